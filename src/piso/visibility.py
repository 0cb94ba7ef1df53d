"""Where the targets are in the sky of a telescope, and when they are up.

All functions are vectorised over targets and work offline.

Model
-----
Target positions (ICRS, degrees) are converted once to CIRS with astropy at a
reference time (precession, nutation, annual aberration and light deflection
are included there). The hour angle then follows from the Earth rotation angle
(``Time.earth_rotation_angle``, which uses UT1 and polar motion from the IERS
table) and the elevation and azimuth from the spherical-astronomy formulae on
the site's geodetic latitude. What is left out:

* **refraction** (as astropy's `~astropy.coordinates.AltAz` with its default
  zero pressure): at 8° elevation the true refraction is ~6′, so a source
  reaches a refracted 8° about 0.5–1 min before the geometric time used here;
* diurnal aberration (≤ 0.3″) and the drift of the CIRS position after the
  reference time (precession ~0.14″ per day).

Against astropy's full `~astropy.coordinates.AltAz` transform the elevation
agrees to < 1″ (measured in the tests; the tolerance asserted is 1′).

Rise and set times are analytic: the hour angle H₀ at which the elevation
equals the horizon, cos H₀ = (sin h − sin φ sin δ)/(cos φ cos δ), reached at
the sidereal rate. They agree with astroplan to a few seconds.

Offline time data
-----------------
``piso`` switches IERS auto-download off (:mod:`piso._config`). The bundled
``astropy-iers-data`` IERS-A table carries UT1−UTC and polar-motion
predictions about a year past its release (to 2027-12 for the installed
version). Beyond the table astropy holds the last values (its "outside IERS
table" warnings are silenced here): |UT1−UTC| stays below 0.9 s, i.e. < 14″ in
hour angle, < 1 s in rise and set times. If the IERS-A table is missing
altogether astropy falls back to the bundled IERS-B table (measured values
only, ending a few weeks before the package release), with the same bound;
for mid-2027 the elevation then differs by ~3″ (measured).
"""

from __future__ import annotations

import warnings
from contextlib import contextmanager
from dataclasses import dataclass

import astropy.units as u
import numpy as np
from astropy.coordinates import CIRS, SkyCoord, get_sun
from astropy.time import Time, TimeDelta

from ._config import fast_iers_table
from .errors import PisoError
from .units import value_in

__all__ = [
    "Visibility",
    "Window",
    "altaz",
    "fraction_up",
    "hour_angle",
    "next_time_up",
    "observable_mask",
    "observable_window",
    "rise_set",
]

SIDEREAL_RATE = 360.0 * 1.00273781191135448 / 86400.0
"""Rate of the Earth rotation angle, degrees per (UT1) second."""

SIDEREAL_DAY = 360.0 / SIDEREAL_RATE
"""One turn of the Earth rotation angle, seconds (≈ 86164.1 s)."""


# ----------------------------------------------------------------------------
# Helpers


def _telescope(telescope):
    from .telescopes import get_telescope

    return get_telescope(telescope)


def _deg(x, name):
    return value_in(x, u.deg, name)


def _horizon(telescope, horizon):
    if horizon is None:
        return telescope.elevation_limit.to_value(u.deg)
    return float(_deg(horizon, "horizon"))


@contextmanager
def _quiet_iers():
    """Silence astropy's "outside IERS table" warnings (see the module docstring:
    the fallback costs at most ~14″ in hour angle, far below what scheduling needs).

    Also installs the bundled IERS table from piso's binary copy on first use
    (:func:`piso._config.fast_iers_table`: the same values, ~1 s sooner)."""
    fast_iers_table()
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r".*IERS.*")
        warnings.filterwarnings("ignore", message=r".*polar motion.*")
        yield


def _apparent(ra, dec, time):
    """ICRS (deg) -> CIRS right ascension and declination (deg) at ``time``."""
    with _quiet_iers():
        c = SkyCoord(ra * u.deg, dec * u.deg, frame="icrs").transform_to(CIRS(obstime=time))
        return c.ra.deg, c.dec.deg


