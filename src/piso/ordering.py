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

   **Due together** (Horn's condition on what is left): the pointings due by a
   deadline ``d`` must all be done between ``max(now, the first of them rises)``
   and ``d``. Each pointing's work is its scan plus the mean of its three
   cheapest slews in; when the pointings due by some ``d`` leave less than
   ``urgency_s`` of that interval free, b and c choose only among those due by
   the earliest such ``d`` (a wait for them is filled only with scans that end
   before the first of them rises). So a field up all block does not take the
   time a field that rises later and sets sooner needs (MS220722v, 12 h).

   What is left when no unvisited pointing is feasible is tried again by
   cheapest feasible insertion anywhere in the path; what still does not fit
   is returned in ``dropped``.
3. **Local search** on the open path with the first pointing fixed, with
   neighbour lists (the ``neighbours`` nearest pointings of each, 10 by
   default) and a queue of pointings to look at (initially all, then those
   whose edges changed):

   * 2-opt: make a pointing adjacent to one of its near pointings by reversing
     the section between them (both for the edge after it and the edge before
     it), or reverse the whole tail after it (an open path has no closing
     edge);
   * Or-opt: move a segment of 1-3 pointings that begins or ends at it,
     forwards or reversed, next to a near pointing of either end.

   The best improving move around a pointing is applied if, with deadlines,
   the whole timeline stays feasible (checked in O(n) with the max-plus
   recursion of :func:`timeline`; up to 6 candidates are tried). Every delta
   is O(1); asymmetric costs are handled (the inner edges of a reversed
   section from prefix sums). ``local_search`` selects the move types.
4. **Restarts** (``n_starts``, default 4): steps 2-3 are run again with the
   second pointing forced to the 2nd, 3rd, ... nearest of the start. With a
   fixed first pointing the main failure of NN + local search is leaving the
   start in the wrong direction; restart 0 is the plain nearest-neighbour
   path, so the result is never worse than NN followed by local search.
5. **Iterated local search** on each distinct restart path, the shortest
   first: a kick swaps two adjacent random sections of at most 50 pointings
   (the open-path double bridge, the first pointing fixed), the local search
   of step 3 repairs the path from the pointings around the cuts, and the
   result is kept if it is shorter (with deadlines: only feasible kicks and
   moves). It stops after ``kicks`` kicks (default 100 per pointing), after as
   many kicks without improvement as there are pointings, or when the call's
   ``effort`` is spent. The random stream of a run depends only on its
   starting path, so the result does not depend on the other restarts. The
   path with the fewest dropped pointings, then the lowest cost, is returned.
6. **Earliest deadline first as a fallback**: when every restart dropped
   pointings, the earliest-deadline-first order from the same start (a pointing
   that would end late where it comes is skipped, then inserted where it fits)
   competes too, after its local search (which keeps every deadline). So no
   pointing is lost to its deadline when the EDF order keeps it.

**Effort, not time**: the local search of step 3 runs to its local optimum; the
iterated local search of step 5 (all restarts together) stops after ``effort`` work units (default ``EFFORT_PER_POINT`` = 10 per pointing; a unit is
one look for moves around a pointing, one kick or one feasibility check of the
timeline), so the same inputs give the same order on any machine and under any
load. ``max_seconds`` (default 10 s) is a wall-clock safety net that the default
effort does not reach (a 360-pointing path with deadlines takes ~0.5 s on this
project's machine). Pointings the nearest neighbour could not fit are inserted
where they are cheapest with every place checked at once (:func:`_slack`).

With up to ~20 pointings everything ends in milliseconds (random 4-10 point
sets: the optimum in all of 300, measured against :func:`best_path_exact`); on
the shared real maps the effort-bounded path is as short as the former
1-second search gave (``benchmarks/results/end_to_end.md``, helper P's section).
"""

from __future__ import annotations

import random as _random
import time as _time

import numpy as np

__all__ = ["best_path_exact", "nnls_order", "path_cost", "timeline"]

LOCAL_SEARCHES = ("2opt+oropt", "2opt", "oropt", "none")
_LAST = None  # the _Meter of the last call (its work and whether the safety net stopped it)
_KICK_LEN = 50  # longest segment moved by a kick
_PATIENCE = 1  # kicks without improvement, per pointing, before the search stops


EFFORT_PER_POINT = 10
"""Default work of :func:`nnls_order` per pointing (see :class:`_Meter`)."""


class _Meter:
    """The effort of one :func:`nnls_order` call: work units spent, their limit, a wall-clock net.

    A work unit is one look for moves around a pointing, one kick of the iterated local
    search, or one feasibility check of a whole timeline; the search stops when ``limit``
    units are spent, so the result depends only on the inputs. ``stop_at`` (a
    ``perf_counter`` time) is a safety net only: with the default effort it is not reached.
    """

    def __init__(self, limit, stop_at):
        self.work, self.limit, self.stop_at = 0, float(limit), float(stop_at)
        self.timed_out = False

    def spent(self):
        if self.work >= self.limit:
            return True
        if _time.perf_counter() > self.stop_at:
            self.timed_out = True
            return True
        return False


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


class _Fast:
    """Open path under neighbour-list local search and iterated local search (pure Python lists).

    Moves are looked for only around *dirty* pointings (a queue, "don't-look
    bits"): for a pointing ``a``, 2-opt moves that make ``a`` adjacent to one of
    its ``k`` nearest pointings (both the edge after and the edge before ``a``,
    and the reversal of the whole tail after ``a``), and Or-opt moves of the
    segments of 1-3 pointings that begin or end at ``a``, forwards or reversed,
    to a place next to a near pointing of either end. Every delta is O(1)
    (asymmetric costs: the reversed inner edges from prefix sums, rebuilt after
    each applied move). The first pointing never moves.
    """

    def __init__(self, order, cost, near, feasible, eps, use2=True, use_or=True, or_neighbours=6):
        self.C = cost.tolist()
        self.near_or = [row[:or_neighbours] for row in near]
        self.sym = bool(np.allclose(cost, cost.T))
        self.near = near
        self.feasible = feasible
        self.eps = eps
        self.use2, self.use_or = use2, use_or
        self.set(list(int(x) for x in order))

    def set(self, o):
        self.o = o
        self.pos = [0] * len(self.C)
        for k, x in enumerate(o):
            self.pos[x] = k
        if not self.sym:
            C = self.C
            f, b, sf, sb = [0.0], [0.0], 0.0, 0.0
            for t in range(len(o) - 1):
                sf += C[o[t]][o[t + 1]]
                sb += C[o[t + 1]][o[t]]
                f.append(sf)
                b.append(sb)
            self.fwd, self.bwd = f, b

    def cost(self, o=None):
        o = self.o if o is None else o
        C = self.C
        return sum(C[o[t]][o[t + 1]] for t in range(len(o) - 1))

    def _rev(self, s, e):
        """Change of the inner edges when ``o[s..e]`` is reversed."""
        if self.sym or e <= s:
            return 0.0
        return (self.bwd[e] - self.bwd[s]) - (self.fwd[e] - self.fwd[s])

    def _candidates(self, a):
        """Improving moves around ``a``: (delta, kind, args)."""
        C, o, pos, eps = self.C, self.o, self.pos, self.eps
        n = len(o)
        i = pos[a]
        out = []
        if self.use2:
            a1 = o[i + 1] if i < n - 1 else -1
            a0 = o[i - 1] if i >= 1 else -1
            if 0 <= i < n - 2:  # reverse the whole tail after a
                last = o[n - 1]
                d = C[a][last] - C[a][a1] + self._rev(i + 1, n - 1)
                if d < -eps:
                    out.append((d, 0, i + 1, n - 1))
            for b in self.near[a]:
                j = pos[b]
                if a1 >= 0 and j > i + 1:  # a -> b, reverse o[i+1..j]
                    d = C[a][b] - C[a][a1] + self._rev(i + 1, j)
                    if j < n - 1:
                        bn = o[j + 1]
                        d += C[a1][bn] - C[b][bn]
                    if d < -eps:
                        out.append((d, 0, i + 1, j))
                elif j < i - 1:  # b -> a, reverse o[j+1..i]
                    b1 = o[j + 1]
                    d = C[b][a] - C[b][b1] + self._rev(j + 1, i)
                    if a1 >= 0:
                        d += C[b1][a1] - C[a][a1]
                    if d < -eps:
                        out.append((d, 0, j + 1, i))
                if a0 >= 0 and j > i + 1:  # a0 -> b0 and a -> b, reverse o[i..j-1]
                    b0 = o[j - 1]
                    d = C[a0][b0] + C[a][b] - C[a0][a] - C[b0][b] + self._rev(i, j - 1)
                    if d < -eps:
                        out.append((d, 0, i, j - 1))
                elif a0 >= 0 and 1 <= j < i - 1:  # b0 -> a0 and b -> a, reverse o[j..i-1]
                    b0 = o[j - 1]
                    d = C[b0][a0] + C[b][a] - C[b0][b] - C[a0][a] + self._rev(j, i - 1)
                    if d < -eps:
                        out.append((d, 0, j, i - 1))
        if self.use_or:
            near_or = self.near_or
            for L in (1, 2, 3):
                for s in ((i,) if L == 1 else (i, i - L + 1)):
                    e = s + L - 1
                    if s < 1 or e > n - 1:
                        continue
                    p = o[s - 1]
                    s0, s1 = o[s], o[e]
                    if e < n - 1:
                        q = o[e + 1]
                        gain = C[p][s0] + C[s1][q] - C[p][q]
                    else:
                        q = -1
                        gain = C[p][s0]
                    inner = self._rev(s, e) if L > 1 else 0.0
                    Cs0, Cs1 = C[s0], C[s1]
                    for b in (near_or[s0] + near_or[s1] if L > 1 else near_or[s0]):
                        jb = pos[b]
                        if s <= jb <= e:
                            continue
                        # the edges (u, v) next to b of the path without the segment
                        for u, v in ((b, q if jb + 1 == s else (o[jb + 1] if jb < n - 1 else -1)),
                                     ((p if jb - 1 == e else o[jb - 1]) if jb >= 1 else -1, b)):
                            if u < 0 or (u == p and v == q):
                                continue
                            Cu = C[u]
                            if v >= 0:
                                uv = Cu[v] + gain
                                d = Cu[s0] + Cs1[v] - uv
                                if d < -eps:
                                    out.append((d, 1, s, e, u, False))
                                if L > 1:
                                    d = Cu[s1] + Cs0[v] - uv + inner
                                    if d < -eps:
                                        out.append((d, 1, s, e, u, True))
                            else:
                                d = Cu[s0] - gain
                                if d < -eps:
                                    out.append((d, 1, s, e, u, False))
                                if L > 1:
                                    d = Cu[s1] + inner - gain
                                    if d < -eps:
                                        out.append((d, 1, s, e, u, True))
        return out

    def _build(self, mv):
        o = self.o
        if mv[1] == 0:
            s, e = mv[2], mv[3]
            new = o[:s] + o[s:e + 1][::-1] + o[e + 1:]
            touched = [o[s - 1], o[s], o[e]] + ([o[e + 1]] if e + 1 < len(o) else [])
            return new, touched
        _, _, s, e, u, rev = mv
        seg = o[s:e + 1]
        if rev:
            seg = seg[::-1]
        k = self.pos[u]
        if k < s:
            new = o[:k + 1] + seg + o[k + 1:s] + o[e + 1:]
        else:
            new = o[:s] + o[e + 1:k + 1] + seg + o[k + 1:]
        touched = [o[s - 1], o[s], o[e], u] + ([o[e + 1]] if e + 1 < len(o) else [])
        return new, touched

    def improve(self, a):
        """Apply the best feasible improving move around ``a``; the pointings touched, or None."""
        self.meter.work += 1
        cands = self._candidates(a)
        if not cands:
            return None
        cands.sort(key=lambda m: m[0])
        for mv in cands[:6]:
            new, touched = self._build(mv)
            if self.feasible is not None:
                self.meter.work += 1
            if self.feasible is None or self.feasible(new):
                self.set(new)
                self.value += mv[0]
                return touched
        return None

    def descend(self, dirty):
        """Local search from the dirty pointings until none improves (or the effort is spent)."""
        from collections import deque

        queue = deque(dict.fromkeys(dirty))
        inq = set(queue)
        spent = self.meter.spent
        while queue:
            if spent():
                return False
            a = queue.popleft()
            inq.discard(a)
            touched = self.improve(a)
            if touched is not None:
                for x in touched + [a]:
                    if x not in inq:
                        inq.add(x)
                        queue.append(x)
        return True

    def ils(self, kicks, patience, max_len, rng):
        """Iterated local search: segment-swap (double-bridge) kicks, kept when the path gets shorter."""
        n = len(self.o)
        if n < 4:
            return
        best, best_value = list(self.o), self.value
        since = 0
        for _ in range(kicks):
            if since >= patience or self.meter.spent():
                break
            self.meter.work += 1
            o = best
            s = rng.randrange(1, n - 1)
            room = n - s
            if room < 2:
                since += 1
                continue
            l1 = rng.randint(1, min(max_len, room - 1))
            l2 = rng.randint(1, min(max_len, room - l1))
            m, e = s + l1, s + l1 + l2
            new = o[:s] + o[m:e] + o[s:m] + o[e:]
            if self.feasible is not None:
                self.meter.work += 1
                if not self.feasible(new):
                    since += 1
                    continue
            C = self.C
            d = C[o[s - 1]][o[m]] + C[o[e - 1]][o[s]] - C[o[s - 1]][o[s]] - C[o[m - 1]][o[m]]
            if e < n:
                d += C[o[m - 1]][o[e]] - C[o[e - 1]][o[e]]
            self.set(new)
            self.value = best_value + d
            dirty = [o[s - 1], o[s], o[m - 1], o[m], o[e - 1]] + ([o[e]] if e < n else [])
            self.descend(dirty)
            if self.value < best_value - self.eps:
                best, best_value, since = list(self.o), self.value, 0
            else:
                since += 1
        self.set(best)
        self.value = best_value


def _slack(order, tc, dur, rel, dl, t0):
    """Finish times of ``order`` and the delay each scan's start can take, the rest staying in time.

    ``slack[j] = min(dl[j] - finish[j], wait[j + 1] + slack[j + 1])``: a delay of scan
    ``j`` is absorbed by the wait before the next scan (it starts at its release).
    """
    f = timeline(order, tc, dur, rel, t0)
    m = order.size
    wait = np.zeros(m)
    if m > 1:
        wait[1:] = (f[1:] - dur[order[1:]]) - (f[:-1] + tc[order[:-1], order[1:]])
    room = dl[order] - f
    slack = room.copy()
    for j in range(m - 2, -1, -1):
        slack[j] = min(room[j], wait[j + 1] + slack[j + 1])
    return f, slack


def _insert_dropped(order, dropped, cost, tc, dur, rel, dl, t0, deadline_at):
    """Cheapest feasible insertion of each dropped pointing (earliest deadline first).

    Every place is checked at once with the slack of the path (:func:`_slack`): the
    inserted scan must end by its deadline and delay the next scan's start by no more
    than that scan's slack.
    """
    order = np.asarray(order, dtype=np.intp)
    still = []
    rel_ = np.full(tc.shape[0], -np.inf) if rel is None else rel
    for k in sorted(dropped, key=lambda k: dl[k]):
        if _time.perf_counter() > deadline_at:  # safety net only
            still.append(k)
            continue
        n = order.size
        # add cost of k after position p (k never goes first: the start is fixed)
        p = np.arange(n)
        nxt = order[np.minimum(p + 1, n - 1)]
        add = cost[order, k] + np.where(p < n - 1, cost[k, nxt] - cost[order, nxt], 0.0)
        f, slack = _slack(order, tc, dur, rel_, dl, t0)
        fk = np.maximum(f + tc[order, k], rel_[k]) + dur[k]
        ok = fk <= dl[k] + 1e-9
        if n > 1:  # the next scan's start may move by at most its slack
            b_next = f[1:] - dur[order[1:]]
            new_b = np.maximum(fk[:-1] + tc[k, order[1:]], rel_[order[1:]])
            ok[:-1] &= new_b - b_next <= slack[1:] + 1e-9
        if not ok.any():
            still.append(k)
            continue
        q = next(int(q) for q in np.argsort(add, kind="stable") if ok[q])
        order = np.concatenate([order[:q + 1], [k], order[q + 1:]])
    return order, still


def nnls_order(cost, start=None, *, deadline=None, duration=None, time_cost=None, t0=0.0,
               release=None, urgency_s=None, local_search="2opt+oropt", n_starts=4, max_seconds=10.0,
               kicks=None, neighbours=10, effort=None):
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
        Wall-clock safety net of the whole call (the local search stops there; a
        search that stops on it depends on the machine's speed, which ``effort``
        avoids: with the default effort it is not reached).
    kicks : int, optional
        Kicks of the iterated local search per restart (step 5); default 100
        per pointing; 0 for none (NN + local search only).
    neighbours : int
        Near pointings looked at per pointing by the local search.
    effort : float, optional
        Work units of the local and iterated local search for the whole call (a look
        for moves around a pointing, a kick, a feasibility check; see :class:`_Meter`);
        default ``EFFORT_PER_POINT`` per pointing. The search stops when it is spent,
        so the same inputs give the same order on any machine.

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
    global _LAST
    _LAST = meter = _Meter(EFFORT_PER_POINT * c.shape[0] if effort is None else effort, deadline_at)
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
    # NN + local search from every restart, then the iterated local search on each, the
    # shortest first: each runs until its kick count or patience is spent or the time is up
    # (with few pointings all of them finish; with many the first takes the time)
    runs = []
    for second in seconds:
        order, dropped, fast = _nn_ls(c, start, second, timed, tc, dur, rel, dl, t0, urgency_s,
                                      local_search, deadline_at, neighbours, meter)
        runs.append([(len(dropped), path_cost(c, order)), order, dropped, fast])
    if timed and min(r[0][0] for r in runs) > 0:
        # the nearest neighbour lost pointings to their deadlines: the earliest-deadline-first
        # order from the same start competes (with its local search), so no pointing is lost
        # that the EDF order keeps
        edf, edf_dropped = _edf(start, tc, dur, rel, dl, t0)
        if len(edf_dropped) < min(r[0][0] for r in runs):
            order, dropped, fast = _nn_ls(c, start, None, timed, tc, dur, rel, dl, t0, urgency_s, local_search,
                                          deadline_at, neighbours, meter, initial=(edf, edf_dropped))
            runs.append([(len(dropped), path_cost(c, order)), order, dropped, fast])
    done = set()
    for run in sorted(runs, key=lambda r: r[0]):
        fast = run[3]
        key = tuple(run[1].tolist())
        if fast is None or key in done:  # the same path would give the same result
            continue
        done.add(key)
        m = len(fast.o)
        n_kicks = 100 * m if kicks is None else int(kicks)
        if n_kicks > 0 and m >= 4:
            # the kicks' random stream depends only on the path, so a run is reproducible
            fast.ils(n_kicks, patience=max(12, _PATIENCE * m), max_len=max(1, min(_KICK_LEN, m // 3)),
                     rng=_random.Random(hash(key)))
            run[1] = np.asarray(fast.o, dtype=np.intp)
            run[0] = (len(run[2]), path_cost(c, run[1]))
    best = min(runs, key=lambda r: r[0])[:3]
    _, order, dropped = best
    return order, np.asarray(sorted(dropped), dtype=np.intp)


def _due_order(dl, dur, tc):
    """Pointings with a finite deadline, earliest first, and each one's work estimate: its
    scan plus the mean of the three cheapest slews into it."""
    n = dl.size
    fin = np.isfinite(dl)
    by_dl = np.flatnonzero(fin)[np.argsort(dl[fin], kind="stable")]
    work = dur.copy()
    if n > 1:
        inc = np.where(np.eye(n, dtype=bool), np.inf, tc)
        m = min(3, n - 1)
        work += np.partition(inc, m - 1, axis=0)[:m].mean(axis=0)
    return by_dl, work


def _due_by(by_dl, alive, work, rel, dl, t, margin):
    """The earliest deadline ``d`` whose pointings, taken together, have less than ``margin``
    of slack from ``t`` (their work estimates between ``max(t, first rise)`` and ``d``); None
    when every such set has room.

    This is Horn's condition on the pointings still to do: those due by ``d`` must all fit
    before ``d``; when one set is nearly full, the nearest neighbour takes from it only.
    """
    lk = by_dl[alive[by_dl]]
    if lk.size == 0:
        return None
    room = dl[lk] - np.maximum(np.minimum.accumulate(rel[lk]), t) - np.cumsum(work[lk])
    low = np.flatnonzero(room < margin)
    return float(dl[lk[low[0]]]) if low.size else None


def _edf(start, tc, dur, rel, dl, t0):
    """Earliest deadline first from ``start``: ``(order, dropped)``, a pointing that would end
    after its deadline where it comes is skipped (dropped)."""
    n = tc.shape[0]
    rest = [k for k in np.lexsort((rel, dl)).tolist() if k != start]
    order, dropped = [start], []
    t, cur = max(t0, rel[start]) + dur[start], start
    for k in rest:
        f = max(t + tc[cur, k], rel[k]) + dur[k]
        if f <= dl[k] + 1e-9:
            order.append(k)
            t, cur = f, k
        else:
            dropped.append(k)
    assert len(order) + len(dropped) == n
    return np.asarray(order, dtype=np.intp), dropped


def _nn_ls(c, start, second, timed, tc, dur, rel, dl, t0, urgency_s, local_search, deadline_at,
           neighbours, meter, initial=None):
    """Nearest neighbour from ``start`` (optionally forced through ``second``), then local search;
    ``initial``: ``(order, dropped)`` to start the local search from instead."""
    if initial is not None:
        order, dropped = np.asarray(initial[0], dtype=np.intp), list(initial[1])
        if dropped:
            order, dropped = _insert_dropped(order, dropped, c, tc, dur, rel, dl, t0, deadline_at)
        return _ls(order, dropped, c, timed, tc, dur, rel, dl, t0, local_search, deadline_at, neighbours, meter)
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
    if timed:
        by_dl, work = _due_order(dl, dur, tc)
        alive = np.zeros(n, bool)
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
            alive[:] = False
            alive[cand[feas]] = True
            due = _due_by(by_dl, alive, work, rel, dl, t, urgency_s)
            pool = feas if due is None else feas & (dl[cand] <= due + 1e-9)
            ready = pool & (rel[cand] <= arrive)
            if due is not None and not ready.any():
                # the pointings due are not up yet: fill the wait with what ends before they rise
                first_up = rel[cand[pool]].min()
                ready = feas & (rel[cand] <= arrive) & (finish <= first_up + 1e-9)
            if urgent.any():
                k = np.flatnonzero(urgent)[np.argmin(slack[urgent])]
            elif ready.any():
                k = np.flatnonzero(ready)[np.argmin(c[cur, cand[ready]])]
            else:
                idx = np.flatnonzero(pool)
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
    return _ls(order, dropped, c, timed, tc, dur, rel, dl, t0, local_search, deadline_at, neighbours, meter)


def _ls(order, dropped, c, timed, tc, dur, rel, dl, t0, local_search, deadline_at, neighbours, meter):
    """The local search of a feasible path (step 3): ``(order, dropped, fast)``."""
    if local_search != "none" and order.size > 2:
        m = order.size
        scale = float(np.abs(c[order[:-1], order[1:]]).sum()) or 1.0
        eps = 1e-12 * scale
        # k nearest pointings of each (symmetrised cost), among those on the path
        sub = c[np.ix_(order, order)]
        d = sub + sub.T
        np.fill_diagonal(d, np.inf)
        k = int(min(max(1, neighbours), m - 1))
        near_local = np.argpartition(d, k - 1, axis=1)[:, :k] if k < m - 1 else np.argsort(d, axis=1)[:, :k]
        near_local = np.take_along_axis(near_local, np.argsort(
            np.take_along_axis(d, near_local, 1), axis=1), 1)
        near = [[] for _ in range(c.shape[0])]
        for a, row in zip(order.tolist(), order[near_local].tolist()):
            near[a] = row
        feasible = None
        if timed and dl is not None and np.isfinite(dl[order]).any():
            def feasible(o):
                oo = np.asarray(o, dtype=np.intp)
                return bool(np.all(timeline(oo, tc, dur, rel, t0) <= dl[oo] + 1e-9))
        fast = _Fast(order, c, near, feasible, eps, use2="2opt" in local_search,
                     use_or="oropt" in local_search)
        # the first descent ends at a local optimum by itself (the safety net aside); the
        # effort bounds the iterated local search that follows
        fast.meter = _Meter(np.inf, deadline_at)
        fast.value = fast.cost()
        fast.descend(fast.o)
        fast.meter = meter
        return np.asarray(fast.o, dtype=np.intp), dropped, fast
    return order, dropped, None
