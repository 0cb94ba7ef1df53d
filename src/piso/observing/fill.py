"""Spare time of a block: deepen the pointings worth most (after order → calibrators → time → cut).

When a block has time left over -- everything observable in the region is covered before
it ends, or the targets left cannot be placed in the gaps (waits for a rising region,
an unused tail) -- :func:`use_spare_time` gives that time to the pointings already in the
block as longer exposures, and schedules the block again. A longer exposure reaches a
fainter afterglow: the noise falls as ``t^-1/2``, so a pointing exposed ``f`` times its
planned time reaches ``f^-1/2`` of the luminosity limit at every galaxy it claims.

Which pointings: the extra time maximises ``sum_i p_i sqrt(t_i / t0_i)`` (``p_i`` the
pointing's probability, ``t0_i`` its planned exposure): with afterglow luminosities
spread as ``N(>L) ∝ L^-1`` the chance of detecting one above the limit grows as
``sqrt(t)``. The optimum gives ``t_i = max(t0_i, k p_i^2 / t0_i)`` -- the pointings of most
probability (and most probability per second) first, each at most to the time its
centre stays up in the block (water-filling on ``k``).

Invariants (checked before a deepened block is kept, else the block stays as it was):
the same pointings are kept whole (so the same galaxies and the same probability:
deepening only adds exposure, every claimed galaxy is still reached), the block fits
its budget, and the time on source or calibrators grows. Each deepened pointing records
``planned_exposure_s``, ``depth_factor`` (its luminosity limit over the planned one,
``sqrt(t0/t)``) and, when the limit is set by a luminosity, ``luminosity_limit_erg_s_hz``
(at 3 GHz, reached at every galaxy of the pointing); the summary gets ``spare_time``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["MODES", "use_spare_time", "deepen_exposures", "scan_efficiency", "SCAN_EFFICIENCY"]

MODES = ("deepen", "none")
"""``deepen``: spare time lengthens the exposures of the pointings worth most; ``none``: the
block keeps its spare time (the summary says how much)."""

SCAN_EFFICIENCY = 0.9
"""The efficiency rule, for a block whose slews take more than ``1 - e`` of it: a target scan's
exposure is at least ``k`` times the block's mean slew + settle before a target scan,
``k = e / (1 - e)`` (0.9: 9 x, the slew at most 10 % of the scan and its slew). Shorter pointings are lengthened (deepened: ``depth_factor``) and the block
is timed again; what then no longer fits is cut by value (least probability per second of
block first). Kept only if the probability lost is at most :data:`EFFICIENCY_MAX_LOSS`
(else a smaller ``k``, :data:`FALLBACK_K`)."""
EFFICIENCY_MAX_LOSS = 0.05
"""Largest share of the block's probability the efficiency rule may give up."""
FALLBACK_K = (6.0, 4.0)
"""Smaller ``k`` the efficiency rule tries, in turn, when ``k`` of :data:`SCAN_EFFICIENCY` costs too much."""
MIN_SPARE_S = 120.0
"""Less spare time than this is left as it is."""
ROUNDS = 6
"""Most deepen → schedule rounds (each takes what the last one left, or halves a failed step)."""


