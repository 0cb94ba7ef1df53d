"""GW localizations: HEALPix sky maps (flat or multi-order) with the 3D distance ansatz.

A :class:`Localization` holds a sky map as a multi-order (NUNIQ, NESTED) table in
plain numpy arrays, whatever the file's layout (flat NESTED or RING, multi-order,
gzipped or not). The distance layers follow the ansatz of Singer et al. (2016):
in each cell, the probability per unit volume along the line of sight is

.. math::

    \\frac{dP}{dV}(r) = \\rho_\\Omega \\, N \\, \\frac{1}{\\sigma\\sqrt{2\\pi}}
        \\exp\\left[-\\frac{(r - \\mu)^2}{2\\sigma^2}\\right], \\qquad r \\ge 0,

with :math:`\\rho_\\Omega` the probability per steradian (``PROBDENSITY``) and
:math:`\\mu, \\sigma, N` the ``DISTMU``, ``DISTSIGMA`` and ``DISTNORM`` layers.

Credible volumes are computed in closed form, cell by cell (no distance grid):
the superlevel set :math:`\\{dP/dV \\ge \\rho_*\\}` in a cell is the interval
:math:`[\\max(0, \\mu - k\\sigma), \\mu + k\\sigma]` with
:math:`k = \\sqrt{2 \\ln(A/\\rho_*)}`, :math:`A = \\rho_\\Omega N / (\\sigma\\sqrt{2\\pi})`,
and the probability inside it is
:math:`P = p_\\mathrm{cell} N [F(z_b) - F(z_a)]` where
:math:`F(z) = (\\mu^2 + \\sigma^2)\\Phi(z) - \\sigma(\\mu + r)\\phi(z)`, :math:`r = \\mu + \\sigma z`
is an antiderivative of :math:`r^2 \\phi(z)` with respect to :math:`z`.

Cells that ligo.skymap marks as having no distance information (``DISTMU`` infinite,
``DISTNORM`` zero, ``DISTSIGMA`` not positive, or NaN) have zero volume density.

Probability normalisation of the file: if the cells' probabilities sum to within
``1e-3`` of one they are used as they are; within ``1e-2`` they are renormalised
with a :class:`PisoWarning`; further off (or NaN, or negative) is a
:class:`~piso.errors.PisoError`.
"""

from __future__ import annotations

import functools
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import astropy.units as u
import numpy as np
from scipy.special import ndtr

from .errors import PisoError, PisoWarning

__all__ = ("Localization", "PisoWarning")

#: Sky maps whose probabilities sum to within this of one are used as they are.
SUM_TOLERANCE = 1e-3
#: ... and within this are renormalised with a warning; beyond it is an error.
SUM_ERROR = 1e-2
#: The credible-volume search starts from the cells in this 2D credible region
#: (then adds any other cell whose peak density reaches the threshold, so the
#: result is exact).
_SEARCH_LEVEL = 0.9999

_SQRT_2PI = np.sqrt(2 * np.pi)
_FOUR_PI = 4 * np.pi


def _read_error(path, message):
    return PisoError(f"{path}: {message}")


#: The smallest NUNIQ index of each order 0..29 (4 * 4**order).
_UNIQ_STARTS = np.int64(4) << (2 * np.arange(30, dtype=np.int64))


def _uniq_to_order_ipix(uniq):
    """NUNIQ -> (order, NESTED pixel index), in exact integer arithmetic."""
    uniq = np.asarray(uniq, dtype=np.int64)
    order = np.searchsorted(_UNIQ_STARTS, uniq, side="right").astype(np.int64) - 1
    return order, uniq - _UNIQ_STARTS[np.maximum(order, 0)]


def _nside_to_pixarea(nside):
    return _FOUR_PI / (12 * int(nside) ** 2)


def _npix_to_nside(npix):
    """NSIDE of a map of ``npix`` pixels; ValueError unless npix = 12 NSIDE^2 with NSIDE a power of 2."""
    nside = int(round(np.sqrt(npix / 12)))
    if npix <= 0 or 12 * nside * nside != npix or nside & (nside - 1):
        raise ValueError(f"{npix} is not a valid number of HEALPix pixels")
    return nside


