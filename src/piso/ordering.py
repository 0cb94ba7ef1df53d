"""Observing order: the paper's "Nearest Neighbour and Local Search" (NNLS).

Rana & Mooley (2019) §2.2 and flowchart step 8: the slew problem is a
travelling-salesman problem on an *open* path (the antenna does not come back
to where it started). The first pointing is the one that sets first; the
order then follows nearest neighbours, refined by local search.

This module is pure combinatorics on plain numpy arrays: a cost matrix (great
circle degrees, the paper's figure, or slew seconds), and optionally time
windows. Astronomy (where the targets are, when they set) is in
:mod:`piso.schedule`.

Algorithm (:func:`nnls_order`)
------------------------------
1. **Start**: the given index, or the earliest deadline among the pointings
   that can start earliest (with every pointing up at ``t0`` this is the
   earliest-setting pointing, as in the paper). Without deadlines: index 0.
2. **Nearest neighbour** from the current pointing, among the *feasible*
   unvisited pointings (those that can still end before their deadline if
   taken next):

   a. if some have a slack (deadline − earliest finish) below ``urgency_s``,
      take the one with the smallest slack (earliest-deadline-first for the
      pointings about to set);
   b. else, among those that need no waiting (already risen), the nearest by
      ``cost``;
   c. else (all need waiting) the one that can start earliest.

   What is left when no unvisited pointing is feasible is tried again by
   cheapest feasible insertion anywhere in the path; what still does not fit
   is returned in ``dropped``.
3. **Local search** on the open path with the first pointing fixed, until a
   full pass improves nothing or ``max_seconds`` is spent:

   * 2-opt: reverse ``order[i..j]`` (``j`` may be the last position, where an
     open path has no closing edge). For each ``i`` the deltas of all ``j``
     are evaluated at once (numpy); the most improving feasible ``j`` is
     applied and the scan goes on with the next ``i`` (first improvement over
     ``i``, best over ``j``).
   * Or-opt: move a segment of 1–3 pointings, forwards or reversed, to any
     other place in the path, again all places at once per segment.

   A move is applied only if it lowers the cost by more than a relative
   1e-12 and, with deadlines, the whole timeline stays feasible (checked in
   O(n) with the max-plus recursion of :func:`timeline`). Asymmetric costs
   are handled (the reversal of a segment changes its inner edges).
4. **Restarts** (``n_starts``, default 4): steps 2–3 are run again with the
   second pointing forced to the 2nd, 3rd, … nearest of the start, and the
   path with the fewest dropped pointings, then the lowest cost, is kept.
   With a fixed first pointing the main failure of NN + local search is
   leaving the start in the wrong direction, which no 2-opt/Or-opt move
   repairs; the restarts cut the share of random 4–10 point sets more than
   3 % above the optimum from ~3 % to ~0.4 % (measured against
   :func:`best_path_exact`). Restart 0 is the plain nearest-neighbour path,
   so the result is never worse than NN followed by local search.

The ``max_seconds`` limit is shared by the restarts; when it is reached the
result depends on the machine's speed. 300 random points need ~0.35 s
without time windows; with deadlines and releases the feasibility checks
can use the whole default 1 s (measured on the development machine).
"""

from __future__ import annotations

import time as _time

import numpy as np

__all__ = ["best_path_exact", "nnls_order", "path_cost", "timeline"]

LOCAL_SEARCHES = ("2opt+oropt", "2opt", "oropt", "none")


def path_cost(cost, order):
    """Sum of ``cost[a, b]`` along consecutive pointings of ``order``.

    Parameters
    ----------
    cost : array_like, shape (n, n)
    order : array_like of int

    Returns
    -------
    float
    """
    cost = np.asarray(cost, float)
    o = np.asarray(order, dtype=np.intp)
    return float(cost[o[:-1], o[1:]].sum()) if o.size > 1 else 0.0


