"""The observing timeline: order the pointings of a plan and time every scan.

Paper flowchart step 8 (Rana & Mooley 2019 §2.2): the first pointing is the
one that sets first, the rest follow the "Nearest Neighbour and Local Search"
order (:func:`piso.ordering.nnls_order`). The galaxy-ranked baseline keeps its
rank order. Then a timeline is built scan by scan on the real sky:

* each pointing's window comes from :func:`piso.visibility.observable_window`
  (declination limits, elevation limit, Sun);
* ``start[k+1] = stop[k] + slew[k+1] + wait[k+1]``, the slew timed with
  :meth:`piso.slew.SlewModel.move_time` from where the antenna is (the
  unwrapped azimuth at the end of the previous scan, tracking included) to
  where the target will be when the antenna gets there (found by iteration;
  the target moves ≤ 15″/s), on the cable-wrap side that is fastest and
  keeps the whole track of the scan inside the wrap limits;
* a scan that would end after its pointing sets, or past the budget, is
  left out with a reason, and the antenna stays where it was.

Budget
------
``slew_in_budget=True`` (default): the block is wall-clock time, every scan
must end by ``start + budget``, so exposures + slews + waits ≤ budget.
``slew_in_budget=False`` (the paper's accounting, "slew time is treated
independently"): exposures + waits ≤ budget, slews come on top.

Positions during the timeline use the hour angle of
:func:`piso.visibility.hour_angle` at the block start advanced at the
sidereal rate (< 1″ from :func:`piso.visibility.altaz` over a day); the
az/el written to the plan come from :func:`piso.visibility.altaz` at the scan
start and end.

What is not done here: re-planning with the time freed by left-out pointings
(reported as ``time_freed_s``; see :func:`observable_mask` to drop galaxies
that cannot be observed before planning), calibrator scans, and choosing
which pointings to cut by probability when slews overrun the block (the last
ones in observing order are cut).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import astropy.units as u
import numpy as np
from astropy.time import Time, TimeDelta

from .errors import PisoError
from .ordering import nnls_order
from .plan import Plan
from .slew import great_circle_deg
from .visibility import (
    SIDEREAL_DAY,
    SIDEREAL_RATE,
    _azimuth,
    _elevation,
    _quiet_iers,
    altaz,
    hour_angle,
    observable_mask,  # re-exported: it lives in piso.visibility
    observable_window,
    rise_set,
)

__all__ = ["LEFT_OUT_REASONS", "ScheduleSettings", "observable_mask", "schedule_plan"]

LEFT_OUT_REASONS = {
    "below declination limit": "unobservable: below declination limit",
    "above declination limit": "unobservable: above declination limit",
    "never rises above elevation limit": "unobservable: never rises",
    "does not rise before end": "unobservable: never rises",
    "sun too close": "unobservable: sun too close",
}
"""Reasons of :func:`~piso.visibility.observable_window` → ``left_out`` keys.
A pointing that rises only after the block counts as "never rises" (in the
block). The timeline adds ``"sets before it can be observed"`` (its window is
shorter than its exposure, or it would set before the scan ends),
``"budget spent"`` and, with ``rise_wait=False``, ``"unobservable: not up at
start"``."""

SETS = "sets before it can be observed"
BUDGET = "budget spent"
NOT_UP = "unobservable: not up at start"


def _deg_or_none(x, name):
    if x is None:
        return None
    if isinstance(x, u.Quantity):
        try:
            return float(x.to_value(u.deg))
        except u.UnitConversionError:
            raise PisoError(f"{name}: {x} is not an angle") from None
    return float(x)


def _seconds(x, name):
    if isinstance(x, u.Quantity):
        try:
            return float(x.to_value(u.s))
        except u.UnitConversionError:
            raise PisoError(f"{name}: {x} is not a time") from None
    return float(x)


