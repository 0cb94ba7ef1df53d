"""Azimuthally symmetric primary-beam power patterns, cut at a power point.

The PISO paper counts a galaxy as "contained within the beam" out to about the
10 % power point of the primary beam (Rana & Mooley 2019, footnote in §2), and
weights it by the beam power there. Every model here gives

* :meth:`PrimaryBeam.response_arcmin` -- power response (1 on axis) for offsets
  in arcmin, plain numpy, for hot loops;
* :meth:`PrimaryBeam.radius_at` -- the offset where the response first falls to
  a power level;
* :attr:`PrimaryBeam.fwhm` and :attr:`PrimaryBeam.cut_radius` (radius at
  :attr:`PrimaryBeam.cutoff`).

Models
------
:class:`PolynomialBeam`
    VLA (Perley 2016, EVLA Memo 195, as tabulated in CASA) and uGMRT (2022).
:class:`InversePolynomialBeam`
    ATCA, MIRIAD ``pb.for`` IPOLY fits.
:class:`CosineTaperBeam`
    MeerKAT katbeam JimBeam (2020) or Mauch et al. (2020).
:class:`GaussianBeam`
    Any telescope, given a FWHM.
:class:`TabulatedBeam`
    A user's own radial profile.

Every model is zero beyond its first null or the end of its valid range, so a
response is always in [0, 1] and never rises again with offset. The
coefficient tables are package data (``piso/data/beams``; see the README there
for provenance).

Examples
--------
>>> import astropy.units as u
>>> beam = get_beam("vla", 3 * u.GHz)
>>> beam.name
'VLA Perley 2016 (3052 MHz entry)'
>>> round(beam.cut_radius_arcmin, 2)
11.64
"""

from __future__ import annotations

import abc
import csv
import functools
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import astropy.units as u
import numpy as np
from scipy.optimize import brentq

from .errors import PisoError
from .units import parse_quantity

__all__ = [
    "PrimaryBeam",
    "PolynomialBeam",
    "InversePolynomialBeam",
    "CosineTaperBeam",
    "GaussianBeam",
    "TabulatedBeam",
    "BEAM_MODELS",
    "get_beam",
    "parse_beam_spec",
]

#: Beam model names accepted by :func:`get_beam` and :func:`parse_beam_spec`.
BEAM_MODELS = ("vla", "ugmrt", "atca", "meerkat", "meerkat-mauch", "gaussian", "table")

#: katbeam JimBeam taper constant: half power at rho = r/FWHM = 0.5.
KATBEAM_TAPER = 1.18896

#: Mauch et al. (2020) taper constant (eqn 3).
MAUCH_TAPER = 1.189

_XTOL_ARCMIN = 1e-9  # root-finding tolerance; the API promises 1e-6 arcmin


# ---------------------------------------------------------------------------
# Package data


def _read_csv_rows(name):
    """Rows (dicts of str) of a packaged coefficient CSV, ``#`` lines skipped."""
    text = resources.files("piso").joinpath("data", "beams", name).read_text(encoding="utf-8")
    lines = [line for line in text.splitlines() if line.strip() and not line.startswith("#")]
    return list(csv.DictReader(lines))


def _float(text):
    return float(text) if text.strip() else 0.0


@functools.lru_cache(maxsize=None)
def _vla_table():
    """Perley (2016) table: (frequencies in MHz, (N, 4) array of a, b, c, d)."""
    rows = _read_csv_rows("vla_perley2016_pb_coeffs.csv")
    freqs = np.array([float(r["freq_MHz"]) for r in rows])
    coeffs = np.array([[_float(r[k]) for k in "abcd"] for r in rows])
    order = np.argsort(freqs, kind="stable")
    freqs, coeffs = freqs[order], coeffs[order]
    freqs.setflags(write=False)
    coeffs.setflags(write=False)
    return freqs, coeffs


@functools.lru_cache(maxsize=None)
def _ugmrt_table():
    """uGMRT "Source A" (EveryBeam / NCRA 2022) rows: (band, lo, hi, (a, b, c, d))."""
    out = []
    for r in _read_csv_rows("ugmrt_pb_coeffs.csv"):
        if r["source"].strip() != "2022":
            continue
        lo, hi = (float(v) for v in r["range_MHz"].split("-"))
        # The CSV holds the full values (a = -3.263e-3); convert to Perley units.
        coeffs = (_float(r["a"]) / 1e-3, _float(r["b"]) / 1e-7,
                  _float(r["c"]) / 1e-10, _float(r["d"]) / 1e-13)
        out.append((r["band"].strip(), lo, hi, coeffs))
    return tuple(sorted(out, key=lambda row: row[1]))


@functools.lru_cache(maxsize=None)
def _atca_table():
    """MIRIAD ATCA fits used for selection: (name, lo_GHz, hi_GHz, (c0..c4), cutoff).

    ``ATCA_S_old`` (pre-CABB 2.1-2.6 GHz fit) is left out: the seven CABB
    16 cm sub-band fits supersede it.
    """
    out = []
    for r in _read_csv_rows("atca_miriad_pb_coeffs.csv"):
        if r["name"].strip() == "ATCA_S_old":
            continue
        coeffs = tuple(_float(r[k]) for k in ("c0", "c1", "c2", "c3", "c4"))
        out.append((r["name"].strip(), float(r["f_lo_GHz"]), float(r["f_hi_GHz"]),
                    coeffs, float(r["cutoff"])))
    return tuple(sorted(out, key=lambda row: row[1]))


