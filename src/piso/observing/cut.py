"""Step 4 of a block: when it overruns, drop whole pointings of least value per second.

A pointing's *block cost* is the time of the block it uses: the exposure of its scans,
the slews into them and the waits before them (slews only when they count in the
budget), and its share of the phase-calibrator visits it causes (each calibrator scan,
with its slew, is shared equally by the target scans of the sub-block it opens; the
closing scan of the block by those of the last sub-block). A pointing left out of the
timeline is costed at its exposure times the overhead ratio measured on the scheduled
ones. The set-up and the flux/bandpass scans are fixed costs of the block.

:func:`value_cut` keeps the pointings in decreasing order of probability per second of
block cost while their costs fit in the budget left after the fixed costs, and drops the
rest; the caller orders and times the block again and repeats until nothing is left out.

Then the freed time goes back (:func:`give_back`): the pointings cut, best value per second
first, are put back into the order at their cheapest place (great-circle detour) and the
block re-timed; one is kept back when the block still fits with every pointing whole. So a
pointing stays out only if it is worth less per second than those kept or does not fit.

The cut is never worse than cutting the tail of its own order: :func:`tail_prefix` gives the
whole pointings of the longest prefix of the block timed without end that fits; when those
hold more probability than the value cut kept (rare: the costs are measured on the block
without end, and re-timing a thinned order can cost more), the caller re-times them in that
order and gives the freed time back from there.
"""

from __future__ import annotations

import numpy as np

__all__ = ["block_costs", "give_back", "insert_cheapest", "tail_prefix", "value_cut", "whole_pointings"]


def block_costs(raw, owner, units, n, slew_in_budget=True):
    """``({pointing index: block cost s}, fixed cost s)`` of a timed block (see the module docstring)."""
    cost = {}
    fixed = float(raw[0].get("overhead", 0.0)) if raw else 0.0
    pending = 0.0  # calibrator time waiting for the targets of its sub-block
    group = []  # target scans of the open sub-block
    last_group = []

    def own(s):
        return (s["stop"] - s["begin"]) + s["wait"] + (s["slew"] if slew_in_budget else 0.0)

    for s in raw:
        k = s["k"]
        if k < n:
            group.append(s)
            pi = int(owner[k])
            cost[pi] = cost.get(pi, 0.0) + own(s)
            continue
        kind = units[k].get("kind", "phase")
        if kind != "phase":
            fixed += own(s)
            continue
        if group:  # the calibrator scan closing this sub-block: the cost of the opener goes to it
            _share(cost, group, owner, pending)
            last_group, group, pending = group, [], 0.0
        pending += own(s)
    if group:
        _share(cost, group, owner, pending)
    elif pending and last_group:  # the closing calibrator scan of the block
        _share(cost, last_group, owner, pending)
    return cost, fixed


def _share(cost, group, owner, amount):
    each = amount / len(group)
    for s in group:
        pi = int(owner[s["k"]])
        cost[pi] = cost.get(pi, 0.0) + each


def value_cut(raw, owner, units, n, pointings, candidates, left_budget, budget, slew_in_budget=True):
    """Indices of the pointings to drop so that the block fits (see the module docstring).

    Parameters
    ----------
    raw : list of dict
        The timed scans (targets ``k < n``, calibrators above).
    owner : array of int
        Pointing index of each target unit.
    units : list of dict
        All units (targets then calibrators), for their ``kind``.
    pointings : list of `~piso.plan.Pointing`
    candidates : list of int
        Pointings still in the block or left out of it for the budget.
    left_budget : list of int
        Those left out (wholly or in part) for the budget.
    budget : float
        Block length (s).
    """
    cost, fixed = block_costs(raw, owner, units, n, slew_in_budget)
    exp_in = sum(pointings[pi].exposure_s for pi in cost)
    ratio = (sum(cost.values()) / exp_in) if exp_in > 0 else 1.0
    est = {}
    for pi in candidates:
        c = cost.get(pi, 0.0)
        seen = sum((s["stop"] - s["begin"]) for s in raw if s["k"] < n and int(owner[s["k"]]) == pi)
        est[pi] = c + max(0.0, pointings[pi].exposure_s - seen) * max(ratio, 1.0)
    order = sorted(candidates, key=lambda pi: (-pointings[pi].probability / max(est[pi], 1e-9), pi))
    room = budget - fixed
    keep, used = set(), 0.0
    for pi in order:
        if used + est[pi] > room + 1e-6:
            break
        keep.add(pi)
        used += est[pi]
    drop = [pi for pi in candidates if pi not in keep]
    if not drop:  # estimates too optimistic: drop the least valuable of those left out
        drop = [min(left_budget, key=lambda pi: (pointings[pi].probability / max(est[pi], 1e-9), -pi))]
    return sorted(drop)