def _flat_to_moc(nest_columns, npix, words=None):
    """Losslessly merge a flat NESTED map into multi-order cells.

    Four sibling pixels merge into their parent when every column is exactly
    equal in all four (recursively), as ``ligo.skymap.bayestar.derasterize``
    does, but vectorised level by level.

    Parameters
    ----------
    nest_columns : list of numpy.ndarray
        Per-pixel values in NESTED order, one array per column (any float dtype and
        byte order, e.g. views into the FITS rows; the output is float64).
    npix : int
        Number of pixels, ``12 * 4**order``.
    words : numpy.ndarray, optional
        ``(npix, k)`` uint64 view of the same values' bit patterns (float64 columns).
        The finest level, the only large one, then compares bits instead of converting
        every column to native floats first. Bit equality is float equality except for
        NaN (equal bits, unequal floats) and +0/-0 (unequal bits, equal floats); if a
        merged group holds a NaN or an unmerged pixel is -0, the floats decide instead,
        so the cells are the same either way.

    Returns
    -------
    uniq : numpy.ndarray
    columns : list of numpy.ndarray
    """
    order = int(round(np.log2(npix // 12) / 2))
    cols = list(nest_columns)
    out_uniq, out_cols = [], [[] for _ in cols]
    uniform = None
    if words is not None and order > 0:
        w4 = words.reshape(-1, 4, words.shape[1])
        same = (w4[:, 1:, :] == w4[:, :1, :]).all(axis=(1, 2))
        del w4
        ipix = np.flatnonzero(~np.repeat(same, 4))
        emitted = [np.asarray(c[ipix], dtype=np.float64) for c in cols]
        reps = [np.asarray(c[0::4], dtype=np.float64) for c in cols]
        if not (any(np.isnan(r[same]).any() for r in reps)
                or any((np.signbit(e) & (e == 0)).any() for e in emitted)):
            out_uniq.append(ipix + (4 << (2 * order)))
            for o, e in zip(out_cols, emitted):
                o.append(e)
            cols, uniform, order = reps, same, order - 1
        del emitted, reps
    cols = [np.asarray(c, dtype=np.float64) for c in cols]
    if uniform is None:
        uniform = np.ones(npix, dtype=bool)  # cell is uniform down to the max order
    while True:
        if order > 0:
            same = uniform.reshape(-1, 4).all(axis=1)
            for c in cols:
                c4 = c.reshape(-1, 4)
                same &= (c4[:, 1:] == c4[:, :1]).all(axis=1)
            emit = uniform & ~np.repeat(same, 4)
        else:
            emit = uniform
        ipix = np.flatnonzero(emit)
        out_uniq.append(ipix + (4 << (2 * order)))
        for o, c in zip(out_cols, cols):
            o.append(c[ipix])
        if order == 0:
            break
        cols = [c.reshape(-1, 4)[:, 0] for c in cols]
        uniform = same
        order -= 1
    uniq = np.concatenate(out_uniq).astype(np.int64)
    columns = [np.concatenate(o) for o in out_cols]
    i = np.argsort(uniq)
    return uniq[i], [c[i] for c in columns]


def _std_normal_pdf(z):
    return np.exp(-0.5 * np.square(z)) / _SQRT_2PI


def _r2_gauss_antiderivative(z, mu, sigma):
    """F(z) with dF/dz = r^2 phi(z), r = mu + sigma z (F(-inf) = 0)."""
    finite = np.isfinite(z)
    zf = np.where(finite, z, 0.0)
    tail = np.where(finite, (2 * mu + sigma * zf) * _std_normal_pdf(zf), 0.0)  # (mu + r) phi(z)
    return (np.square(mu) + np.square(sigma)) * ndtr(z) - sigma * tail


@dataclass(eq=False)
class Localization:
    """A GW sky map as a multi-order (NUNIQ) table in plain numpy arrays, NESTED, sorted by uniq.

    Build one with :meth:`read`; constructing it from arrays directly also
    validates and sorts them.
    """

    uniq: np.ndarray
    """NUNIQ index of each cell (int64, sorted)."""

    probdensity: np.ndarray
    """Probability per steradian in each cell."""

    distmu: np.ndarray | None = None
    """Distance location parameter (Mpc) of the ansatz, or None for a 2D map."""

    distsigma: np.ndarray | None = None
    """Distance scale parameter (Mpc), or None for a 2D map."""

    distnorm: np.ndarray | None = None
    """Distance normalisation (Mpc^-2), or None for a 2D map."""

    path: str = "<in memory>"
    """The file the map was read from (used in messages)."""

    meta: dict = field(default_factory=dict)
    """Header metadata as parsed by ligo.skymap: ``objid``, ``instruments``,
    ``gps_time``, ``distmean``/``diststd`` (Mpc), ``creator``, ... plus
    ``ordering`` (``'NESTED'``, ``'RING'`` or ``'NUNIQ'`` in the file) and, for a
    flat file, ``nside``."""

    _cache: dict = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self):
        path = self.path
        uniq = np.asarray(self.uniq).astype(np.int64, copy=False).ravel()
        probdensity = np.asarray(self.probdensity, dtype=np.float64).ravel()
        if uniq.size == 0 or uniq.size != probdensity.size or np.any(uniq < 4):
            raise _read_error(path, "not a valid multi-order sky map (bad UNIQ column)")
        layers = [self.distmu, self.distsigma, self.distnorm]
        if any(x is None for x in layers) and not all(x is None for x in layers):
            raise _read_error(path, "has only some of the distance layers DISTMU/DISTSIGMA/DISTNORM")
        if layers[0] is not None:
            layers = [np.asarray(x, dtype=np.float64).ravel() for x in layers]
            if any(x.size != uniq.size for x in layers):
                raise _read_error(path, "distance layers do not match the probability column in length")
        order = np.argsort(uniq, kind="stable")
        if np.any(order != np.arange(order.size)):
            uniq = uniq[order]
            probdensity = probdensity[order]
            if layers[0] is not None:
                layers = [x[order] for x in layers]
        self.uniq = uniq
        self.probdensity = probdensity
        self.distmu, self.distsigma, self.distnorm = (
            layers if layers[0] is not None else (None, None, None)
        )
        self._check_tiling()
        self._check_probability()

    # ------------------------------------------------------------------ reading

    @classmethod
    def read(cls, path) -> "Localization":
        """Read a HEALPix sky map (flat NESTED/RING or multi-order; gzipped or not).

        The header metadata are parsed as :func:`ligo.skymap.io.read_sky_map`
        does; the table is read with :mod:`astropy.io.fits` directly (three
        times faster than going through an astropy Table for NSIDE-1024 maps)
        and a flat map is merged losslessly into multi-order cells.

        Parameters
        ----------
        path : str or os.PathLike
            The FITS file.

        Returns
        -------
        Localization

        Raises
        ------
        PisoError
            If the file is missing, not FITS, not a HEALPix sky map, or its
            probabilities are NaN, negative or do not sum to one.
        """
        path = os.fspath(path)
        columns, meta = _read_healpix_table(path)
        try:
            if "UNIQ" in columns:
                uniq = columns.pop("UNIQ").astype(np.int64)
                probdensity = columns.pop("PROBDENSITY")
                dist = [columns.get(n) for n in ("DISTMU", "DISTSIGMA", "DISTNORM")]
            else:
                words = columns.pop(_WORDS, None)
                prob = columns.pop("PROB")
                npix = prob.size
                nside = meta["nside"]
                cols = [prob]
                names = [n for n in ("DISTMU", "DISTSIGMA", "DISTNORM") if n in columns]
                cols += [columns.pop(n) for n in names]
                if meta["ordering"] == "RING":
                    from astropy_healpix.core import nested_to_ring

                    r = nested_to_ring(np.arange(npix), nside)
                    cols = [c[r] for c in cols]
                    words = None
                    del r
                del prob, columns
                # cells merge where the file's values are equal; density = probability / pixel area
                uniq, cols = _flat_to_moc(cols, npix, words)
                del words
                probdensity = cols[0] / _nside_to_pixarea(nside)
                found = dict(zip(names, cols[1:]))
                dist = [found.get(n) for n in ("DISTMU", "DISTSIGMA", "DISTNORM")]
        except MemoryError:
            raise _read_error(path, "not enough memory to read the sky map") from None
        if dist[0] is None or dist[1] is None:
            dist = [None, None, None]
        elif dist[2] is None:  # old files without DISTNORM
            from ligo.skymap.distance import parameters_to_moments

            with np.errstate(all="ignore"):
                dist[2] = parameters_to_moments(dist[0], dist[1])[2]
        return cls(uniq, probdensity, *dist, path=path, meta=meta)

    # --------------------------------------------------------------- validation

    def _check_tiling(self):
        order, ipix = _uniq_to_order_ipix(self.uniq)
        max_order = int(order.max())
        if max_order > 29:
            raise _read_error(self.path, "UNIQ index beyond HEALPix order 29")
        shift = 2 * (max_order - order)
        start = ipix << shift
        stop = (ipix + 1) << shift
        perm = np.argsort(start, kind="stable")
        start, stop = start[perm], stop[perm]
        npix_max = 12 << (2 * max_order)
        if start[0] != 0 or stop[-1] != npix_max or np.any(stop[:-1] != start[1:]):
            raise _read_error(
                self.path, "the multi-order cells do not tile the sky exactly once"
            )
        self._order = order
        self._max_order = max_order
        self._perm = perm
        self._starts = start

    def _check_probability(self):
        path = self.path
        rho = self.probdensity
        if not np.all(np.isfinite(rho)):
            raise _read_error(path, f"{np.count_nonzero(~np.isfinite(rho))} cells have NaN or infinite probability")
        if np.any(rho < 0):
            raise _read_error(path, f"{np.count_nonzero(rho < 0)} cells have negative probability")
        total = float(np.sum(rho * self.pixel_area_sr))
        if abs(total - 1) > SUM_ERROR:
            raise _read_error(
                path, f"probabilities sum to {total:.6g}, not 1: not a probability sky map?"
            )
        if abs(total - 1) > SUM_TOLERANCE:
            warnings.warn(
                f"{path}: probabilities sum to {total:.6g}; renormalised to 1",
                PisoWarning,
                stacklevel=3,
            )
            self.probdensity = rho / total

    # ---------------------------------------------------------------- properties

    @property
    def is_3d(self) -> bool:
        """Whether the map has distance layers (DISTMU/DISTSIGMA/DISTNORM)."""
        return self.distmu is not None

    @property
    def order(self) -> np.ndarray:
        """HEALPix order of each cell."""
        return self._order

    @property
    def max_order(self) -> int:
        """Finest HEALPix order in the map."""
        return self._max_order

    @functools.cached_property
    def pixel_area_sr(self) -> np.ndarray:
        """Solid angle of each cell (sr)."""
        return _FOUR_PI / (12.0 * np.ldexp(1.0, 2 * self._order))

    def probability(self) -> np.ndarray:
        """Probability in each cell (sums to 1)."""
        return self.probdensity * self.pixel_area_sr

    @functools.cached_property
    def _dist(self):
        """(mu, sigma, norm, valid) with invalid cells sanitised to zero density."""
        self._require_3d()
        mu, sigma, norm = self.distmu, self.distsigma, self.distnorm
        valid = (
            np.isfinite(mu)
            & np.isfinite(sigma)
            & (sigma > 0)
            & np.isfinite(norm)
            & (norm > 0)
        )
        mu = np.where(valid, mu, 0.0)
        sigma = np.where(valid, sigma, 1.0)
        norm = np.where(valid, norm, 0.0)
        return mu, sigma, norm, valid

    def _require_3d(self):
        if not self.is_3d:
            raise PisoError(f"{self.path} has no distance layers (DISTMU/DISTSIGMA/DISTNORM)")

    # ------------------------------------------------------------------ lookups

    def cell_index(self, ra_deg, dec_deg) -> np.ndarray:
        """Index of the cell containing each point (-1 for non-finite or out-of-range input).

        Parameters
        ----------
        ra_deg, dec_deg : array_like or `~astropy.units.Quantity`
            ICRS right ascension and declination (deg if plain numbers).

        Returns
        -------
        numpy.ndarray of int
        """
        ra = _to_deg(ra_deg)
        dec = _to_deg(dec_deg)
        ra, dec = np.broadcast_arrays(ra, dec)
        ok = np.isfinite(ra) & np.isfinite(dec) & (np.abs(dec) <= 90)
        out = np.full(ra.shape, -1, dtype=np.int64)
        if not np.any(ok):
            return out
        from astropy_healpix.core import lonlat_to_healpix

        ipix = lonlat_to_healpix(np.deg2rad(np.mod(ra[ok], 360.0)) * u.rad, np.deg2rad(dec[ok]) * u.rad,
                                 1 << self._max_order, order="nested")
        # cells sorted by first max-order pixel; the tiling is exact, so the
        # containing cell is the last one starting at or before ipix
        j = np.searchsorted(self._starts, ipix, side="right") - 1
        out[ok] = self._perm[j]
        return out

    def sky_density(self, ra_deg, dec_deg) -> np.ndarray:
        """Probability per steradian, dP/dΩ, at each point (NaN for invalid coordinates)."""
        i = self.cell_index(ra_deg, dec_deg)
        out = self.probdensity[np.maximum(i, 0)]
        return np.where(i >= 0, out, np.nan)

    def volume_density(self, ra_deg, dec_deg, distance_mpc) -> np.ndarray:
        """Probability per Mpc³, dP/dV, at each point (exact ansatz).

        ``dP/dΩ · N · exp(-(r-μ)²/2σ²) / (σ√2π)``, i.e.
        ``probdensity · conditional_pdf(r) / r²``. Zero for r < 0 and in cells
        without distance information; NaN for non-finite input.

        Raises
        ------
        PisoError
            For a 2D map.
        """
        self._require_3d()
        r = _to_mpc(distance_mpc)
        i = self.cell_index(ra_deg, dec_deg)
        i, r = np.broadcast_arrays(i, r)
        return self._volume_density_at(i, r)

    def _volume_density_at(self, i, r):
        mu, sigma, norm, _ = self._dist
        j = np.maximum(i, 0)
        with np.errstate(invalid="ignore", over="ignore"):
            z = (r - mu[j]) / sigma[j]
            out = self.probdensity[j] * norm[j] * _std_normal_pdf(z) / sigma[j]
        out = np.where(r >= 0, out, 0.0)
        return np.where((i >= 0) & np.isfinite(r), out, np.nan)

    # ---------------------------------------------------------- credible regions

    def credible_area_cells(self, level=0.9) -> np.ndarray:
        """Cells in the smallest region holding ``level`` of the 2D probability.

        Cells are taken in order of decreasing probability density until the
        cumulative probability reaches ``level`` (the last cell straddles it).

        Returns
        -------
        numpy.ndarray of bool, one per cell
        """
        level = _check_level(level)
        key = ("area_cells", level)
        if key not in self._cache:
            order = self._density_order
            cum = np.cumsum(self.probability()[order])
            n = int(np.searchsorted(cum, level * cum[-1], side="left")) + 1
            mask = np.zeros(self.uniq.size, dtype=bool)
            mask[order[:n]] = True
            self._cache[key] = mask
        return self._cache[key]

    @functools.cached_property
    def _density_order(self):
        return np.argsort(-self.probdensity, kind="stable")

    def area(self, level=0.9) -> u.Quantity:
        """Area of the ``level`` credible region (deg²): the cells of :meth:`credible_area_cells`."""
        mask = self.credible_area_cells(level)
        return (np.sum(self.pixel_area_sr[mask]) * u.sr).to(u.deg**2)

    def in_credible_area(self, ra_deg, dec_deg, level=0.9) -> np.ndarray:
        """Whether each point lies in the ``level`` 2D credible region."""
        i = self.cell_index(ra_deg, dec_deg)
        return np.where(i >= 0, self.credible_area_cells(level)[np.maximum(i, 0)], False)

    def _cell_intervals(self, log_rho, cells):
        """Per-cell r-interval [ra, rb] where dP/dV ≥ exp(log_rho), and its probability."""
        mu, sigma, norm, _ = self._dist
        mu, sigma, norm = mu[cells], sigma[cells], norm[cells]
        log_a = self._log_amplitude[cells]
        with np.errstate(invalid="ignore"):
            k = np.sqrt(np.maximum(2.0 * (log_a - log_rho), 0.0))
        k = np.where(log_a > log_rho, k, 0.0)
        ra = np.maximum(0.0, mu - sigma * k)
        rb = np.maximum(0.0, mu + sigma * k)
        za = (ra - mu) / sigma
        zb = (rb - mu) / sigma
        frac = norm * (_r2_gauss_antiderivative(zb, mu, sigma) - _r2_gauss_antiderivative(za, mu, sigma))
        prob = self.probability()[cells] * np.maximum(frac, 0.0)
        return ra, rb, prob

    @functools.cached_property
    def _log_amplitude(self):
        """log of A = ρ_Ω N / (σ√2π), the Gaussian's peak; -inf where the density is zero."""
        mu, sigma, norm, valid = self._dist
        with np.errstate(divide="ignore"):
            return np.log(self.probdensity * norm / (sigma * _SQRT_2PI))

    @functools.cached_property
    def _log_peak(self):
        """log of the largest dP/dV over r ≥ 0 in each cell (at r = max(μ, 0))."""
        mu, sigma, _, _ = self._dist
        z0 = np.minimum(mu, 0.0) / sigma  # distance of r = 0 from mu when mu < 0
        return self._log_amplitude - 0.5 * np.square(z0)

    def volume_density_threshold(self, level=0.9) -> float:
        """The dP/dV value ρ* (Mpc⁻³) with P(dP/dV ≥ ρ*) = ``level``.

        Found by a bracketed root search (Brent's method, a safeguarded
        bisection) in log ρ, vectorised over cells, using the closed-form
        probability inside each cell's superlevel interval. The search starts
        from the cells of the 99.99 % 2D region and then adds every other cell
        whose peak density reaches ρ*, repeating until none is left out, so the
        restriction does not change the result.

        Raises
        ------
        PisoError
            For a 2D map, or if less than ``level`` of the probability has
            distance information.
        """
        level = _check_level(level)
        key = ("rho", level)
        if key in self._cache:
            return self._cache[key][0]
        _, _, _, valid = self._dist
        prob = self.probability()
        total = float(np.sum(prob[valid]))
        if total < level:
            raise PisoError(
                f"{self.path}: only {total:.4f} of the probability has distance information, "
                f"less than the requested level {level}"
            )
        log_peak = self._log_peak
        cells = np.flatnonzero(self.credible_area_cells(max(_SEARCH_LEVEL, level)) & valid)
        while True:
            log_rho = self._solve_threshold(level, cells)
            missing = valid & (log_peak >= log_rho)
            missing[cells] = False
            if not np.any(missing):
                break
            cells = np.union1d(cells, np.flatnonzero(missing))
        ra, rb, _ = self._cell_intervals(log_rho, cells)
        volume = float(np.sum(self.pixel_area_sr[cells] * (rb**3 - ra**3)) / 3.0)
        self._cache[key] = (float(np.exp(log_rho)), volume)
        return self._cache[key][0]

    def _solve_threshold(self, level, cells):
        log_peak = self._log_peak[cells]
        hi = float(np.max(log_peak))

        def excess(log_rho):
            return float(np.sum(self._cell_intervals(log_rho, cells)[2])) - level

        lo = float(np.min(log_peak)) - 20.0
        while excess(lo) < 0:
            lo -= 50.0
            if lo < hi - 2000:  # the restricted cells cannot hold `level`
                raise PisoError(f"{self.path}: cannot find the {level} credible volume")
        from scipy.optimize import brentq  # scipy.optimize costs ~0.15 s to import: only when needed

        return brentq(excess, lo, hi, xtol=1e-12, rtol=1e-14, maxiter=500)

    def credible_volume(self, level=0.9) -> u.Quantity:
        """Volume (Mpc³) of the smallest region holding ``level`` of the 3D probability."""
        self.volume_density_threshold(level)
        return self._cache[("rho", _check_level(level))][1] * u.Mpc**3

    def credible_intervals(self, level=0.9):
        """Cells of the ``level`` credible volume and each one's distance interval.

        Returns
        -------
        cells : numpy.ndarray of int
            Indices of the cells that hold part of the volume.
        r_lo, r_hi : numpy.ndarray
            The distance interval (Mpc) of the volume in each of those cells.
        """
        rho = self.volume_density_threshold(level)
        _, _, _, valid = self._dist
        cells = np.flatnonzero(valid & (self._log_peak >= np.log(rho)))
        ra, rb, _ = self._cell_intervals(np.log(rho), cells)
        keep = rb > ra
        return cells[keep], ra[keep], rb[keep]

    def in_credible_volume(self, ra_deg, dec_deg, distance_mpc, level=0.9) -> np.ndarray:
        """Whether each point lies in the ``level`` credible volume: dP/dV(x) ≥ ρ*."""
        rho = self.volume_density_threshold(level)
        dens = self.volume_density(ra_deg, dec_deg, distance_mpc)
        return np.nan_to_num(dens, nan=-1.0) >= rho

    def distance_summary(self):
        """Posterior mean and standard deviation of the distance.

        From the header DISTMEAN/DISTSTD if present, else
        ``ligo.skymap.distance.parameters_to_marginal_moments``.

        Returns
        -------
        mean, std : `~astropy.units.Quantity` (Mpc)
        """
        mean, std = self.meta.get("distmean"), self.meta.get("diststd")
        if mean is None or std is None or not (np.isfinite(mean) and np.isfinite(std)):
            self._require_3d()
            from ligo.skymap.distance import parameters_to_marginal_moments

            mu, sigma, _, valid = self._dist
            mean, std = parameters_to_marginal_moments(
                self.probability()[valid], mu[valid], sigma[valid]
            )
        return float(mean) * u.Mpc, float(std) * u.Mpc

    def __repr__(self):
        name = self.meta.get("objid") or Path(self.path).name
        kind = "3D" if self.is_3d else "2D"
        return (
            f"<Localization {name}: {kind}, {self.uniq.size} cells, "
            f"orders {int(self._order.min())}-{self._max_order}>"
        )


def _read_healpix_table(path):
    """Columns (float64/int64 1D arrays, upper-case names) and metadata of a sky-map file."""
    p = Path(path)
    if not p.exists():
        raise _read_error(path, "no such file")
    if not p.is_file():
        raise _read_error(path, "not a file")
    from .fileio import check_fits  # truncation is told apart before the reader sees the file

    try:
        layout = check_fits(p)
    except OSError as exc:
        raise _read_error(path, f"cannot read ({_one_line(exc)})") from None
    if layout["hdus"] == 1 and not layout["tables"] and not layout["primary_data"]:
        raise _read_error(path, "truncated or corrupt FITS file, or not a sky map (no table after the "
                                "primary header)")
    fast = _read_flat_raw(path) if FLAT_FAST_PATH else None
    if fast is not None:
        columns, header = fast
        is_moc = False
    else:
        columns, header, is_moc = _read_with_astropy(path)
    return _check_table(path, columns, header, is_moc)


#: Read large flat maps with :func:`_read_flat_raw` (False: always through astropy.io.fits).
FLAT_FAST_PATH = True

#: Smallest number of pixels read by the raw-buffer path (any: it is faster at every size).
FLAT_FAST_MIN_PIXELS = 0

_FITS_BLOCK = 2880

#: Bytes read into the rows at a time (a gzip stream copies each request through a bytes object).
_READ_CHUNK = 1 << 24


def _read_flat_raw(path):
    """Columns and header of a flat HEALPix map read straight from the FITS bytes, or None.

    For a plain layout only: a primary HDU without data, then a BINTABLE of float
    columns (``D``/``E``, scalar or ``1024D``-style vectors) without scaling or nulls,
    with at least :data:`FLAT_FAST_MIN_PIXELS` pixels. The rows are read into one numpy
    record array in a single pass (gunzipped on the fly), which avoids astropy's
    table machinery and copies (NSIDE 1024: ~4x faster). Anything else returns None
    and the astropy reader is used; the values are the same either way.
    """
    import gzip
    import re

    from astropy.io import fits

    try:
        with open(path, "rb") as raw:
            gz = raw.read(2) == b"\x1f\x8b"
        f = gzip.open(path, "rb") if gz else open(path, "rb")
        with f:
            headers = []
            for _ in range(2):
                text = b""
                while True:
                    block = f.read(_FITS_BLOCK)
                    if len(block) < _FITS_BLOCK:
                        return None
                    text += block
                    if any(block[i:i + 8] == b"END     " for i in range(0, _FITS_BLOCK, 80)):
                        break
                headers.append(fits.Header.fromstring(text.decode("ascii")))
            primary, header = headers
            if primary.get("NAXIS", 0) != 0 or header.get("XTENSION") != "BINTABLE":
                return None
            if header.get("PCOUNT", 0) or str(header.get("ORDERING", "")).upper() == "NUNIQ":
                return None
            nrows, width, nfields = int(header["NAXIS2"]), int(header["NAXIS1"]), int(header["TFIELDS"])
            names, formats, offsets, offset = [], [], [], 0
            for k in range(1, nfields + 1):
                m = re.fullmatch(r"\s*(\d*)([A-Z])\s*", str(header.get(f"TFORM{k}", "")))
                if not m or any(f"{key}{k}" in header for key in ("TSCAL", "TZERO", "TNULL", "TDIM")):
                    return None
                repeat, code = int(m[1] or 1), m[2]
                size = {"D": 8, "E": 4, "K": 8, "J": 4, "I": 2, "B": 1, "L": 1}.get(code)
                if size is None:
                    return None
                if code in "DE":
                    names.append(str(header.get(f"TTYPE{k}", f"col{k}")).strip())
                    formats.append((f">f{size}", (repeat,)) if repeat > 1 else f">f{size}")
                    offsets.append(offset)
                offset += repeat * size
            if offset != width:
                return None
            upper = {n.upper(): n for n in names}
            if "PROBABILITY" in upper and "PROB" not in upper:
                upper["PROB"] = upper.pop("PROBABILITY")
            if "PROB" not in upper or "UNIQ" in upper:
                return None
            dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": width})
            if nrows * int(np.prod(dtype[upper["PROB"]].shape)) < FLAT_FAST_MIN_PIXELS:
                return None
            rows = np.empty(nrows, dtype=dtype)
            view = memoryview(rows.view(np.uint8).reshape(-1))
            got = 0
            while got < view.nbytes:  # in chunks: GzipFile.readinto reads a whole request into a temporary
                n = f.readinto(view[got:got + _READ_CHUNK])
                if not n:
                    return None
                got += n
    except Exception:  # anything unusual: the astropy reader says what is wrong
        return None
    columns = {}
    keys = [key for key in ("PROB", "DISTMU", "DISTSIGMA", "DISTNORM") if key in upper]
    for key in keys:
        col = rows[upper[key]]
        columns[key] = col if col.ndim == 1 else col.astype(np.float64).ravel()  # scalar: a view
    fields = [dtype.fields[upper[key]] for key in keys]
    if width % 8 == 0 and all(f[0] == np.dtype(">f8") and f[1] % 8 == 0 for f in fields):
        idx = sorted(f[1] // 8 for f in fields)
        if idx == list(range(idx[0], idx[-1] + 1)):  # one run of 8-byte words in each row
            words = rows.view(np.uint8).view(np.uint64).reshape(nrows, width // 8)
            columns[_WORDS] = words[:, idx[0]:idx[-1] + 1]
    return columns, header


#: Key of the rows' bit patterns among the raw reader's columns (see :func:`_flat_to_moc`).
_WORDS = "__words__"


def _read_with_astropy(path):
    """Columns, header and whether it is multi-order, read with astropy.io.fits."""
    from astropy.io import fits

    p = Path(path)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with fits.open(path, memmap=False) as hdul:
                hdu = next(
                    (h for h in hdul if isinstance(h, (fits.BinTableHDU, fits.TableHDU))), None
                )
                if hdu is None:
                    raise _read_error(
                        path, "FITS file but not a HEALPix sky map (no binary-table extension)"
                    )
                header = hdu.header
                names = list(hdu.columns.names)
                upper = {n.upper(): n for n in names}
                if "PROBABILITY" in upper and "PROB" not in upper:  # Fermi GBM naming
                    upper["PROB"] = upper.pop("PROBABILITY")
                wanted = ["UNIQ", "PROBDENSITY", "PROB", "DISTMU", "DISTSIGMA", "DISTNORM"]
                is_moc = "UNIQ" in upper or str(header.get("ORDERING", "")).upper() == "NUNIQ"
                if is_moc and not {"UNIQ", "PROBDENSITY"} <= set(upper):
                    raise _read_error(
                        path,
                        "not a HEALPix sky map: a multi-order table needs UNIQ and PROBDENSITY "
                        f"columns (has {', '.join(names) or 'none'})",
                    )
                if not is_moc and "PROB" not in upper:
                    raise _read_error(
                        path,
                        "not a HEALPix sky map: no PROB (or UNIQ/PROBDENSITY) column "
                        f"(has {', '.join(names) or 'none'})",
                    )
                data = hdu.data
                if data is None or len(data) == 0:
                    raise _read_error(path, "not a HEALPix sky map: the table is empty")
                columns = {}
                for key in wanted:
                    if key in upper and not (is_moc and key == "PROB"):
                        dtype = np.int64 if key == "UNIQ" else np.float64
                        columns[key] = np.asarray(data[upper[key]]).astype(dtype).ravel()
                del data
                header = header.copy()
    except PisoError:
        raise
    except MemoryError:
        raise _read_error(path, "not enough memory to read the sky map") from None
    except Exception as exc:  # astropy raises OSError, TypeError, ... for non-FITS input
        raise _read_error(path, f"not a FITS file ({_one_line(exc)})") from None
    return columns, header, is_moc


def _check_table(path, columns, header, is_moc):
    """Header checks and metadata common to both readers."""

    if str(header.get("COORDSYS", "C")).upper()[:1] not in ("C", "Q"):
        raise _read_error(path, f"sky map is in COORDSYS={header['COORDSYS']}, not equatorial (C)")
    meta = _parse_meta(header)
    if is_moc:
        meta["ordering"] = "NUNIQ"
    else:
        ordering = str(header.get("ORDERING", "RING")).upper()
        if ordering not in ("RING", "NESTED"):
            raise _read_error(path, f"unknown HEALPix ORDERING {ordering!r}")
        meta["ordering"] = ordering
        npix = columns["PROB"].size
        try:
            nside = _npix_to_nside(npix)
        except ValueError:
            raise _read_error(
                path, f"not a HEALPix sky map: {npix} pixels is not 12 NSIDE^2"
            ) from None
        if "NSIDE" in header and int(header["NSIDE"]) != nside:
            raise _read_error(path, f"NSIDE={header['NSIDE']} but the map has {npix} pixels")
        meta["nside"] = int(nside)
    n = len(next(iter(columns.values())))
    if any(len(c) != n for c in columns.values()):
        raise _read_error(path, "columns of different lengths")
    return columns, meta


def _objid(value):
    """OBJECT as ligo.skymap gives it: an int if it is one (or an ``...:N`` id), else a string."""
    text = str(value).strip()
    for candidate in (text, text.rsplit(":", 1)[-1] if text.count(":") == 2 else None):
        try:
            return int(candidate)
        except (TypeError, ValueError):
            pass
    return text


def _iso_to_gps(value):
    from astropy.time import Time

    return Time(str(value), scale="utc").gps


#: Header card -> (metadata key, conversion), with ligo.skymap's key names.
_META_CARDS = {
    "OBJECT": ("objid", _objid), "REFERENC": ("url", str),
    "INSTRUME": ("instruments", lambda v: {s.strip() for s in str(v).split(",") if s.strip()}),
    "DATE-OBS": ("gps_time", _iso_to_gps), "DATE": ("gps_creation_time", _iso_to_gps),
    "CREATOR": ("creator", str), "ORIGIN": ("origin", str), "RUNTIME": ("runtime", float),
    "DISTMEAN": ("distmean", float), "DISTSTD": ("diststd", float), "LOGBCI": ("log_bci", float),
    "LOGBSN": ("log_bsn", float), "VCSVERS": ("vcs_version", str), "VCSREV": ("vcs_revision", str),
    "DATE-BLD": ("build_date", str),
}  # fmt: skip


def _parse_meta(header):
    """Header -> metadata dict, with ligo.skymap's keys and conversions (without importing it)."""
    meta = {}
    for card, (key, convert) in _META_CARDS.items():
        if card in header and key not in meta:
            try:
                meta[key] = convert(header[card])
            except Exception:  # a malformed optional card is not fatal
                pass
    if "HISTORY" in header:
        meta["HISTORY"] = [str(h) for h in header["HISTORY"]]
    return meta


def _one_line(exc):
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def _to_deg(x):
    if isinstance(x, u.Quantity):
        return x.to_value(u.deg)
    return np.asarray(x, dtype=np.float64)


def _to_mpc(x):
    if isinstance(x, u.Quantity):
        return x.to_value(u.Mpc)
    return np.asarray(x, dtype=np.float64)


def _check_level(level):
    level = float(level)
    if not 0 < level < 1:
        raise PisoError(f"credible level must be between 0 and 1, got {level}")
    return level
