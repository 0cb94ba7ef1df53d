"""Step 3 of a block: time every scan of an order on the real sky.

One function times a scan from where the antenna is (:func:`time_scan`); the order's
scans are timed one after another by the caller (targets only in
:func:`piso.schedule.schedule_plan`, with calibrator visits in
:func:`piso.calibrators.schedule.calibrator_timeline`) and turned into
:class:`~piso.observing.scans.Scan` objects by :func:`make_scans`.

* ``start[k+1] = stop[k] + slew[k+1] + wait[k+1]``, all whole seconds from the block
  start (slews rounded up to the next second); the slew is timed with
  :meth:`piso.slew.SlewModel.move_time` from where the antenna is (the unwrapped azimuth
  at the end of the previous scan, tracking included) to where the target will be when
  the antenna gets there (found by iteration; the target moves <= 15"/s), on the
  cable-wrap side that is fastest and keeps the whole track of the scan inside the wrap
  limits. When the fastest side needs an unwind (a long slew to the other side) and the
  source has not yet risen, the wait is spent on the near side instead.
* Positions use the hour angle of :func:`piso.visibility.hour_angle` at the block start
  advanced at the sidereal rate (< 1" from :func:`piso.visibility.altaz` over a day); the
  az/el written to the plan come from :func:`piso.visibility.altaz` at the scan start and
  end.
"""

from __future__ import annotations

import math

import numpy as np
from astropy.time import Time, TimeDelta

from ..slew import great_circle_deg
from ..visibility import _azimuth, _elevation, _quiet_iers, altaz, hour_angle
from .scans import Scan

__all__ = ["Sky", "Antenna", "time_scan", "make_scans", "iso", "SETS", "BUDGET", "NOT_UP", "SIDEREAL_RATE"]

from ..visibility import SIDEREAL_RATE  # noqa: E402

SETS = "sets before it can be observed"
BUDGET = "budget spent"
NOT_UP = "unobservable: not up at start"


class Sky:
    """Fast az/el of a set of positions: hour angle at the start + sidereal rate."""

    def __init__(self, tel, ra, dec, start):
        self.lat = tel.location.lat.deg
        self.ha0, self.dec = hour_angle(tel, ra, dec, start)

    def __call__(self, k, t_s):
        ha = self.ha0[k] + SIDEREAL_RATE * np.asarray(t_s, float)
        dec = self.dec[k]
        return _azimuth(self.lat, dec, ha), _elevation(self.lat, dec, ha)


def wrap_delta(a, b):
    return (np.asarray(b, float) - np.asarray(a, float) + 180.0) % 360.0 - 180.0


class Antenna:
    """Choose the cable-wrap side and time the slews along the timeline."""

    def __init__(self, model):
        self.m = model
        self.mid = 0.5 * (model.az_min + model.az_max) if np.isfinite(model.az_min) else 0.0

    def approach(self, az_track, el0, cur, slack=0.0):
        """Unwrapped start azimuth, end azimuth and slew time to a scan whose track is ``az_track``.

        The side (``az + 360 m``) is the fastest to reach from ``cur`` (or the nearest the
        middle of the range without a current position) among those whose whole track stays
        within the wrap limits. ``slack`` (seconds the antenna would wait anyway): a side
        whose slew fits in it is as good as the fastest, and the shortest move among those
        is taken (no unwind when waiting hides the slew).
        """
        m = self.m
        steps = np.concatenate([[0.0], np.cumsum(wrap_delta(az_track[:-1], az_track[1:]))])
        lo, hi = steps.min(), steps.max()
        base = az_track[0] % 360.0
        cands = base + 360.0 * np.arange(-3, 4)
        if np.isfinite(m.az_min):
            ok = (cands + lo >= m.az_min - 1e-9) & (cands + hi <= m.az_max + 1e-9)
            if not ok.any():  # the track is longer than the wrap allows: nearest side
                ok = (cands >= m.az_min) & (cands <= m.az_max)
            cands = cands[ok]
        if cur is None:
            az0 = cands[np.argmin(np.abs(cands - self.mid))]
            return float(az0), float(az0 + steps[-1]), 0.0
        t = np.atleast_1d(m.move_time(cands - cur[0], el0 - cur[1]))
        i = int(np.argmin(t))
        if slack > 0:
            hidden = np.flatnonzero(t <= max(slack, t[i]) + 1e-9)
            i = int(hidden[np.argmin(np.abs(cands[hidden] - cur[0]))])
        return float(cands[i]), float(cands[i] + steps[-1]), float(t[i])