@functools.lru_cache(maxsize=None)
def _meerkat_table():
    """katbeam mean FWHM per band: {band: (freq_MHz array, mean FWHM arcmin array)}."""
    cols = ("Hx_fwhm_arcmin", "Hy_fwhm_arcmin", "Vx_fwhm_arcmin", "Vy_fwhm_arcmin")
    bands = {}
    for r in _read_csv_rows("meerkat_katbeam_2020_fwhm_squint.csv"):
        band = r["model"].split("-")[2]  # MKAT-AA-<band>-JIM-2020
        bands.setdefault(band, []).append((float(r["freq_MHz"]), np.mean([float(r[c]) for c in cols])))
    out = {}
    for band, pairs in bands.items():
        pairs.sort()
        freqs = np.array([p[0] for p in pairs])
        fwhm = np.array([p[1] for p in pairs])
        freqs.setflags(write=False)
        fwhm.setflags(write=False)
        out[band] = (freqs, fwhm)
    return out


# MeerKAT digitised band edges in MHz (FACTS.md §2.1). S starts at the L upper
# edge so there is no gap; 1712-1750 MHz is a short extrapolation of S.
_MEERKAT_RANGES = {"UHF": (544.0, 1088.0), "L": (856.0, 1712.0), "S": (1712.0, 3500.0)}


def _nearest_vla_index(freq_mhz):
    """Index of the Perley entry CASA ``PBMath1DEVLA::nearestVPArray`` picks.

    CASA takes ``lower_bound`` (first key >= f) and its predecessor, and keeps
    the predecessor only if strictly nearer: ties go to the higher key.
    Frequencies outside the table take the end entry.
    """
    freqs, _ = _vla_table()
    i = int(np.searchsorted(freqs, freq_mhz, side="left"))
    if i == len(freqs):
        return i - 1
    if i == 0:
        return 0
    return i - 1 if abs(freq_mhz - freqs[i - 1]) < abs(freqs[i] - freq_mhz) else i


def _pick_range(rows, value, lo_index=1, hi_index=2):
    """The row whose [lo, hi] contains ``value``, else the nearest (first on ties)."""
    def distance(row):
        return max(row[lo_index] - value, value - row[hi_index], 0.0)
    return min(rows, key=distance)


# ---------------------------------------------------------------------------
# Validation helpers


def _as_frequency(value, what="frequency"):
    """A positive, finite frequency Quantity in GHz (bare numbers are refused)."""
    if not isinstance(value, (u.Quantity, str)):
        raise PisoError(f"{what}: {value!r} has no unit (give e.g. '3GHz')")
    q = parse_quantity(value, u.GHz, name=what)
    if not (q.isscalar and np.isfinite(q.value) and q.value > 0):
        raise PisoError(f"{what}: must be a positive frequency, got {value}")
    return q


def _as_angle(value, what):
    """A positive, finite angle Quantity in arcmin (bare numbers are refused)."""
    if not isinstance(value, (u.Quantity, str)):
        raise PisoError(f"{what}: {value!r} has no unit (give e.g. '14arcmin')")
    q = parse_quantity(value, u.arcmin, name=what)
    if not (q.isscalar and np.isfinite(q.value) and q.value > 0):
        raise PisoError(f"{what}: must be a positive angle, got {value}")
    return q


def _as_level(value, what="cutoff"):
    try:
        level = float(value)
    except (TypeError, ValueError):
        raise PisoError(f"{what}: {value!r} is not a number") from None
    if not 0.0 < level <= 1.0:
        raise PisoError(f"{what}: power level must be in (0, 1], got {value}")
    return level


def _first_positive_root(poly):
    """Smallest positive real root of a numpy Polynomial, polished; inf if none."""
    if poly.degree() < 1:
        return math.inf
    candidates = sorted(z.real for z in poly.roots()
                        if z.real > 0 and abs(z.imag) <= 1e-9 * max(1.0, abs(z)))
    if not candidates:
        return math.inf
    y = candidates[0]
    lo, hi = 0.999 * y, 1.001 * y
    if poly(lo) * poly(hi) < 0:
        y = brentq(poly, lo, hi, xtol=1e-14 * y, rtol=4 * np.finfo(float).eps)
    return float(y)


# ---------------------------------------------------------------------------
# Base class


