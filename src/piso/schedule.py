"""The observing block: order → insert calibrators → time → cut, until the block fits.

Paper flowchart step 8 (Rana & Mooley 2019 §2.2). :func:`schedule_plan` drives the steps
of :mod:`piso.observing`:

1. **order**: the first pointing is the one that sets first, the rest follow the
   "Nearest Neighbour and Local Search" order (:func:`piso.ordering.nnls_order`) with
   setting times as hard deadlines; the galaxy-ranked baselines keep their rank order;
2. **insert calibrators** (with :attr:`ScheduleSettings.calibrators`,
   :func:`piso.calibrators.schedule.calibrator_timeline`): long pointings are split into
   parts of whole seconds between phase-calibrator visits, targets are grouped around
   their phase calibrator (the group that sets first goes first, its earliest-setting
   target first);
3. **time** every scan (:mod:`piso.observing.timeline`): slews, waits, set-up, az/el;
4. **cut** (:mod:`piso.observing.cut`): a pointing is *whole* or absent -- a pointing
   with a part left out is dropped with all its parts; when the block overruns, the
   pointings of least probability per second of block they use (exposure, slews, waits,
   calibrator visits they cause) are dropped, and the block is timed again; then the
   freed time goes back to the pointings cut, best value first, where they fit whole
   (re-timed in order, so the earliest-setting pointing still leads), and the cut is
   never worse than cutting the tail of the same order. The iterations are reported in
   the summary (``cut_iterations``: ``dropped_by_value``, ``filled``, ``tail_floor``).

Budget
------
``slew_in_budget=True`` (default): the block is wall-clock time, every scan
must end by ``start + budget``, so exposures + slews + waits + calibrators ≤ budget.
``slew_in_budget=False`` (the paper's accounting, "slew time is treated
independently"): exposures + waits + calibrators ≤ budget, slews come on top.
"""

from __future__ import annotations

from dataclasses import dataclass

import astropy.units as u
import numpy as np
from astropy.time import Time, TimeDelta

from .errors import PisoError
from .units import value_in
from .observing.cut import give_back, insert_cheapest, tail_prefix, value_cut, whole_pointings
from .observing.timeline import BUDGET, NOT_UP, SETS, Antenna, Sky, iso, make_scans, time_scan, wrap_delta
from .ordering import nnls_order
from .plan import Plan
from .slew import great_circle_deg
from .visibility import SIDEREAL_DAY, observable_mask, observable_window, rise_set  # noqa: F401 (observable_mask re-exported)