def timeline(order, time_cost, duration, release=None, t0=0.0):
    """Finish time of each scan of ``order`` (seconds, same origin as ``t0``).

    Scan ``order[0]`` starts at ``max(t0, release)``; each next scan starts at
    ``max(finish of the previous + time_cost, release)`` (waiting if it has not
    risen yet). Computed without a Python loop: with ``A`` the cumulative sum
    of durations and slews, ``finish = A + cummax(release − (A − duration))``.

    Parameters
    ----------
    order : array_like of int, shape (m,)
    time_cost : array_like, shape (n, n)
        Slew seconds between pointings.
    duration : array_like, shape (n,)
        Scan seconds.
    release : array_like, shape (n,), optional
        Earliest start of each scan (default: none).
    t0 : float
        Earliest start of the first scan.

    Returns
    -------
    finish : `numpy.ndarray`, shape (m,)
    """
    o = np.asarray(order, dtype=np.intp)
    if o.size == 0:
        return np.zeros(0)
    tc = np.asarray(time_cost, float)
    d = np.asarray(duration, float)[o]
    legs = np.zeros(o.size)
    legs[1:] = tc[o[:-1], o[1:]]
    a = np.cumsum(d + legs)
    r = np.full(o.size, -np.inf) if release is None else np.asarray(release, float)[o].copy()
    r[0] = max(r[0], float(t0))
    return a + np.maximum.accumulate(r - (a - d))


def best_path_exact(cost, start=None):
    """The cheapest open path through all points (Held–Karp dynamic programme).

    Exponential (``O(2^n n^2)``): for tests and benchmarks, ``n ≤ 12``.

    Parameters
    ----------
    cost : array_like, shape (n, n)
    start : int, optional
        First point; default any.

    Returns
    -------
    order : `numpy.ndarray` of int
    total : float
    """
    c = np.asarray(cost, float)
    n = c.shape[0]
    if n > 12:
        raise ValueError("best_path_exact: n ≤ 12 only (the cost is 2^n n^2)")
    if n == 0:
        return np.zeros(0, dtype=np.intp), 0.0
    full = (1 << n) - 1
    dp = np.full((1 << n, n), np.inf)
    parent = np.full((1 << n, n), -1, dtype=np.intp)
    starts = range(n) if start is None else [int(start)]
    for s in starts:
        dp[1 << s, s] = 0.0
    bits = 1 << np.arange(n)
    for mask in range(1, full + 1):
        row = dp[mask]
        if not np.isfinite(row).any():
            continue
        # extend every path ending at j in mask to every k not in mask
        via = row[:, None] + c  # (j, k)
        best_j = np.argmin(via, axis=0)
        best = via[best_j, np.arange(n)]
        for k in np.flatnonzero((mask & bits) == 0):
            m2 = mask | (1 << k)
            if best[k] < dp[m2, k]:
                dp[m2, k] = best[k]
                parent[m2, k] = best_j[k]
    last = int(np.argmin(dp[full]))
    total = float(dp[full, last])
    order, mask = [], full
    while last >= 0:
        order.append(last)
        prev = parent[mask, last]
        mask ^= 1 << last
        last = int(prev)
    return np.asarray(order[::-1], dtype=np.intp), total