class PrimaryBeam(abc.ABC):
    """Azimuthally symmetric primary-beam power response, cut at a power level.

    Concrete models are frozen dataclasses with the attributes below.
    Subclasses implement :meth:`response_arcmin` and set ``_support_arcmin``
    (offset beyond which the response is 0) and ``_floor`` (lowest level the
    response reaches continuously, just inside the support).
    """

    frequency: u.Quantity
    """Observing frequency."""

    cutoff: float
    """Power level at which the beam is cut: galaxies closer than
    :attr:`cut_radius` are "contained in the beam" (paper: 0.1)."""

    name: str
    """Human-readable model name, e.g. ``'VLA Perley 2016 (3052 MHz entry)'``."""

    _support_arcmin = math.inf
    _floor = 0.0

    @abc.abstractmethod
    def response_arcmin(self, offset_arcmin):
        """Power response for offsets in arcmin (hot path, plain numpy).

        Parameters
        ----------
        offset_arcmin : float or `~numpy.ndarray`
            Angular offsets from the pointing centre in arcmin, any shape. The
            sign is ignored; non-finite offsets give 0.

        Returns
        -------
        `~numpy.ndarray`
            Response in [0, 1]: 1 on axis, non-increasing with offset, 0 beyond
            the first null or the end of the model's valid range.
        """

    _THETA2_TABLE = 1 << 14
    """Intervals of the table :meth:`response_theta2` interpolates (uniform in offset², up to the cut)."""

    def response_theta2(self, theta2_arcmin2):
        """:meth:`response_arcmin` at offsets given by their squares (arcmin²), for the search's hot loops.

        Inside the cut radius the response is linearly interpolated in offset² on a fine table
        (:data:`_THETA2_TABLE` intervals; within ~2e-9 of the model for the smooth models here, see
        ``test_beams``), which avoids a square root and the model's transcendental functions per
        galaxy; beyond the cut it is the model itself. Models with a closed form in offset² or a
        table of their own override this with the exact value.
        """
        theta2 = np.asarray(theta2_arcmin2, dtype=float)
        table = self.__dict__.get("_theta2_table")
        if table is None:
            n = self._THETA2_TABLE
            top = self.cut_radius_arcmin**2 * (1 + 1e-9)
            values = self.response_arcmin(np.sqrt(np.linspace(0.0, top, n + 1)))
            table = (n / top, values[:-1], np.diff(values), n)
            object.__setattr__(self, "_theta2_table", table)
        scale, values, slope, n = table
        x = theta2 * scale
        far = ~(x <= n)  # beyond the table (or NaN): the model itself
        with np.errstate(invalid="ignore"):
            i = np.minimum(x, n - 1).astype(np.intp)
        np.maximum(i, 0, out=i)
        x -= i
        out = values[i] + x * slope[i]
        if far.any():
            out[far] = self.response_arcmin(np.sqrt(np.abs(theta2[far])))
        return out

    def response(self, offset):
        """Power response at angular ``offset`` (a `~astropy.units.Quantity`).

        Returns
        -------
        `~numpy.ndarray`
            As :meth:`response_arcmin`.
        """
        return self.response_arcmin(u.Quantity(offset).to_value(u.arcmin))

    def radius_at(self, level):
        """Smallest offset at which the response falls to ``level``.

        Parameters
        ----------
        level : float
            Power level in (0, 1].

        Returns
        -------
        `~astropy.units.Quantity`
            Offset in arcmin, accurate to better than 1e-6 arcmin.

        Raises
        ------
        PisoError
            If the model is not valid down to ``level``.
        """
        level = _as_level(level, "level")
        if level < self._floor:
            raise PisoError(
                f"{self.name}: the model is valid only down to {self._floor:.3g} of peak power, "
                f"so it has no {level:g} power point; use a cutoff of at least {math.ceil(self._floor * 1e3) / 1e3:g}")
        if level == 1.0:
            return 0.0 * u.arcmin
        hi = self._support_arcmin
        if not math.isfinite(hi):
            hi = 1.0
            while self.response_arcmin(hi) > level:
                hi *= 2.0
        r = brentq(lambda r: float(self.response_arcmin(r)) - level, 0.0, hi,
                   xtol=_XTOL_ARCMIN, rtol=4 * np.finfo(float).eps)
        return r * u.arcmin

    @functools.cached_property
    def fwhm(self):
        """Full width at half power, ``2 * radius_at(0.5)``, in arcmin."""
        return 2 * self.radius_at(0.5)

    @functools.cached_property
    def cut_radius(self):
        """Radius at which the response falls to :attr:`cutoff`, in arcmin."""
        return self.radius_at(self.cutoff)

    @functools.cached_property
    def cut_radius_arcmin(self):
        """:attr:`cut_radius` as a plain float in arcmin, for hot loops."""
        return float(self.cut_radius.to_value(u.arcmin))

    def _check(self):
        """Normalise the shared fields and fail early on a bad cutoff."""
        cutoff = _as_level(self.cutoff)
        if cutoff >= 1.0:
            raise PisoError(f"cutoff: power level must be below 1, got {self.cutoff}")
        object.__setattr__(self, "cutoff", cutoff)
        self.cut_radius_arcmin  # noqa: B018 -- raises PisoError if unreachable


# ---------------------------------------------------------------------------
# Polynomial (VLA, uGMRT)


