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


GRID_SPACING = 0.35
"""Side of the HEALPix pixels whose centres are the grid planner's candidate beam centres,
over the cut radius (the pixel side is just below it)."""

GRID_SLACK = 0.5
"""A grid centre's score times (1 + this) is its priority until it is refined (a guess of
what the refinement can add): the larger, the more centres are refined before each pick."""

GRID_REFINE_LEVELS = 9
"""Least number of step halvings of the grid planner's pattern search (from half a pixel)."""

GRID_GALAXY_CENTRES = True
"""The galaxies' positions are candidate centres too."""

GRID_MAX_PAIRS = 200
"""The grid planner gives way to the seed search above this many galaxies per candidate
centre on average (S240422ed with 1e5 galaxies and MeerKAT's beam: ~600)."""

GRID_MIN_GALAXIES = None
"""With the speed-ups on, problems of at least this many galaxies use the grid planner
(if the shift radius is at least the cut radius); smaller ones the seed search. ``None``
(the default): never. On the real benchmark cases (fixed start, 7.5 h) the grid planner
covered less than the seed search (dense GW170817 + 1e4, VLA S: 0.9503 against 0.9996;
S190425z + 1e5, MeerKAT L: 0.2206 against 0.2306) and was slower on S190425z + 1e5,
VLA S (19 s and 900 MB against 4.8 s and 300 MB), so it is opt-in until it is as good."""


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


def _fit_window(search, problem, centre, nb, vec, prob, tau, alive, cap, tries=4):
    """``search.members`` with the cap lowered until the beam fits the windows of its galaxies."""
    placed = search.members(centre, nb, vec, prob, tau, alive, cap)
    if problem.window_s is None:
        return placed
    for _ in range(tries):
        if placed.members.size == 0:
            return placed
        win = float(np.min(problem.window_s[placed.members]))
        if placed.exposure_s <= win + 1e-9:
            return placed
        if win < search.tmin:
            return None
        cap = min(cap, win)
        placed = search.members(centre, nb, vec, prob, tau, alive, cap)
    return None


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
        unchanged), reuse the seeds and neighbourhoods of an earlier call on the same
        problem, and seed pixels of :data:`SEED_SPACING` x the cut radius. ``False``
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
    if fast and GRID_MIN_GALAXIES is not None and n >= GRID_MIN_GALAXIES and search.shift_arcmin >= search.cut_arcmin:
        beams = _plan_grid(problem, search, budget_s)
        if beams is not None:
            return beams
    vec, prob = problem.vec, problem.prob
    tau = _tau(problem, search)
    alive = prob > 0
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
    version = np.zeros(seeds.size, np.int64)
    at_centre = np.full(seeds.size, -np.inf)  # score at the current centre, as last computed
    tier = np.zeros(seeds.size, np.int8)
    score_of = np.full(seeds.size, -np.inf)
    T_of = np.full(seeds.size, np.nan)
    centre = np.zeros((seeds.size, 3))
    heap = [(-s, int(k), 0, 0) for k, s in enumerate(ub) if np.isfinite(s)]
    heapq.heapify(heap)

    def push(ks, priority, level):
        version[ks] += 1
        tier[ks] = level
        for k, sk in zip(ks, priority):
            if np.isfinite(sk):
                heapq.heappush(heap, (-sk, int(k), int(version[k]), level))

    def search_full(ks):
        ks = np.unique(np.asarray(ks, dtype=np.intp))
        # fast: the last centre is tried too, so a search never scores below it
        also = np.where((tier[ks] > 0)[:, None], centre[ks], np.nan) if fast else None
        s, T, c = search.evaluate(seeds[ks], [neighbours(k) for k in ks], vec, prob, tau, alive, cap(), also=also)
        score_of[ks], T_of[ks], centre[ks], at_centre[ks] = s, T, c, s
        push(ks, s, 2)

    def estimate(ks, keep_old):
        """Re-score at the old centres; the old score stays the priority if it is higher."""
        ks = np.unique(np.asarray(ks, dtype=np.intp))
        if ks.size == 0:
            return
        if fast:
            s, T = search.rescore_csr(centre[ks], ks, csr, vec, prob, tau, alive, cap())
        else:
            s, T = search.rescore(centre[ks], [neighbours(k) for k in ks], vec, prob, tau, alive, cap())
        T_of[ks], at_centre[ks] = T, s
        if fast:
            # a full search's best that still scores as much is still the best (scores only fall)
            exact = (tier[ks] == 2) & (s >= score_of[ks])
            push(ks[exact], score_of[ks[exact]], 2)
            ks, s = ks[~exact], s[~exact]
        push(ks, np.maximum(s, score_of[ks]) if keep_old else s, 1)

    def estimate_touched(ks, claimed):
        """:func:`estimate` (keep_old) of ``ks``, re-scoring only those with a claimed galaxy
        inside the cut of their centre or a time above the time left: for the others the
        score at the centre is unchanged, so the last one is reused."""
        ks = np.unique(np.asarray(ks, dtype=np.intp))
        if ks.size == 0:
            return
        cos_cut = np.cos(min(np.pi, search.cut_arcmin * (1 + 1e-6) * np.pi / (180 * 60)))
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
        placed = _fit_window(search, problem, centre[k].copy(), neighbours(k), vec, prob, tau, alive, cap())
        if placed is None or placed.members.size == 0:  # nothing left to claim here (or in its window)
            version[k] += 1
            continue
        if placed.exposure_s > remaining + 1e-9:
            estimate([k], keep_old=False)
            continue
        placed.seed = int(problem.index[seeds[k]])
        chosen.append(placed)
        alive[placed.members] = False
        remaining -= placed.exposure_s
        # Candidates that shared galaxies with the chosen beam (and the chosen seed itself)
        # are estimated again: removals mostly lower a score, and the estimate keeps the old
        # one unless the re-score at the old centre is higher (a slow galaxy went). Those
        # that no longer fit in the time left take the re-score with the time left as cap.
        touched = np.unique(np.concatenate(
            [gal_seeds[gal_ptr[g]:gal_ptr[g + 1]] for g in placed.members] + [[k]]))
        if fast:
            estimate_touched(touched[(tier[touched] > 0) | (touched == k)], placed.members)
        else:
            estimate(touched[(tier[touched] > 0) | (touched == k)], keep_old=True)
        too_long = np.flatnonzero((tier > 0) & (T_of > remaining))
        if remaining >= search.tmin:
            estimate(too_long, keep_old=False)
    return chosen