@dataclass
class ScheduleSettings:
    """How to lay out a block of observing time."""

    start: Time
    """Start of the block (UTC)."""

    slew_in_budget: bool = True
    """Whether slews (and waits) are part of the budget. Default True: a real
    observer's block is wall-clock time, slews included. The paper treats
    slew time separately (False): exposures + waits ≤ budget, slews extra."""

    order_by: str = "time"
    """What the ordering minimises: ``"sky"`` (great-circle degrees, the
    paper's figure) or ``"time"`` (slew seconds of the antenna, default:
    azimuth is twice as fast as elevation on the VLA and a wrap-side slew
    costs time, not sky angle, and time is what the block is made of)."""

    initial_az: u.Quantity | float | None = None
    """Antenna azimuth at the block start (stow or park, unwrapped, degrees
    if a number). Default None: the antenna is taken to be on the first
    target already, no slew before the first scan."""

    initial_el: u.Quantity | float | None = None
    """Antenna elevation at the block start; needed with :attr:`initial_az`."""

    horizon: u.Quantity | float | None = None
    """Elevation limit; default the telescope's."""

    rise_wait: bool = True
    """Allow waiting (idle, reported) for a pointing that rises later in the
    block. If False, pointings not up at the start are left out."""

    max_seconds: float = 1.0
    """Time limit of the ordering (see :func:`piso.ordering.nnls_order`)."""

    calibrators: object = None
    """A :class:`piso.calibrators.CalibratorSettings` to put flux/bandpass and
    phase-calibrator scans into the block (see "Calibrators" in the module
    docstring); None (default): targets only, as before."""

    def __post_init__(self):
        self.start = Time(self.start)
        if not self.start.isscalar:
            raise PisoError("ScheduleSettings: start must be a single time")
        if self.order_by not in ("sky", "time"):
            raise PisoError(f"ScheduleSettings: order_by must be 'sky' or 'time', not {self.order_by!r}")
        if (self.initial_az is None) != (self.initial_el is None):
            raise PisoError("ScheduleSettings: give both initial_az and initial_el, or neither")
        if self.calibrators is not None:
            from .calibrators.select import CalibratorSettings

            if not isinstance(self.calibrators, CalibratorSettings):
                raise PisoError("ScheduleSettings: calibrators must be a CalibratorSettings or None")


class _Sky:
    """Fast az/el of the plan's pointings: hour angle at the start + sidereal rate."""

    def __init__(self, tel, ra, dec, start):
        self.lat = tel.location.lat.deg
        self.ha0, self.dec = hour_angle(tel, ra, dec, start)

    def __call__(self, k, t_s):
        ha = self.ha0[k] + SIDEREAL_RATE * np.asarray(t_s, float)
        dec = self.dec[k]
        return _azimuth(self.lat, dec, ha), _elevation(self.lat, dec, ha)


def _wrap_delta(a, b):
    return (np.asarray(b, float) - np.asarray(a, float) + 180.0) % 360.0 - 180.0


class _Antenna:
    """Choose the cable-wrap side and time the slews along the timeline."""

    def __init__(self, model):
        self.m = model
        self.mid = 0.5 * (model.az_min + model.az_max) if np.isfinite(model.az_min) else 0.0

    def approach(self, az_track, el0, cur):
        """Unwrapped start azimuth and slew time to a scan whose track is ``az_track``.

        The side (``az + 360 m``) is the fastest to reach from ``cur`` (or the
        nearest the middle of the range without a current position) among
        those whose whole track stays within the wrap limits.
        """
        m = self.m
        steps = np.concatenate([[0.0], np.cumsum(_wrap_delta(az_track[:-1], az_track[1:]))])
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
        t = m.move_time(cands - cur[0], el0 - cur[1])
        i = int(np.argmin(t))
        return float(cands[i]), float(cands[i] + steps[-1]), float(np.atleast_1d(t)[i])


def _reason_counts(left):
    out = {}
    for _, reason in left:
        out[reason] = out.get(reason, 0) + 1
    return out


