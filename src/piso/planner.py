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

from .placement import BeamSearch, chord_of_arcmin, radec_to_vec

__all__ = ["Problem", "plan_piso", "plan_ranked", "METHODS"]

METHODS = ("piso", "ranked")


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

    @classmethod
    def from_arrays(cls, ra_deg, dec_deg, prob, distance_mpc, index=None):
        prob = np.asarray(prob, float)
        index = np.arange(prob.size) if index is None else np.asarray(index)
        return cls(index=index, vec=radec_to_vec(ra_deg, dec_deg), prob=prob,
                   distance_mpc=np.asarray(distance_mpc, float))

    def __len__(self):
        return self.prob.size


def _neighbourhoods(search, seed_vec, vec):
    """CSR (indptr, indices, angle in arcmin) of galaxies within each seed's neighbourhood."""
    radius = chord_of_arcmin(search.neighbourhood_arcmin)
    pairs = cKDTree(seed_vec).sparse_distance_matrix(cKDTree(vec), radius, output_type="ndarray")
    order = np.lexsort((pairs["j"], pairs["i"]))
    i, j, chord = pairs["i"][order], pairs["j"][order], pairs["v"][order]
    indptr = np.searchsorted(i, np.arange(len(seed_vec) + 1))
    sep = 2 * np.rad2deg(np.arcsin(np.clip(chord / 2, 0, 1))) * 60
    return indptr, j.astype(np.intp), sep


def _seeds(problem, search):
    """One seed per small HEALPix pixel (side <= half the cut radius): its most probable galaxy."""
    import astropy_healpix as ah

    side = 0.5 * max(search.cut_arcmin, 1e-3)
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


def plan_piso(problem, search: BeamSearch, budget_s):
    """Greedy PISO selection.

    Parameters
    ----------
    problem : Problem
    search : BeamSearch
    budget_s : float
        Time on source available (the paper's :math:`T_\\mathrm{ToO}`), seconds.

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
    seeds = _seeds(problem, search)
    csr = _neighbourhoods(search, vec[seeds], vec)
    indptr, indices, _ = csr
    # reverse map: galaxy -> seeds whose neighbourhood holds it
    rows = np.repeat(np.arange(seeds.size), np.diff(indptr))
    by_gal = np.argsort(indices, kind="stable")
    gal_ptr = np.searchsorted(indices[by_gal], np.arange(n + 1))
    gal_seeds = rows[by_gal]

    def neighbours(k):
        return indices[indptr[k]:indptr[k + 1]]

    remaining = float(budget_s)
    cap = lambda: min(search.cap, remaining)  # noqa: E731
    ub = search.upper_bounds(csr, prob, tau, alive, cap())
    # heap of (-score, seed, version, tier): tier 0 = upper bound, 1 = quick search, 2 = full search
    version = np.zeros(seeds.size, np.int64)
    tier = np.zeros(seeds.size, np.int8)
    tier_T = np.full(seeds.size, np.nan)
    centre = np.zeros((seeds.size, 3))
    heap = [(-s, int(k), 0, 0) for k, s in enumerate(ub) if np.isfinite(s)]
    heapq.heapify(heap)

    def evaluate(ks, level):
        ks = np.unique(np.asarray(ks, dtype=np.intp))
        if ks.size == 0:
            return
        s, T, c = search.evaluate(seeds[ks], [neighbours(k) for k in ks], vec, prob, tau, alive,
                                  cap(), full=level == 2)
        version[ks] += 1
        tier[ks], tier_T[ks], centre[ks] = level, T, c
        for k, sk in zip(ks, s):
            if np.isfinite(sk):
                heapq.heappush(heap, (-sk, int(k), int(version[k]), level))
            else:
                tier[k] = 0

    def demote(ks):
        ks = np.unique(np.asarray(ks, dtype=np.intp))
        if ks.size == 0:
            return
        bound = search.upper_bounds(csr, prob, tau, alive, cap(), rows=ks)
        version[ks] += 1
        tier[ks] = 0
        for k, sk in zip(ks, bound):
            if np.isfinite(sk):
                heapq.heappush(heap, (-sk, int(k), int(version[k]), 0))

    chosen = []
    batch = 64
    while heap and remaining >= search.tmin:
        _, k, ver, level = heap[0]
        if ver != version[k]:
            heapq.heappop(heap)
            continue
        if level < 2:
            todo = {0: [], 1: []}
            while heap and len(todo[0]) + len(todo[1]) < batch:
                _, k, ver, level = heap[0]
                if ver != version[k]:
                    heapq.heappop(heap)
                    continue
                if level == 2:
                    break
                heapq.heappop(heap)
                todo[level].append(k)
            evaluate(todo[0] + todo[1], 2)
            continue
        heapq.heappop(heap)
        placed = search.members(centre[k].copy(), neighbours(k), vec, prob, tau, alive, cap())
        if placed.members.size == 0 or placed.exposure_s > remaining + 1e-9:
            demote([k])
            continue
        placed.seed = int(problem.index[seeds[k]])
        chosen.append(placed)
        alive[placed.members] = False
        remaining -= placed.exposure_s
        # What the removal touched falls back to its (recomputed) upper bound, and so does
        # the chosen seed if anything is left near it. A searched candidate that no longer
        # fits in the time left is re-scored at its centre with the time left as cap, a
        # quick-search score that a full search will improve on when it reaches the top.
        touched = np.unique(np.concatenate(
            [gal_seeds[gal_ptr[g]:gal_ptr[g + 1]] for g in placed.members] + [[k]]))
        touched = touched[(tier[touched] > 0) | (touched == k)]
        demote(touched)
        too_long = np.flatnonzero((tier > 0) & (tier_T > remaining))
        if too_long.size and remaining >= search.tmin:
            s, T = search.rescore(centre[too_long], [neighbours(j) for j in too_long],
                                  vec, prob, tau, alive, cap())
            version[too_long] += 1
            tier[too_long], tier_T[too_long] = 1, T
            for j, sj in zip(too_long, s):
                if np.isfinite(sj):
                    heapq.heappush(heap, (-sj, int(j), int(version[j]), 1))
                else:
                    tier[j] = 0
    return chosen


def plan_ranked(problem, search: BeamSearch, budget_s):
    """Galaxy-ranked baseline: beams centred on galaxies in decreasing probability.

    Each beam claims the not-yet-claimed galaxies inside the cut radius that it
    reaches within the cap, and takes the time of the slowest of them. A beam
    that does not fit in the time left claims only what the time left reaches,
    provided its own galaxy is among them; otherwise it is skipped.
    """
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
        cap = min(search.cap, remaining)
        if max(search.tmin, np.ceil(tau[g])) > cap:
            continue
        nb = np.asarray(tree.query_ball_point(vec[g], radius), dtype=np.intp)
        placed = search.members(vec[g], nb, vec, prob, tau, alive, cap)
        if g not in placed.members:
            continue
        placed.seed = int(problem.index[g])
        chosen.append(placed)
        alive[placed.members] = False
        remaining -= placed.exposure_s
    return chosen