def deepen_exposures(prob, t0, extra_s, cap_s, *, step_s=1.0):
    """Exposures ``t_i >= t0_i`` adding at most ``extra_s`` seconds that maximise ``sum p_i sqrt(t_i/t0_i)``.

    Water-filling: ``t_i = clip(k p_i^2 / t0_i, t0_i, t0_i + cap_i)`` with ``k`` the largest
    value whose total extra is at most ``extra_s``; whole multiples of ``step_s``.

    Parameters
    ----------
    prob, t0, cap_s : array_like
        Probability, planned exposure (s) and largest extra time (s) of each pointing.
    extra_s : float
        Extra time to give.
    """
    prob, t0 = np.asarray(prob, float), np.asarray(t0, float)
    cap = np.maximum(np.asarray(cap_s, float), 0.0)
    if extra_s <= 0 or prob.size == 0 or not np.any((cap > 0) & (prob > 0)):
        return t0.copy()
    w = np.where(prob > 0, prob**2 / np.maximum(t0, 1e-9), 0.0)

    def add(k):
        return np.clip(k * w, t0, t0 + cap) - t0

    if add(np.inf).sum() <= extra_s:
        k = np.inf
    else:
        lo, hi = 0.0, 1.0
        while add(hi).sum() < extra_s:
            hi *= 2.0
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if add(mid).sum() <= extra_s else (lo, mid)
        k = lo
    more = np.floor(np.nan_to_num(add(k), posinf=0.0) / step_s) * step_s
    return t0 + more


def _windows(tel, pointings, start, block_s, horizon):
    """Seconds each pointing's centre is up in the block (from the block start or its rise)."""
    import astropy.units as u

    from ..visibility import rise_set

    ra = np.array([p.ra_deg for p in pointings], float)
    dec = np.array([p.dec_deg for p in pointings], float)
    vis = rise_set(tel, ra, dec, start, horizon=horizon)
    rise = np.where(vis.up_at_start, 0.0, np.ma.filled((vis.rise - start).to_value(u.s), np.inf))
    sets = np.ma.filled((vis.set - start).to_value(u.s), np.inf)
    sets = np.where(vis.up_at_start | (sets > rise), sets, np.inf)
    sets = np.where(vis.always_up, block_s, np.where(vis.never_up, 0.0, np.minimum(sets, block_s)))
    win = np.where(vis.always_up, block_s, sets - np.minimum(rise, block_s))
    return np.maximum(win, 0.0), sets


def _spare(s, last_set_s=None):
    """Seconds of the block neither on source, on calibrators, slewing nor setting up (with
    ``last_set_s``: only the tail before the last pointing sets, the time deepening can use)."""
    block = float(s.get("budget_s", 0.0))
    end = block if last_set_s is None else min(block, last_set_s)
    return float(s.get("idle_s", 0.0)) + max(0.0, end - float(s.get("block_used_s", block)))


def _on_source(s):
    return float(s.get("total_exposure_s", 0.0)) + float(s.get("total_calibrator_s", 0.0))


def _luminosity_limit(summary):
    lim = summary.get("settings", {}).get("limit", {})
    return lim.get("luminosity_erg_s_hz")


