"""Tests for piso.catalogs: every shared sample catalog, mapping, validation, synthetic."""

import logging

import astropy.units as u
import numpy as np
import pytest
from astropy.cosmology import Planck18
from astropy.table import Table
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from piso.catalogs import (
    GLADE_PLUS_COLUMNS,
    GalaxyCatalog,
    luminosity_distance_mpc,
    parse_column_map,
    read_catalog,
    read_glade_plus,
    synthetic_catalog,
)
from piso.catalogs.glade import _read_python
from piso.errors import PisoError

# (file, catalog name, rows kept by default, rows in the file per SOURCES.md)
SHARED = [
    ("50MGC_catalog_short.fits.gz", "50MGC", 15_398, 15_424),  # 26 have no bestdist
    ("GW170817_galaxies.csv", "GLADE", 390, 390),
    ("gwemopt_catalog_glade.csv", "GLADE (gwemopt)", 2_000, 2_000),
    ("skyportal_GLADE.csv", "GLADE+", 100, 101),  # GLADE no 31 has d_L null
    ("skyportal_GLADE.txt", "GLADE+", 100, 101),
    ("skyportal_CLU_mini.hdf5", "CLU", 92, 92),
    ("PGAL_S230615az.ecsv", "DESI PGAL", 200, 200),
    ("PGAL_S230601bf.ecsv", "DESI PGAL", 2_000, 2_000),
]

FIELDS = ["ra_deg", "dec_deg", "distance_mpc", "mag_b", "mag_k", "mass_msun", "sfr_msun_yr"]


@pytest.mark.parametrize("filename,name,kept,rows", SHARED)
def test_shared_catalog_loads(catalogs, filename, name, kept, rows):
    cat = read_catalog(catalogs / filename)
    assert (len(cat), cat.name) == (kept, name)
    assert len(read_catalog(catalogs / filename, missing_distance="keep")) == rows
    assert np.all((cat.ra_deg >= 0) & (cat.ra_deg < 360) & (np.abs(cat.dec_deg) <= 90))
    assert np.all(cat.distance_mpc > 0)
    assert cat.id.dtype.kind == "U" and all(len(v) for v in cat.id)
    n = len(cat)
    assert all(getattr(cat, f).shape == (n,) and getattr(cat, f).dtype == np.float64 for f in FIELDS)
    assert np.allclose(np.linalg.norm(cat.unit_vectors, axis=1), 1)


def test_missing_distance_logged(catalogs, caplog):
    with caplog.at_level(logging.WARNING, logger="piso.catalogs"):
        read_catalog(catalogs / "50MGC_catalog_short.fits.gz")
    assert "dropped 26 of 15424" in caplog.text


def test_50mgc_ngc4993(catalogs):
    cat = read_catalog(catalogs / "50MGC_catalog_short.fits.gz")
    (i,) = np.flatnonzero(cat.id == "NGC4993")
    assert cat.ra_deg[i] == pytest.approx(197.4488, abs=1e-4)
    assert cat.dec_deg[i] == pytest.approx(-23.3839, abs=1e-4)
    assert cat.distance_mpc[i] == pytest.approx(40.7, abs=0.05)
    assert np.log10(cat.mass_msun[i]) == pytest.approx(10.57, abs=0.005)
    assert np.isfinite(cat.mass_msun).sum() == 11_740  # SOURCES.md: logmass finite for 11,740


def test_glade_v23_ngc4993(catalogs):
    cat = read_catalog(catalogs / "GW170817_galaxies.csv")
    i = np.flatnonzero((np.abs(cat.distance_mpc - 33.8) < 0.05) & np.isclose(cat.mag_b, 12.87))
    assert len(i) == 1
    assert cat.ra_deg[i[0]] == pytest.approx(197.45, abs=0.01)


def test_column_contents(catalogs):
    clu = read_catalog(catalogs / "skyportal_CLU_mini.hdf5")
    counts = [np.isfinite(clu.mass_msun).sum(), np.isfinite(clu.sfr_msun_yr).sum(), np.isfinite(clu.mag_b).sum()]
    assert counts == [89, 62, 76]
    gwemopt = read_catalog(catalogs / "gwemopt_catalog_glade.csv")
    assert np.isfinite(gwemopt.mag_b).sum() == np.isfinite(gwemopt.mag_k).sum() == 371
    assert gwemopt.id[0] == "0"  # PGC is mostly '<NA>', so the index column is the id
    pgal = read_catalog(catalogs / "PGAL_S230615az.ecsv")
    assert np.allclose(pgal.distance_mpc, Planck18.luminosity_distance(pgal.extra["z"]).to_value(u.Mpc))
    assert pgal.extra["p_gal"].shape == (200,)