def schedule_plan(plan, telescope, settings, *, budget_s, keep_order=False) -> Plan:
    """Order and time the pointings of a plan for one block of observing.

    Parameters
    ----------
    plan : `~piso.plan.Plan`
        Pointings from the planner. A galaxy-ranked plan
        (``summary["method"] == "ranked"``) keeps its rank order.
    telescope : `~piso.telescopes.Telescope` or str
    settings : ScheduleSettings
    budget_s : `~astropy.units.Quantity` or float
        The block length (seconds if a number); see :attr:`ScheduleSettings.slew_in_budget`.
    keep_order : bool
        Keep the plan's order (skip what cannot be observed) instead of NNLS.

    Returns
    -------
    `~piso.plan.Plan`
        The scheduled pointings in observing order, each ``extra`` with
        ``start_utc``, ``stop_utc`` (ISO 8601 UTC), ``lst_start_h``,
        ``slew_deg`` (great circle from the previous scan, 0 for the first),
        ``slew_s``, ``wait_s``, ``az_start_deg``, ``el_start_deg``,
        ``az_end_deg``, ``el_end_deg`` (az unwrapped, i.e. the cable-wrap
        side, in the telescope's range), ``set_utc`` ("" if it never sets).
        The summary keeps every key of ``plan.summary`` and adds
        ``start_utc``, ``end_utc``, ``total_slew_deg``, ``total_slew_s``,
        ``total_exposure_s``, ``idle_s``, ``slew_in_budget``, ``budget_s``,
        ``order_by``, ``ordering``, ``n_scheduled``, ``scheduled_probability``,
        ``left_out`` ({reason: count}), ``left_out_pointings``
        ([{name, reason}]) and ``time_freed_s`` (exposure of the pointings
        left out, for the caller to re-plan).
    """
    from .telescopes import get_telescope

    tel = get_telescope(telescope)
    if not isinstance(settings, ScheduleSettings):
        raise PisoError("schedule_plan: settings must be a ScheduleSettings")
    budget = _seconds(budget_s, "budget_s")
    if not (budget > 0 and np.isfinite(budget)):
        raise PisoError(f"schedule_plan: budget_s must be positive, not {budget}")
    start = settings.start
    model = tel.slew_model()
    antenna = _Antenna(model)
    pts = list(plan.pointings)
    n = len(pts)
    ranked = keep_order or plan.summary.get("method") == "ranked"

    cur = None
    if settings.initial_az is not None:
        az_i = _deg_or_none(settings.initial_az, "initial_az")
        if np.isfinite(model.az_min) and not model.az_min <= az_i <= model.az_max:
            az_i = float(model.az_min + (az_i - model.az_min) % 360.0)
        cur = (az_i, _deg_or_none(settings.initial_el, "initial_el"))

    left = []  # (index, reason)
    scans = []
    cal_info = None
    calset = settings.calibrators
    if calset is not None and n:
        from .calibrators.schedule import split_long_targets

        pts = split_long_targets(pts, tel, calset, plan.summary.get("band"))
        n = len(pts)
    if n:
        ra = np.array([p.ra_deg for p in pts], float)
        dec = np.array([p.dec_deg for p in pts], float)
        exp = np.array([p.exposure_s for p in pts], float)
        # windows: to the block end, or with slews outside the budget, to a
        # bound on the block end (every slew at most a half-turn)
        slack = 0.0 if settings.slew_in_budget else n * float(model.move_time(180.0, 90.0))
        end = start + TimeDelta(budget + slack, format="sec")
        win = observable_window(tel, ra, dec, start, end, horizon=settings.horizon)
        vis = rise_set(tel, ra, dec, start, horizon=settings.horizon)
        rise_s = np.ma.filled((vis.rise - start).to_value(u.s), np.inf)
        set_s = np.ma.filled((vis.set - start).to_value(u.s), np.inf)
        set_s = np.where(vis.up_at_start | (set_s > rise_s), set_s, set_s + SIDEREAL_DAY)
        set_s = np.where(vis.always_up, np.inf, set_s)
        release = np.where(vis.up_at_start, 0.0, rise_s)

        usable = np.zeros(n, bool)
        for k in range(n):
            if not win.observable[k]:
                left.append((k, LEFT_OUT_REASONS.get(win.reason[k], "unobservable: " + win.reason[k])))
            elif not settings.rise_wait and not vis.up_at_start[k]:
                left.append((k, NOT_UP))
            elif set_s[k] - release[k] < exp[k]:
                left.append((k, SETS))
            else:
                usable[k] = True
        idx = np.flatnonzero(usable)
        sky = _Sky(tel, ra, dec, start)

        if calset is not None:
            from .calibrators.schedule import calibrator_timeline

            scans, cal_info = calibrator_timeline(
                pts, idx, tel, model, antenna, start, budget, settings, calset,
                plan.summary.get("band"), ra, dec, exp, release, set_s, cur, left, ranked,
                nnls=lambda ix, sky_: _nnls(ix, sky_, ra, dec, exp, release, set_s, budget, settings,
                                            model, cur),
                time_scan=_time_scan, sky_class=_Sky)
            ordering = cal_info["ordering"]
            order = []
        elif ranked:
            order = list(idx)
            ordering = "rank"
        else:
            order = list(idx[_nnls(idx, sky, ra, dec, exp, release, set_s, budget, settings,
                                   model, cur)])
            ordering = "nnls"

        t = 0.0  # seconds since the block start: end of the last scan
        used_exp = used_idle = 0.0
        for k in order:
            scan = _time_scan(k, t, cur, sky, antenna, exp[k], release[k])
            stop = scan["begin"] + exp[k]
            if stop > set_s[k] + 1e-6:
                left.append((k, SETS))
                continue
            if settings.slew_in_budget:
                over = stop > budget + 1e-6
            else:
                over = used_exp + used_idle + exp[k] + scan["wait"] > budget + 1e-6
            if over:
                left.append((k, BUDGET))
                continue
            scans.append(dict(scan, k=k, stop=stop))
            used_exp += exp[k]
            used_idle += scan["wait"]
            cur = (scan["az_end"], scan["el_end"])
            t = stop
    else:
        ordering = "rank" if ranked else "nnls"
        set_s = np.zeros(0)

    allpts, all_set = pts, set_s
    if cal_info is not None:
        allpts = pts + cal_info["pointings"]
        all_set = np.concatenate([set_s, cal_info["set_s"]])
    out = _build(plan, allpts, scans, left, tel, start, all_set)
    summary = dict(plan.summary)
    left_sorted = sorted(left, key=lambda x: x[0])
    tscans = [s for s in scans if s["k"] < n]
    sched = [pts[s["k"]] for s in tscans]
    summary.update(
        start_utc=_iso(start),
        end_utc=_iso(start + TimeDelta(scans[-1]["stop"] if scans else 0.0, format="sec")),
        total_slew_deg=float(sum(p.extra["slew_deg"] for p in out)),
        total_slew_s=float(sum(s["slew"] for s in scans)),
        total_exposure_s=float(sum(p.exposure_s for p in sched)),
        idle_s=float(sum(s["wait"] for s in scans)),
        slew_in_budget=bool(settings.slew_in_budget),
        budget_s=budget,
        order_by=settings.order_by,
        ordering=ordering,
        rise_wait=bool(settings.rise_wait),
        n_scheduled=len(tscans),
        scheduled_probability=float(sum(p.probability for p in sched)),
        left_out=_reason_counts(left_sorted),
        left_out_pointings=[{"name": pts[k].name, "reason": r} for k, r in left_sorted],
        time_freed_s=float(sum(pts[k].exposure_s for k, _ in left_sorted)),
    )
    if cal_info is not None:
        from .calibrators.schedule import calibrator_summary

        summary.update(calibrator_summary(cal_info, scans, out, n))
    return Plan(pointings=out, summary=summary)


