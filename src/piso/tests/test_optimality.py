"""Exact selection of candidate beams (piso.optimality): agrees with brute force."""

import itertools

import numpy as np
import pytest

from piso.optimality import Candidate, solve_coverage


def brute_force(prob, cands, budget):
    best, best_set = 0.0, ()
    for r in range(len(cands) + 1):
        for sub in itertools.combinations(range(len(cands)), r):
            if sum(cands[k].time_s for k in sub) > budget + 1e-9:
                continue
            g = set().union(*[set(cands[k].members.tolist()) for k in sub]) if sub else set()
            v = float(prob[list(g)].sum()) if g else 0.0
            if v > best + 1e-12:
                best, best_set = v, sub
    return best, best_set


@pytest.mark.parametrize("seed", range(12))
def test_milp_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    n_gal, n_cand = 15, int(rng.integers(3, 10))
    prob = rng.dirichlet(np.ones(n_gal))
    cands = [Candidate(rng.choice(n_gal, size=int(rng.integers(1, 5)), replace=False),
                       float(rng.integers(60, 600))) for _ in range(n_cand)]
    budget = float(rng.uniform(0.2, 0.7) * sum(c.time_s for c in cands))
    best, _ = brute_force(prob, cands, budget)
    res = solve_coverage(prob, cands, budget, mip_rel_gap=1e-9)
    assert res.optimal
    assert res.value == pytest.approx(best, rel=1e-9, abs=1e-12)
    assert res.time_used_s <= budget + 1e-9
    # the value reported is that of the chosen candidates, each galaxy once
    g = np.unique(np.concatenate([cands[k].members for k in res.chosen])) if res.chosen.size else []
    assert res.value == pytest.approx(float(prob[g].sum()) if len(g) else 0.0)
    assert res.bound >= res.value - 1e-12


def test_overlap_counted_once():
    prob = np.array([0.5, 0.3, 0.2])
    cands = [Candidate(np.array([0, 1]), 100.0), Candidate(np.array([0, 2]), 100.0),
             Candidate(np.array([1]), 60.0)]
    # two beams fit: {0,1} + {0,2} covers everything; counting 0 twice would prefer nothing else
    res = solve_coverage(prob, cands, 200.0)
    assert res.value == pytest.approx(1.0) and sorted(res.chosen.tolist()) == [0, 1]
    res = solve_coverage(prob, cands, 160.0)  # {0,1} + {1} = 0.8 vs {0,2} + {1} = 1.0
    assert res.value == pytest.approx(1.0) and sorted(res.chosen.tolist()) == [1, 2]


def test_warm_start_is_a_floor():
    prob = np.array([0.6, 0.4])
    cands = [Candidate(np.array([0]), 10.0), Candidate(np.array([1]), 10.0)]
    res = solve_coverage(prob, cands, 20.0, warm=[0])
    assert res.value == pytest.approx(1.0)
    assert solve_coverage(prob, [], 20.0).value == 0.0


def test_candidates_from_a_greedy_plan():
    """On a dense field the optimum of the greedy's candidates is >= the greedy and <= the bound."""
    import astropy.units as u

    from piso.beams import GaussianBeam
    from piso.exposure import ExposureModel
    from piso.optimality import candidate_beams
    from piso.placement import BeamSearch
    from piso.planner import Problem, plan_piso

    rng = np.random.default_rng(3)
    n = 300
    ra, dec = 150 + rng.uniform(-1.5, 1.5, n), 20 + rng.uniform(-1.5, 1.5, n)
    p = rng.pareto(1.5, n) + 0.01
    problem = Problem.from_arrays(ra, dec, p / p.sum(), rng.uniform(50, 200, n))
    search = BeamSearch(GaussianBeam(fwhm=14 * u.arcmin, frequency=3 * u.GHz), ExposureModel(cap=1 * u.h))
    budget = 2 * 3600.0
    greedy = plan_piso(problem, search, budget)
    cands = candidate_beams(problem, search, budget, chosen=greedy)
    assert sum(c.source == "greedy" for c in cands) == len(greedy)
    for c in cands:  # every candidate is a real beam: its galaxies once, its time within the budget
        assert c.members.size == np.unique(c.members).size and 0 < c.time_s <= budget
    value = float(sum(problem.prob[b.members].sum() for b in greedy))
    warm = np.arange(len(cands) - len(greedy), len(cands))
    res = solve_coverage(problem.prob, cands, budget, time_limit=20, warm=warm)
    assert res.value >= value - 1e-12
    assert res.bound >= res.value - 1e-12 and res.time_used_s <= budget + 1e-6