def test_glade_plus_text_and_csv_agree(catalogs):
    """Two independent readers (pyarrow text, astropy CSV) of the same 101 rows."""
    txt = read_glade_plus(catalogs / "skyportal_GLADE.txt", missing_distance="keep")
    csv = read_catalog(catalogs / "skyportal_GLADE.csv", missing_distance="keep")
    assert len(txt) == len(csv) == 101
    np.testing.assert_array_equal(txt.id, csv.id)
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(txt, f), getattr(csv, f), err_msg=f)
    for key in ["dist_flag", "mass_flag", "merger_rate_log10_gyr"]:
        np.testing.assert_array_equal(txt.extra[key], csv.extra[key], err_msg=key)
    # The CSV rounds z_cmb to ~7 significant digits.
    np.testing.assert_allclose(txt.extra["z_cmb"], csv.extra["z_cmb"], rtol=1e-6, atol=1e-9)
    assert np.isfinite(txt.mass_msun).sum() == 12
    assert np.nanmin(txt.mass_msun) > 1e8  # M* column is in 1e10 Msun


def test_glade_plus_slow_path_agrees(catalogs):
    path = catalogs / "skyportal_GLADE.txt"
    fast = read_glade_plus(path)
    slow = _read_python(path)
    assert np.array_equal(slow["d_L"][np.isfinite(slow["d_L"])], fast.distance_mpc)


def test_glade_plus_quasars_dropped(catalogs, tmp_path):
    lines = (catalogs / "skyportal_GLADE.txt").read_text().splitlines()
    fields = lines[1].split(" ")
    fields[7] = "Q"
    lines[1] = " ".join(fields)
    path = tmp_path / "glade.txt"
    path.write_text("\n".join(lines) + "\n")
    cat = read_catalog(path)
    assert len(cat) == 99 and "2" not in cat.id


def test_glade_plus_wrong_field_count(catalogs, tmp_path):
    lines = (catalogs / "skyportal_GLADE.txt").read_text().splitlines()
    lines[4] = lines[4].rsplit(" ", 1)[0]  # line 5 loses its last field
    path = tmp_path / "glade.txt"
    path.write_text("\n".join(lines) + "\n")
    for reader in (read_glade_plus, read_catalog):
        with pytest.raises(PisoError, match=r"glade\.txt: line 5 has 39 fields"):
            reader(path)


def test_glade_plus_bad_number(catalogs, tmp_path):
    lines = (catalogs / "skyportal_GLADE.txt").read_text().splitlines()
    fields = lines[2].split(" ")
    fields[32] = "abc"
    lines[2] = " ".join(fields)
    path = tmp_path / "glade.txt"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(PisoError, match=r"line 3, column 33 \(d_L\): cannot read 'abc'"):
        read_glade_plus(path)


def test_glade_plus_any_whitespace(catalogs, tmp_path):
    text = (catalogs / "skyportal_GLADE.txt").read_text().replace(" ", " \t ")
    path = tmp_path / "glade.txt"
    path.write_text(text)
    a = read_glade_plus(path)
    b = read_glade_plus(catalogs / "skyportal_GLADE.txt")
    assert np.array_equal(a.distance_mpc, b.distance_mpc) and np.array_equal(a.id, b.id)


def test_glade_plus_columns_list():
    assert len(GLADE_PLUS_COLUMNS) == 40
    assert GLADE_PLUS_COLUMNS[32] == "d_L" and GLADE_PLUS_COLUMNS[35] == "M*"


# --- mapping -----------------------------------------------------------------


def test_parse_column_map():
    assert parse_column_map("ra=RAJ2000, dec=DEJ2000,distance=Dist,mag_b=Bmag,id=PGC") == {
        "ra": "RAJ2000", "dec": "DEJ2000", "distance": "Dist", "mag_b": "Bmag", "id": "PGC",
    }  # fmt: skip
    assert parse_column_map("id=GLADE no,distance=") == {"id": "GLADE no", "distance": None}
    for bad, match in [("ra", "not FIELD=COLUMN"), ("foo=x", "unknown field 'foo'"), ("ra=a,ra=b", "twice")]:
        with pytest.raises(PisoError, match=match):
            parse_column_map(bad)