class _Path:
    """An open path under local search, with feasibility of its timeline."""

    def __init__(self, order, cost, tc, dur, rel, dl, t0, eps):
        self.o = np.asarray(order, dtype=np.intp)
        self.c, self.tc, self.dur, self.rel, self.dl, self.t0 = cost, tc, dur, rel, dl, t0
        self.symmetric = np.allclose(cost, cost.T)
        self.eps = eps

    def feasible(self, o):
        if self.dl is None:
            return True
        f = timeline(o, self.tc, self.dur, self.rel, self.t0)
        return bool(np.all(f <= self.dl[o] + 1e-9))

    def _try(self, deltas, build):
        """Apply the best feasible of up to 8 improving candidates; True if applied."""
        idx = np.flatnonzero(deltas < -self.eps)
        if idx.size == 0:
            return False
        for k in idx[np.argsort(deltas[idx])][:8]:
            o = build(int(k))
            if self.feasible(o):
                self.o = o
                return True
        return False

    def two_opt_pass(self, deadline_at):
        c, improved = self.c, False
        n = self.o.size
        for i in range(1, n - 1):
            if _time.perf_counter() > deadline_at:
                break
            o = self.o
            j = np.arange(i + 1, n)
            a, b = o[i - 1], o[i]
            d = c[a, o[j]] - c[a, b]
            inner = j < n - 1
            jn = j[inner]
            d[inner] += c[b, o[jn + 1]] - c[o[jn], o[jn + 1]]
            if not self.symmetric:
                fwd = np.concatenate([[0.0], np.cumsum(c[o[:-1], o[1:]])])
                bwd = np.concatenate([[0.0], np.cumsum(c[o[1:], o[:-1]])])
                d += (bwd[j] - bwd[i]) - (fwd[j] - fwd[i])
            build = lambda k, o=o, i=i, j=j: np.concatenate([o[:i], o[i:j[k] + 1][::-1], o[j[k] + 1:]])
            improved |= self._try(d, build)
        return improved

    def or_opt_pass(self, deadline_at):
        c, improved = self.c, False
        for seg_len in (1, 2, 3):
            i = 1
            while i + seg_len <= self.o.size:
                if _time.perf_counter() > deadline_at:
                    return improved
                o = self.o
                n = o.size
                seg = o[i:i + seg_len]
                s0, s1 = seg[0], seg[-1]
                prev = o[i - 1]
                removed = c[prev, s0]
                if i + seg_len < n:
                    removed += c[s1, o[i + seg_len]] - c[prev, o[i + seg_len]]
                rest = np.concatenate([o[:i], o[i + seg_len:]])
                m = rest.size
                p = np.arange(m)  # insert after rest[p]
                inner = p < m - 1
                base = np.zeros(m)
                base[inner] = -c[rest[p[inner]], rest[p[inner] + 1]]
                nxt = rest[np.minimum(p + 1, m - 1)]
                fwd = c[rest, s0] + base + np.where(inner, c[s1, nxt], 0.0)
                rev = c[rest, s1] + base + np.where(inner, c[s0, nxt], 0.0)
                if seg_len > 1 and not self.symmetric:
                    rev += c[seg[1:], seg[:-1]].sum() - c[seg[:-1], seg[1:]].sum()
                d = np.concatenate([fwd, rev]) - removed
                d[i - 1] = np.inf  # back where it was, unchanged
                if seg_len == 1:
                    d[m:] = np.inf  # a single pointing reversed is itself

                def build(k, rest=rest, seg=seg, m=m):
                    s = seg if k < m else seg[::-1]
                    q = k % m
                    return np.concatenate([rest[:q + 1], s, rest[q + 1:]])

                if self._try(d, build):
                    improved = True
                else:
                    i += 1
        return improved


def _insert_dropped(order, dropped, cost, tc, dur, rel, dl, t0, deadline_at):
    """Cheapest feasible insertion of each dropped pointing (earliest deadline first)."""
    order = np.asarray(order, dtype=np.intp)
    still = []
    for k in sorted(dropped, key=lambda k: dl[k]):
        if _time.perf_counter() > deadline_at:
            still.append(k)
            continue
        n = order.size
        # add cost of k after position p (k never goes first: the start is fixed)
        p = np.arange(n)
        nxt = order[np.minimum(p + 1, n - 1)]
        add = cost[order, k] + np.where(p < n - 1, cost[k, nxt] - cost[order, nxt], 0.0)
        placed = False
        for q in np.argsort(add, kind="stable"):
            cand = np.concatenate([order[:q + 1], [k], order[q + 1:]])
            f = timeline(cand, tc, dur, rel, t0)
            if np.all(f <= dl[cand] + 1e-9):
                order, placed = cand, True
                break
        if not placed:
            still.append(k)
    return order, still


