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
"""

from __future__ import annotations

import numpy as np

__all__ = ["block_costs", "value_cut"]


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
