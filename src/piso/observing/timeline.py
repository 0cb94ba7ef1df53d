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

import functools
import math

import numpy as np
from astropy.time import Time, TimeDelta

from ..slew import great_circle_deg
from ..visibility import _apparent, _azimuth, _elevation, _local_era, _quiet_iers, _reference_time, hour_angle
from .scans import Scan

__all__ = ["Sky", "Antenna", "time_scan", "make_scans", "iso", "SETS", "BUDGET", "NOT_UP", "SIDEREAL_RATE"]

from ..visibility import SIDEREAL_RATE  # noqa: E402

MEMO = True
"""Whether an :class:`Antenna` keeps the scans :func:`time_scan` timed (False: time every
scan again; the same results, for the tests)."""

SETS = "sets before it can be observed"
BUDGET = "budget spent"
NOT_UP = "unobservable: not up at start"


_SKY_MEMO = {}
"""Apparent hour angle at the start and declination of each position, per telescope and block start."""


class Sky:
    """Fast az/el of a set of positions: hour angle at the start + sidereal rate."""

    def __init__(self, tel, ra, dec, start):
        self.lat = tel.location.lat.deg
        ra, dec = np.ravel(np.asarray(ra, float)), np.ravel(np.asarray(dec, float))
        # a plan times the same sources at the same start many times (cut rounds, calibrator
        # walks, re-plan rounds): their apparent positions are computed once per block start
        key = (tel.name, repr(tel.location), float(start.jd1), float(start.jd2))
        memo = _SKY_MEMO.get(key)
        if memo is None:
            if len(_SKY_MEMO) >= 4:
                _SKY_MEMO.pop(next(iter(_SKY_MEMO)))
            memo = _SKY_MEMO[key] = {}
        pairs = list(zip(ra.tolist(), dec.tolist()))
        miss = [i for i, p in enumerate(pairs) if p not in memo]
        if miss:
            ha, d = hour_angle(tel, ra[miss], dec[miss], start)
            for i, h, dd in zip(miss, np.ravel(ha).tolist(), np.ravel(d).tolist()):
                memo[pairs[i]] = (h, dd)
        got = np.array([memo[p] for p in pairs], float).reshape(-1, 2)
        self.ha0, self.dec = got[:, 0].copy(), got[:, 1].copy()
        self._keys = None

    def key(self, k):
        """What the position of source ``k`` depends on (for :func:`time_scan`'s memo)."""
        if self._keys is None:
            self._keys = list(zip(self.ha0.tolist(), self.dec.tolist()))
        return self._keys[k]

    def __call__(self, k, t_s):
        ha = self.ha0[k] + SIDEREAL_RATE * np.asarray(t_s, float)
        dec = self.dec[k]
        return _azimuth(self.lat, dec, ha), _elevation(self.lat, dec, ha)


def wrap_delta(a, b):
    return (np.asarray(b, float) - np.asarray(a, float) + 180.0) % 360.0 - 180.0


class Antenna:
    """Choose the cable-wrap side and time the slews along the timeline."""

    def __init__(self, model, memo=None):
        self.m = model
        self.memo = {} if (MEMO if memo is None else memo) else None
        """Timed scans by (source position, time, antenna position, exposure, release), or None."""
        self.mid = 0.5 * (model.az_min + model.az_max) if np.isfinite(model.az_min) else 0.0

    def approach(self, az_track, el0, cur, slack=0.0):
        """Unwrapped start azimuth, end azimuth and slew time to a scan whose track is ``az_track``.

        The side (``az + 360 m``) is the fastest to reach from ``cur`` (or the nearest the
        middle of the range without a current position) among those whose whole track stays
        within the wrap limits. ``slack`` (seconds the antenna would wait anyway): a side
        whose slew fits in it is as good as the fastest, and the shortest move among those
        is taken (no unwind when waiting hides the slew).

        Plain floats (the same operations as numpy would do, a few values): this runs
        thousands of times per block.
        """
        m = self.m
        az = az_track.tolist() if isinstance(az_track, np.ndarray) else [float(a) for a in az_track]
        s = lo = hi = 0.0
        for a, b in zip(az[:-1], az[1:]):
            s += (b - a + 180.0) % 360.0 - 180.0
            lo, hi = min(lo, s), max(hi, s)
        base = az[0] % 360.0
        cands = [base + 360.0 * j for j in range(-3, 4)]
        if m.az_min > -math.inf:
            lo_lim, hi_lim = m.az_min - 1e-9, m.az_max + 1e-9
            ok = [c for c in cands if c + lo >= lo_lim and c + hi <= hi_lim]
            if not ok:  # the track is longer than the wrap allows: nearest side
                ok = [c for c in cands if m.az_min <= c <= m.az_max]
            cands = ok
        if cur is None:
            az0 = min(cands, key=lambda c: abs(c - self.mid))
            return float(az0), float(az0 + s), 0.0
        c_az, d_el = float(cur[0]), float(el0) - float(cur[1])
        t = [m.move_time_scalar(c - c_az, d_el) for c in cands]
        i = min(range(len(t)), key=t.__getitem__)
        if slack > 0:
            lim = max(slack, t[i]) + 1e-9
            i = min((j for j in range(len(t)) if t[j] <= lim), key=lambda j: abs(cands[j] - c_az))
        return float(cands[i]), float(cands[i] + s), float(t[i])