def _local_era(telescope, times):
    """Local Earth rotation angle (deg): ERA + longitude, with polar motion."""
    with _quiet_iers():
        return times.earth_rotation_angle(longitude=telescope.location.lon).deg


def _reference_time(times):
    flat = times.ravel()
    return flat[len(flat) // 2] if flat.size else flat


def _elevation(lat, dec, ha):
    """Elevation (deg) from latitude, declination and hour angle (deg)."""
    phi, d, h = np.radians(lat), np.radians(dec), np.radians(ha)
    sin_el = np.sin(phi) * np.sin(d) + np.cos(phi) * np.cos(d) * np.cos(h)
    return np.degrees(np.arcsin(np.clip(sin_el, -1.0, 1.0)))


def _azimuth(lat, dec, ha):
    """Azimuth (deg, N through E, in [0, 360))."""
    phi, d, h = np.radians(lat), np.radians(dec), np.radians(ha)
    y = -np.cos(d) * np.sin(h)
    x = np.sin(d) * np.cos(phi) - np.cos(d) * np.sin(phi) * np.cos(h)
    return np.degrees(np.arctan2(y, x)) % 360.0


def _cos_h0(lat, dec, horizon):
    phi, d, h = np.radians(lat), np.radians(dec), np.radians(horizon)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (np.sin(h) - np.sin(phi) * np.sin(d)) / (np.cos(phi) * np.cos(d))


def _masked_time(start, seconds, mask):
    """``start + seconds`` as a Time, masked where ``mask``."""
    seconds = np.where(mask, 0.0, seconds)
    t = start + TimeDelta(seconds, format="sec")
    if np.any(mask):
        t = Time(np.ma.MaskedArray(t.jd, mask=mask), format="jd", scale=t.scale)
        t.format = start.format
    return t


# ----------------------------------------------------------------------------
# Positions


def hour_angle(telescope, ra_deg, dec_deg, times: Time):
    """Apparent hour angle (deg, in [−180, 180)) and apparent declination (deg).

    Parameters
    ----------
    telescope : `~piso.telescopes.Telescope` or str
    ra_deg, dec_deg : array_like
        ICRS right ascension and declination (degrees), broadcast together.
    times : `~astropy.time.Time`
        Scalar or array.

    Returns
    -------
    ha, dec : `numpy.ndarray`
        Shape ``targets.shape + times.shape``.
    """
    tel = _telescope(telescope)
    ra, dec = np.broadcast_arrays(_deg(ra_deg, "ra"), _deg(dec_deg, "dec"))
    times = Time(times)
    ra_app, dec_app = _apparent(ra, dec, _reference_time(times))
    era = _local_era(tel, times)
    idx = (...,) + (np.newaxis,) * times.ndim
    ha = (era - ra_app[idx] + 180.0) % 360.0 - 180.0
    return ha, np.broadcast_to(dec_app[idx], ha.shape)


def altaz(telescope, ra_deg, dec_deg, times: Time):
    """Azimuth and elevation of targets at a telescope, vectorised.

    Parameters
    ----------
    telescope : `~piso.telescopes.Telescope` or str
    ra_deg, dec_deg : array_like
        ICRS right ascension and declination (degrees), broadcast together.
    times : `~astropy.time.Time`
        Scalar or array of times.

    Returns
    -------
    az_deg, el_deg : `numpy.ndarray`
        Azimuth (N through E, [0, 360)) and geometric (unrefracted) elevation
        in degrees, of shape ``targets.shape + times.shape``, e.g.
        ``(n_targets, n_times)``.
    """
    tel = _telescope(telescope)
    ha, dec = hour_angle(tel, ra_deg, dec_deg, times)
    lat = tel.location.lat.deg
    return _azimuth(lat, dec, ha), _elevation(lat, dec, ha)


def sun_separation(ra_deg, dec_deg, times: Time):
    """Angular distance (deg) from the Sun (geocentric, offline ephemeris)."""
    from .slew import great_circle_deg

    with _quiet_iers():
        sun = get_sun(Time(times))
    return great_circle_deg(_deg(ra_deg, "ra"), _deg(dec_deg, "dec"), sun.ra.deg, sun.dec.deg)


# ----------------------------------------------------------------------------
# Rise and set


@dataclass(frozen=True)
class Visibility:
    """Next rise and set of each target after a start time."""

    start: Time
    """The time after which rise and set are given."""

    horizon: u.Quantity
    """Elevation limit used."""

    rise: Time
    """Next time the target rises above :attr:`horizon` after :attr:`start`;
    masked where the target is always or never up."""

    set: Time
    """Next time the target sets below :attr:`horizon` after :attr:`start`;
    masked where the target is always or never up. When the target is up at
    :attr:`start` this comes before :attr:`rise`."""

    transit: Time
    """Next upper culmination after :attr:`start`."""

    max_elevation: u.Quantity
    """Elevation at transit."""

    up_at_start: np.ndarray
    """Whether the target is above :attr:`horizon` at :attr:`start`."""

    always_up: np.ndarray
    """Circumpolar above :attr:`horizon`."""

    never_up: np.ndarray
    """Never reaches :attr:`horizon`."""

    time_up: u.Quantity
    """Time above :attr:`horizon` per sidereal day (0 if never, 23.93 h if always)."""


def rise_set(telescope, ra_deg, dec_deg, start: Time, horizon=None) -> Visibility:
    """Next rise and set times above the elevation limit after ``start``.

    Parameters
    ----------
    telescope : `~piso.telescopes.Telescope` or str
    ra_deg, dec_deg : array_like
        ICRS right ascension and declination (degrees).
    start : `~astropy.time.Time`
        Scalar start time.
    horizon : `~astropy.units.Quantity` or float, optional
        Elevation limit (degrees if a number); default the telescope's
        :attr:`~piso.telescopes.Telescope.elevation_limit`.

    Returns
    -------
    Visibility
        Arrays of the targets' (broadcast) shape.
    """
    tel = _telescope(telescope)
    start = Time(start)
    if not start.isscalar:
        raise PisoError("rise_set: start must be a single time")
    h = _horizon(tel, horizon)
    ra, dec = np.broadcast_arrays(_deg(ra_deg, "ra"), _deg(dec_deg, "dec"))
    ra_app, dec_app = _apparent(ra, dec, start)
    lat = tel.location.lat.deg
    ha0 = (_local_era(tel, start) - ra_app) % 360.0  # [0, 360)

    cos_h0 = _cos_h0(lat, dec_app, h)
    always = cos_h0 <= -1.0
    never = ~(cos_h0 < 1.0)  # also NaN at the poles
    h0 = np.degrees(np.arccos(np.clip(cos_h0, -1.0, 1.0)))  # semi-arc above horizon
    up = always | (~never & ((ha0 <= h0) | (ha0 >= 360.0 - h0)))
    to_set = ((h0 - ha0) % 360.0) / SIDEREAL_RATE
    to_rise = ((-h0 - ha0) % 360.0) / SIDEREAL_RATE
    to_transit = ((-ha0) % 360.0) / SIDEREAL_RATE
    no_event = always | never
    return Visibility(
        start=start,
        horizon=h * u.deg,
        rise=_masked_time(start, to_rise, no_event),
        set=_masked_time(start, to_set, no_event),
        transit=start + TimeDelta(to_transit, format="sec"),
        max_elevation=(90.0 - np.abs(lat - dec_app)) * u.deg,
        up_at_start=up,
        always_up=always,
        never_up=never,
        time_up=(np.where(never, 0.0, 2.0 * h0) / SIDEREAL_RATE * u.s).to(u.h),
    )


# ----------------------------------------------------------------------------
# Observable windows


@dataclass(frozen=True)
class Window:
    """When each target can be observed between a start and an end time."""

    start: Time
    """Start of the window (masked where not observable)."""

    end: Time
    """End of the window (masked where not observable)."""

    observable: np.ndarray
    """Whether the target has a window."""

    reason: np.ndarray
    """Why not, one string per target ("" if observable): ``"below declination
    limit"``, ``"above declination limit"``, ``"never rises above elevation
    limit"``, ``"sun too close"`` or ``"does not rise before end"``."""

    sun_separation: u.Quantity
    """Distance from the Sun at the window start (or at the session start)."""

    @property
    def duration(self) -> u.Quantity:
        """Length of the window (0 where not observable)."""
        dt = (self.end - self.start).to(u.h)
        return np.where(self.observable, np.ma.filled(dt.value, 0.0), 0.0) * u.h


def observable_window(
    telescope, ra_deg, dec_deg, start: Time, end: Time | None = None, horizon=None,
    sun_avoidance=None,
) -> Window:
    """The first observing window of each target in ``[start, end]``.

    The window is ``[start, set)`` if the target is up at ``start`` and
    ``[rise, set)`` otherwise, clipped to ``end``; circumpolar targets get
    ``[start, end]``.

    Parameters
    ----------
    telescope : `~piso.telescopes.Telescope` or str
    ra_deg, dec_deg : array_like
        ICRS right ascension and declination (degrees).
    start : `~astropy.time.Time`
        Start of the session.
    end : `~astropy.time.Time`, optional
        End of the session; default ``start`` + 1 day (so every target that
        rises at all has a window).
    horizon : `~astropy.units.Quantity` or float, optional
        Elevation limit; default the telescope's.
    sun_avoidance : `~astropy.units.Quantity` or float, optional
        Smallest distance from the Sun; default the telescope's. The Sun is
        taken at the window start (it moves ~1° a day).

    Returns
    -------
    Window
    """
    tel = _telescope(telescope)
    start = Time(start)
    end = start + 1 * u.day if end is None else Time(end)
    if end <= start:
        raise PisoError("observable_window: end must be after start")
    sun_min = (
        tel.sun_avoidance.to_value(u.deg) if sun_avoidance is None
        else float(_deg(sun_avoidance, "sun_avoidance"))
    )
    ra, dec = np.broadcast_arrays(_deg(ra_deg, "ra"), _deg(dec_deg, "dec"))
    vis = rise_set(tel, ra, dec, start, horizon=horizon)

    span = (end - start).to_value(u.s)
    rise_s = np.ma.filled((vis.rise - start).to_value(u.s), np.inf)
    set_s = np.ma.filled((vis.set - start).to_value(u.s), np.inf)
    w0 = np.where(vis.up_at_start, 0.0, rise_s)
    # Up at start: window ends at the next set; otherwise at the set after rise.
    w1 = np.where(vis.up_at_start, set_s, np.where(set_s > rise_s, set_s, set_s + SIDEREAL_DAY))
    w1 = np.minimum(w1, span)

    reason = np.full(ra.shape, "", dtype=object)
    reason[w0 >= span] = "does not rise before end"
    reason[vis.never_up] = "never rises above elevation limit"
    reason[dec > tel.dec_max.to_value(u.deg)] = "above declination limit"
    reason[dec < tel.dec_min.to_value(u.deg)] = "below declination limit"

    t_sun = start + TimeDelta(np.where(reason == "", w0, 0.0), format="sec")
    sep = np.asarray(sun_separation(ra, dec, t_sun))
    reason[(reason == "") & (sep < sun_min)] = "sun too close"
    ok = reason == ""
    return Window(
        start=_masked_time(start, w0, ~ok),
        end=_masked_time(start, w1, ~ok),
        observable=ok,
        reason=reason.astype(str),
        sun_separation=sep * u.deg,
    )


def _sun_vectors(start, span_s, step_s=3600.0):
    """Geocentric apparent Sun unit vectors on a grid of ``step_s`` over ``[0, span_s]`` (s)."""
    n = max(2, int(np.ceil(span_s / step_s)) + 1)
    grid = np.linspace(0.0, max(span_s, 1.0), n)
    with _quiet_iers():
        sun = get_sun(start + TimeDelta(grid, format="sec"))
    ra, dec = np.radians(sun.ra.deg), np.radians(sun.dec.deg)
    return grid, np.stack([np.cos(dec) * np.cos(ra), np.cos(dec) * np.sin(ra), np.sin(dec)], axis=-1)


def _sun_separation_at(ra, dec, start, offset_s, span_s):
    """Distance (deg) of each target from the Sun at ``start + offset_s`` (one Sun per hour,
    interpolated: the Sun moves 0.04° an hour, so the error is below 1e-5 deg)."""
    grid, sun = _sun_vectors(start, span_s)
    x = np.clip(np.asarray(offset_s, float), grid[0], grid[-1])
    k = np.clip(np.searchsorted(grid, x, side="right") - 1, 0, grid.size - 2)
    f = ((x - grid[k]) / (grid[k + 1] - grid[k]))[..., None]
    s = (1 - f) * sun[k] + f * sun[k + 1]
    s /= np.linalg.norm(s, axis=-1, keepdims=True)
    r, d = np.radians(ra), np.radians(dec)
    t = np.stack([np.cos(d) * np.cos(r), np.cos(d) * np.sin(r), np.sin(d)], axis=-1)
    chord = np.linalg.norm(t - s, axis=-1)
    return np.degrees(2 * np.arcsin(np.clip(chord / 2, 0.0, 1.0)))


def observable_mask(telescope, ra_deg, dec_deg, start, end, horizon=None, min_duration=0.0,
                    sun_avoidance=None):
    """Which targets can be observed at all between ``start`` and ``end``.

    For the planner: galaxies outside the mask can be removed before
    planning, so that no beam is spent on them. The same windows as
    :func:`observable_window` (declination limits, elevation limit, Sun
    distance at the window start), computed in plain numpy: one CIRS
    transform at ``start``, analytic rise and set, and one Sun position per
    hour of the block, interpolated.

    Parameters
    ----------
    telescope : `~piso.telescopes.Telescope` or str
    ra_deg, dec_deg : array_like
        ICRS positions (degrees).
    start, end : `~astropy.time.Time`
        The block.
    horizon : `~astropy.units.Quantity` or float, optional
        Elevation limit; default the telescope's.
    min_duration : `~astropy.units.Quantity` or float
        Shortest useful window (seconds if a number), e.g. the exposure.
    sun_avoidance : `~astropy.units.Quantity` or float, optional
        Smallest distance from the Sun; default the telescope's.

    Returns
    -------
    `numpy.ndarray` of bool
        True where the first window in the block is at least ``min_duration``
        long.
    """
    tel = _telescope(telescope)
    start, end = Time(start), Time(end)
    span = float((end - start).to_value(u.s))
    if span <= 0:
        raise PisoError("observable_mask: end must be after start")
    sun_min = (tel.sun_avoidance.to_value(u.deg) if sun_avoidance is None
               else float(_deg(sun_avoidance, "sun_avoidance")))
    h = _horizon(tel, horizon)
    ra, dec = np.broadcast_arrays(_deg(ra_deg, "ra"), _deg(dec_deg, "dec"))
    ok = (dec <= tel.dec_max.to_value(u.deg)) & (dec >= tel.dec_min.to_value(u.deg))
    if not ok.any():
        return ok
    ra_app, dec_app = _apparent(ra, dec, start)
    lat = tel.location.lat.deg
    ha0 = (_local_era(tel, start) - ra_app) % 360.0
    cos_h0 = _cos_h0(lat, dec_app, h)
    always = cos_h0 <= -1.0
    never = ~(cos_h0 < 1.0)
    h0 = np.degrees(np.arccos(np.clip(cos_h0, -1.0, 1.0)))
    up = always | (~never & ((ha0 <= h0) | (ha0 >= 360.0 - h0)))
    to_set = np.where(always | never, np.inf, ((h0 - ha0) % 360.0) / SIDEREAL_RATE)
    to_rise = np.where(always | never, np.inf, ((-h0 - ha0) % 360.0) / SIDEREAL_RATE)
    w0 = np.where(up, 0.0, to_rise)
    w1 = np.where(up, to_set, np.where(to_set > to_rise, to_set, to_set + SIDEREAL_DAY))
    w1 = np.minimum(w1, span)
    ok &= ~never & (w0 < span)
    if ok.any():
        sep = _sun_separation_at(ra[ok], dec[ok], start, w0[ok], span)
        ok[ok] = sep >= sun_min
    need = value_in(min_duration, u.s, "min_duration")  # one for all or one per target
    return ok & (w1 - w0 >= need)


# ----------------------------------------------------------------------------
# A probability-weighted region


def _region(telescope, ra_deg, dec_deg, probability, start, horizon):
    tel = _telescope(telescope)
    ra, dec, p = np.broadcast_arrays(
        _deg(ra_deg, "ra"), _deg(dec_deg, "dec"), np.asarray(probability, float)
    )
    ra, dec, p = ra.ravel(), dec.ravel(), p.ravel()
    if p.size == 0 or not np.all(np.isfinite(p)) or np.any(p < 0) or p.sum() <= 0:
        raise PisoError("probability must be finite, non-negative and not all zero")
    inside = (dec >= tel.dec_min.to_value(u.deg)) & (dec <= tel.dec_max.to_value(u.deg))
    return tel, ra, dec, np.where(inside, p, 0.0) / p.sum(), _horizon(tel, horizon)


def fraction_up(telescope, ra_deg, dec_deg, probability, times: Time, horizon=None):
    """Fraction of ``probability`` above the horizon (and within the declination limits).

    Returns
    -------
    `numpy.ndarray`
        Of shape ``times.shape``.
    """
    times = Time(times)
    tel, ra, dec, p, h = _region(telescope, ra_deg, dec_deg, probability, times, horizon)
    _, el = altaz(tel, ra, dec, times)
    return np.tensordot(p, el >= h, axes=(0, 0))


def next_time_up(
    telescope, ra_deg, dec_deg, probability, start: Time, horizon=None, min_fraction=0.5
) -> Time:
    """Earliest time ≥ ``start`` when the probability-weighted region is up.

    "Up" means that at least ``min_fraction`` of the total ``probability`` is
    above the horizon and inside the telescope's declination limits. If that
    never happens, the earliest time of the largest achievable fraction is
    returned, with a warning. The answer is exact within the model of this
    module (an event sweep over each pixel's rise and set), not gridded.

    Parameters
    ----------
    telescope : `~piso.telescopes.Telescope` or str
    ra_deg, dec_deg : array_like
        ICRS positions (degrees) of the pixels or galaxies of the region.
    probability : array_like
        Their probabilities (any normalisation).
    start : `~astropy.time.Time`
    horizon : `~astropy.units.Quantity` or float, optional
    min_fraction : float
        Fraction of the total probability that must be up.

    Returns
    -------
    `~astropy.time.Time`

    Raises
    ------
    PisoError
        If no part of the region ever rises.
    """
    start = Time(start)
    tel, ra, dec, p, h = _region(telescope, ra_deg, dec_deg, probability, start, horizon)
    ra_app, dec_app = _apparent(ra, dec, start)
    lat = tel.location.lat.deg
    theta0 = _local_era(tel, start)
    cos_h0 = _cos_h0(lat, dec_app, h)
    always = cos_h0 <= -1.0
    never = ~(cos_h0 < 1.0) | (p <= 0)
    part = ~always & ~never
    h0 = np.degrees(np.arccos(np.clip(cos_h0[part], -1.0, 1.0)))
    pp = p[part]
    # Up while the local ERA theta is in (ra - h0, ra + h0); relative to theta0:
    s = (ra_app[part] - h0 - theta0) % 360.0
    e = s + 2.0 * h0
    wraps = e >= 360.0  # up at start, sets at e - 360, rises again at s
    f0 = p[always & ~never].sum() + pp[wraps].sum()
    pos = np.concatenate([s, np.where(wraps, e - 360.0, e)])
    dp = np.concatenate([pp, -pp])
    order = np.lexsort((-dp, pos))  # at equal positions count rises first
    pos, f = pos[order], f0 + np.cumsum(dp[order])
    best = max(f0, f.max(initial=0.0))
    if best <= 0:
        raise PisoError(
            f"the region never rises above {h:g} deg elevation at {tel.name} "
            "(or is outside its declination limits)"
        )
    target = min_fraction
    if best < min_fraction - 1e-12:
        warnings.warn(
            f"at most {best:.3g} of the probability is ever up at {tel.name}; "
            f"returning the first time that much is up (asked for {min_fraction:g})",
            stacklevel=2,
        )
        target = best
    if f0 >= target - 1e-12:
        return start
    i = np.argmax(f >= target - 1e-12)
    return start + TimeDelta(pos[i] / SIDEREAL_RATE, format="sec")