def use_spare_time(plan, telescope, settings, *, budget_s, keep_order=False, mode="deepen", schedule=None,
                   efficiency=0.0):
    """The block with its spare time given to the pointings worth most (see the module docstring).

    Parameters
    ----------
    plan : `~piso.plan.Plan`
        A scheduled block (:func:`piso.schedule.schedule_plan`).
    telescope, settings, budget_s
        As for :func:`piso.schedule.schedule_plan`, which times the deepened block in the
        block's own order (``keep_order``).
    keep_order : bool
        Unused (the block's order is always kept); accepted for symmetry with ``schedule_plan``.
    mode : str
        One of :data:`MODES`.
    schedule : callable, optional
        ``schedule(plan) -> Plan`` (default: :func:`piso.schedule.schedule_plan` with the
        arguments above); for tests.
    efficiency : float
        With ``mode="deepen"``, first the efficiency rule (:func:`scan_efficiency`, e.g.
        :data:`SCAN_EFFICIENCY`; 0: off), reported in ``summary["scan_efficiency"]``.

    Returns
    -------
    `~piso.plan.Plan`
        The deepened block if it keeps the invariants, else ``plan``; either way the summary
        has ``spare_time``: ``mode``, ``spare_s`` before and ``spare_left_s`` after,
        ``n_deepened``, ``extra_exposure_s``, ``rounds`` and a ``note`` in words.
    """
    from ..errors import PisoError
    from ..telescopes import get_telescope

    if mode not in MODES:
        raise PisoError(f"--spare-time must be one of {', '.join(MODES)}, got {mode!r}")
    s0 = plan.summary
    spare0 = _spare(s0)
    info = {"mode": mode, "spare_s": spare0, "spare_left_s": spare0, "n_deepened": 0, "extra_exposure_s": 0.0,
            "rounds": []}
    if schedule is None:
        from ..schedule import schedule_plan

        def schedule(p):
            # the block's own order (its pointings are in the order of their first scan), so
            # the deepened block is the same block with longer scans, not a new NNLS walk
            got = schedule_plan(p, telescope, settings, budget_s=budget_s, keep_order=True)
            got.summary["ordering"] = s0.get("ordering")
            return got

    eff = None
    if mode == "deepen" and efficiency > 0:
        plan, eff = scan_efficiency(plan, schedule, efficiency=efficiency)
        s0 = plan.summary
        spare0 = _spare(s0)
        info.update(spare_s=spare0, spare_left_s=spare0)
    best = plan
    if mode == "deepen" and plan.pointings and plan.scans and spare0 >= MIN_SPARE_S:
        tel = get_telescope(telescope)
        block = float(s0.get("budget_s", 0.0))
        base = {p.name: float(p.extra.get("planned_exposure_s", p.exposure_s)) for p in plan.pointings}
        win, sets = _windows(tel, plan.pointings, settings.start, block, settings.horizon)
        windows = dict(zip([p.name for p in plan.pointings], win))
        last_set = float(np.max(sets))
        if last_set < block - MIN_SPARE_S:
            info["after_last_set_s"] = block - last_set  # the block after every pointing has set
        names = {p.name for p in plan.pointings}
        lum = _luminosity_limit(s0)
        visit, limit = _visit_cost(best), _split_limit(tel, settings, s0.get("band"))
        scale = 1.0
        for _ in range(ROUNDS):
            cur = best.summary
            spare = _spare(cur, last_set)
            if spare < MIN_SPARE_S:
                break
            ps = best.pointings
            t_now = np.array([p.exposure_s for p in ps])
            t0 = np.array([base[p.name] for p in ps])
            prob = np.array([p.probability for p in ps])
            cap = np.maximum(0.0, np.array([windows[p.name] for p in ps]) - t_now)
            first, tol = _delay_tolerance(best, settings.start, block)
            more = scale * _allocate(prob, t0, t_now, cap, np.array([first[p.name] for p in ps]), tol, spare,
                                     visit, limit)
            more = np.floor(more)
            if np.sum(more) < 60.0:
                if not info["rounds"]:
                    info["reason"] = ("the scans after the pointings worth deepening end just before their "
                                      "sources (or their phase calibrator) set")
                break
            trial = _with_exposures(best, t_now + more, base, lum)
            got = schedule(trial)
            ok = ({p.name for p in got.pointings} == names
                  and _on_source(got.summary) > _on_source(cur) + 1.0
                  and float(got.summary.get("block_used_s", 0.0)) <= block + 1e-6)
            info["rounds"].append({"extra_s": float(np.sum(more)), "kept": bool(ok),
                                   "spare_left_s": _spare(got.summary)})
            if ok:
                best, scale = got, 1.0
            else:
                scale *= 0.5  # a smaller step (the block could not take that much)
    if best is not plan:
        deep = [p for p in best.pointings if p.exposure_s > base[p.name] + 0.5]
        info.update(n_deepened=len(deep), extra_exposure_s=float(sum(p.exposure_s - base[p.name] for p in deep)),
                    spare_left_s=_spare(best.summary))
        if deep:
            f = np.array([p.extra["depth_factor"] for p in deep])
            info["depth_factor_min"] = float(f.min())
            info["deepened_probability"] = float(sum(p.probability for p in deep))
    if mode == "deepen" and "after_last_set_s" in info and best is plan \
            and _spare(s0, float(s0.get("budget_s", 0.0)) - info["after_last_set_s"]) < MIN_SPARE_S:
        info["reason"] = "after the last pointing has set"
    info["note"] = _note(best, info, mode)
    best.summary["spare_time"] = info
    if eff is not None:
        best.summary["scan_efficiency"] = eff
    return best


