"""Antenna motion: slew times on an alt-az mount with a cable wrap.

Each axis moves with a trapezoidal velocity profile: constant acceleration
``a`` up to the slew rate ``v``, cruise, and symmetric deceleration. A move of
``d`` takes

* ``2 √(d/a)`` if ``d ≤ v²/a`` (triangular: the axis never reaches full rate),
* ``d/v + v/a`` otherwise.

The axes move at the same time, so a slew takes ``settle + max(t_az, t_el)``.
For example the VLA (40/20 °/min, 2.2 °/s², settle 6 s) needs 21.3 s for a
10° azimuth move, 96.3 s for 60° and 276.3 s for 180°; ATCA's 16′ mosaic step
(800 °/min²) takes 2.19 s of drive time, as the ATCA Users Guide says ("a 16′
drive … approximately 2.2 seconds").

Not modelled: elevation-dependent settle (MeerKAT: 8.1 s after elevation slews
> 7°), slew start-up overheads, over-the-top elevation, and the sky motion of
the target during the slew (≤ 15″/s; use the target position at the expected
arrival time if that matters).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import astropy.units as u
import numpy as np

__all__ = ["SlewModel", "axis_time", "great_circle_deg"]


def axis_time(distance_deg, rate_deg_s, accel_deg_s2):
    """Time (s) for one axis to move ``distance_deg``, starting and ending at rest.

    Parameters
    ----------
    distance_deg : array_like
        Move (degrees); the sign is ignored.
    rate_deg_s : float or array_like
        Maximum rate (deg/s), > 0.
    accel_deg_s2 : float or array_like
        Acceleration and deceleration (deg/s²), > 0; ``inf`` for an
        instantaneous start (time = distance / rate).

    Returns
    -------
    `numpy.ndarray` or float
        Seconds, broadcast over the inputs.
    """
    d = np.abs(np.asarray(distance_deg, dtype=float))
    v = np.asarray(rate_deg_s, dtype=float)
    a = np.asarray(accel_deg_s2, dtype=float)
    if np.any(v <= 0) or np.any(a <= 0):
        raise ValueError("axis_time: rate and acceleration must be positive")
    d_ramp = v * v / a  # distance covered accelerating to v and back to rest
    with np.errstate(invalid="ignore", divide="ignore"):
        tri = 2.0 * np.sqrt(d / a)
        trap = d / v + v / a
    t = np.where(d <= d_ramp, tri, trap)
    return t if t.ndim else float(t)


def _axis_scalar(distance_deg, v, a):
    """:func:`axis_time` of one float (rate and acceleration already checked)."""
    d = abs(float(distance_deg))
    if d <= v * v / a:
        return 2.0 * math.sqrt(d / a)
    return d / v + v / a


def great_circle_deg(ra1, dec1, ra2, dec2):
    """Angular distance (degrees) between sky positions, vectorised.

    Uses the Vincenty formula (atan2 of the cross and dot products), which is
    accurate for tiny and antipodal separations alike.

    Parameters
    ----------
    ra1, dec1, ra2, dec2 : array_like
        Degrees; broadcast together.

    Returns
    -------
    `numpy.ndarray` or float
        Degrees in [0, 180].
    """
    l1, b1, l2, b2 = (np.radians(np.asarray(x, dtype=float)) for x in (ra1, dec1, ra2, dec2))
    dl = l2 - l1
    sb1, cb1, sb2, cb2 = np.sin(b1), np.cos(b1), np.sin(b2), np.cos(b2)
    num = np.hypot(cb2 * np.sin(dl), cb1 * sb2 - sb1 * cb2 * np.cos(dl))
    den = sb1 * sb2 + cb1 * cb2 * np.cos(dl)
    out = np.degrees(np.arctan2(num, den))
    return out if out.ndim else float(out)


def _wrap_delta(a, b):
    """Smallest |a − b| modulo 360 (degrees, in [0, 180])."""
    return np.abs((np.asarray(b, float) - np.asarray(a, float) + 180.0) % 360.0 - 180.0)


@dataclass(frozen=True)
class SlewModel:
    """Slew times of an alt-az antenna with a cable wrap.

    All values are plain floats in degrees and seconds; build it with
    :meth:`from_telescope` to take them from a telescope profile.
    """

    az_rate: float
    """Azimuth slew rate (deg/s)."""

    el_rate: float
    """Elevation slew rate (deg/s)."""

    az_accel: float = np.inf
    """Azimuth acceleration (deg/s²); ``inf`` for none."""

    el_accel: float = np.inf
    """Elevation acceleration (deg/s²); ``inf`` for none."""

    settle: float = 0.0
    """Time added after every slew that moves an axis (s)."""

    az_min: float = -np.inf
    """Lowest unwrapped azimuth (deg, N through E)."""

    az_max: float = np.inf
    """Highest unwrapped azimuth (deg)."""

    def __post_init__(self):
        if not (self.az_rate > 0 and self.el_rate > 0 and self.az_accel > 0 and self.el_accel > 0):
            raise ValueError("SlewModel: rates and accelerations must be positive")
        if self.settle < 0:
            raise ValueError("SlewModel: settle must be non-negative")
        if self.az_max - self.az_min < 360.0:
            raise ValueError("SlewModel: the azimuth range must span at least 360 deg")

    @classmethod
    def from_telescope(cls, telescope) -> SlewModel:
        """The slew model of a `~piso.telescopes.Telescope` (by name: ``get_telescope(name).slew_model()``).

        This module does not import :mod:`piso.telescopes` (the telescope imports its slew
        model), so a name is not accepted here.
        """
        if isinstance(telescope, str):
            raise TypeError("SlewModel.from_telescope takes a Telescope; use get_telescope(name).slew_model()")
        tel = telescope
        return cls(
            az_rate=tel.az_rate.to_value(u.deg / u.s),
            el_rate=tel.el_rate.to_value(u.deg / u.s),
            az_accel=tel.az_accel.to_value(u.deg / u.s**2),
            el_accel=tel.el_accel.to_value(u.deg / u.s**2),
            settle=tel.settle_time.to_value(u.s),
            az_min=tel.az_min.to_value(u.deg),
            az_max=tel.az_max.to_value(u.deg),
        )

    def move_time(self, d_az, d_el):
        """Seconds for a move of ``d_az``, ``d_el`` degrees, settle included.

        A move of exactly zero on both axes takes 0 s: no settle is charged
        when the antenna does not move (e.g. the same pointing twice).
        """
        if isinstance(d_az, float) and isinstance(d_el, float):  # the timeline's hot path
            return self.move_time_scalar(d_az, d_el)
        t_az = axis_time(d_az, self.az_rate, self.az_accel)
        t_el = axis_time(d_el, self.el_rate, self.el_accel)
        moving = (np.asarray(d_az) != 0) | (np.asarray(d_el) != 0)
        t = np.where(moving, self.settle + np.maximum(t_az, t_el), 0.0)
        return t if t.ndim else float(t)

    def move_time_scalar(self, d_az, d_el):
        """:meth:`move_time` of one move (plain floats, no numpy): the same IEEE operations.

        The timeline times thousands of single moves; numpy's per-call overhead is most
        of their cost there.
        """
        if d_az == 0 and d_el == 0:
            return 0.0
        return self.settle + max(_axis_scalar(d_az, self.az_rate, self.az_accel),
                                 _axis_scalar(d_el, self.el_rate, self.el_accel))

    def unwrap(self, az_from, az_to):
        """The azimuth ``az_to + 360 k`` within the wrap limits nearest ``az_from``.

        Parameters
        ----------
        az_from : array_like
            Current unwrapped azimuth (deg), within [:attr:`az_min`, :attr:`az_max`].
        az_to : array_like
            Target azimuth (deg, any turn).

        Returns
        -------
        `numpy.ndarray`
            Unwrapped target azimuth, within the limits. The shortest azimuth
            move is also the fastest, since axis time grows with distance.
        """
        az_from = np.asarray(az_from, dtype=float)
        tol = 1e-9
        if np.any(az_from < self.az_min - tol) or np.any(az_from > self.az_max + tol):
            raise ValueError(
                f"az_from must be an unwrapped azimuth within [{self.az_min}, {self.az_max}]"
            )
        if not np.isfinite(self.az_min):  # no wrap limits: shortest way round
            return az_from + ((np.asarray(az_to, float) - az_from + 180.0) % 360.0 - 180.0)
        base = self.az_min + (np.asarray(az_to, dtype=float) - self.az_min) % 360.0
        best, best_d = None, None
        for k in range(int(np.ceil((self.az_max - self.az_min) / 360.0)) + 1):
            cand = base + 360.0 * k
            d = np.where(cand <= self.az_max + tol, np.abs(cand - az_from), np.inf)
            if best is None:
                best, best_d = np.broadcast_arrays(cand, d)
                best, best_d = best.copy(), best_d.copy()
            else:
                better = d < best_d
                best = np.where(better, cand, best)
                best_d = np.where(better, d, best_d)
        return np.minimum(best, self.az_max)

    def slew_time(self, az_from, el_from, az_to, el_to):
        """Slew time and the unwrapped azimuth reached.

        Parameters
        ----------
        az_from : array_like
            Current unwrapped azimuth (deg), within the wrap limits.
        el_from : array_like
            Current elevation (deg).
        az_to, el_to : array_like
            Target azimuth (deg, any turn; the cable-wrap side is chosen here)
            and elevation (deg).

        Returns
        -------
        seconds : `numpy.ndarray` or float
            ``settle + max(t_az, t_el)``, or 0 if nothing moves.
        az_to_unwrapped : `numpy.ndarray` or float
            The unwrapped target azimuth chosen: among ``az_to + 360 k`` inside
            [:attr:`az_min`, :attr:`az_max`], the nearest to ``az_from``.
        """
        az_unwrapped = self.unwrap(az_from, az_to)
        d_az = az_unwrapped - np.asarray(az_from, float)
        d_el = np.asarray(el_to, float) - np.asarray(el_from, float)
        t = self.move_time(d_az, d_el)
        return t, (az_unwrapped if np.ndim(az_unwrapped) else float(az_unwrapped))

    def pairwise(self, az, el):
        """Matrix of slew times (s) between all pairs of positions, for ordering.

        The cable wrap is ignored: the azimuth move is the shorter way round
        (≤ 180°), a lower bound on the real slew. Use :meth:`path` to time a
        chosen order with the wrap.

        Parameters
        ----------
        az, el : array_like
            Azimuths and elevations (deg), shape ``(n,)``.

        Returns
        -------
        `numpy.ndarray`
            Shape ``(n, n)``, symmetric with zero diagonal.
        """
        az = np.asarray(az, float).ravel()
        el = np.asarray(el, float).ravel()
        d_az = _wrap_delta(az[:, None], az[None, :])
        d_el = np.abs(el[:, None] - el[None, :])
        return np.asarray(self.move_time(d_az, d_el), dtype=float)

    def path(self, az, el, az_start=None, el_start=None):
        """Time a sequence of positions, following the cable wrap.

        Each step takes the wrap side nearest the current azimuth (greedy).

        Parameters
        ----------
        az, el : array_like
            Azimuths (deg, any turn) and elevations (deg) in observing order.
        az_start, el_start : float, optional
            Unwrapped starting position; default the first position (taken on
            the wrap side nearest the middle of the azimuth range).

        Returns
        -------
        seconds : `numpy.ndarray`
            Slew time into each position, shape ``(n,)`` (the first is the slew
            from the start position, 0 if none given).
        az_unwrapped : `numpy.ndarray`
            Unwrapped azimuth at each position.
        """
        az = np.asarray(az, float).ravel()
        el = np.asarray(el, float).ravel()
        n = az.size
        times = np.zeros(n)
        unwrapped = np.zeros(n)
        if n == 0:
            return times, unwrapped
        if az_start is None:
            mid = 0.5 * (self.az_min + self.az_max) if np.isfinite(self.az_min) else 0.0
            cur_az, cur_el = float(self.unwrap(np.clip(mid, self.az_min, self.az_max), az[0])), el[0]
        else:
            cur_az, cur_el = float(az_start), float(el[0] if el_start is None else el_start)
        for i in range(n):
            times[i], cur_az = self.slew_time(cur_az, cur_el, az[i], el[i])
            cur_el = el[i]
            unwrapped[i] = cur_az
        return times, unwrapped