def tail_prefix(raw, owner, units, n, budget, slew_in_budget=True):
    """Pointings whole in the longest prefix of ``raw`` (timed without end) that fits ``budget``.

    With calibrators the prefix ends with a phase-calibrator scan (every kept target lies
    between two visits) or with the last target scan of the block. Without slews in the
    budget, the budget counts exposures, waits and set-up only.
    """
    last, used = -1, 0.0
    has_cal = any(s["k"] >= n for s in raw)
    later_target = np.zeros(len(raw) + 1, bool)
    for j in range(len(raw) - 1, -1, -1):
        later_target[j] = later_target[j + 1] or raw[j]["k"] < n
    for j, s in enumerate(raw):
        used += (s["stop"] - s["begin"]) + s["wait"] + float(s.get("overhead", 0.0))
        if (s["stop"] if slew_in_budget else used) > budget + 1e-6:
            break
        k = s["k"]
        if not has_cal or (k >= n and units[k].get("kind", "phase") == "phase") or not later_target[j + 1]:
            last = j
    return whole_pointings(raw[:last + 1], owner, units, n)


def whole_pointings(raw, owner, units, n):
    """Pointings all of whose parts are in ``raw`` (target units ``< n``)."""
    seen = {}
    for s in raw:
        if s["k"] < n:
            pi = int(owner[s["k"]])
            seen[pi] = seen.get(pi, 0) + 1
    return {pi for pi, c in seen.items() if c == units[int(np.flatnonzero(owner == pi)[0])]["n_parts"]}


def insert_cheapest(seq, ks, ra, dec):
    """``seq`` (unit indices) with the units ``ks`` put in together where they add the least
    great-circle path (between two units, or at the end)."""
    seq = list(seq)
    if not seq:
        return list(ks)
    from ..slew import great_circle_deg

    s = np.asarray(seq)
    x = int(ks[0])
    d_in = great_circle_deg(ra[s], dec[s], ra[x], dec[x])
    hop = great_circle_deg(ra[s[:-1]], dec[s[:-1]], ra[s[1:]], dec[s[1:]])
    detour = np.append(d_in[:-1] + d_in[1:] - hop, d_in[-1])  # after position j
    j = int(np.argmin(detour)) + 1
    return seq[:j] + [int(k) for k in ks] + seq[j:]


def give_back(seq, block, out, pointings, owner, retime, room, insert, fill=None, max_trials=24, max_misses=8):
    """Put pointings cut for the budget back into the block where they now fit.

    Parameters
    ----------
    seq : list of int
        Target units of the block, in its order.
    block : object
        That block, timed (whatever ``retime`` returns).
    out : list of int
        Pointing indices cut for the budget.
    pointings : list of `~piso.plan.Pointing`
    owner : array of int
        Pointing index of each target unit.
    retime : callable
        ``retime(seq) -> (block, ok)``: the block timed in that order, and whether it fits
        with every pointing whole.
    room : callable
        ``room(block) -> s``: budget left after a timed block (a pointing longer than that
        is not tried).
    insert : callable
        ``insert(seq, units) -> seq``: where a pointing's units go (:func:`insert_cheapest`).
    fill : callable, optional
        ``fill(seq, units) -> pointings``: the block timed with ``units`` (best first) after
        ``seq`` wherever they fit, and the pointings that fit whole; tried first, all at
        once; those are then placed with ``insert`` and the block re-timed in order.
    max_trials, max_misses : int
        Most re-timings tried, and tried in a row without one that fits.

    Returns
    -------
    (seq, block, back)
        The order, the timed block and the pointings put back, best value per second first.
    """
    best = sorted(out, key=lambda pi: (-pointings[pi].probability / max(pointings[pi].exposure_s, 1.0), pi))
    def units_of(pis):
        return [int(k) for pi in pis for k in np.flatnonzero(owner == pi)]

    back, trials, left = [], 0, room(block)
    if fill is not None and best:  # all at once: those that fit after the others
        fits = set(fill(seq, units_of(best)))
        come = [pi for pi in best if pi in fits]
        trials += 1
        cheapest = seq
        for pi in come:
            cheapest = insert(cheapest, units_of([pi]))
        for cand in ([cheapest, list(seq) + units_of(come)] if come else []):  # in order, then at the end
            got, ok = retime(cand)
            trials += 1
            if ok:
                seq, block, left = cand, got, room(got)
                back += come
                break
        best = [pi for pi in best if pi not in set(back)]
    misses = 0
    for pi in best:
        if trials >= max_trials or misses >= max_misses:
            break
        if pointings[pi].exposure_s > left + 1e-6:
            continue
        trials += 1
        cand = insert(seq, units_of([pi]))
        got, ok = retime(cand)
        misses = 0 if ok else misses + 1
        if ok:
            seq, block, left = cand, got, room(got)
            back.append(pi)
    return seq, block, back