def _nnls(idx, sky, ra, dec, exp, release, set_s, budget, settings, model, cur):
    """NNLS order (positions into ``idx``) with set times as deadlines."""
    m = idx.size
    if m == 0:
        return np.zeros(0, dtype=np.intp)
    # slew seconds between pointings (wrap ignored): the largest of the
    # matrices at the start, middle and end of the expected span
    span = min(budget, 1.2 * exp[idx].sum())
    tc = np.zeros((m, m))
    for f in (0.0, 0.5, 1.0):
        az, el = sky(idx, f * span)
        tc = np.maximum(tc, model.pairwise(az, el))
    if settings.order_by == "sky":
        cost = great_circle_deg(ra[idx, None], dec[idx, None], ra[None, idx], dec[None, idx])
    else:
        cost = tc
    deadline = set_s[idx]
    if settings.slew_in_budget:
        deadline = np.minimum(deadline, budget)
    rel = release[idx]
    # first pointing: the paper's earliest setting (among those up earliest)
    first = np.maximum(rel, 0.0)
    can = first + exp[idx] <= deadline
    if not can.any():
        return np.arange(m)
    cand = np.flatnonzero(can & (first <= first[can].min() + 1e-9))
    s0 = int(cand[np.argmin(set_s[idx][cand])])  # set time, not clipped to the block
    t0 = 0.0
    if cur is not None:
        az, el = sky(idx[s0], 0.0)
        t0 = float(model.move_time(_wrap_delta(cur[0], az), el - cur[1]))
    if not np.maximum(rel[s0], t0) + exp[idx[s0]] <= deadline[s0]:
        s0 = None
    order, dropped = nnls_order(cost, s0, deadline=deadline, duration=exp[idx], time_cost=tc,
                                t0=t0, release=rel, max_seconds=settings.max_seconds)
    # the dropped go last: the timeline gives each its reason (or fits it after all)
    return np.concatenate([order, dropped]).astype(np.intp)