@dataclass(frozen=True, eq=False)
class PolynomialBeam(PrimaryBeam):
    """Even polynomial power pattern in ``x = offset[arcmin] * frequency[GHz]``.

    PB(x) = 1 + a·1e-3 x² + b·1e-7 x⁴ + c·1e-10 x⁶ + d·1e-13 x⁸ (Perley 2016,
    EVLA Memo 195; CASA ``vp.setpbpoly`` form; uGMRT uses the same form).

    The fit is used out to its first zero or, if the polynomial turns up
    first (some P-band entries), its first minimum; the response is 0 beyond.
    If that minimum lies above :attr:`cutoff`, construction raises
    `~piso.errors.PisoError`.
    """

    coefficients: tuple
    """``(a, b, c, d)`` in the scaled units above (d may be 0)."""

    frequency: u.Quantity
    """Observing frequency."""

    cutoff: float = 0.1
    """Power level at which the beam is cut."""

    name: str = ""
    """Model name; a default is made from the coefficients if empty."""

    table_frequency: u.Quantity | None = None
    """Frequency of the tabulated entry used, if the beam came from a table."""

    def __post_init__(self):
        object.__setattr__(self, "frequency", _as_frequency(self.frequency))
        coeffs = tuple(float(c) for c in self.coefficients)
        if len(coeffs) == 3:
            coeffs += (0.0,)
        if len(coeffs) != 4 or not all(map(math.isfinite, coeffs)) or coeffs[0] >= 0:
            raise PisoError(f"polynomial beam: need finite (a, b, c[, d]) with a < 0, got {self.coefficients!r}")
        object.__setattr__(self, "coefficients", coeffs)
        if not self.name:
            object.__setattr__(self, "name", f"polynomial beam {coeffs}")
        a, b, c, d = coeffs
        ycoeffs = (a * 1e-3, b * 1e-7, c * 1e-10, d * 1e-13)  # in y = x**2
        poly = np.polynomial.Polynomial((1.0,) + ycoeffs)
        y_zero = _first_positive_root(poly)
        y_turn = _first_positive_root(poly.deriv())
        y_end = min(y_zero, y_turn)
        nu = float(self.frequency.to_value(u.GHz))
        object.__setattr__(self, "_ycoeffs", ycoeffs)
        object.__setattr__(self, "_nu_ghz", nu)
        object.__setattr__(self, "_support_y", y_end)
        object.__setattr__(self, "_support_arcmin", math.sqrt(y_end) / nu)
        object.__setattr__(self, "_floor", 0.0 if y_zero <= y_turn else float(poly(y_turn)))
        self._check()

    def response_arcmin(self, offset_arcmin):
        a, b, c, d = self._ycoeffs
        with np.errstate(all="ignore"):
            x = np.asarray(offset_arcmin, dtype=float) * self._nu_ghz
            y = x * x
            pb = 1.0 + y * (a + y * (b + y * (c + y * d)))
        return np.where(y <= self._support_y, np.clip(pb, 0.0, 1.0), 0.0)

    def response_theta2(self, theta2_arcmin2):
        # exact: the polynomial is in offset² already
        a, b, c, d = self._ycoeffs
        with np.errstate(all="ignore"):
            y = np.abs(np.asarray(theta2_arcmin2, dtype=float)) * (self._nu_ghz * self._nu_ghz)
            pb = 1.0 + y * (a + y * (b + y * (c + y * d)))
        return np.where(y <= self._support_y, np.clip(pb, 0.0, 1.0), 0.0)

    @classmethod
    def vla(cls, frequency, cutoff=0.1):
        """VLA beam from the Perley (2016) entry nearest ``frequency``.

        As CASA (``PBMath1DEVLA::nearestVPArray``): the nearest of the 235
        tabulated frequencies, no interpolation; an exact tie goes to the
        higher entry (3000 MHz uses 3052, not 2948); outside 232-43948 MHz
        the end entry is used.

        Caveats of the source table, kept for CASA parity (FACTS.md §1.2):

        * key 10052 appears twice in CASA and EveryBeam; the second value
          (-1.401, 7.12, -1.31) wins, the first (-1.421, 7.46, -1.45) is
          lost, and there is no 11052 entry the second was probably meant
          to be;
        * the Ka entry 37820 is probably a typo for 37920.

        P-band entries whose fit turns up above 10 % power (344 MHz: 13.6 %)
        need a higher ``cutoff``.

        Parameters
        ----------
        frequency : `~astropy.units.Quantity`
            Observing frequency.
        cutoff : float
            Power level of the cut.
        """
        freq = _as_frequency(frequency)
        freqs, coeffs = _vla_table()
        i = _nearest_vla_index(float(freq.to_value(u.MHz)))
        entry = freqs[i]
        return cls(tuple(coeffs[i]), freq, cutoff,
                   name=f"VLA Perley 2016 ({entry:g} MHz entry)",
                   table_frequency=entry * u.MHz)

    @classmethod
    def ugmrt(cls, frequency, cutoff=0.1):
        """uGMRT beam for the band containing (or nearest) ``frequency``.

        Uses the EveryBeam ``gmrtcoefficients.h`` values from NCRA's
        "Upgraded GMRT: (Updated) primary-beam shape parameters" (2022; B4, B5
        updated and B2 added 2023-01-30): B2 125-250, B3 250-500, B4 550-850,
        B5 1050-1450 MHz. Between or beyond bands the nearest band is used.

        Parameters
        ----------
        frequency : `~astropy.units.Quantity`
            Observing frequency.
        cutoff : float
            Power level of the cut.
        """
        freq = _as_frequency(frequency)
        band, lo, hi, coeffs = _pick_range(_ugmrt_table(), float(freq.to_value(u.MHz)))
        return cls(coeffs, freq, cutoff, name=f"uGMRT {band} (NCRA 2022, {lo:g}-{hi:g} MHz)")


# ---------------------------------------------------------------------------
# Inverse polynomial (ATCA)