def _grid_centres(vec, search):
    """Candidate centres: HEALPix pixel centres (side <= :data:`GRID_SPACING` x the cut radius)
    within the cut radius of a galaxy, and the galaxies themselves. Returns unit vectors (C, 3)."""
    import astropy.units as u
    import astropy_healpix as ah

    side = GRID_SPACING * max(search.cut_arcmin, 1e-3)
    nside = 2 ** int(np.clip(np.ceil(np.log2(58.6 * 60 / side)), 0, 29))
    lon = np.arctan2(vec[:, 1], vec[:, 0])
    lat = np.arcsin(np.clip(vec[:, 2], -1, 1))
    pix = np.unique(ah.lonlat_to_healpix(lon * u.rad, lat * u.rad, nside, order="nested"))
    # grow by rings of neighbours until every pixel centre within the cut of a galaxy is in
    rings = int(np.ceil(search.cut_arcmin / (58.6 * 60 / nside) * 1.2)) + 1
    seen = np.zeros(12 * nside**2, bool) if nside <= 1024 else None
    if seen is not None:
        seen[pix] = True
    front = pix
    for _ in range(rings):
        with np.errstate(invalid="ignore"):
            nb = ah.neighbours(front, nside, order="nested").ravel()
        nb = nb[nb >= 0]
        if seen is not None:
            front = np.unique(nb[~seen[nb]])
            seen[front] = True
        else:
            nb = np.unique(nb)
            pos = np.minimum(np.searchsorted(pix, nb), pix.size - 1)
            front = nb[pix[pos] != nb]
            pix = np.union1d(pix, front)
        if front.size == 0:
            break
    if seen is not None:
        pix = np.flatnonzero(seen)
    plon, plat = ah.healpix_to_lonlat(pix, nside, order="nested")
    cv = np.stack([np.cos(plat.value) * np.cos(plon.value), np.cos(plat.value) * np.sin(plon.value),
                   np.sin(plat.value)], axis=1)
    return (np.concatenate([cv, vec]) if GRID_GALAXY_CENTRES else cv), side


