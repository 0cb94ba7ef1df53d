"""Choosing the beams: PISO's greedy selection and the galaxy-ranked baseline.

Paper flowchart steps 6-7 and §5 (Table 1). Both methods work on the galaxies
of the credible region with their galaxy-weighted probabilities, share one
:class:`~piso.placement.BeamSearch` (so the same beam, claim rule and time model)
and stop when the time budget is spent.

PISO
    Repeatedly takes the candidate beam with the best objective, claims its
    galaxies, and re-scores only the candidates those galaxies touched
    (lazy greedy with upper bounds: a candidate is searched in full only when
    its bound reaches the top of the queue).
Galaxy-ranked
    Beams centred on galaxies in decreasing order of probability; no shift, the
    time is that of the slowest galaxy claimed.

A candidate that no longer fits in the time left is re-scored with the time
left as its cap, for both methods, so both fill the budget the same way.
"""

import dataclasses
import heapq
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .placement import BeamSearch, chord_of_arcmin, radec_to_vec, whole_seconds

__all__ = ["Problem", "plan_piso", "plan_ranked", "METHODS"]

METHODS = ("piso", "ranked", "ranked-slowest")
"""``ranked``: the paper's galaxy-ranked baseline (central galaxy's time); ``ranked-slowest``: the
slowest reachable galaxy's time."""

SEED_SPACING = 0.5
"""Seed pixel side over the cut radius with the speed-ups on (0.5 without). 0.6 (one
HEALPix order coarser for VLA S) is 2.5x faster in dense fields but lost up to 0.3 % of
the probability covered on a clustered field, so it stays at 0.5."""


@dataclass
class Problem:
    """Galaxies of the credible region, ready for the search (plain arrays)."""

    index: np.ndarray
    """Row of each galaxy in the catalog."""
    vec: np.ndarray
    """Unit vectors (N, 3)."""
    prob: np.ndarray
    """Galaxy-weighted probability (normalised over the whole catalog)."""
    distance_mpc: np.ndarray
    """Luminosity distance."""
    window_s: np.ndarray | None = None
    """Longest time each galaxy is observable in the block (None: no limit). A beam is never
    longer than the window of a galaxy it claims (it could not be completed before it sets)."""
    windows: "BlockWindows | None" = None
    """When each galaxy is up in the block (:class:`~piso.deadlines.BlockWindows`; None: no
    limit). With it the selection keeps its beams observable before they set
    (:class:`~piso.deadlines.DeadlineBook`)."""

    @classmethod
    def from_arrays(cls, ra_deg, dec_deg, prob, distance_mpc, index=None):
        prob = np.asarray(prob, float)
        index = np.arange(prob.size) if index is None else np.asarray(index)
        return cls(index=index, vec=radec_to_vec(ra_deg, dec_deg), prob=prob,
                   distance_mpc=np.asarray(distance_mpc, float))

    def __len__(self):
        return self.prob.size


def _neighbourhoods(search, seed_vec, vec, pairs_per_piece=1 << 19):
    """CSR (indptr, indices, angle in arcmin) of galaxies within each seed's neighbourhood.

    Seeds are taken in pieces of about ``pairs_per_piece`` pairs (from the number of
    galaxies per seed so far), so the temporaries stay small and their memory is reused."""
    radius = chord_of_arcmin(search.neighbourhood_arcmin)
    tree = cKDTree(vec)
    counts, js, chords = [], [], []
    start, step = 0, 1024
    while start < len(seed_vec):
        part = seed_vec[start:start + step]
        pairs = cKDTree(part).sparse_distance_matrix(tree, radius, output_type="ndarray")
        order = np.argsort(pairs["i"].astype(np.int64) * len(vec) + pairs["j"])  # = lexsort((j, i)): pairs are unique
        i = pairs["i"][order]
        counts.append(np.bincount(i, minlength=len(part)))
        js.append(pairs["j"][order].astype(np.intp))
        chords.append(pairs["v"][order])
        start += len(part)
        step = int(np.clip(pairs_per_piece * len(part) / max(len(pairs), 1), 16, 1 << 16))
    indptr = np.r_[0, np.cumsum(np.concatenate(counts + [np.zeros(0, np.intp)]))].astype(np.intp)
    j = np.concatenate(js + [np.zeros(0, np.intp)])
    chord = np.concatenate(chords + [np.zeros(0)])
    sep = 2 * np.rad2deg(np.arcsin(np.clip(chord / 2, 0, 1))) * 60
    return indptr, j, sep