def _time_scan(k, t, cur, sky, antenna, exposure, release):
    """Slew, wait and track of scan ``k`` when the previous one ends at ``t``."""
    n_track = int(max(2, np.ceil(exposure / 60.0) + 1))  # a sample a minute at least
    begin = max(t, release)
    for _ in range(5):
        az, el = sky(k, begin + np.linspace(0.0, exposure, n_track))
        az0u, az1u, slew = antenna.approach(az, el[0], cur)
        new_begin = max(t + slew, release)
        if abs(new_begin - begin) < 1e-6:
            break
        begin = new_begin
    wait = max(0.0, release - (t + slew))
    return {"begin": t + slew + wait, "slew": slew, "wait": wait,
            "az_start": az0u, "el_start": float(el[0]), "az_end": az1u, "el_end": float(el[-1])}


def _iso(t):
    t = Time(t).utc
    t.precision = 3
    return t.isot


def _build(plan, pts, scans, left, tel, start, set_s):
    """The scheduled pointings with their timeline in ``extra``."""
    if not scans:
        return []
    ks = np.array([s["k"] for s in scans])
    t_start = start + TimeDelta(np.array([s["begin"] for s in scans]), format="sec")
    t_stop = start + TimeDelta(np.array([s["stop"] for s in scans]), format="sec")
    ra = np.array([pts[k].ra_deg for k in ks])
    dec = np.array([pts[k].dec_deg for k in ks])
    az_s, el_s = _altaz_pairs(tel, ra, dec, t_start)
    az_e, el_e = _altaz_pairs(tel, ra, dec, t_stop)
    with _quiet_iers():
        lst = t_start.sidereal_time("apparent", longitude=tel.location.lon).hour
    slew_deg = np.zeros(ks.size)
    if ks.size > 1:
        slew_deg[1:] = great_circle_deg(ra[:-1], dec[:-1], ra[1:], dec[1:])
    out = []
    for i, (s, k) in enumerate(zip(scans, ks)):
        p = pts[k]
        # azimuths on the cable-wrap side the timeline chose
        az0 = s["az_start"] + _wrap_delta(s["az_start"], az_s[i])
        az1 = s["az_end"] + _wrap_delta(s["az_end"], az_e[i])
        st = set_s[k]
        extra = dict(p.extra)
        extra.update(
            start_utc=_iso(t_start[i]), stop_utc=_iso(t_stop[i]), lst_start_h=float(lst[i]),
            slew_deg=float(slew_deg[i]), slew_s=float(s["slew"]), wait_s=float(s["wait"]),
            **({"overhead_s": float(s["overhead"])} if "overhead" in s else {}),
            az_start_deg=float(az0), el_start_deg=float(el_s[i]),
            az_end_deg=float(az1), el_end_deg=float(el_e[i]),
            set_utc="" if not np.isfinite(st) else _iso(start + TimeDelta(st, format="sec")),
        )
        out.append(dataclasses.replace(p, extra=extra))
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
