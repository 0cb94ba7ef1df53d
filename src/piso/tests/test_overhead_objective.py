"""The per-pointing overhead in the PISO objective (BeamSearch.overhead_s): P / (T + o)."""

import astropy.units as u
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from piso.beams import PolynomialBeam
from piso.errors import PisoError
from piso.exposure import ExposureModel
from piso.placement import BeamSearch
from piso.planner import Problem, plan_piso

VLA_S = PolynomialBeam.vla(3 * u.GHz)


def field(n, seed, radius_deg=0.6, dmax=200.0):
    rng = np.random.default_rng(seed)
    r = radius_deg * np.sqrt(rng.uniform(0, 1, n))
    phi = rng.uniform(0, 2 * np.pi, n)
    dec = 20.0 + r * np.sin(phi)
    ra = 150.0 + r * np.cos(phi) / np.cos(np.deg2rad(dec))
    d = dmax * rng.uniform(0.05, 1, n) ** (1 / 3)
    p = rng.lognormal(0, 1.5, n)
    return Problem.from_arrays(ra, dec, p / p.sum(), d)


def _search(o, **kw):
    return BeamSearch(VLA_S, ExposureModel(), overhead_s=o, **kw)


@settings(max_examples=30, deadline=None)
@given(n=st.integers(2, 80), seed=st.integers(0, 10_000), o=st.floats(0.5, 300.0))
def test_overhead_claims_a_longer_prefix_at_the_same_centre(n, seed, o):
    """At a fixed centre the best claim under P/(T + o) is the same or a longer prefix (by time)
    than under P/T: a claim of time T < T* (P/T's) has P <= P* T / T*, so P/(T + o) < P*/(T* + o).
    Its galaxies are a superset, its time at least as long, its score the objective's."""
    problem = field(n, seed)
    tau = ExposureModel().on_axis_time_s(problem.distance_mpc)
    alive = np.ones(n, bool)
    nb = np.arange(n)
    plain, over = _search(0.0), _search(o)
    for centre in problem.vec[:5]:
        a = plain.members(centre, nb, problem.vec, problem.prob, tau, alive, np.inf)
        b = over.members(centre, nb, problem.vec, problem.prob, tau, alive, np.inf)
        assert set(a.members) <= set(b.members)
        assert b.exposure_s >= a.exposure_s
        if b.members.size:
            pb = float(np.sum(problem.prob[b.members] * b.response))
            assert b.score == pytest.approx(pb / (b.exposure_s + o), rel=1e-6)


@pytest.mark.parametrize("o", [0.0, 8.0, 60.0])
def test_upper_bounds_stay_bounds_and_the_first_pick_is_the_best(o):
    """The bounds of every seed are >= its full search's score with the overhead, and the lazy
    greedy's first beam scores as the best of all seeds searched in full."""
    from piso.planner import _neighbourhoods, _seeds

    problem = field(400, 4, radius_deg=1.0)
    search = _search(o)
    tau = search.exposure.on_axis_time_s(problem.distance_mpc)
    seeds = _seeds(problem, search)
    csr = _neighbourhoods(search, problem.vec[seeds], problem.vec)
    indptr, indices, _ = csr
    nbs = [indices[indptr[k]:indptr[k + 1]] for k in range(seeds.size)]
    alive = np.ones(len(problem), bool)
    scores, _, _ = search.evaluate(seeds, nbs, problem.vec, problem.prob, tau, alive, np.inf)
    ub = search.upper_bounds(csr, problem.prob, tau, alive, np.inf)
    ok = np.isfinite(scores)
    assert np.all(ub[ok] >= scores[ok] * (1 - 1e-5))
    first = plan_piso(problem, search, 1e6)[0]
    assert first.score == pytest.approx(scores.max(), rel=1e-4)


def test_overhead_zero_is_the_papers_rate():
    """The default is P/T: the same plan as an explicit 0, and a positive overhead changes scores."""
    problem = field(300, 7)
    a = plan_piso(problem, BeamSearch(VLA_S, ExposureModel()), 3 * 3600)
    b = plan_piso(problem, _search(0.0), 3 * 3600)
    assert [x.exposure_s for x in a] == [x.exposure_s for x in b]
    assert all(np.array_equal(x.members, y.members) for x, y in zip(a, b))
    for x in a:
        p = float(np.sum(problem.prob[x.members] * x.response))
        assert x.score == pytest.approx(p / x.exposure_s, rel=1e-6)


def test_a_negative_or_nan_overhead_is_an_error():
    for bad in (-1.0, np.nan, np.inf):
        with pytest.raises(PisoError):
            _search(bad)


def test_observe_counts_the_slew_allowance_only_when_slews_count():
    """pipeline.observe gives PISO's search the slew allowance of the telescope's slew model when
    slews count in the block, and none when they do not (the paper's accounting)."""
    from astropy.time import Time

    from piso.pipeline import OVERHEAD_MOVE_DEG, selection_overhead_s
    from piso.schedule import ScheduleSettings
    from piso.telescopes import get_telescope

    tel = get_telescope("vla")
    on = selection_overhead_s(tel, ScheduleSettings(start=Time('2026-12-15T19:00:00'), slew_in_budget=True))
    assert on == pytest.approx(tel.slew_model().move_time(OVERHEAD_MOVE_DEG, OVERHEAD_MOVE_DEG)) and on > 6.0
    assert selection_overhead_s(tel, ScheduleSettings(start=Time('2026-12-15T19:00:00'), slew_in_budget=False)) == 0.0