def test_mapping_overrides(catalogs):
    path = catalogs / "GW170817_galaxies.csv"
    auto = read_catalog(path)
    mapped = read_catalog(path, columns="distance=DistGWGC,mag_b=BmagHyp,mag_k=Kmag2MPZ")
    table = Table.read(path, format="ascii.csv")
    np.testing.assert_array_equal(mapped.distance_mpc, table["DistGWGC"])
    np.testing.assert_array_equal(mapped.mag_b, table["BmagHyp"])
    np.testing.assert_array_equal(mapped.mag_k, table["Kmag2MPZ"])
    np.testing.assert_array_equal(mapped.ra_deg, auto.ra_deg)
    # Case-insensitive, and a mapped redshift replaces the auto-detected distance.
    gwemopt = read_catalog(catalogs / "gwemopt_catalog_glade.csv", columns={"REDSHIFT": "Z", "id": "HyperLEDA"})
    assert gwemopt.id[1] == "IC1587"
    np.testing.assert_allclose(gwemopt.distance_mpc, luminosity_distance_mpc(gwemopt.extra["z"]))
    # Turning distance off keeps every row with NaN distance.
    nodist = read_catalog(catalogs / "50MGC_catalog_short.fits.gz", columns="distance=")
    assert len(nodist) == 15_424 and np.isnan(nodist.distance_mpc).all()


def test_units_honoured(tmp_path):
    table = Table(
        {
            "name": ["a", "b"],
            "ra": [1.0, 23.0] * u.hourangle,
            "dec": [0.1, -0.2] * u.rad,
            "distance": [40_000.0, 5e3] * u.kpc,
            "mstar": [1e10, 2e10] * u.solMass,
        }
    )
    path = tmp_path / "units.ecsv"
    table.write(path)
    cat = read_catalog(path)
    np.testing.assert_allclose(cat.ra_deg, [15, 345])
    np.testing.assert_allclose(cat.dec_deg, np.rad2deg([0.1, -0.2]))
    np.testing.assert_allclose(cat.distance_mpc, [40, 5])
    np.testing.assert_allclose(cat.mass_msun, [1e10, 2e10])


@pytest.mark.parametrize("ext", ["ecsv", "fits", "parquet", "hdf5", "csv"])
def test_to_table_round_trip(catalogs, tmp_path, ext):
    cat = read_catalog(catalogs / "skyportal_CLU_mini.hdf5")
    table = cat.to_table()
    assert table["distance"].unit == u.Mpc and table["mass"].unit == u.solMass
    path = tmp_path / f"cat.{ext}"
    kwargs = {"path": "data", "serialize_meta": True} if ext == "hdf5" else {}
    table.write(path, **kwargs)
    back = read_catalog(path)
    np.testing.assert_array_equal(back.id, cat.id)
    for f in FIELDS:
        np.testing.assert_allclose(getattr(back, f), getattr(cat, f), rtol=1e-12, err_msg=f)


def test_luminosities(catalogs):
    cat = read_catalog(catalogs / "GW170817_galaxies.csv")
    lum_b, lum_k = cat.lum_b(), cat.lum_k()
    abs_b = cat.mag_b - 5 * np.log10(cat.distance_mpc * 1e5)
    np.testing.assert_allclose(lum_b, 10 ** (-0.4 * (abs_b - 5.48)))
    assert np.all((lum_b > 1e6) & (lum_b < 1e12) & (lum_k > 1e6) & (lum_k < 1e13))
    assert np.isnan(read_catalog(catalogs / "50MGC_catalog_short.fits.gz").lum_b()).all()


# --- bad input ---------------------------------------------------------------