def time_scan(k, t, cur, sky, antenna, exposure, release):
    """Slew, wait and track of scan ``k`` when the previous one ends at ``t`` (seconds).

    Returns a dict with ``begin``, ``slew``, ``wait`` (whole seconds when ``t`` is),
    ``az_start``, ``el_start``, ``az_end``, ``el_end`` (unwrapped azimuths).
    """
    n_track = int(max(2, np.ceil(exposure / 60.0) + 1))  # a sample a minute at least
    release = math.ceil(release - 1e-6) if np.isfinite(release) else release
    begin = max(t, release)
    for _ in range(5):
        az, el = sky(k, begin + np.linspace(0.0, exposure, n_track))
        az0u, az1u, slew = antenna.approach(az, el[0], cur, slack=max(0.0, release - t))
        slew = float(math.ceil(slew - 1e-6))
        new_begin = max(t + slew, release)
        if abs(new_begin - begin) < 1e-6:
            break
        begin = new_begin
    wait = max(0.0, release - (t + slew))
    return {"begin": t + slew + wait, "slew": slew, "wait": wait,
            "az_start": az0u, "el_start": float(el[0]), "az_end": az1u, "el_end": float(el[-1])}


def iso(t):
    t = Time(t).utc
    t.precision = 3
    return t.isot


def make_scans(raw, units, tel, start, set_s):
    """:class:`~piso.observing.scans.Scan` objects from timed raw scans.

    Parameters
    ----------
    raw : list of dict
        ``k`` (row in ``units``), ``begin``, ``stop``, ``slew``, ``wait`` (seconds from the
        block start), ``az_start``/``az_end`` (unwrapped), optionally ``overhead`` (set-up)
        and ``phase_cal`` (row of the target's phase calibrator).
    units : list of dict
        What each row is: ``name``, ``kind``, ``pointing``, ``ra_deg``, ``dec_deg``,
        ``part``, ``n_parts``, ``probability``, ``n_galaxies``, ``extra``.
    set_s : array_like
        Set time of each row (seconds from the start; inf: never sets).
    """
    if not raw:
        return []
    ks = np.array([s["k"] for s in raw])
    t_start = start + TimeDelta(np.array([s["begin"] for s in raw], float), format="sec")
    t_stop = start + TimeDelta(np.array([s["stop"] for s in raw], float), format="sec")
    ra = np.array([units[k]["ra_deg"] for k in ks], float)
    dec = np.array([units[k]["dec_deg"] for k in ks], float)
    az_s, el_s = _altaz_pairs(tel, ra, dec, t_start)
    az_e, el_e = _altaz_pairs(tel, ra, dec, t_stop)
    with _quiet_iers():
        lst = t_start.sidereal_time("apparent", longitude=tel.location.lon).hour
    slew_deg = np.zeros(ks.size)
    if ks.size > 1:
        slew_deg[1:] = great_circle_deg(ra[:-1], dec[:-1], ra[1:], dec[1:])
    start_iso = [iso(x) for x in t_start]
    stop_iso = [iso(x) for x in t_stop]
    out = []
    seen = {}  # parts are numbered in observing order
    for i, (s, k) in enumerate(zip(raw, ks)):
        un = units[k]
        if un["kind"] == "target":
            seen[un["pointing"]] = part = seen.get(un["pointing"], 0) + 1
        else:
            part = 1
        extra = dict(un.get("extra", {}))
        st = set_s[k]
        extra["set_utc"] = "" if not np.isfinite(st) else iso(start + TimeDelta(float(st), format="sec"))
        if "phase_cal" in s:
            c = units[s["phase_cal"]]
            extra["phase_calibrator"] = c["name"]
            extra["phase_calibrator_sep_deg"] = float(great_circle_deg(un["ra_deg"], un["dec_deg"],
                                                                       c["ra_deg"], c["dec_deg"]))
        last = part == un.get("n_parts", 1)
        out.append(Scan(
            name=un["name"], kind=un["kind"], pointing=un.get("pointing", ""), part=part,
            n_parts=un.get("n_parts", 1), ra_deg=float(ra[i]), dec_deg=float(dec[i]),
            exposure_s=float(s["stop"] - s["begin"]), start_utc=start_iso[i], stop_utc=stop_iso[i],
            slew_s=float(s["slew"]), slew_deg=float(slew_deg[i]), wait_s=float(s["wait"]),
            setup_s=float(s.get("overhead", 0.0)),
            az_start_deg=float(s["az_start"] + wrap_delta(s["az_start"], az_s[i])), el_start_deg=float(el_s[i]),
            az_end_deg=float(s["az_end"] + wrap_delta(s["az_end"], az_e[i])), el_end_deg=float(el_e[i]),
            lst_start=float(lst[i]), probability=float(un.get("probability", 0.0)) if last else 0.0,
            n_galaxies=int(un.get("n_galaxies", 0)) if last else 0, extra=extra))
    return out


def _altaz_pairs(tel, ra, dec, times, chunk=256):
    """:func:`~piso.visibility.altaz` of target i at time i (diagonal, in chunks)."""
    az = np.empty(ra.size)
    el = np.empty(ra.size)
    for a in range(0, ra.size, chunk):
        b = min(a + chunk, ra.size)
        A, E = altaz(tel, ra[a:b], dec[a:b], times[a:b])
        az[a:b] = np.diagonal(A)
        el[a:b] = np.diagonal(E)
    return az, el