def _seeds(problem, search, spacing=0.5):
    """One seed per small HEALPix pixel (side <= ``spacing`` x the cut radius): its most probable galaxy.

    With a side below the cut radius / sqrt(2) every point of a pixel is within the shift
    radius of the pixel's seed, so every centre stays reachable."""
    import astropy_healpix as ah

    side = spacing * max(search.cut_arcmin, 1e-3)
    order_ = int(np.clip(np.ceil(np.log2(58.6 * 60 / side)), 0, 29))
    nside = 2**order_
    lon = np.arctan2(problem.vec[:, 1], problem.vec[:, 0])
    lat = np.arcsin(np.clip(problem.vec[:, 2], -1, 1))
    import astropy.units as u

    pix = ah.lonlat_to_healpix(lon * u.rad, lat * u.rad, nside, order="nested")
    order = np.lexsort((-problem.prob, pix))
    first = np.ones(order.size, bool)
    first[1:] = pix[order][1:] != pix[order][:-1]
    return np.sort(order[first])


def _tau(problem, search):
    return search.exposure.on_axis_time_s(problem.distance_mpc)


def _fit_window(search, problem, centre, nb, vec, prob, tau, alive, cap, tries=4, book=None):
    """``search.members`` with the cap lowered until the beam fits the windows of its galaxies
    and, with a ``book`` (:class:`~piso.deadlines.DeadlineBook`), the slack the beams already
    booked leave in its window. None: it does not fit."""
    placed = search.members(centre, nb, vec, prob, tau, alive, cap)
    if problem.window_s is None and problem.windows is None:
        return placed
    for _ in range(tries):
        if placed.members.size == 0:
            return placed
        win = np.inf if problem.window_s is None else float(np.min(problem.window_s[placed.members]))
        if problem.windows is not None:
            release, deadline = problem.windows.of(placed.members)
            win = min(win, deadline - release)
            if book is not None:
                win = min(win, book.slack_s(release, deadline))
        if placed.exposure_s <= win + 1e-9:
            return placed
        if win < search.tmin:
            return None
        cap = min(cap, win)
        placed = search.members(centre, nb, vec, prob, tau, alive, cap)
    return None


def _book(problem):
    """An empty deadline book for the problem's block (None without windows)."""
    return None if problem.windows is None else problem.windows.book()


def _booked(book, problem, placed, alive, need):
    """Book an accepted beam and return the galaxies it claims plus those of ``alive`` that
    no beam can reach any more in their window (slack below ``need``, their least time)."""
    if book is None:
        return placed.members
    book.add(*problem.windows.of(placed.members), placed.exposure_s)
    rest = alive.copy()
    rest[placed.members] = False
    rows = np.flatnonzero(rest)
    return np.concatenate([placed.members, problem.windows.unreachable(book, rows, need[rows])])


class _Trail:
    """The costly steps of a :func:`plan_piso` call, in order, and what they gave, so that a later
    call on the same problem (a re-plan round with a smaller budget) takes them over for as long
    as it makes the same steps and the results hold at its own cap.

    A step's result holds at a cap from its longest claim (``longest``) up to the cap it was
    computed at: a claim is cut by the cap only if it takes longer. Steps whose input is
    computed afresh (a pick) are checked and never taken over."""

    def __init__(self, before):
        self.before, self.at, self.steps = before, 0, []

    def recall(self, tag, check, cap=None):
        """The earlier call's result of this step, or None (and none from here on)."""
        if self.before is not None and self.at < len(self.before):
            t, chk, c1, longest, out = self.before[self.at]
            if t == tag and _same(chk, check) and (cap is None or (cap <= c1 and longest <= cap)):
                self.at += 1
                return longest, out
        self.before = None
        return None

    def note(self, tag, check, cap, longest, out):
        self.steps.append((tag, check, cap, longest, out))


def _same(a, b):
    if isinstance(a, tuple):
        return isinstance(b, tuple) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(a, b)
    return a == b