@dataclass(frozen=True, eq=False)
class InversePolynomialBeam(PrimaryBeam):
    """MIRIAD IPOLY power pattern in ``x = offset[arcmin] * frequency[GHz]``.

    PB(x) = 1 / (c0 + c1 x² + c2 x⁴ + c3 x⁶ + c4 x⁸), with c0 = 1.

    MIRIAD sets the beam to 0 where PB falls below the fit's own cutoff
    (0.06 for the CABB 16 cm fits, 0.03 otherwise): that is
    :attr:`model_cutoff` here, and the response is 0 beyond it. A
    :attr:`cutoff` below :attr:`model_cutoff` raises `~piso.errors.PisoError`.
    """

    coefficients: tuple
    """``(c0, c1, c2, c3, c4)`` as in MIRIAD ``pb.for`` (x in arcmin·GHz)."""

    frequency: u.Quantity
    """Observing frequency."""

    cutoff: float = 0.1
    """Power level at which the beam is cut."""

    model_cutoff: float = 0.0
    """MIRIAD's cutoff: the response is 0 where PB < this level."""

    name: str = ""
    """Model name; a default is made from the coefficients if empty."""

    def __post_init__(self):
        object.__setattr__(self, "frequency", _as_frequency(self.frequency))
        coeffs = tuple(float(c) for c in self.coefficients)
        coeffs += (0.0,) * (5 - len(coeffs))
        if len(coeffs) != 5 or not all(map(math.isfinite, coeffs)) or abs(coeffs[0] - 1) > 1e-9 or coeffs[1] <= 0:
            raise PisoError(f"inverse-polynomial beam: need finite (c0=1, c1>0, c2..c4), got {self.coefficients!r}")
        model_cutoff = float(self.model_cutoff)
        if not 0.0 <= model_cutoff < 1.0:
            raise PisoError(f"inverse-polynomial beam: model_cutoff must be in [0, 1), got {self.model_cutoff}")
        object.__setattr__(self, "coefficients", coeffs)
        object.__setattr__(self, "model_cutoff", model_cutoff)
        if not self.name:
            object.__setattr__(self, "name", f"inverse-polynomial beam {coeffs}")
        q = np.polynomial.Polynomial(coeffs)  # in y = x**2
        y_turn = _first_positive_root(q.deriv())  # 1/q would rise again beyond
        y_cut = _first_positive_root(q - 1.0 / model_cutoff) if model_cutoff > 0 else math.inf
        y_end = min(y_turn, y_cut)
        nu = float(self.frequency.to_value(u.GHz))
        object.__setattr__(self, "_qcoeffs", coeffs)
        object.__setattr__(self, "_nu_ghz", nu)
        object.__setattr__(self, "_support_y", y_end)
        object.__setattr__(self, "_support_arcmin", math.sqrt(y_end) / nu)
        object.__setattr__(self, "_floor", float(1.0 / q(y_end)) if math.isfinite(y_end) else 0.0)
        self._check()

    def response_arcmin(self, offset_arcmin):
        c0, c1, c2, c3, c4 = self._qcoeffs
        with np.errstate(all="ignore"):
            x = np.asarray(offset_arcmin, dtype=float) * self._nu_ghz
            y = x * x
            q = c0 + y * (c1 + y * (c2 + y * (c3 + y * c4)))
            pb = 1.0 / q
        return np.where(y <= self._support_y, np.clip(pb, 0.0, 1.0), 0.0)

    def response_theta2(self, theta2_arcmin2):
        # exact: the polynomial is in offset² already
        c0, c1, c2, c3, c4 = self._qcoeffs
        with np.errstate(all="ignore"):
            y = np.abs(np.asarray(theta2_arcmin2, dtype=float)) * (self._nu_ghz * self._nu_ghz)
            pb = 1.0 / (c0 + y * (c1 + y * (c2 + y * (c3 + y * c4))))
        return np.where(y <= self._support_y, np.clip(pb, 0.0, 1.0), 0.0)

    @classmethod
    def atca(cls, frequency, cutoff=0.1):
        """ATCA beam from the MIRIAD fit whose band contains (or is nearest) ``frequency``.

        16 cm (CABB): seven 256-MHz sub-band fits from 1.204 to 2.996 GHz
        (J. Stevens' data, MIRIAD cutoff 0.06); 4 cm: C 4.0-6.9 and
        X 6.9-9.9 GHz; 15 mm 15.5-25.5; 7 mm (MIRIAD reuses the 15 mm fit);
        3 mm 80-120 GHz (MIRIAD cutoff 0.03). Frequencies between or beyond
        these use the nearest band.

        Parameters
        ----------
        frequency : `~astropy.units.Quantity`
            Observing frequency.
        cutoff : float
            Power level of the cut; must not be below MIRIAD's cutoff.
        """
        freq = _as_frequency(frequency)
        name, lo, hi, coeffs, model_cutoff = _pick_range(_atca_table(), float(freq.to_value(u.GHz)))
        return cls(coeffs, freq, cutoff, model_cutoff,
                   name=f"ATCA MIRIAD {name} ({lo:g}-{hi:g} GHz)")


# ---------------------------------------------------------------------------
# Cosine taper (MeerKAT)