def nnls_order(cost, start=None, *, deadline=None, duration=None, time_cost=None, t0=0.0,
               release=None, urgency_s=None, local_search="2opt+oropt", n_starts=4, max_seconds=1.0):
    """Order pointings on an open path: nearest neighbour, then local search.

    See the module docstring for the exact rules.

    Parameters
    ----------
    cost : array_like, shape (n, n)
        What to minimise along the path, e.g. great-circle degrees (the paper)
        or slew seconds. Need not be symmetric.
    start : int, optional
        Index of the first pointing; default the earliest deadline among the
        pointings that can start earliest (0 without deadlines).
    deadline : array_like, shape (n,), optional
        Latest *end* of each scan, seconds on the same clock as ``t0``
        (``inf`` for none), e.g. the set time.
    duration : array_like, shape (n,), optional
        Scan length (s); required with ``deadline``.
    time_cost : array_like, shape (n, n), optional
        Slew seconds between pointings, for the timeline; default ``cost``.
    t0 : float
        Earliest start of the first scan (s).
    release : array_like, shape (n,), optional
        Earliest start of each scan (s), e.g. the rise time; waiting is allowed.
    urgency_s : float, optional
        Slack below which a pointing is taken before nearer ones (step 2a);
        default twice the median scan plus the median slew.
    local_search : {"2opt+oropt", "2opt", "oropt", "none"}
        Moves to use; ``"none"`` (or None) skips the local search.
    n_starts : int
        Nearest-neighbour restarts (step 4); 1 for the plain NN (+ local search).
    max_seconds : float
        Wall-clock limit of the whole call (the local search stops there).

    Returns
    -------
    order : `numpy.ndarray` of int
        Indices in observing order; with deadlines every scan ends in time.
    dropped : `numpy.ndarray` of int
        Indices that cannot be fitted before their deadline (empty without
        deadlines). ``order`` and ``dropped`` together hold every index once.

    Raises
    ------
    ValueError
        Bad shapes or options, or an explicit ``start`` that cannot end before
        its own deadline.
    """
    t_begin = _time.perf_counter()
    deadline_at = t_begin + float(max_seconds)
    c = np.asarray(cost, float)
    if c.ndim != 2 or c.shape[0] != c.shape[1]:
        raise ValueError("nnls_order: cost must be a square matrix")
    n = c.shape[0]
    local_search = "none" if local_search is None else str(local_search)
    if local_search not in LOCAL_SEARCHES:
        raise ValueError(f"nnls_order: local_search must be one of {LOCAL_SEARCHES}")
    if n == 0:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)

    timed = deadline is not None or release is not None
    if timed:
        if duration is None:
            raise ValueError("nnls_order: deadlines and releases need durations")
        dur = np.broadcast_to(np.asarray(duration, float), (n,)).copy()
        dl = np.full(n, np.inf) if deadline is None else np.broadcast_to(
            np.asarray(deadline, float), (n,)).copy()
        rel = np.full(n, -np.inf) if release is None else np.broadcast_to(
            np.asarray(release, float), (n,)).copy()
        tc = c if time_cost is None else np.asarray(time_cost, float)
        if tc.shape != c.shape:
            raise ValueError("nnls_order: time_cost must have the shape of cost")
        earliest = np.maximum(rel, t0)
        ok0 = earliest + dur <= dl + 1e-9  # can be done at all
    else:
        dur = rel = dl = tc = None
        ok0 = np.ones(n, bool)

    if start is None:
        if timed:
            if not ok0.any():
                return np.zeros(0, dtype=np.intp), np.arange(n, dtype=np.intp)
            first = np.where(ok0, earliest, np.inf)
            cand = np.flatnonzero(ok0 & (first <= first.min() + 1e-9))
            start = int(cand[np.argmin(dl[cand])])
        else:
            start = 0
    start = int(start)
    if not 0 <= start < n:
        raise ValueError(f"nnls_order: start {start} out of range")
    if not ok0[start]:
        raise ValueError(f"nnls_order: pointing {start} cannot end before its deadline")

    if timed and urgency_s is None:
        off = tc[~np.eye(n, dtype=bool)]
        urgency_s = 2.0 * (np.median(dur) + (np.median(off) if off.size else 0.0))
    # restart 0 is the plain nearest neighbour; the others force the second
    # pointing to the 2nd, 3rd, ... nearest of the start (the way the path leaves it)
    near = np.argsort(np.where(np.arange(n) == start, np.inf, c[start]), kind="stable")
    seconds = [None] + list(near[1:max(1, min(int(n_starts), n - 1))])
    best = None
    for k, second in enumerate(seconds):
        # share the time left between the restarts still to run
        stop_at = _time.perf_counter() + (deadline_at - _time.perf_counter()) / (len(seconds) - k)
        order, dropped = _nn_ls(c, start, second, timed, tc, dur, rel, dl, t0, urgency_s,
                                local_search, stop_at)
        key = (len(dropped), path_cost(c, order))
        if best is None or key < best[0]:
            best = (key, order, dropped)
    _, order, dropped = best
    return order, np.asarray(sorted(dropped), dtype=np.intp)


