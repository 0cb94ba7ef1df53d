"""Well-known column names, and the catalogs they come from.

:func:`piso.catalogs.read_catalog` looks a table's columns up here
(case-insensitively, first match wins) when the user gives no mapping.
The lists cover the shared sample catalogs (see ``shared/data/SOURCES.md``):

========================  =====================================================
Catalog                   Columns used
========================  =====================================================
50MGC (Ohlson+2024)       objname, ra, dec, bestdist, logmass
GLADE v2.3 (VizieR)       (index), RAJ2000, DEJ2000, Dist, Bmag, Kmag2
gwemopt GLADE selection   (index), ra, dec, distmpc, magb, magk
GLADE+ CSV with header    handled by :mod:`piso.catalogs.glade` (40 columns)
CLU (Cook+2019)           name, ra, dec, distmpc, magb, mstar, sfr_fuv
DESI PGAL lists           TARGET_RA, TARGET_DEC, Z (redshift), P_GAL
piso's own tables         id, ra, dec, distance, mag_b, mag_k, mass, sfr
========================  =====================================================
"""

#: Keys of a column mapping, with what each means.
FIELDS = {
    "id": "galaxy identifier",
    "ra": "right ascension (deg, or the column's unit)",
    "dec": "declination (deg, or the column's unit)",
    "distance": "luminosity distance (Mpc, or the column's unit)",
    "redshift": "redshift, converted to luminosity distance if there is no distance column",
    "mag_b": "apparent B magnitude",
    "mag_k": "apparent K(s) magnitude",
    "mass": "stellar mass (Msun, linear)",
    "log_mass": "log10 stellar mass (Msun)",
    "sfr": "star-formation rate (Msun/yr)",
}

#: Column names tried for each field, in order of preference (compared lower-case).
ALIASES = {
    "id": ["id", "glade no", "glade_no", "objname", "name", "galaxy", "objid",
           "pgc", "pgc no", "pgc_no", "leda"],
    "ra": ["ra", "ra_deg", "raj2000", "ra_icrs", "radeg", "target_ra", "_raj2000", "alpha"],
    "dec": ["dec", "dec_deg", "dej2000", "decj2000", "de_icrs", "dedeg", "target_dec",
            "_dej2000", "delta", "de"],
    "distance": ["distance", "distance_mpc", "dist", "distmpc", "dist_mpc", "bestdist",
                 "d_l", "dl", "lumdist", "dist_lum"],
    "redshift": ["redshift", "z", "z_cmb", "zcmb", "z_helio", "zhelio", "zspec", "z_spec"],
    "mag_b": ["mag_b", "magb", "bmag", "b_mag", "bmag_gwgc"],
    "mag_k": ["mag_k", "magk", "kmag", "kmag2", "ksmag", "mag_ks", "k_mag", "ks"],
    "mass": ["mass", "mass_msun", "mstar", "m_star", "stellar_mass", "smass_msun"],
    "log_mass": ["log_mass", "logmass", "logmstar", "log_mstar", "lmass", "logm"],
    "sfr": ["sfr", "sfr_msun_yr", "sfr_fuv", "sfr_ha", "sfr_total"],
}

#: Fields that are alternatives for one quantity: mapping one by hand turns
#: off auto-detection of the others.
GROUPS = [("distance", "redshift"), ("mass", "log_mass")]

#: Numeric columns copied into ``GalaxyCatalog.extra`` when present (lower-case name -> key).
EXTRA_ALIASES = {"p_gal": "p_gal", "pgal": "p_gal"}

#: Index-like names given to a CSV's unnamed first column (astropy, pandas).
INDEX_NAMES = {"", "col0", "col1", "unnamed: 0", "index"}

#: Strings that mean "no value" in text columns.
MISSING_STRINGS = {"", "null", "nan", "none", "--", "---", "<na>", "n/a", "na"}


def guess_name(colnames, default=""):
    """Short catalog name recognised from a table's columns, else ``default``.

    Parameters
    ----------
    colnames : iterable of str
        The table's column names.
    default : str
        Returned when no known catalog matches (e.g. the file's stem).

    Returns
    -------
    str
    """
    cols = {c.lower() for c in colnames}
    if {"objname", "bestdist", "logmass"} <= cols:
        return "50MGC"
    if {"glade no", "object type flag", "d_l", "m*"} <= cols:
        return "GLADE+"
    if {"raj2000", "dej2000", "dist", "bmag"} <= cols:
        return "GLADE"
    if {"distmpc", "magb", "magk", "gwgc", "pgc"} <= cols:
        return "GLADE (gwemopt)"
    if {"distmpc", "mstar", "sfr_fuv"} <= cols:
        return "CLU"
    if {"target_ra", "target_dec", "z", "p_gal"} <= cols:
        return "DESI PGAL"
    return default