def _target_overhead_s(plan):
    """Mean seconds of slew (with settle) before a target scan of the block."""
    sl = [x.slew_s for x in plan.scans if x.kind == "target"]
    return float(np.mean(sl)) if sl else 0.0


def scan_efficiency(plan, schedule, *, efficiency=SCAN_EFFICIENCY, max_loss=EFFICIENCY_MAX_LOSS, rounds=3):
    """The block with every pointing exposed at least ``k`` times its expected slew + settle.

    Only for a block whose slews take more than ``1 - efficiency`` of it (``slew_share``).
    ``k = efficiency / (1 - efficiency)``; the expected overhead ``o`` is the block's mean
    slew before a target scan. Pointings shorter than ``k o`` get ``ceil(k o)`` seconds (the
    extra time deepens them: ``planned_exposure_s``, ``depth_factor``) and ``schedule`` times
    the block again in its order, cutting by value what no longer fits; repeated (at most
    ``rounds``) while the new block's own mean overhead asks for more. The new block is kept
    when it has more time on source or calibrators and keeps at least ``1 - max_loss`` of
    the probability (only fewer pointings, never a
    pointing shortened: every galaxy still claimed is reached); else the same with the
    smaller ``k`` of :data:`FALLBACK_K`, else the block stays as it was.

    Returns
    -------
    (plan, info)
        ``info``: ``efficiency``, ``k`` (the one kept, or the first tried), ``overhead_s``
        (``o`` of the block kept), ``min_exposure_s``, ``n_lengthened``, ``n_dropped``,
        ``probability_before`` / ``_after`` (``_trial``: of the first ``k`` when nothing was
        kept), ``applied``, ``holds`` (the rule on every pointing of the block kept), ``tried``
        ([k, probability]) and a ``note``.
    """
    k0 = efficiency / (1.0 - efficiency) if 0 < efficiency < 1 else 0.0
    p0 = float(plan.probability)
    o0 = _target_overhead_s(plan)
    info = {"efficiency": efficiency, "k": k0, "overhead_s": o0, "min_exposure_s": float(np.ceil(k0 * o0)),
            "n_lengthened": 0, "n_dropped": 0, "probability_before": p0, "probability_after": p0,
            "applied": False, "tried": []}
    if k0 <= 0 or not plan.pointings or not plan.scans:
        info["note"] = "efficiency rule off"
        return plan, info
    base = {p.name: float(p.extra.get("planned_exposure_s", p.exposure_s)) for p in plan.pointings}
    block = float(plan.summary.get("budget_s", 0.0))
    share = float(plan.summary.get("total_slew_s", 0.0)) / block if block > 0 else 0.0
    info["slew_share"] = share
    if share <= 1.0 - efficiency:
        info["note"] = f"slews {share:.0%} of the block: the efficiency rule is not needed"
        return plan, info
    if all(p.exposure_s >= k0 * o0 - 1e-6 for p in plan.pointings):
        info.update(applied=True, holds=True)
        info["note"] = f"every pointing already at least {k0:.0f} x the {o0:.0f} s mean slew + settle"
        return plan, info
    lum = _luminosity_limit(plan.summary)
    for k in [k0] + [x for x in FALLBACK_K if x < k0]:
        short0 = {p.name for p in plan.pointings if p.exposure_s < k * o0 - 1e-6}
        cur, o = plan, o0
        for _ in range(rounds):
            floor_s = float(np.ceil(k * o))
            t_now = np.array([p.exposure_s for p in cur.pointings])
            if np.all(t_now >= floor_s - 1e-6):
                break
            cur = schedule(_with_exposures(cur, np.maximum(t_now, floor_s), base, lum))
            o = _target_overhead_s(cur)
            if not cur.pointings:
                break
        p1 = float(cur.probability)
        info["tried"].append([k, p1])
        if not cur.pointings or p1 < (1.0 - max_loss) * p0 - 1e-12 or _on_source(cur.summary) <= _on_source(
                plan.summary) + 1.0:
            continue  # too costly, or no more time on source or calibrators
        lengthened = [p.name for p in cur.pointings if p.exposure_s > base[p.name] + 0.5 and p.name in short0]
        info.update(k=k, overhead_s=o, min_exposure_s=float(np.ceil(k * o)), n_lengthened=len(lengthened),
                    n_dropped=len(plan.pointings) - len(cur.pointings), probability_after=p1, applied=True,
                    holds=all(p.exposure_s >= k * o - 0.5 for p in cur.pointings))
        info["note"] = (f"scan efficiency: {len(lengthened)} pointings lengthened to >= {info['min_exposure_s']:.0f} s "
                        f"({k:.0f} x the {o:.0f} s mean slew + settle), {info['n_dropped']} dropped, probability "
                        f"{p0:.4f} -> {p1:.4f} ({(p1 - p0) / p0:+.1%})" if p0 > 0 else "scan efficiency applied")
        return cur, info
    p1 = info["tried"][0][1]
    info["probability_trial"] = p1
    info["note"] = (f"scan efficiency not applied: pointings of >= {k0:.0f} x the slew would cost "
                    f"{(p0 - p1) / p0:.1%} of the probability (at most {max_loss:.0%} allowed, and only for more "
                    f"time on source; also tried {', '.join(f'{x:.0f} x' for x in FALLBACK_K if x < k0)})"
                    if p0 > 0 else "scan efficiency not applied")
    return plan, info