def _csv(tmp_path, text, name="bad.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_nonexistent_path(tmp_path):
    with pytest.raises(PisoError, match="nope.csv: no such catalog file"):
        read_catalog(tmp_path / "nope.csv")


def test_no_ra_dec_column(tmp_path):
    path = _csv(tmp_path, "x,y,dist\n1,2,3\n")
    with pytest.raises(PisoError, match=r"bad\.csv: no RA/Dec column found among 'x', 'y', 'dist'.*--columns"):
        read_catalog(path)


def test_mapped_column_missing(tmp_path):
    path = _csv(tmp_path, "ra,dec,dist\n1,2,3\n")
    with pytest.raises(PisoError, match=r"bad\.csv: column 'Distance' \(given for distance\) not found"):
        read_catalog(path, columns={"distance": "Distance"})
    with pytest.raises(PisoError, match="unknown field 'dist'"):
        read_catalog(path, columns={"dist": "dist"})


def test_negative_distance(tmp_path, caplog):
    path = _csv(tmp_path, "name,ra,dec,dist\ng1,1,2,3\ng2,1,2,-3\ng3,1,2,-4\ng4,1,2,inf\n")
    with pytest.raises(PisoError, match=r"bad\.csv: 3 row\(s\) with a negative.*column 'dist'.*row 2 \(id 'g2'\)"):
        read_catalog(path)
    with caplog.at_level(logging.WARNING, logger="piso.catalogs"):
        cat = read_catalog(path, drop_invalid=True)
    assert list(cat.id) == ["g1"] and "3 row(s)" in caplog.text


def test_nan_ra(tmp_path):
    path = _csv(tmp_path, "name,ra,dec,dist\ng1,1,2,3\ng2,nan,2,3\n")
    with pytest.raises(PisoError, match=r"bad\.csv: 1 row\(s\) with RA outside.*'ra'/'dec'.*row 2 \(id 'g2'\)"):
        read_catalog(path)
    path = _csv(tmp_path, "name,ra,dec,dist\ng1,1,2,3\ng2,1,,3\n")
    with pytest.raises(PisoError, match=r"row 2 \(id 'g2'\)"):
        read_catalog(path)


def test_out_of_range_position(tmp_path):
    path = _csv(tmp_path, "ra,dec,dist\n-1,2,3\n10,95,3\n360,0,3\n")
    with pytest.raises(PisoError, match=r"2 row\(s\).*row 1 \(id '1'\): RA=-1.0"):
        read_catalog(path)
    cat = read_catalog(path, drop_invalid=True)
    assert list(cat.ra_deg) == [0.0]  # RA = 360 is RA = 0


def test_bad_number_in_column(tmp_path):
    path = _csv(tmp_path, "ra,dec,dist\n1,2,3\n1,2,far\n")
    with pytest.raises(PisoError, match=r"bad\.csv: column 'dist' row 2: cannot read 'far'"):
        read_catalog(path)


def test_bad_redshift(tmp_path):
    path = _csv(tmp_path, "ra,dec,z\n1,2,0.01\n1,2,-0.001\n")
    with pytest.raises(PisoError, match=r"1 row\(s\) with a zero, negative or infinite redshift.*'z'"):
        read_catalog(path)
    assert len(read_catalog(path, drop_invalid=True)) == 1


def test_unreadable_file(tmp_path):
    path = tmp_path / "junk.fits"
    path.write_bytes(b"SIMPLE  = garbage" + b"\0" * 100)
    with pytest.raises(PisoError, match=r"junk\.fits: cannot read as fits table"):
        read_catalog(path)
    path = tmp_path / "junk.bin"
    path.write_bytes(bytes(range(256)))
    with pytest.raises(PisoError, match=r"junk\.bin: unknown binary format"):
        read_catalog(path)


def test_mapping_on_glade_plus_text_rejected(catalogs):
    with pytest.raises(PisoError, match="fixed column layout"):
        read_catalog(catalogs / "skyportal_GLADE.txt", columns="ra=RA")


# --- redshift -> distance ----------------------------------------------------


def test_redshift_distance_planck18():
    z = np.array([0.001, 0.01, 0.1, 0.5, 1.0, 2.0])
    expected = Planck18.luminosity_distance(z).to_value(u.Mpc)
    np.testing.assert_allclose(luminosity_distance_mpc(z), expected, rtol=1e-6)
    assert np.isnan(luminosity_distance_mpc([np.nan]))[0]


def test_redshift_distance_interpolated():
    """Above 10^5 redshifts the interpolated path is used; still within 1e-6."""
    z = np.random.default_rng(1).uniform(0.0, 1.0, 100_001)
    z[0] = 0.0
    got = luminosity_distance_mpc(z)
    check = np.r_[1:100_001:997]
    np.testing.assert_allclose(got[check], Planck18.luminosity_distance(z[check]).to_value(u.Mpc), rtol=1e-6)
    assert got[0] == 0


def test_unknown_cosmology():
    with pytest.raises(PisoError, match="unknown cosmology 'Planck99'"):
        luminosity_distance_mpc([0.1], "Planck99")


# --- GalaxyCatalog and synthetic catalogs ------------------------------------


def _catalog(n, seed=0):
    rng = np.random.default_rng(seed)
    return GalaxyCatalog(
        id=np.arange(n).astype(str),
        ra_deg=rng.uniform(0, 360, n),
        dec_deg=rng.uniform(-90, 90, n),
        distance_mpc=rng.uniform(1, 100, n),
        mag_b=rng.uniform(10, 20, n),
        mag_k=rng.uniform(10, 20, n),
        mass_msun=rng.uniform(1e8, 1e11, n),
        sfr_msun_yr=rng.uniform(0, 10, n),
        extra={"flag": np.arange(n)},
    )


@settings(max_examples=50, deadline=None)
@given(n=st.integers(0, 50), data=st.data())
def test_select_keeps_arrays_aligned(n, data):
    cat = _catalog(n)
    mask = np.array(data.draw(st.lists(st.booleans(), min_size=n, max_size=n)), dtype=bool)
    index = np.array(data.draw(st.lists(st.integers(0, max(n - 1, 0)), max_size=20 if n else 0)), dtype=int)
    for key in (mask, index):
        sub = cat.select(key)
        rows = sub.extra["flag"]
        assert len(sub) == len(rows)
        np.testing.assert_array_equal(sub.id, cat.id[rows])
        for f in FIELDS:
            np.testing.assert_array_equal(getattr(sub, f), getattr(cat, f)[rows])
        np.testing.assert_array_equal(sub.unit_vectors, cat.unit_vectors[rows])


def test_select_rejects_bad_mask():
    with pytest.raises(IndexError):
        _catalog(5).select(np.ones(4, bool))


@settings(max_examples=30, deadline=None)
@given(
    ra=st.floats(0, 359.99),
    dec=st.floats(-90, 90),
    radius=st.floats(0.1, 180),
    d_lo=st.floats(0, 500),
    width=st.floats(1, 500),
    seed=st.integers(0, 2**32 - 1),
)
def test_synthetic_inside_cap(ra, dec, radius, d_lo, width, seed):
    cat = synthetic_catalog(200, center=(ra, dec), radius_deg=radius, distance_range=(d_lo, d_lo + width), seed=seed)
    centre = np.array([np.cos(np.deg2rad(dec)) * np.cos(np.deg2rad(ra)),
                       np.cos(np.deg2rad(dec)) * np.sin(np.deg2rad(ra)),
                       np.sin(np.deg2rad(dec))])  # fmt: skip
    sep = np.rad2deg(np.arccos(np.clip(cat.unit_vectors @ centre, -1, 1)))
    assert np.all(sep <= radius + 1e-6)
    assert np.all((cat.distance_mpc >= d_lo) & (cat.distance_mpc <= d_lo + width))
    assert np.all((cat.ra_deg >= 0) & (cat.ra_deg < 360) & (np.abs(cat.dec_deg) <= 90))


def test_synthetic_distance_and_sky_distribution():
    d_lo, d_hi = 20.0, 200.0
    cat = synthetic_catalog(5000, distance_range=(d_lo, d_hi), seed=42)
    cdf = lambda d: (d**3 - d_lo**3) / (d_hi**3 - d_lo**3)  # noqa: E731
    assert stats.kstest(cat.distance_mpc, cdf).pvalue > 1e-3
    # Isotropic: sin(dec) uniform on [-1, 1], RA uniform.
    assert stats.kstest(np.sin(np.deg2rad(cat.dec_deg)), "uniform", args=(-1, 2)).pvalue > 1e-3
    assert stats.kstest(cat.ra_deg, "uniform", args=(0, 360)).pvalue > 1e-3


def test_synthetic_reproducible_and_masses(catalogs):
    a = synthetic_catalog(100, center=(197.45, -23.38), radius_deg=10, seed=7)
    b = synthetic_catalog(100, center=(197.45, -23.38), radius_deg=10, seed=7)
    assert all(np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True) for f in FIELDS)
    assert np.median(np.log10(a.mass_msun)) == pytest.approx(10, abs=0.2)
    ref = read_catalog(catalogs / "skyportal_CLU_mini.hdf5")
    c = synthetic_catalog(300, seed=1, mass_from=ref)
    assert np.isin(c.mass_msun, ref.mass_msun).all()
    box = synthetic_catalog(300, ra_range=(350, 10), dec_range=(-10, 10), seed=3)
    assert np.all(((box.ra_deg >= 350) | (box.ra_deg <= 10)) & (np.abs(box.dec_deg) <= 10))