class _CentreScores:
    """Fixed candidate centres and their galaxies inside the cut, scored in flat arrays.

    Each pair's response, time and weight are computed once; pairs are sorted by
    (centre, time), so a score with the galaxies left and a cap is a masked cumulative
    sum per centre. Scores at a fixed centre only fall as galaxies go and the cap
    shrinks, which is what the lazy greedy of :func:`_plan_grid` relies on.
    """

    def __init__(self, search, centres, vec, prob, tau, tmax):
        radius = chord_of_arcmin(search.cut_arcmin * (1 + 1e-9))
        self.tree = cKDTree(centres)
        pairs = self.tree.sparse_distance_matrix(cKDTree(vec), radius, output_type="ndarray")
        i, j = pairs["i"].astype(np.int64), pairs["j"].astype(np.intp)
        chord = pairs["v"]
        theta = 2 * np.arcsin(np.clip(chord / 2, 0, 1)) / (np.pi / (180 * 60))
        ok = theta <= search.cut_arcmin
        resp = np.where(ok, search.beam.response_arcmin(np.minimum(theta, search.cut_arcmin)), 0.0)
        with np.errstate(divide="ignore"):
            t = whole_seconds(tau[j] / resp**2)
        keep = ok & (resp > 0) & (t <= tmax) & (prob[j] > 0)
        i, j, resp, t = i[keep], j[keep], resp[keep], t[keep]
        order = np.argsort(i * (int(t.max(initial=0)) + 1) + t.astype(np.int64))
        # int32 indices and float32 times (whole seconds, exact below 2**24 s) keep the pairs small
        self.centre_of, self.gal = i[order].astype(np.int32), j[order].astype(np.int32)
        self.t = t[order].astype(np.float32)
        resp = resp[order]
        self.pw = prob[self.gal] * (resp if search.objective != "rate-unweighted" else 1.0)
        self.ptr = np.searchsorted(self.centre_of, np.arange(len(centres) + 1))
        self.search, self.tmax, self.radius = search, tmax, radius

    def centres_of(self, points):
        """Centres whose cut holds any of the unit vectors ``points`` (P, 3)."""
        hits = self.tree.query_ball_point(points, self.radius, return_sorted=False)
        return np.unique(np.concatenate([np.asarray(h, dtype=np.intp) for h in hits] + [np.zeros(0, np.intp)]))

    def bounds(self):
        """Scores that no later score at a centre exceeds: all its galaxies at :math:`T_\\mathrm{min}`."""
        P = np.bincount(self.centre_of, weights=self.pw, minlength=self.ptr.size - 1)
        return np.where(P > 0, self.search._objective(P, np.full(P.size, self.search.tmin)), -np.inf)

    def score(self, cs, alive, cap):
        """Scores and times (B,) of centres ``cs`` with the galaxies ``alive`` and time cap ``cap``."""
        search = self.search
        cs = np.asarray(cs, dtype=np.intp)
        B = cs.size
        score, T = np.full(B, -np.inf), np.full(B, np.inf)
        counts = self.ptr[cs + 1] - self.ptr[cs]
        if B == 0 or counts.sum() == 0:
            return score, T
        owner = np.repeat(np.arange(B), counts)
        pos = np.repeat(self.ptr[cs] - np.cumsum(counts) + counts, counts) + np.arange(counts.sum())
        keep = alive[self.gal[pos]] & (self.t[pos] <= cap)
        owner, pos = owner[keep], pos[keep]
        if owner.size == 0:
            return score, T
        t, pw = self.t[pos], self.pw[pos]
        starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
        who = owner[starts]
        if search.claim == "all":
            tmax = np.maximum.reduceat(t, starts)
            T[who] = np.maximum(search.tmin, tmax)
            score[who] = search._objective(np.add.reduceat(pw, starts), T[who])
            return score, T
        csum = np.cumsum(pw)
        before = np.repeat(np.r_[0.0, csum[starts[1:] - 1]], np.diff(np.r_[starts, owner.size]))
        s = search._objective(csum - before, np.maximum(search.tmin, t))
        best = np.maximum.reduceat(s, starts)
        score[who] = best
        at = np.flatnonzero(s == np.repeat(best, np.diff(np.r_[starts, owner.size])))
        first = np.r_[True, owner[at[1:]] != owner[at[:-1]]]  # the first (fastest) of equal scores
        T[owner[at[first]]] = np.maximum(search.tmin, t[at[first]])
        return score, T