def _delay_tolerance(plan, start, block_s):
    """First scan of each pointing, and how long each scan's end may be delayed without a
    later scan ending after its source sets or the block's end (waits absorb delays)."""
    from astropy.time import Time

    scans = plan.scans
    stop = (Time([x.stop_utc for x in scans], format="isot", scale="utc") - start).to_value("s")
    sets = np.array([(Time(x.extra["set_utc"], format="isot", scale="utc") - start).to_value("s")
                     if x.extra.get("set_utc") else np.inf for x in scans])
    wait = np.array([x.wait_s for x in scans], float)
    tol = np.empty(len(scans))
    nxt = block_s - stop[-1]
    for j in range(len(scans) - 1, -1, -1):
        tol[j] = min(sets[j] - stop[j], nxt)
        nxt = tol[j] + wait[j]  # a delay before scan j is absorbed by its wait first
    first = {}
    for j, x in enumerate(scans):
        if x.kind == "target":
            first.setdefault(x.pointing, j)
    return first, np.maximum(tol, 0.0)


def _visit_cost(plan):
    """Seconds a phase-calibrator visit costs in this block (scan and the slews to and from it)."""
    scans = plan.scans
    cost = [x.exposure_s + x.slew_s + (scans[j + 1].slew_s if j + 1 < len(scans) else 0.0)
            for j, x in enumerate(scans) if x.kind == "phase"]
    return float(np.mean(cost)) if cost else 0.0


def _split_limit(tel, settings, band):
    if settings.calibrators is None:
        return np.inf
    from ..calibrators.schedule import split_limit_s

    return float(split_limit_s(tel, settings.calibrators, band))