@dataclass(frozen=True, eq=False)
class CosineTaperBeam(PrimaryBeam):
    """Cosine-taper power pattern (MeerKAT katbeam JimBeam; Mauch et al. 2020).

    V(ρ) = cos(π k ρ) / (1 − 4 (k ρ)²), ρ = r / :attr:`width`, power = V²,
    with k = 1.18896 (katbeam) so that half power falls at ρ = 0.5, i.e. the
    width is the FWHM (to 4e-6; Mauch's k = 1.189 gives 3e-5). The point
    k ρ = 0.5 is a removable singularity (V = π/4) and is evaluated exactly.
    The response is 0 beyond the first null, k ρ = 1.5 (r ≈ 1.26 width).

    This is a symmetric model: katbeam's separate H/V, x/y widths are averaged
    and its pointing squint (up to about 1.3′) is ignored.
    """

    width: u.Quantity
    """Width parameter θ_pb of the taper (ρ = r / θ_pb): katbeam's FWHM. The
    half-power width :attr:`fwhm` is within 4e-6 of it for k = 1.18896."""

    frequency: u.Quantity
    """Observing frequency."""

    cutoff: float = 0.1
    """Power level at which the beam is cut."""

    name: str = ""
    """Model name; a default is made from the width if empty."""

    taper: float = KATBEAM_TAPER
    """Taper constant k."""

    def __post_init__(self):
        width = _as_angle(self.width, "width")
        object.__setattr__(self, "width", width)
        object.__setattr__(self, "frequency", _as_frequency(self.frequency))
        taper = float(self.taper)
        if not (math.isfinite(taper) and taper > 0):
            raise PisoError(f"cosine-taper beam: taper must be positive, got {self.taper}")
        object.__setattr__(self, "taper", taper)
        if not self.name:
            object.__setattr__(self, "name", f"cosine-taper beam (width {width.to_value(u.arcmin):.4g} arcmin)")
        width_arcmin = float(width.to_value(u.arcmin))
        object.__setattr__(self, "_k_over_width", taper / width_arcmin)
        object.__setattr__(self, "_support_arcmin", 1.5 * width_arcmin / taper)
        self._check()

    def response_arcmin(self, offset_arcmin):
        # cos(pi t) / (1 - 4 t^2) == (pi/2) sinc((1 - 2t)/2) / (1 + 2t): no 0/0 at t = 1/2.
        with np.errstate(all="ignore"):
            t = np.abs(np.asarray(offset_arcmin, dtype=float)) * self._k_over_width
            v = (0.5 * np.pi) * np.sinc(0.5 - t) / (1.0 + 2.0 * t)
            return np.where(t <= 1.5, np.clip(v * v, 0.0, 1.0), 0.0)

    @classmethod
    def katbeam(cls, frequency, cutoff=0.1, band=None):
        """MeerKAT beam with the katbeam JimBeam 2020 FWHM at ``frequency``.

        The FWHM is the mean of katbeam's H and V, x and y FWHM, interpolated
        linearly in frequency within the band's table (as katbeam does), and
        scaled as 1/ν from the nearest table end beyond it.

        Parameters
        ----------
        frequency : `~astropy.units.Quantity`
            Observing frequency, within 544-3500 MHz.
        cutoff : float
            Power level of the cut.
        band : {'UHF', 'L', 'S'}, optional
            Receiver. By default L for 856-1712 MHz, UHF below, S above.

        Raises
        ------
        PisoError
            If the frequency is outside the receiver's digitised band.
        """
        freq = _as_frequency(frequency)
        f_mhz = float(freq.to_value(u.MHz))
        if band is None:
            band = next((b for b in ("L", "UHF", "S") if _in_range(f_mhz, _MEERKAT_RANGES[b])), None)
            if band is None:
                raise PisoError(f"MeerKAT: frequency {f_mhz:g} MHz is outside the UHF, L and S bands (544-3500 MHz)")
        else:
            key = {b.lower(): b for b in _MEERKAT_RANGES}.get(str(band).lower())
            if key is None:
                raise PisoError(f"MeerKAT: unknown band {band!r}; choose one of: UHF, L, S")
            band = key
            lo, hi = _MEERKAT_RANGES[band]
            if not _in_range(f_mhz, (lo, hi)):
                raise PisoError(f"MeerKAT {band} band: frequency {f_mhz:g} MHz is outside {lo:g}-{hi:g} MHz")
        freqs, fwhms = _meerkat_table()[band]
        if f_mhz < freqs[0]:
            fwhm = fwhms[0] * freqs[0] / f_mhz
        elif f_mhz > freqs[-1]:
            fwhm = fwhms[-1] * freqs[-1] / f_mhz
        else:
            fwhm = float(np.interp(f_mhz, freqs, fwhms))
        return cls(fwhm * u.arcmin, freq, cutoff,
                   name=f"MeerKAT katbeam JimBeam 2020 {band} band (mean H/V FWHM {fwhm:.2f} arcmin)")

    @classmethod
    def mauch2020(cls, frequency, cutoff=0.1):
        """MeerKAT L-band beam of Mauch et al. (2020): θ_pb = 57.5′ (ν / 1.5 GHz)⁻¹.

        Same taper with k = 1.189 (their eqn 3). Fitted at L band; it is
        applied at any frequency as given.

        Parameters
        ----------
        frequency : `~astropy.units.Quantity`
            Observing frequency.
        cutoff : float
            Power level of the cut.
        """
        freq = _as_frequency(frequency)
        fwhm = 57.5 * 1.5 / float(freq.to_value(u.GHz))
        return cls(fwhm * u.arcmin, freq, cutoff, taper=MAUCH_TAPER,
                   name=f"MeerKAT Mauch et al. 2020 (theta_pb {fwhm:.2f} arcmin)")


def _in_range(value, bounds):
    return bounds[0] <= value <= bounds[1]


# ---------------------------------------------------------------------------
# Gaussian


@dataclass(frozen=True, eq=False)
class GaussianBeam(PrimaryBeam):
    """Gaussian power pattern exp(−4 ln 2 (r / FWHM)²)."""

    fwhm: u.Quantity = field()
    """Full width at half power."""

    frequency: u.Quantity = field()
    """Observing frequency (for the record; the FWHM is not rescaled)."""

    cutoff: float = 0.1
    """Power level at which the beam is cut."""

    name: str = ""
    """Model name; a default is made from the FWHM if empty."""

    def __post_init__(self):
        fwhm = _as_angle(self.fwhm, "fwhm")
        object.__setattr__(self, "fwhm", fwhm)
        object.__setattr__(self, "frequency", _as_frequency(self.frequency))
        if not self.name:
            object.__setattr__(self, "name", f"Gaussian beam (FWHM {fwhm.to_value(u.arcmin):.4g} arcmin)")
        object.__setattr__(self, "_scale", -4.0 * math.log(2.0) / float(fwhm.to_value(u.arcmin)) ** 2)
        self._check()

    def response_arcmin(self, offset_arcmin):
        r = np.asarray(offset_arcmin, dtype=float)
        with np.errstate(all="ignore"):
            out = np.exp(self._scale * r * r)
        return np.where(np.isfinite(r), out, 0.0)

    def response_theta2(self, theta2_arcmin2):
        r2 = np.abs(np.asarray(theta2_arcmin2, dtype=float))
        with np.errstate(all="ignore"):
            out = np.exp(self._scale * r2)
        return np.where(np.isfinite(r2), out, 0.0)

    def radius_at(self, level):
        level = _as_level(level, "level")
        half_width = 0.5 * self.fwhm.to_value(u.arcmin)
        return half_width * math.sqrt(math.log(1.0 / level) / math.log(2.0)) * u.arcmin

    radius_at.__doc__ = PrimaryBeam.radius_at.__doc__


# ---------------------------------------------------------------------------
# Tabulated