def _refine(search, centres, step, tree, vec, prob, tau, alive, cap, levels):
    """Pattern search (8 directions, step halving from ``step / 2``) from each of ``centres``
    (B, 3), with exact scores. Returns the centres, scores and times reached."""
    from .placement import _tangent_basis

    B = len(centres)
    lists = tree.query_ball_point(centres, chord_of_arcmin(search.cut_arcmin + 2 * step), return_sorted=False)
    live = [np.asarray(x, dtype=np.intp) for x in lists]
    live = [x[alive[x]] for x in live]
    n = max(1, max(x.size for x in live))
    nb = np.zeros((B, n), dtype=np.intp)
    ok = np.zeros((B, n), dtype=bool)
    for i, x in enumerate(live):
        nb[i, :x.size] = x
        ok[i, :x.size] = True
    caps = np.full(B, cap)
    east, north = _tangent_basis(centres)
    ang = np.arange(8) * np.pi / 4
    d = np.cos(ang)[None, :, None] * east[:, None, :] + np.sin(ang)[None, :, None] * north[:, None, :]
    s, T, _ = search._score(centres[:, None, :], nb, ok, caps, vec, prob, tau)
    best, T_best, centre = s[:, 0], T[:, 0], centres.copy()
    rows = np.arange(B)
    h = 0.5 * step * np.pi / (180 * 60)
    for _ in range(levels):
        trial = centre[:, None, :] + h * d
        trial /= np.linalg.norm(trial, axis=2, keepdims=True)
        s, T, _ = search._score(trial, nb, ok, caps, vec, prob, tau)
        j = np.argmax(s, axis=1)
        better = s[rows, j] > best
        best = np.where(better, s[rows, j], best)
        T_best = np.where(better, T[rows, j], T_best)
        centre = np.where(better[:, None], trial[rows, j], centre)
        h *= 0.5
    return centre, best, T_best