def plan_piso(problem, search: BeamSearch, budget_s, *, fast=True):
    """Greedy PISO selection.

    Parameters
    ----------
    problem : Problem
    search : BeamSearch
    budget_s : float
        Time on source available (the paper's :math:`T_\\mathrm{ToO}`), seconds.
    fast : bool
        Speed-ups (default): after a pick, re-score at their centre only the candidates
        whose centre has a claimed galaxy inside the cut (the others' score there is
        unchanged), reuse the seeds, neighbourhoods and upper bounds of an earlier call on
        the same problem (bounds of a cap at least this one's) and its searches and re-scores
        while this call makes the same steps and they hold at this call's cap (:class:`_Trail`),
        leave out the candidates that can claim nothing any more, and seed pixels of :data:`SEED_SPACING` x the cut radius. ``False``
        re-scores every touched candidate, rebuilds everything and seeds at half the cut
        radius (the reference for the tests).

    Returns
    -------
    list of :class:`~piso.placement.PlacedBeam`
        In the order chosen; ``members`` index ``problem``'s arrays.
    """
    n = len(problem)
    if n == 0:
        return []
    vec, prob = problem.vec, problem.prob
    tau = _tau(problem, search)
    alive = prob > 0
    book, need = _book(problem), np.maximum(tau, search.tmin)
    key = (search.cut_arcmin, search.neighbourhood_arcmin)
    cached = problem.__dict__.get("_neighbourhoods") if fast else None
    if cached is not None and cached[0] == key:
        seeds, csr, gal_ptr, gal_seeds = cached[1]
    else:
        seeds = _seeds(problem, search, SEED_SPACING if fast else 0.5)
        csr = _neighbourhoods(search, vec[seeds], vec)
        # reverse map: galaxy -> seeds whose neighbourhood holds it
        rows = np.repeat(np.arange(seeds.size), np.diff(csr[0]))
        by_gal = np.argsort(csr[1], kind="stable")
        gal_ptr = np.searchsorted(csr[1][by_gal], np.arange(n + 1))
        gal_seeds = rows[by_gal]
        if fast:  # observe() plans the same problem again with a smaller budget
            problem.__dict__["_neighbourhoods"] = (key, (seeds, csr, gal_ptr, gal_seeds))
    indptr, indices, _ = csr

    def neighbours(k):
        return indices[indptr[k]:indptr[k + 1]]

    remaining = float(budget_s)
    cap = lambda: min(search.cap, remaining)  # noqa: E731
    # Heap entries (-priority, seed, version, tier). Tier 0: an upper bound of the score;
    # tier 1: an estimate (an earlier search, or a re-score at the old centre); tier 2: a
    # full search with the galaxies and time left now. Only a current tier-2 entry at the
    # top is taken; anything else that reaches the top is searched first.
    # the bounds only fall as the cap shrinks, so those of an earlier call with at least this cap hold
    bounds = problem.__dict__.get("_upper_bounds") if fast else None
    if bounds is not None and bounds[0] is search and bounds[1] == key and bounds[2] >= cap():
        ub = bounds[3]
    else:
        ub = search.upper_bounds(csr, prob, tau, alive, cap())
        if fast:
            problem.__dict__["_upper_bounds"] = (search, key, cap(), ub)
    trail = problem.__dict__.get("_trail") if fast else None
    trail = _Trail(trail[3] if trail is not None and trail[0] is search and trail[1] == key and trail[2] is ub
                   else None)
    version = np.zeros(seeds.size, np.int64)
    at_centre = np.full(seeds.size, -np.inf)  # score at the current centre, as last computed
    tier = np.zeros(seeds.size, np.int8)
    score_of = np.full(seeds.size, -np.inf)
    T_of = np.full(seeds.size, np.nan)
    centre = np.zeros((seeds.size, 3))
    # fast: candidates that can claim nothing any more (BeamSearch.claimable): every later
    # search or re-score of theirs gives nothing, so they are left out of all of them
    dead = np.zeros(seeds.size, bool)
    heap = [(-s, int(k), 0, 0) for k, s in enumerate(ub) if np.isfinite(s)]
    heapq.heapify(heap)

    def push(ks, priority, level):
        version[ks] += 1
        tier[ks] = level
        for k, sk in zip(ks, priority):
            if np.isfinite(sk):
                heapq.heappush(heap, (-sk, int(k), int(version[k]), level))

    def bury(ks, s):
        """fast: mark dead those of ``ks`` that scored nothing (``s``) and can claim nothing;
        their heap entry goes (as the re-score of a time above the time left would drop it)."""
        if not fast:
            return
        ks = ks[~np.isfinite(s)]
        if ks.size:
            got = trail.recall("c", ks, cap())
            ok = search.claimable(csr, tau, alive, cap(), ks) if got is None else got[1]
            trail.note("c", ks, cap(), 0.0, ok)
            gone = ks[~ok]
            dead[gone] = True
            version[gone] += 1

    def search_full(ks):
        ks = np.unique(np.asarray(ks, dtype=np.intp))
        # fast: the last centre is tried too, so a search never scores below it
        also = np.where((tier[ks] > 0)[:, None], centre[ks], np.nan) if fast else None
        got = trail.recall("s", ks, cap()) if fast else None
        if got is None:
            most = []
            s, T, c = search.evaluate(seeds[ks], [neighbours(k) for k in ks], vec, prob, tau, alive, cap(),
                                      also=also, longest=most)
            got = (most[0], (s, T, c))
        else:
            s, T, c = got[1]
        if fast:
            trail.note("s", ks, cap(), *got)
        score_of[ks], T_of[ks], centre[ks], at_centre[ks] = s, T, c, s
        push(ks, s, 2)
        bury(ks, s)

    def estimate(ks, keep_old):
        """Re-score at the old centres; the old score stays the priority if it is higher."""
        ks = np.unique(np.asarray(ks, dtype=np.intp))
        ks = ks[~dead[ks]]
        if ks.size == 0:
            return
        if fast:
            got = trail.recall("r", ks, cap())
            if got is None:
                s, T = search.rescore_csr(centre[ks], ks, csr, vec, prob, tau, alive, cap())
                t = T[np.isfinite(T)]
                got = (float(t.max()) if t.size else 0.0, (s, T))
            s, T = got[1]
            trail.note("r", ks, cap(), *got)
        else:
            s, T = search.rescore(centre[ks], [neighbours(k) for k in ks], vec, prob, tau, alive, cap())
        T_of[ks], at_centre[ks] = T, s
        if fast:
            # a full search's best that still scores as much is still the best (scores only fall)
            exact = (tier[ks] == 2) & (s >= score_of[ks])
            push(ks[exact], score_of[ks[exact]], 2)
            ks, s = ks[~exact], s[~exact]
        push(ks, np.maximum(s, score_of[ks]) if keep_old else s, 1)
        bury(ks, s)

    def estimate_touched(ks, claimed):
        """:func:`estimate` (keep_old) of ``ks``, re-scoring only those with a claimed galaxy
        inside the cut of their centre or a time above the time left: for the others the
        score at the centre is unchanged, so the last one is reused."""
        ks = np.unique(np.asarray(ks, dtype=np.intp))
        ks = ks[~dead[ks]]
        if ks.size == 0:
            return
        cos_cut = np.cos(min(np.pi, search.cut_arcmin * (1 + 1e-6) * np.pi / (180 * 60)))
        claimed = np.asarray(claimed, dtype=np.intp)
        if ks.size * claimed.size > 1 << 22:  # many claimed (a booking made galaxies unreachable): a tree
            # dot >= cos_cut - 1e-12  <=>  chord <= sqrt(2 - 2 cos_cut + 2e-12)
            bound = np.sqrt(2.0 - 2.0 * cos_cut + 2e-12) * (1 + 1e-12)
            d, _ = cKDTree(vec[claimed]).query(centre[ks], distance_upper_bound=bound)
            hit = np.isfinite(d)
        else:
            hit = np.zeros(ks.size, bool)
            for start in range(0, ks.size, 4096):
                part = slice(start, start + 4096)
                hit[part] = (centre[ks[part]] @ vec[claimed].T >= cos_cut - 1e-12).any(axis=1)
        hit |= T_of[ks] > cap()  # the time left now cuts their claim: re-score those too
        estimate(ks[hit], keep_old=True)
        rest = ks[~hit]
        exact = (tier[rest] == 2) & (at_centre[rest] >= score_of[rest])
        push(rest[exact], score_of[rest[exact]], 2)  # nothing inside their cut changed
        rest = rest[~exact]
        push(rest, np.maximum(at_centre[rest], score_of[rest]), 1)

    chosen = []
    batch = 64
    while heap and remaining >= search.tmin:
        _, k, ver, level = heap[0]
        if ver != version[k]:
            heapq.heappop(heap)
            continue
        if level < 2:
            # Search the stale entries at the top. fast: only those whose bound beats the best
            # score already reachable (``floor``, a popped candidate's score at its centre, which
            # its search cannot go below); the others may never need a search.
            todo, floor = [], -np.inf
            while heap and len(todo) < batch:
                negp, k, ver, level = heap[0]
                if ver != version[k]:
                    heapq.heappop(heap)
                elif level == 2 or (fast and todo and -negp < floor):
                    break
                else:
                    heapq.heappop(heap)
                    todo.append(k)
                    if level == 1:
                        floor = max(floor, at_centre[k])
            search_full(todo)
            continue
        heapq.heappop(heap)
        placed = _fit_window(search, problem, centre[k].copy(), neighbours(k), vec, prob, tau, alive, cap(), book=book)
        if fast:  # a pick is made afresh and checked: the steps after it are taken over only if it is the same
            check = (k, None) if placed is None else (k, placed.exposure_s, placed.members.copy(),
                                                      bool(placed.exposure_s > remaining + 1e-9))
            trail.recall("p", check)
            trail.note("p", check, None, 0.0, None)
        if placed is None or placed.members.size == 0:  # nothing left to claim here (or in its window)
            version[k] += 1
            continue
        if placed.exposure_s > remaining + 1e-9:
            estimate([k], keep_old=False)
            continue
        placed.seed = int(problem.index[seeds[k]])
        chosen.append(placed)
        gone = _booked(book, problem, placed, alive, need)  # its galaxies, and any its booking made unreachable
        alive[gone] = False
        remaining -= placed.exposure_s
        # Candidates that shared galaxies with the chosen beam (and the chosen seed itself)
        # are estimated again: removals mostly lower a score, and the estimate keeps the old
        # one unless the re-score at the old centre is higher (a slow galaxy went). Those
        # that no longer fit in the time left take the re-score with the time left as cap.
        touched = np.unique(np.concatenate(
            [gal_seeds[gal_ptr[g]:gal_ptr[g + 1]] for g in gone] + [[k]]))
        if fast:
            estimate_touched(touched[(tier[touched] > 0) | (touched == k)], gone)
        else:
            estimate(touched[(tier[touched] > 0) | (touched == k)], keep_old=True)
        too_long = np.flatnonzero((tier > 0) & (T_of > remaining) & ~dead)
        if remaining >= search.tmin:
            estimate(too_long, keep_old=False)
    if fast:
        problem.__dict__["_trail"] = (search, key, ub, trail.steps)
    return chosen