@dataclass(frozen=True, eq=False)
class TabulatedBeam(PrimaryBeam):
    """User-defined radial power profile, linearly interpolated.

    Offsets must start at 0 and increase; responses must start at 1 and not
    increase, so the interpolant is monotone. The response is 0 beyond the last
    offset. The table is used as given at any frequency (no ν scaling).
    """

    offsets: np.ndarray
    """Offsets in arcmin (a Quantity is converted)."""

    responses: np.ndarray
    """Power response at each offset, 1 on axis."""

    frequency: u.Quantity | None = None
    """Observing frequency (for the record; optional)."""

    cutoff: float = 0.1
    """Power level at which the beam is cut."""

    name: str = "tabulated beam"
    """Model name; also prefixes error messages (the file name, from :meth:`from_file`)."""

    def __post_init__(self):
        if self.frequency is not None:
            object.__setattr__(self, "frequency", _as_frequency(self.frequency))
        offsets = self.offsets
        if isinstance(offsets, u.Quantity):
            try:
                offsets = offsets.to_value(u.arcmin)
            except u.UnitConversionError:
                raise PisoError(f"{self.name}: offsets must be angles, got unit {offsets.unit}") from None
        offsets = np.array(offsets, dtype=float).ravel()
        responses = np.array(self.responses, dtype=float).ravel()
        self._validate(offsets, responses)
        responses[0] = 1.0
        offsets.setflags(write=False)
        responses.setflags(write=False)
        object.__setattr__(self, "offsets", offsets)
        object.__setattr__(self, "responses", responses)
        object.__setattr__(self, "_support_arcmin", float(offsets[-1]))
        object.__setattr__(self, "_floor", float(responses[-1]))
        self._check()

    def _validate(self, offsets, responses):
        where = self.name
        if offsets.shape != responses.shape:
            raise PisoError(f"{where}: offsets and responses differ in length")
        if offsets.size < 2:
            raise PisoError(f"{where}: need at least two rows (offset_arcmin, response)")
        if not (np.all(np.isfinite(offsets)) and np.all(np.isfinite(responses))):
            raise PisoError(f"{where}: offsets and responses must be finite numbers")
        if offsets[0] != 0 or np.any(np.diff(offsets) <= 0):
            raise PisoError(f"{where}: offsets must start at 0 and increase strictly")
        if abs(responses[0] - 1.0) > 1e-6 or np.any(np.diff(responses) > 0):
            raise PisoError(f"{where}: response must start at 1 on axis and decrease")
        if responses[-1] < 0:
            raise PisoError(f"{where}: response must not be negative")

    def response_arcmin(self, offset_arcmin):
        r = np.abs(np.asarray(offset_arcmin, dtype=float))
        out = np.interp(r, self.offsets, self.responses, right=0.0)
        return np.where(np.isfinite(r), out, 0.0)

    def response_theta2(self, theta2_arcmin2):
        # exact: the table is linear in offset, not offset²
        return self.response_arcmin(np.sqrt(np.abs(np.asarray(theta2_arcmin2, dtype=float))))

    def radius_at(self, level):
        level = _as_level(level, "level")
        if level < self._floor:
            raise PisoError(f"{self.name}: the table ends at response {self._floor:.3g}, "
                            f"above the {level:g} power level; extend it to lower power")
        i = int(np.argmax(self.responses <= level))  # first row at or below level
        if i == 0:
            return 0.0 * u.arcmin
        r0, r1 = self.offsets[i - 1], self.offsets[i]
        p0, p1 = self.responses[i - 1], self.responses[i]
        return (r0 + (p0 - level) / (p0 - p1) * (r1 - r0)) * u.arcmin

    radius_at.__doc__ = PrimaryBeam.radius_at.__doc__

    @classmethod
    def from_file(cls, path, frequency=None, cutoff=0.1):
        """Read a two-column table: offset (arcmin) and power response.

        ``.ecsv`` files are read with astropy: columns ``offset_arcmin`` and
        ``response`` (or the first two; an offset column with an angle unit
        is converted). Anything else is read as CSV: ``#`` comment lines and
        one header line are allowed.

        Parameters
        ----------
        path : str or `~pathlib.Path`
            The file.
        frequency : `~astropy.units.Quantity`, optional
            Observing frequency, for the record.
        cutoff : float
            Power level of the cut.

        Raises
        ------
        PisoError
            If the file is missing or its table is not a valid beam; the
            message names the file.
        """
        path = Path(path)
        where = str(path)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise PisoError(f"{where}: no such file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise PisoError(f"{where}: cannot read ({exc.__class__.__name__})") from None
        if path.suffix.lower() == ".ecsv":
            offsets, responses = _read_ecsv(path, where)
        else:
            offsets, responses = _read_two_column_csv(text, where)
        return cls(offsets, responses, frequency, cutoff, name=where)


def _read_ecsv(path, where):
    from astropy.table import Table

    try:
        table = Table.read(str(path), format="ascii.ecsv")
    except Exception as exc:  # astropy raises many types for a bad file
        raise PisoError(f"{where}: not a readable ECSV table ({exc.__class__.__name__})") from None
    names = table.colnames
    if len(names) < 2:
        raise PisoError(f"{where}: need two columns (offset_arcmin, response)")
    off_name = next((n for n in ("offset_arcmin", "offset") if n in names), names[0])
    resp_name = "response" if "response" in names else next(n for n in names if n != off_name)
    off = table[off_name]
    if off.unit is not None:
        try:
            offsets = u.Quantity(off).to_value(u.arcmin)
        except u.UnitConversionError:
            raise PisoError(f"{where}: column {off_name!r} has unit {off.unit}, not an angle") from None
    else:
        offsets = np.asarray(off, dtype=float)
    try:
        responses = np.asarray(table[resp_name], dtype=float)
    except (TypeError, ValueError):
        raise PisoError(f"{where}: column {resp_name!r} is not numeric") from None
    return offsets, responses


def _read_two_column_csv(text, where):
    offsets, responses = [], []
    header_allowed = True
    for lineno, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        cells = [c.strip() for c in next(csv.reader([stripped]))]
        try:
            if len(cells) < 2:
                raise ValueError
            off, resp = float(cells[0]), float(cells[1])
        except ValueError:
            if header_allowed:
                header_allowed = False
                continue
            raise PisoError(f"{where}: line {lineno}: expected two numbers (offset_arcmin, response)") from None
        header_allowed = False
        offsets.append(off)
        responses.append(resp)
    if not offsets:
        raise PisoError(f"{where}: no data rows (expected offset_arcmin, response)")
    return np.array(offsets), np.array(responses)


# ---------------------------------------------------------------------------
# Factory


def get_beam(model, frequency, cutoff=0.1, fwhm=None, path=None):
    """Make a primary beam by model name.

    Parameters
    ----------
    model : str
        One of :data:`BEAM_MODELS` (case-insensitive):
        ``vla`` (Perley 2016, nearest entry), ``ugmrt`` (NCRA 2022),
        ``atca`` (MIRIAD), ``meerkat`` (katbeam 2020), ``meerkat-mauch``
        (Mauch et al. 2020), ``gaussian`` (needs ``fwhm``), ``table`` (needs
        ``path``).
    frequency : `~astropy.units.Quantity` or str
        Observing frequency (a string such as ``'3GHz'`` is parsed).
    cutoff : float
        Power level of the cut (paper: 0.1).
    fwhm : `~astropy.units.Quantity` or str, optional
        FWHM of the ``gaussian`` model.
    path : str or `~pathlib.Path`, optional
        Table file of the ``table`` model.

    Returns
    -------
    PrimaryBeam

    Raises
    ------
    PisoError
        For an unknown model, a missing or misplaced ``fwhm``/``path``, or a
        bad value.
    """
    key = str(model).strip().lower()
    if key not in BEAM_MODELS:
        raise PisoError(f"unknown beam model {model!r}; choose one of: {', '.join(BEAM_MODELS)}")
    if fwhm is not None and key != "gaussian":
        raise PisoError(f"beam model {key!r}: fwhm applies only to 'gaussian'")
    if path is not None and key != "table":
        raise PisoError(f"beam model {key!r}: path applies only to 'table'")
    if key == "table":
        if path is None:
            raise PisoError("beam model 'table' needs a file: e.g. 'table:beam.csv'")
        freq = None if frequency is None else _as_frequency(frequency)
        return TabulatedBeam.from_file(path, freq, cutoff)
    freq = _as_frequency(frequency)
    if key == "vla":
        return PolynomialBeam.vla(freq, cutoff)
    if key == "ugmrt":
        return PolynomialBeam.ugmrt(freq, cutoff)
    if key == "atca":
        return InversePolynomialBeam.atca(freq, cutoff)
    if key == "meerkat":
        return CosineTaperBeam.katbeam(freq, cutoff)
    if key == "meerkat-mauch":
        return CosineTaperBeam.mauch2020(freq, cutoff)
    if fwhm is None:
        raise PisoError("beam model 'gaussian' needs a FWHM: e.g. 'gaussian:fwhm=14arcmin'")
    return GaussianBeam(_as_angle(fwhm, "fwhm"), freq, cutoff)


_SPEC_KEYS = ("fwhm", "path", "cutoff")


def parse_beam_spec(text, frequency, cutoff=0.1):
    """Make a beam from a command-line string.

    The form is ``model[:options]``, options being comma-separated
    ``key=value`` with keys ``fwhm``, ``path`` and ``cutoff`` (which overrides
    the ``cutoff`` argument). ``gaussian:14arcmin`` and ``table:beam.csv``
    are short for ``fwhm=`` and ``path=``; a bare table path is taken whole,
    commas included.

    Examples: ``vla``, ``meerkat``, ``gaussian:fwhm=14arcmin``,
    ``gaussian:fwhm=14arcmin,cutoff=0.2``, ``table:path/to/beam.csv``.

    Parameters
    ----------
    text : str
        The specification.
    frequency : `~astropy.units.Quantity` or str
        Observing frequency.
    cutoff : float
        Power level of the cut, unless the spec gives one.

    Returns
    -------
    PrimaryBeam

    Raises
    ------
    PisoError
        For a malformed spec, an unknown model or option, or a bad value.
    """
    model, _, rest = str(text).strip().partition(":")
    key = model.strip().lower()
    if key not in BEAM_MODELS:
        raise PisoError(f"--beam: unknown beam model {model.strip()!r} in {text!r}; "
                        f"choose one of: {', '.join(BEAM_MODELS)}")
    rest = rest.strip()
    options = {}
    bare = {"gaussian": "fwhm", "table": "path"}.get(key)
    if key == "table" and rest and not any(rest.startswith(k + "=") for k in _SPEC_KEYS):
        options["path"] = rest
    elif rest:
        for item in rest.split(","):
            name, eq, value = (s.strip() for s in item.partition("="))
            if not eq:
                if bare is None or bare in options or not name:
                    raise PisoError(f"--beam: cannot read option {item.strip()!r} in {text!r}; "
                                    f"use key=value with keys: {', '.join(_SPEC_KEYS)}")
                name, value = bare, name
            name = name.lower()
            if name not in _SPEC_KEYS:
                raise PisoError(f"--beam: unknown option {name!r} in {text!r}; valid keys: {', '.join(_SPEC_KEYS)}")
            if name in options:
                raise PisoError(f"--beam: option {name!r} given twice in {text!r}")
            options[name] = value
    if "cutoff" in options:
        cutoff = options.pop("cutoff")
    return get_beam(key, frequency, _as_level(cutoff), fwhm=options.get("fwhm"), path=options.get("path"))