def _allocate(prob, t0, t_now, cap, first, tol, extra_s, visit_s, limit_s, passes=4):
    """Extra seconds per pointing: :func:`deepen_exposures`'s share of ``extra_s``, each pointing
    (in the order of its priority ``p^2/t0``) taking only what the scans after it can still
    absorb (``tol``: a pointing deepened delays every later scan), counting a phase-calibrator
    visit for each new part and one for a sub-block closed earlier; what a pass could not
    place is shared again among the pointings with room left."""
    room = tol.astype(float).copy()
    out = np.zeros(prob.size)
    left = float(extra_s)
    prio = np.argsort(-np.where(prob > 0, prob**2 / np.maximum(t0, 1e-9), 0.0), kind="stable")
    fixed = visit_s if visit_s > 0 else 0.0

    def parts(t):
        return np.ceil(t / limit_s - 1e-9) if np.isfinite(limit_s) else 1.0

    def cost(i, e):
        return e + visit_s * (parts(t_now[i] + e) - parts(t_now[i])) + (fixed if out[i] == 0 else 0.0)

    for _ in range(passes):
        suffix = np.minimum.accumulate(room[::-1])[::-1]
        can = np.maximum(0.0, np.minimum(cap - out, suffix[first] - fixed))
        have = t_now + out
        want = np.maximum(deepen_exposures(prob, t0, left + float(np.sum(have - t0)), (have - t0) + can) - have, 0.0)
        added = 0.0
        for i in prio:
            if want[i] < 1.0 or left < 30.0:
                continue
            capacity = float(np.min(room[first[i]:]))
            e = min(float(want[i]), left)
            for _ in range(4):
                if cost(i, e) <= capacity:
                    break
                e = capacity - (cost(i, e) - e)
            e = float(np.floor(e))
            if e < 30.0:
                continue
            c = cost(i, e)
            out[i] += e
            room[first[i]:] -= c
            left -= c
            added += e
        if added < 30.0 or left < 60.0:
            break
    return out


def _with_exposures(plan, t_new, base, lum):
    """A copy of ``plan``'s pointings with exposures ``t_new`` (and their depth recorded)."""
    from ..plan import Plan

    out = []
    for p, t in zip(plan.pointings, t_new):
        extra = {k: v for k, v in p.extra.items() if k not in ("set_utc",)}
        t0 = base[p.name]
        if t > t0 + 0.5:
            extra["planned_exposure_s"] = t0
            extra["depth_factor"] = float(np.sqrt(t0 / t))
            need = np.asarray(p.galaxies.get("time_needed_s", []), float)
            if lum is not None and need.size:
                # the limit is reached at the slowest galaxy of the pointing in its planned time;
                # t seconds reach sqrt(need/t) of it there
                extra["luminosity_limit_erg_s_hz"] = float(lum * np.sqrt(np.max(need) / t))
        else:
            for k in ("planned_exposure_s", "depth_factor", "luminosity_limit_erg_s_hz"):
                extra.pop(k, None)
        out.append(dataclasses.replace(p, exposure_s=float(t), extra=extra))
    return Plan(pointings=out, summary=dict(plan.summary))


def _hm(seconds):
    m = int(round(seconds / 60.0))
    return f"{m // 60}h{m % 60:02d}m"


def _note(plan, info, mode):
    s = plan.summary
    spare = info["spare_left_s"]
    tail = ""
    if info.get("after_last_set_s") and info.get("reason") != "after the last pointing has set":
        tail = f" ({_hm(info['after_last_set_s'])} of it after the last pointing has set)"
    if info["n_deepened"]:
        return (f"spare time {_hm(info['spare_s'])}: {info['n_deepened']} pointings deepened by "
                f"{_hm(info['extra_exposure_s'])} in all (luminosity limit down to "
                f"x{info['depth_factor_min']:.2f} of the plan's); {_hm(spare)} of the block still free" + tail)
    if info["spare_s"] < MIN_SPARE_S:
        return "no spare time"
    if not plan.pointings:
        return f"{_hm(spare)} of the block free: no pointing could be observed in it"
    why = {"deepen": "not deepened: " + info.get("reason", "the block could not take longer exposures"),
           "none": "--spare-time none"}[mode]
    return f"{_hm(spare)} of the block free ({why}); {s.get('n_galaxies', 0)} galaxies covered" + tail