def time_scan(k, t, cur, sky, antenna, exposure, release):
    """Slew, wait and track of scan ``k`` when the previous one ends at ``t`` (seconds).

    Returns a dict with ``begin``, ``slew``, ``wait`` (whole seconds when ``t`` is),
    ``az_start``, ``el_start``, ``az_end``, ``el_end`` (unwrapped azimuths).

    A scan is a function of where the source is (its hour angle at the block start and
    declination), where the antenna is, ``t``, ``exposure`` and ``release``: the answer is
    kept in ``antenna`` for those values (a block is re-timed many times, after every
    cut and for every calibrator tried, mostly from the same states).
    """
    memo = antenna.memo
    if memo is None:
        return _time_scan(k, t, cur, sky, antenna, exposure, release)
    key = (sky.lat, sky.key(k), t, cur, exposure, release)
    got = memo.get(key)
    if got is None:
        got = memo[key] = _time_scan(k, t, cur, sky, antenna, exposure, release)
    return dict(got)


@functools.lru_cache(maxsize=4096)
def _track_offsets(exposure, n_track):
    out = np.linspace(0.0, exposure, n_track)
    out.flags.writeable = False
    return out


def _time_scan(k, t, cur, sky, antenna, exposure, release):
    n_track = int(max(2, np.ceil(exposure / 60.0) + 1))  # a sample a minute at least
    release = math.ceil(release - 1e-6) if np.isfinite(release) else release
    begin = max(t, release)
    offsets = _track_offsets(float(exposure), n_track)
    for _ in range(5):
        az, el = sky(k, begin + offsets)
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


def iso_all(t):
    """:func:`iso` of every element of an array Time, in one conversion (a list of str)."""
    t = Time(t).utc
    t.precision = 3
    return [str(x) for x in np.atleast_1d(t.isot)]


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
    start_iso, stop_iso = iso_all(t_start), iso_all(t_stop)
    # set times: one Time for all of them (the same strings as iso() of each)
    set_k = np.asarray(set_s, float)[ks]
    fin = np.isfinite(set_k)
    set_iso = np.full(ks.size, "", dtype=object)
    if fin.any():
        set_iso[fin] = iso_all(start + TimeDelta(set_k[fin], format="sec"))
    out = []
    seen = {}  # parts are numbered in observing order
    for i, (s, k) in enumerate(zip(raw, ks)):
        un = units[k]
        if un["kind"] == "target":
            seen[un["pointing"]] = part = seen.get(un["pointing"], 0) + 1
        else:
            part = 1
        extra = dict(un.get("extra", {}))
        extra["set_utc"] = set_iso[i]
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
    """:func:`~piso.visibility.altaz` of target i at time i (the diagonal of its matrix).

    In chunks of ``chunk`` scans, each with its apparent places at the chunk's middle
    time as :func:`~piso.visibility.hour_angle` takes them; only the diagonal is computed.
    """
    az = np.empty(ra.size)
    el = np.empty(ra.size)
    lat = tel.location.lat.deg
    for a in range(0, ra.size, chunk):
        b = min(a + chunk, ra.size)
        t = times[a:b]
        ra_app, dec_app = _apparent(ra[a:b], dec[a:b], _reference_time(t))
        era = _local_era(tel, t)
        ha = (era - ra_app + 180.0) % 360.0 - 180.0
        az[a:b] = _azimuth(lat, dec_app, ha)
        el[a:b] = _elevation(lat, dec_app, ha)
    return az, el