__all__ = ["LEFT_OUT_REASONS", "ScheduleSettings", "observable_mask", "schedule_plan", "split_exposure",
           "SETS", "BUDGET", "NOT_UP"]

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
``"budget spent"`` (cut by value) and, with ``rise_wait=False``,
``"unobservable: not up at start"``."""

MAX_CUTS = 8
"""Most order → time → cut rounds (each drops at least one pointing; 2-3 are typical)."""


def _deg_or_none(x, name):
    return None if x is None else float(value_in(x, u.deg, name))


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

    max_seconds: float = 10.0
    """Wall-clock safety net of the ordering of a block (see :func:`piso.ordering.nnls_order`:
    its effort is a number of work units per pointing, so the order does not depend on the
    machine's speed; this limit is not reached with the default effort)."""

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


def split_exposure(total_s, n_parts):
    """Whole-second parts of ``total_s`` (a whole number of seconds): the first ones 1 s longer."""
    total = int(round(total_s))
    base, extra = divmod(total, int(n_parts))
    return [float(base + (1 if i < extra else 0)) for i in range(int(n_parts))]


def _parts(pointings, tel, calset, band):
    """Target units (rows of the timeline): one per pointing, or its parts with calibrators."""
    limit = np.inf
    if calset is not None:
        from .calibrators.schedule import split_limit_s

        limit = split_limit_s(tel, calset, band)
    units, owner = [], []
    for pi, p in enumerate(pointings):
        m = int(np.ceil(p.exposure_s / limit - 1e-9)) if np.isfinite(limit) and p.exposure_s > limit else 1
        for j, length in enumerate(split_exposure(p.exposure_s, m)):
            units.append({"name": p.name, "kind": "target", "pointing": p.name, "ra_deg": float(p.ra_deg),
                          "dec_deg": float(p.dec_deg), "exposure_s": length, "part": j + 1, "n_parts": m,
                          "probability": float(p.probability), "n_galaxies": int(p.n_galaxies), "extra": {}})
            owner.append(pi)
    return units, np.array(owner, dtype=np.intp)


def schedule_plan(plan, telescope, settings, *, budget_s, keep_order=False) -> Plan:
    """Order, calibrate, time and cut the pointings of a plan into one block of observing.

    Parameters
    ----------
    plan : `~piso.plan.Plan`
        Pointings from the planner. A galaxy-ranked plan (method ``ranked*``) keeps its
        rank order.
    telescope : `~piso.telescopes.Telescope` or str
    settings : ScheduleSettings
    budget_s : `~astropy.units.Quantity` or float
        The block length (seconds if a number); see :attr:`ScheduleSettings.slew_in_budget`.
    keep_order : bool
        Keep the plan's order (skip what cannot be observed) instead of NNLS.

    Returns
    -------
    `~piso.plan.Plan`
        ``pointings``: the whole pointings kept, in the order of their first scan;
        ``scans``: the timeline (:class:`~piso.observing.scans.Scan`, targets and
        calibrators). The summary keeps every key of ``plan.summary`` and adds
        ``start_utc``, ``end_utc``, ``total_slew_deg``, ``total_slew_s``,
        ``total_exposure_s``, ``idle_s``, ``slew_in_budget``, ``budget_s``,
        ``block_used_s``, ``order_by``, ``ordering``, ``n_scheduled``,
        ``scheduled_probability``, ``left_out`` ({reason: count} of pointings),
        ``left_out_pointings`` ([{name, reason}]), ``time_freed_s`` (exposure of the
        pointings left out), ``cut_iterations`` and the counts of :meth:`Plan.recount`.
    """
    from .telescopes import get_telescope

    tel = get_telescope(telescope)
    if not isinstance(settings, ScheduleSettings):
        raise PisoError("schedule_plan: settings must be a ScheduleSettings")
    budget = float(value_in(budget_s, u.s, "budget_s"))
    if not (budget > 0 and np.isfinite(budget)):
        raise PisoError(f"schedule_plan: budget_s must be positive, not {budget}")
    start = settings.start
    model = tel.slew_model()
    antenna = Antenna(model)
    pointings = list(plan.pointings)
    ranked = keep_order or str(plan.summary.get("method", "")).startswith("ranked")
    calset = settings.calibrators
    band = plan.summary.get("band")
    cur0 = None
    if settings.initial_az is not None:
        az_i = _deg_or_none(settings.initial_az, "initial_az")
        if np.isfinite(model.az_min) and not model.az_min <= az_i <= model.az_max:
            az_i = float(model.az_min + (az_i - model.az_min) % 360.0)
        cur0 = (az_i, _deg_or_none(settings.initial_el, "initial_el"))

    units, owner = _parts(pointings, tel, calset, band)
    n = len(units)
    dropped = {}  # pointing index -> reason
    ra = np.array([x["ra_deg"] for x in units], float)
    dec = np.array([x["dec_deg"] for x in units], float)
    exp = np.array([x["exposure_s"] for x in units], float)
    set_s = np.zeros(n)
    release = np.zeros(n)
    if n:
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
        for k in range(n):
            pi = int(owner[k])
            if pi in dropped:
                continue
            if not win.observable[k]:
                dropped[pi] = LEFT_OUT_REASONS.get(win.reason[k], "unobservable: " + win.reason[k])
            elif not settings.rise_wait and not vis.up_at_start[k]:
                dropped[pi] = NOT_UP
            elif set_s[k] - release[k] < pointings[pi].exposure_s:
                dropped[pi] = SETS
    sky = Sky(tel, ra, dec, start) if n else None
    ctx = dict(tel=tel, model=model, antenna=antenna, start=start, budget=budget, settings=settings,
               calset=calset, band=band, units=units, owner=owner, ra=ra, dec=dec, exp=exp,
               release=release, set_s=set_s, cur0=cur0, ranked=ranked, sky=sky, pointings=pointings)
    iterations = []
    raw, cal_info, ordering, seq = [], None, "rank" if ranked else "nnls", None
    measured, tail = False, None
    for it in range(MAX_CUTS + 1):
        idx = np.array([k for k in range(n) if int(owner[k]) not in dropped], dtype=np.intp)
        max_s = settings.max_seconds
        raw, left, cal_info, ordering, seq = _one_block(ctx, idx, max_s, seq=seq)
        done = {int(owner[s["k"]]) for s in raw if s["k"] < n}
        partial = {}
        for k, reason in left:
            partial.setdefault(int(owner[k]), reason)
        whole = whole_pointings(raw, owner, units, n)
        incomplete = sorted((done - whole) | set(partial))
        reasons = {}
        for pi in incomplete:
            r = partial.get(pi, BUDGET)
            reasons[r] = reasons.get(r, 0) + 1
        iterations.append({"n_pointings": len(whole), "n_left": len(incomplete), "left": reasons,
                           "block_end_s": float(raw[-1]["stop"]) if raw else 0.0})
        if not incomplete:
            raw, cal_info, seq = _give_back(ctx, raw, cal_info, seq, dropped, iterations[-1], tail, max_s)
            break
        budget_left = [pi for pi in incomplete if partial.get(pi, BUDGET) == BUDGET]
        for pi in incomplete:  # left out for a reason of their own (sets, no calibrator...)
            if pi not in budget_left:
                dropped[pi] = partial[pi]
        if budget_left and not measured:
            # the block without its end: every pointing's cost measured, then cut by value
            measured = True
            big = dict(ctx, budget=budget + 2 * float(exp.sum()) + 4 * 3600.0)
            idx2 = np.array([k for k in range(n) if int(owner[k]) not in dropped], dtype=np.intp)
            # costs measured in the block's own order (kept: ordered with the budget's deadlines);
            # the tail floor from an order made afresh without them, whose tail a cut by
            # position would keep
            raw_b, _, info_b, _, seq_b = _one_block(big, idx2, max_s, seq=seq)
            # a ranked plan keeps its rank order: the fresh order is the same block
            raw_t, _, info_t, _, seq_t = (raw_b, None, info_b, None, seq_b) if ctx["ranked"] \
                else _one_block(big, idx2, max_s)
            tail = (raw_t, units + (info_t["units"] if info_t else []), seq_t)
            cut = value_cut(raw_b, owner, units + (info_b["units"] if info_b else []), n, pointings,
                            [pi for pi in range(len(pointings)) if pi not in dropped], budget_left, budget,
                            settings.slew_in_budget)
        elif budget_left:  # the measured cut left a few out at the end: they go
            cut = list(budget_left)
        if budget_left:
            for pi in cut:
                dropped[pi] = BUDGET
            iterations[-1]["dropped_by_value"] = [pointings[pi].name for pi in cut]
        if it == MAX_CUTS:  # give up cutting: keep only what is whole
            for pi in incomplete:
                dropped.setdefault(pi, partial.get(pi, BUDGET))
            raw = [s for s in raw if s["k"] >= n or int(owner[s["k"]]) not in dropped]
            raw = _drop_orphan_calibrators(raw, n)
    return _result(plan, ctx, raw, cal_info, ordering, dropped, iterations)


def _give_back(ctx, raw, cal_info, seq, dropped, note, tail, max_s):
    """The block that fits: no worse than the tail of its own order, then the freed time given
    back to the pointings cut for the budget (:mod:`piso.observing.cut`); ``dropped`` and the
    iteration record ``note`` are updated."""
    units, owner, pointings, budget = ctx["units"], ctx["owner"], ctx["pointings"], ctx["budget"]
    n = len(units)

    def retime(order):
        got, left, info, _, used = _one_block(ctx, np.array(sorted(order), dtype=np.intp), max_s, seq=order)
        want = {int(owner[k]) for k in order}
        return (got, info, list(used)), not left and whole_pointings(got, owner, units, n) == want

    def room(block):
        got = block[0]
        if ctx["settings"].slew_in_budget:
            return budget - (float(got[-1]["stop"]) if got else 0.0)
        return budget - sum((x["stop"] - x["begin"]) + x["wait"] + float(x.get("overhead", 0.0)) for x in got)

    whole = whole_pointings(raw, owner, units, n)
    if tail is not None:
        keep = tail_prefix(tail[0], owner, tail[1], n, budget, ctx["settings"].slew_in_budget)
        if sum(pointings[pi].probability for pi in keep) > sum(pointings[pi].probability for pi in whole) + 1e-15:
            block, ok = retime([k for k in tail[2] if int(owner[k]) in keep])
            if ok:
                raw, cal_info, seq = block
                for pi in whole - keep:
                    dropped[pi] = BUDGET
                for pi in keep:
                    dropped.pop(pi, None)
                whole = keep
                note["tail_floor"] = True
    out = [pi for pi, r in dropped.items() if r == BUDGET]
    if out and seq is not None:
        pos = ctx["ra"], ctx["dec"]
        seq0 = [k for k in seq if int(owner[k]) in whole]
        place = (lambda q, ks: list(q) + list(ks)) if ctx["ranked"] else (lambda q, ks: insert_cheapest(q, ks, *pos))

        def fill(order, ks):
            got, _, _, _, _ = _one_block(ctx, np.array(sorted(order), dtype=np.intp), max_s,
                                         np.array(ks, dtype=np.intp), seq=order)
            return sorted(whole_pointings(got, owner, units, n) - {int(owner[k]) for k in order})

        _, block, back = give_back(seq0, (raw, cal_info, seq), out, pointings, owner, retime, room, place, fill)
        if back:
            raw, cal_info, seq = block
            for pi in back:
                del dropped[pi]
            note["filled"] = [pointings[pi].name for pi in sorted(back)]
    return raw, cal_info, seq




def _drop_orphan_calibrators(raw, n):
    """Phase-calibrator scans with no target scan between them and the previous one."""
    out = []
    for s in raw:
        if s["k"] >= n and out and out[-1]["k"] >= n and s["k"] == out[-1]["k"]:
            continue
        out.append(s)
    return out


def _one_block(ctx, idx, max_seconds, fill=None, seq=None):
    """Order, (calibrators,) time the target units ``idx``, then ``fill`` where they fit.

    ``seq``: an earlier order (after a cut the block is re-timed in the same order, the
    cut pointings taken out, so that the cut converges; the earliest-setting target that
    can start first is moved to the front if it is not there). Returns ``(raw scans,
    left, cal_info, ordering, order)``.
    """
    settings, budget, n = ctx["settings"], ctx["budget"], len(ctx["units"])
    left = []
    fill = np.zeros(0, dtype=np.intp) if fill is None else fill
    if idx.size + fill.size == 0:
        return [], left, None, "rank" if ctx["ranked"] else "nnls", []
    exp, release, set_s, sky = ctx["exp"], ctx["release"], ctx["set_s"], ctx["sky"]
    if seq is not None:
        keep = set(idx.tolist())
        seq = [k for k in seq if k in keep]
        if seq and not ctx["ranked"]:
            arr = np.array(seq)
            up = np.maximum(release[arr], 0.0)
            cand = arr[up <= up.min() + 1e-9]
            lead = int(cand[np.argmin(set_s[cand])])
            seq = [lead] + [k for k in seq if k != lead]
    if ctx["calset"] is not None:
        from .calibrators.schedule import calibrator_timeline

        raw, info = calibrator_timeline(
            ctx["units"], idx, ctx["tel"], ctx["model"], ctx["antenna"], ctx["start"], budget, settings,
            ctx["calset"], ctx["band"], ctx["ra"], ctx["dec"], exp, release, set_s, ctx["cur0"], left,
            ctx["ranked"], max_seconds=max_seconds, fill=fill, seq=seq,
            nnls=lambda ix, sky_: _nnls(ix, sky_, ctx["ra"], ctx["dec"], exp, release, set_s, budget, settings,
                                        ctx["model"], ctx["cur0"], max_seconds))
        return raw, left, info, info["ordering"], info["seq"]
    if seq is not None:
        order, ordering = list(seq), "rank" if ctx["ranked"] else "nnls"
    elif ctx["ranked"]:
        order, ordering = list(idx), "rank"
    else:
        order = list(idx[_nnls(idx, sky, ctx["ra"], ctx["dec"], exp, release, set_s, budget, settings,
                               ctx["model"], ctx["cur0"], max_seconds)])
        ordering = "nnls"
    ordered = list(order)
    order += list(fill)
    raw = []
    cur, t, used = ctx["cur0"], 0.0, 0.0
    for k in order:
        scan = time_scan(k, t, cur, sky, ctx["antenna"], exp[k], release[k])
        stop = scan["begin"] + exp[k]
        if stop > set_s[k] + 1e-6:
            left.append((k, SETS))
            continue
        new_used = used + exp[k] + scan["wait"]
        if (stop if settings.slew_in_budget else new_used) > budget + 1e-6:
            left.append((k, BUDGET))
            continue
        raw.append(dict(scan, k=k, stop=stop))
        used, cur, t = new_used, (scan["az_end"], scan["el_end"]), stop
    return raw, left, None, ordering, ordered


def _result(plan, ctx, raw, cal_info, ordering, dropped, iterations):
    n, units, owner, start = len(ctx["units"]), ctx["units"], ctx["owner"], ctx["start"]
    pointings = list(plan.pointings)
    all_units, all_set = units, ctx["set_s"]
    if cal_info is not None:
        all_units = units + cal_info["units"]
        all_set = np.concatenate([ctx["set_s"], cal_info["set_s"]])
    scans = make_scans(raw, all_units, ctx["tel"], start, all_set)
    kept_order = []
    for s in raw:
        if s["k"] < n and int(owner[s["k"]]) not in kept_order:
            kept_order.append(int(owner[s["k"]]))
    set_of = {}
    for s in scans:
        if s.kind == "target":
            set_of.setdefault(s.pointing, s.extra.get("set_utc", ""))
    kept = []
    for pi in kept_order:
        p = pointings[pi]
        extra = dict(p.extra, set_utc=set_of.get(p.name, ""))
        kept.append(type(p)(name=p.name, ra_deg=p.ra_deg, dec_deg=p.dec_deg, exposure_s=p.exposure_s,
                            probability=p.probability, beam_probability=p.beam_probability,
                            galaxies=p.galaxies, extra=extra))
    left_sorted = sorted(dropped.items())
    counts = {}
    for _, r in left_sorted:
        counts[r] = counts.get(r, 0) + 1
    summary = dict(plan.summary)
    end_s = float(raw[-1]["stop"]) if raw else 0.0
    tscans = [s for s in scans if s.kind == "target"]
    summary.update(
        start_utc=iso(start), end_utc=iso(start + TimeDelta(end_s, format="sec")),
        total_slew_deg=float(sum(s.slew_deg for s in scans)),
        total_slew_s=float(sum(s.slew_s for s in scans)),
        total_exposure_s=float(sum(s.exposure_s for s in tscans)),
        idle_s=float(sum(s.wait_s for s in scans)),
        block_used_s=end_s,
        slew_in_budget=bool(ctx["settings"].slew_in_budget), budget_s=ctx["budget"],
        order_by=ctx["settings"].order_by, ordering=ordering, rise_wait=bool(ctx["settings"].rise_wait),
        n_scheduled=len(kept), scheduled_probability=float(sum(p.probability for p in kept)),
        left_out=counts, left_out_pointings=[{"name": pointings[pi].name, "reason": r} for pi, r in left_sorted],
        time_freed_s=float(sum(pointings[pi].exposure_s for pi, _ in left_sorted)),
        cut_iterations=iterations,
    )
    if cal_info is not None:
        from .calibrators.schedule import calibrator_summary

        summary.update(calibrator_summary(cal_info, scans))
    else:
        summary.pop("calibrators", None)
        summary.update(total_calibrator_s=0.0, setup_s=0.0)
    return Plan(pointings=kept, summary=summary, scans=scans).recount()


def _nnls(idx, sky, ra, dec, exp, release, set_s, budget, settings, model, cur, max_seconds=None):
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
        t0 = float(model.move_time(wrap_delta(cur[0], az), el - cur[1]))
    if not np.maximum(rel[s0], t0) + exp[idx[s0]] <= deadline[s0]:
        s0 = None
    order, dropped = nnls_order(cost, s0, deadline=deadline, duration=exp[idx], time_cost=tc,
                                t0=t0, release=rel, max_seconds=settings.max_seconds if max_seconds is None else max_seconds)
    # the dropped go last: the timeline gives each its reason (or fits it after all)
    return np.concatenate([order, dropped]).astype(np.intp)