def _plan_grid(problem, search, budget_s):
    """Lazy greedy over fixed candidate centres (:func:`_grid_centres`), the chosen centre
    refined by a pattern search before it is taken.

    A candidate's score at its centre can only fall as galaxies are claimed and the time
    left shrinks, so a max-heap of possibly stale scores is exact: only a stale entry that
    reaches the top is re-scored (in batches), and a current one at the top is the best.
    The pairs, centres and first scores are kept on ``problem`` for the re-plan rounds.
    Returns None (use the seed search) when the centres hold too many galaxies each.
    """
    vec, prob = problem.vec, problem.prob
    tau = _tau(problem, search)
    alive = prob > 0
    remaining = float(budget_s)
    cap = lambda: min(search.cap, remaining)  # noqa: E731
    key = (search.cut_arcmin, search.objective, search.claim, id(search.beam), search.tmin)
    cached = problem.__dict__.get("_grid")
    if cached is not None and cached[0] == key and cached[1] >= cap() and np.array_equal(cached[2], tau):
        _, _, _, centres, side, table, tree, s0, T0 = cached
        score_of, T_of = s0.copy(), T0.copy()
    else:
        centres, side = _grid_centres(vec, search)
        tree = cKDTree(vec)
        pairs = cKDTree(centres).count_neighbors(tree, chord_of_arcmin(search.cut_arcmin))
        if pairs > GRID_MAX_PAIRS * len(centres):
            return None  # hundreds of galaxies per beam: the seed search is faster
        table = _CentreScores(search, centres, vec, prob, tau, cap())
        score_of, T_of = table.bounds(), np.full(len(centres), np.inf)  # bounds: stale until scored
        problem.__dict__["_grid"] = (key, cap(), tau, centres, side, table, tree, score_of.copy(), T_of.copy())
    version = np.zeros(len(centres), np.int64)
    stale = np.ones(len(centres), bool)  # the first scores are bounds (or a run with more time)
    heap = [(-s, int(c), 0) for c, s in enumerate(score_of.tolist()) if s > -np.inf]
    heapq.heapify(heap)
    refined = np.zeros(len(centres), bool)  # score_of/T_of are those at ``moved``
    moved = np.zeros((len(centres), 3))
    levels = max(search.refine_levels, GRID_REFINE_LEVELS)
    chosen = []
    batch, refine_batch = 256, 16
    while heap and remaining >= search.tmin:
        negs, c, ver = heap[0]
        if ver != version[c]:
            heapq.heappop(heap)
            continue
        if stale[c] or T_of[c] > cap():
            todo = []
            while heap and len(todo) < batch:
                negs, c, ver = heap[0]
                if ver != version[c]:
                    heapq.heappop(heap)
                elif stale[c] or T_of[c] > cap():
                    heapq.heappop(heap)
                    todo.append(c)
                else:
                    break
            todo = np.asarray(todo, dtype=np.intp)
            s, T = table.score(todo, alive, cap())
            score_of[todo], T_of[todo], stale[todo], refined[todo] = s, T, False, False
            version[todo] += 1
            for ck, sk in zip(todo.tolist(), (s * (1 + GRID_SLACK)).tolist()):
                if sk > -np.inf:
                    heapq.heappush(heap, (-sk, ck, int(version[ck])))
            continue
        if not refined[c]:  # current grid scores at the top: refine them, and back in the queue
            todo = []
            while heap and len(todo) < refine_batch:
                negs, c, ver = heap[0]
                if ver != version[c]:
                    heapq.heappop(heap)
                elif stale[c] or T_of[c] > cap() or refined[c]:
                    break
                else:
                    heapq.heappop(heap)
                    todo.append(c)
            todo = np.asarray(todo, dtype=np.intp)
            at, s, T = _refine(search, centres[todo], side, tree, vec, prob, tau, alive, cap(), levels)
            refined[todo], moved[todo], score_of[todo], T_of[todo] = True, at, s, T
            version[todo] += 1
            for ck, sk in zip(todo.tolist(), s.tolist()):
                if sk > -np.inf:
                    heapq.heappush(heap, (-sk, ck, int(version[ck])))
            continue
        heapq.heappop(heap)
        version[c] += 1
        at = moved[c]
        nb = np.asarray(tree.query_ball_point(at, chord_of_arcmin(search.cut_arcmin * (1 + 1e-9))), dtype=np.intp)
        placed = _fit_window(search, problem, at, nb, vec, prob, tau, alive, cap())
        if placed is None or placed.members.size == 0 or placed.exposure_s > remaining + 1e-9:
            continue  # this centre cannot be observed in its galaxies' windows: dropped
        if placed.score < score_of[c] * (1 - 1e-9) and placed.exposure_s == T_of[c]:
            # a galaxy claimed since went out of the refined beam: queue it with what it scores now
            score_of[c] = placed.score
            heapq.heappush(heap, (-placed.score, c, int(version[c])))
            continue
        m = placed.members
        placed.seed = int(problem.index[m[np.argmax(prob[m] * placed.response)]])
        chosen.append(placed)
        alive[m] = False
        remaining -= placed.exposure_s
        touched = table.centres_of(vec[m])
        stale[touched], refined[touched] = True, False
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
        placed = _fit_window(search, problem, vec[g], nb, vec, prob, tau, alive, cap)
        if placed is None or g not in placed.members:
            continue
        placed.seed = int(problem.index[g])
        chosen.append(placed)
        alive[placed.members] = False
        remaining -= placed.exposure_s
    return chosen