def plan_ranked(problem, search: BeamSearch, budget_s, *, exposure="slowest"):
    """Galaxy-ranked baseline: beams centred on galaxies in decreasing probability.

    Each beam claims the not-yet-claimed galaxies inside the cut radius that it
    reaches within its time. With ``exposure="slowest"`` (the issue's definition,
    method ``ranked``) the time is that of the slowest galaxy reachable within
    the cap; a beam that does not fit in the time left claims only what the time
    left reaches, provided its own galaxy is among them, else it is skipped.
    With ``exposure="central"`` each beam gets its central galaxy's on-axis time
    (the paper's "integration time not optimised" read literally).
    """
    if exposure not in ("slowest", "central"):
        raise ValueError(f"exposure must be 'slowest' or 'central', got {exposure!r}")
    n = len(problem)
    if n == 0:
        return []
    search = dataclasses.replace(search, claim="all")
    vec, prob = problem.vec, problem.prob
    tau = _tau(problem, search)
    alive = prob > 0
    tree = cKDTree(vec)
    radius = chord_of_arcmin(search.cut_arcmin)
    remaining = float(budget_s)
    book, need = _book(problem), np.maximum(tau, search.tmin)
    chosen = []
    for g in np.argsort(-prob, kind="stable"):
        if remaining < search.tmin:
            break
        if not alive[g]:
            continue
        own = max(search.tmin, float(whole_seconds(tau[g])))
        cap = min(search.cap, remaining)
        if own > cap:
            continue
        if exposure == "central":
            cap = own
        nb = np.asarray(tree.query_ball_point(vec[g], radius), dtype=np.intp)
        placed = _fit_window(search, problem, vec[g], nb, vec, prob, tau, alive, cap, book=book)
        if placed is None or g not in placed.members:
            continue
        placed.seed = int(problem.index[g])
        chosen.append(placed)
        alive[_booked(book, problem, placed, alive, need)] = False
        remaining -= placed.exposure_s
    return chosen
