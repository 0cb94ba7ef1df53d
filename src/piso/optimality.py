"""How far the greedy selection is from the best selection of the same candidate beams.

The PISO greedy (:func:`piso.planner.plan_piso`) picks beams one at a time. To
put a number on what that costs, this module states the *selection* problem on a
fixed set of candidate beams and solves it exactly as a mixed-integer linear
programme (HiGHS through :func:`scipy.optimize.milp`):

.. math::

    \\max \\sum_g p_g y_g \\quad\\text{s.t.}\\quad
    y_g \\le \\sum_{b \\ni g} x_b,\\quad
    \\sum_b T_b x_b \\le T_\\mathrm{budget},\\quad
    x_b \\in \\{0, 1\\},\\ 0 \\le y_g \\le 1,

so each galaxy counts once however many chosen beams hold it.

**Model.** Each candidate is a *fixed* pair (claim set, time): a beam placed at
its centre claims the galaxies it reaches within the time cap and takes the time
of the slowest of them (:meth:`piso.placement.BeamSearch.members`). In the
greedy, a beam's claim set and time depend on what earlier beams took (a beam
next to an earlier one claims less and may be shorter); the programme does not
model that: a candidate keeps the claim set and time it has on the full galaxy
set, and overlaps are only counted once. The candidates are (i) for every seed of
the greedy, its best centre on the full galaxy set (the greedy's own first
search, :meth:`~piso.placement.BeamSearch.evaluate`), and (ii) the beams the
greedy chose, with the claim sets and times they had when chosen, so the greedy
plan is itself a feasible solution and ``greedy / optimum <= 1``.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Candidate", "CoverageOptimum", "candidate_beams", "solve_coverage"]


@dataclass
class Candidate:
    """A beam as the selection problem sees it: the galaxies it claims and its time."""

    members: np.ndarray
    """Indices of the claimed galaxies (into the problem's arrays)."""
    time_s: float
    """Time on source."""
    centre: np.ndarray | None = None
    """Unit vector of the centre (for information)."""
    source: str = "seed"
    """``seed`` (best centre of a seed on the full galaxy set) or ``greedy`` (a chosen beam)."""


@dataclass
class CoverageOptimum:
    """Result of :func:`solve_coverage`."""

    value: float
    """Probability of the best selection found."""
    bound: float
    """Upper bound on the optimum (equals ``value`` when proven optimal)."""
    optimal: bool
    """True when HiGHS proved optimality (within ``mip_rel_gap``)."""
    chosen: np.ndarray
    """Indices of the chosen candidates."""
    time_used_s: float
    wall_s: float
    status: str = ""
    n_candidates: int = 0
    n_galaxies: int = 0
    extra: dict = field(default_factory=dict)


def candidate_beams(problem, search, budget_s, chosen=None):
    """The candidates of the selection problem (see the module docstring).

    Parameters
    ----------
    problem : piso.planner.Problem
    search : piso.placement.BeamSearch
    budget_s : float
        The time budget (caps each beam's time like the greedy's first search).
    chosen : list of piso.placement.PlacedBeam, optional
        The greedy's beams, added as candidates with the claim sets they had.

    Returns
    -------
    list of Candidate
    """
    from .planner import _neighbourhoods, _seeds, _tau

    out = []
    if len(problem) == 0:
        return out
    vec, prob = problem.vec, problem.prob
    tau = _tau(problem, search)
    alive = prob > 0
    cap = min(search.cap, float(budget_s))
    seeds = _seeds(problem, search)
    indptr, indices, _ = _neighbourhoods(search, vec[seeds], vec)
    nbs = [indices[indptr[k]:indptr[k + 1]] for k in range(seeds.size)]
    score, T, centres = search.evaluate(seeds, nbs, vec, prob, tau, alive, cap)
    for k in np.flatnonzero(np.isfinite(score)):
        placed = search.members(centres[k], nbs[k], vec, prob, tau, alive, cap)
        if placed.members.size and placed.exposure_s <= budget_s:
            out.append(Candidate(np.asarray(placed.members, dtype=np.intp), float(placed.exposure_s),
                                 centres[k].copy(), "seed"))
    for b in chosen or []:
        out.append(Candidate(np.asarray(b.members, dtype=np.intp), float(b.exposure_s),
                             np.asarray(b.centre).copy(), "greedy"))
    return out


def solve_coverage(prob, candidates, budget_s, *, time_limit=60.0, mip_rel_gap=1e-4, warm=None):
    """Best selection of ``candidates`` within ``budget_s`` (maximum coverage with a knapsack).

    Parameters
    ----------
    prob : array (N,)
        Probability of each galaxy.
    candidates : list of Candidate
    budget_s : float
    time_limit : float
        HiGHS time limit (s); when reached, the best solution found and the best bound are returned.
    mip_rel_gap : float
        Relative gap at which HiGHS stops (1e-4: the optimum to 0.01 %).
    warm : array of int, optional
        Indices of a known feasible selection (e.g. the greedy's beams): its value is
        a lower bound on the answer even if HiGHS finds nothing better in time.

    Returns
    -------
    CoverageOptimum
    """
    from scipy.optimize import Bounds, LinearConstraint, milp
    from scipy.sparse import csr_matrix, hstack, identity, vstack

    t0 = _time.perf_counter()
    prob = np.asarray(prob, float)
    B = len(candidates)
    if B == 0:
        return CoverageOptimum(0.0, 0.0, True, np.zeros(0, np.intp), 0.0, 0.0, "no candidates")
    rows = np.concatenate([c.members for c in candidates]).astype(np.intp)
    cols = np.repeat(np.arange(B), [c.members.size for c in candidates])
    gal, rows = np.unique(rows, return_inverse=True)  # only galaxies some candidate holds
    G = gal.size
    T = np.array([c.time_s for c in candidates], float)
    member = csr_matrix((np.ones(rows.size), (rows, cols)), shape=(G, B))
    member.data[:] = 1.0  # a galaxy listed twice in a candidate counts once
    A = vstack([hstack([-member, identity(G, format="csr")]),
                hstack([csr_matrix(T[None, :]), csr_matrix((1, G))])]).tocsr()
    upper = np.concatenate([np.zeros(G), [float(budget_s)]])
    cons = LinearConstraint(A, -np.inf, upper)
    c = np.concatenate([np.zeros(B), -prob[gal]])
    integrality = np.concatenate([np.ones(B), np.zeros(G)])
    res = milp(c, constraints=cons, integrality=integrality, bounds=Bounds(0, 1),
               options={"time_limit": float(time_limit), "mip_rel_gap": float(mip_rel_gap),
                        "disp": False})
    status = {0: "optimal", 1: "time or iteration limit", 2: "infeasible", 3: "unbounded",
              4: "other"}.get(res.status, str(res.status))
    chosen = np.zeros(0, np.intp)
    value = 0.0
    if res.x is not None:
        chosen = np.flatnonzero(res.x[:B] > 0.5)
        value = _value(prob, candidates, chosen)
    if warm is not None:
        w = np.asarray(warm, dtype=np.intp)
        wv = _value(prob, candidates, w)
        if wv > value:
            value, chosen = wv, w
    bound = getattr(res, "mip_dual_bound", None)
    bound = -float(bound) if bound is not None and np.isfinite(bound) else np.inf
    optimal = res.status == 0
    if optimal:
        bound = max(value, min(bound, value * (1 + mip_rel_gap))) if np.isfinite(bound) else value
    return CoverageOptimum(value=value, bound=max(bound, value), optimal=optimal, chosen=chosen,
                           time_used_s=float(T[chosen].sum()), wall_s=_time.perf_counter() - t0,
                           status=status, n_candidates=B, n_galaxies=G)


def _value(prob, candidates, chosen):
    if len(chosen) == 0:
        return 0.0
    g = np.unique(np.concatenate([candidates[k].members for k in chosen]))
    return float(prob[g].sum())