def _nn_ls(c, start, second, timed, tc, dur, rel, dl, t0, urgency_s, local_search, deadline_at):
    """Nearest neighbour from ``start`` (optionally forced through ``second``), then local search."""
    n = c.shape[0]
    order = [start]
    left = np.ones(n, bool)
    left[start] = False
    if timed:
        t = max(t0, rel[start]) + dur[start]
    cur = start
    if second is not None:
        second = int(second)
        if timed:
            t2 = max(t + tc[cur, second], rel[second]) + dur[second]
            if t2 > dl[second] + 1e-9:
                second = None
            else:
                t = t2
    if second is not None:
        order.append(second)
        left[second] = False
        cur = second
    while left.any():
        cand = np.flatnonzero(left)
        if timed:
            arrive = t + tc[cur, cand]
            begin = np.maximum(arrive, rel[cand])
            finish = begin + dur[cand]
            feas = finish <= dl[cand] + 1e-9
            if not feas.any():
                break
            slack = dl[cand] - finish
            urgent = feas & (slack < urgency_s)
            ready = feas & (rel[cand] <= arrive)
            if urgent.any():
                k = np.flatnonzero(urgent)[np.argmin(slack[urgent])]
            elif ready.any():
                k = np.flatnonzero(ready)[np.argmin(c[cur, cand[ready]])]
            else:
                idx = np.flatnonzero(feas)
                k = idx[np.lexsort((c[cur, cand[idx]], begin[idx]))[0]]
            t = finish[k]
        else:
            k = np.argmin(c[cur, cand])
        cur = int(cand[k])
        order.append(cur)
        left[cur] = False
    order = np.asarray(order, dtype=np.intp)
    dropped = list(np.flatnonzero(left))
    if dropped:
        order, dropped = _insert_dropped(order, dropped, c, tc, dur, rel, dl, t0, deadline_at)

    # --- local search
    if local_search != "none" and order.size > 2:
        scale = float(np.abs(c[order[:-1], order[1:]]).sum()) or 1.0
        path = _Path(order, c, tc, dur, rel, dl, t0, eps=1e-12 * scale)
        use2, use_or = "2opt" in local_search, "oropt" in local_search
        while _time.perf_counter() < deadline_at:
            improved = False
            if use2:
                improved |= path.two_opt_pass(deadline_at)
            if use_or:
                improved |= path.or_opt_pass(deadline_at)
            if not improved:
                break
        order = path.o
    return order, dropped
