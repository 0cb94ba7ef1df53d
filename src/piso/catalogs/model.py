"""The in-memory galaxy catalog: one numpy array per quantity."""

from dataclasses import dataclass, field
from functools import cached_property

import astropy.units as u
import numpy as np
from astropy.table import Table

__all__ = ["GalaxyCatalog", "M_B_SUN", "M_K_SUN"]

#: Absolute B magnitude of the Sun (Vega), the GLADE/GLADE+ convention
#: (Dálya et al. 2018, 2022). Willmer (2018, ApJS 236, 47) gives 5.44 for
#: Johnson B; the 0.04 mag difference is a 4% scale on every L_B.
M_B_SUN = 5.48

#: Absolute 2MASS K_s magnitude of the Sun (Vega), Willmer (2018, ApJS 236, 47,
#: Table 3). Older values range 3.28-3.33 (Binney & Merrifield 1998; Bell+2003),
#: i.e. a few per cent in L_K.
M_K_SUN = 3.27

_FLOAT_FIELDS = ("ra_deg", "dec_deg", "distance_mpc", "mag_b", "mag_k", "mass_msun", "sfr_msun_yr")


def _luminosity(mag, distance_mpc, m_sun):
    """Luminosity in solar units from apparent magnitude and luminosity distance.

    No K-correction or extinction correction is applied.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        abs_mag = mag - 5 * np.log10(distance_mpc) - 25
        return 10 ** (-0.4 * (abs_mag - m_sun))


@dataclass(eq=False)
class GalaxyCatalog:
    """Galaxies as plain numpy arrays (hot loops use these), one row per galaxy."""

    id: np.ndarray
    """The catalog's own identifier (GLADE no, objname, name, ... or row number), str."""

    ra_deg: np.ndarray
    """Right ascension, ICRS, degrees in [0, 360)."""

    dec_deg: np.ndarray
    """Declination, ICRS, degrees in [-90, 90]."""

    distance_mpc: np.ndarray
    """Luminosity distance in Mpc; NaN where unknown."""

    mag_b: np.ndarray
    """Apparent B magnitude; NaN if missing."""

    mag_k: np.ndarray
    """Apparent K(s) magnitude; NaN if missing."""

    mass_msun: np.ndarray
    """Stellar mass in Msun (linear); NaN if missing."""

    sfr_msun_yr: np.ndarray
    """Star-formation rate in Msun/yr; NaN if missing."""

    source: str = ""
    """Where the galaxies came from (file path or description)."""

    name: str = ""
    """Short catalog name, e.g. ``"GLADE+"`` or ``"50MGC"``."""

    extra: dict = field(default_factory=dict)
    """Other per-galaxy arrays kept from the input (e.g. GLADE+ merger rate)."""

    def __post_init__(self):
        self.id = np.asarray(self.id).astype(str)
        for name in _FLOAT_FIELDS:
            setattr(self, name, np.asarray(getattr(self, name), dtype=np.float64))
        self.extra = {key: np.asarray(value) for key, value in self.extra.items()}
        n = len(self.id)
        lengths = {name: len(getattr(self, name)) for name in _FLOAT_FIELDS}
        lengths.update({f"extra[{key!r}]": len(value) for key, value in self.extra.items()})
        bad = {name: length for name, length in lengths.items() if length != n}
        if bad:
            raise ValueError(f"GalaxyCatalog arrays differ in length from id ({n}): {bad}")

    def __len__(self):
        return len(self.id)

    def __repr__(self):
        label = self.name or "GalaxyCatalog"
        return f"<GalaxyCatalog {label!r}: {len(self)} galaxies from {self.source!r}>"

    def select(self, mask_or_index):
        """Subset of the galaxies, with every array (``extra`` too) cut the same way.

        Parameters
        ----------
        mask_or_index : array of bool, array of int, or slice
            A boolean mask of length ``len(self)``, integer row indices, or a slice.

        Returns
        -------
        GalaxyCatalog
        """
        key = mask_or_index
        if not isinstance(key, slice):
            key = np.asarray(key)
            if key.dtype == bool:
                if key.shape != (len(self),):
                    raise IndexError(
                        f"boolean mask has shape {key.shape}, catalog has {len(self)} rows"
                    )
            elif key.dtype.kind not in "iu":
                raise IndexError(f"cannot select rows with an array of dtype {key.dtype}")
        return GalaxyCatalog(
            id=self.id[key],
            **{name: getattr(self, name)[key] for name in _FLOAT_FIELDS},
            source=self.source,
            name=self.name,
            extra={k: v[key] for k, v in self.extra.items()},
        )

    @cached_property
    def unit_vectors(self):
        """Cartesian unit vectors towards the galaxies, shape (N, 3), float64."""
        ra = np.deg2rad(self.ra_deg)
        dec = np.deg2rad(self.dec_deg)
        cos_dec = np.cos(dec)
        return np.stack([cos_dec * np.cos(ra), cos_dec * np.sin(ra), np.sin(dec)], axis=-1)

    def lum_b(self):
        """B-band luminosity in L_B,sun (``M_B_SUN`` = 5.48); NaN where mag or distance is missing."""
        return _luminosity(self.mag_b, self.distance_mpc, M_B_SUN)

    def lum_k(self):
        """K-band luminosity in L_K,sun (``M_K_SUN`` = 3.27); NaN where mag or distance is missing."""
        return _luminosity(self.mag_k, self.distance_mpc, M_K_SUN)

    def to_table(self):
        """The catalog as an `~astropy.table.Table` with units.

        Columns ``id, ra, dec, distance, mag_b, mag_k, mass, sfr`` and then the
        ``extra`` arrays; :func:`piso.catalogs.read_catalog` reads such a table
        back without a column mapping.
        """
        table = Table(
            {
                "id": self.id,
                "ra": self.ra_deg * u.deg,
                "dec": self.dec_deg * u.deg,
                "distance": self.distance_mpc * u.Mpc,
                "mag_b": self.mag_b * u.mag,
                "mag_k": self.mag_k * u.mag,
                "mass": self.mass_msun * u.solMass,
                "sfr": self.sfr_msun_yr * u.solMass / u.yr,
            },
            meta={"name": self.name, "source": self.source},
        )
        for key, value in self.extra.items():
            table[key] = value
        return table
