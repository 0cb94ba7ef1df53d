"""Beam placement and selection: the paper's Fig. 3 cases and the invariants of every plan."""

import astropy.units as u
import numpy as np
import pytest
from astropy.coordinates import SkyCoord
from hypothesis import given, settings, strategies as st

from piso.beams import GaussianBeam, PolynomialBeam
from piso.exposure import ExposureModel
from piso.placement import BeamSearch, separation_arcmin
from piso.planner import Problem, plan_piso, plan_ranked

VLA_S = PolynomialBeam.vla(3 * u.GHz)


def two_galaxies(d1, d2, p1, p2, sep_arcmin=8.0, objective="rate", claim="all"):
    """G1 at (sep, 0) and G2 at the origin of a small patch at Dec 0; returns the best beam."""
    ra = np.array([sep_arcmin / 60, 0.0]) + 150.0
    dec = np.zeros(2)
    problem = Problem.from_arrays(ra, dec, np.array([p1, p2]), np.array([d1, d2]))
    search = BeamSearch(VLA_S, ExposureModel(minimum=0 * u.s), objective=objective, claim=claim,
                        grid_step=1 / 8, refine_levels=8)
    beams = plan_piso(problem, search, budget_s=1e6)
    first = beams[0]
    g1, g2 = problem.vec
    return first, separation_arcmin(first.centre, g1), separation_arcmin(first.centre, g2)


# Fig. 3 is about a beam that holds both galaxies: with --claim all it must; with --claim best it
# does when sharing the beam pays (6' apart here: at 8' one galaxy alone is as good, a near tie).
FIG3 = pytest.mark.parametrize("claim, sep", [("all", 8.0), ("best", 6.0)])


@FIG3
def test_fig3_equal_galaxies_beam_between_them(claim, sep):
    """Top panels: two equal galaxies; the beam moves from G2 to midway, where both see the same response."""
    beam, off1, off2 = two_galaxies(100, 100, 0.5, 0.5, sep_arcmin=sep, claim=claim)
    assert set(beam.members) == {0, 1}
    assert off1 == pytest.approx(off2, abs=0.05)
    assert off1 + off2 == pytest.approx(sep, abs=0.05)
    # the top-left placement (centre on G2, G1 off axis) needs more time than the chosen one
    t_on_g2 = ExposureModel().time_s(100, VLA_S.response_arcmin(sep))
    assert beam.exposure_s < t_on_g2


@FIG3
def test_fig3_far_and_probable_g1_beam_closer_to_g1(claim, sep):
    """Bottom-left: G1 farther and more probable: the centre moves towards G1."""
    beam, off1, off2 = two_galaxies(120, 100, 0.7, 0.3, sep_arcmin=sep, claim=claim)
    assert set(beam.members) == {0, 1}
    assert off1 < off2


@FIG3
def test_fig3_far_but_improbable_g1_beam_closer_to_g2(claim, sep):
    """Bottom-right: G1 farther but much less probable: the centre stays closer to G2."""
    beam, off1, off2 = two_galaxies(110, 100, 0.05, 0.95, sep_arcmin=sep, claim=claim)
    assert off2 < off1


def test_fig3_unweighted_rate_is_time_driven():
    """Without the response weighting, only time matters: closer to the farther galaxy."""
    beam, off1, off2 = two_galaxies(110, 100, 0.3, 0.7, objective="rate-unweighted")
    assert set(beam.members) == {0, 1}
    assert off1 < off2


def test_isolated_galaxy_beam_on_axis():
    problem = Problem.from_arrays([10.0], [-30.0], [1.0], [150.0])
    (beam,) = plan_piso(problem, BeamSearch(VLA_S, ExposureModel()), 1e5)
    assert separation_arcmin(beam.centre, problem.vec[0]) < 0.05
    assert beam.exposure_s == max(60, np.ceil(ExposureModel().on_axis_time_s(150.0)))


def check_plan(problem, search, beams, budget_s):
    """Every invariant a plan must hold, recomputed independently."""
    claimed = np.concatenate([b.members for b in beams]) if beams else np.array([], int)
    assert claimed.size == np.unique(claimed).size, "a galaxy is counted twice"
    assert sum(b.exposure_s for b in beams) <= budget_s + 1e-9, "budget exceeded"
    exposure = search.exposure
    gal = SkyCoord(*_radec(problem.vec[claimed]), unit="deg") if claimed.size else None
    for b in beams:
        assert b.exposure_s >= exposure.minimum_s
        assert b.exposure_s <= min(exposure.cap_s, budget_s)
        c = SkyCoord(*_radec(b.centre), unit="deg")
        offs = c.separation(SkyCoord(*_radec(problem.vec[b.members]), unit="deg")).arcmin
        np.testing.assert_allclose(offs, b.offset_arcmin, atol=1e-6)
        assert np.all(offs <= search.cut_arcmin + 1e-9), "claimed galaxy outside the cut radius"
        need = exposure.time_s(problem.distance_mpc[b.members], search.beam.response_arcmin(offs))
        assert np.all(need <= b.exposure_s * (1 + 1e-9)), "claimed galaxy not reached to the limit"
    del gal


def _radec(vec):
    from piso.placement import vec_to_radec

    return vec_to_radec(vec)


def synthetic_problem(n, seed, centre=(150.0, 20.0), radius_deg=3.0, dmax=200.0):
    rng = np.random.default_rng(seed)
    r = radius_deg * np.sqrt(rng.uniform(0, 1, n))
    phi = rng.uniform(0, 2 * np.pi, n)
    dec = centre[1] + r * np.sin(phi)
    ra = centre[0] + r * np.cos(phi) / np.cos(np.deg2rad(dec))
    d = dmax * rng.uniform(0.05, 1, n) ** (1 / 3)
    p = rng.lognormal(0, 1.5, n)
    return Problem.from_arrays(ra, dec, p / p.sum(), d)


@pytest.mark.parametrize("objective", ["rate", "rate-unweighted", "probability"])
@pytest.mark.parametrize("claim", ["all", "best"])
def test_invariants_dense_field(objective, claim):
    problem = synthetic_problem(3000, 1)
    search = BeamSearch(VLA_S, ExposureModel(cap=1 * u.h), objective=objective, claim=claim)
    for select in (plan_piso, plan_ranked):
        beams = select(problem, search, 7.5 * 3600)
        assert beams
        check_plan(problem, search, beams, 7.5 * 3600)


def test_ranked_beams_are_centred_on_galaxies_in_rank_order():
    problem = synthetic_problem(500, 2)
    search = BeamSearch(VLA_S, ExposureModel())
    beams = plan_ranked(problem, search, 4 * 3600)
    seeds = [b.seed for b in beams]
    for b in beams:
        assert separation_arcmin(b.centre, problem.vec[b.seed]) < 1e-6
        assert b.seed in b.members
    assert np.all(np.diff(problem.prob[seeds]) <= 0), "ranked beams out of rank order"


def test_greedy_beats_or_equals_ranked_when_time_is_short():
    """Not a law, but on a dense field with a tight budget PISO's beams must pay off."""
    problem = synthetic_problem(3000, 3)
    search = BeamSearch(VLA_S, ExposureModel(cap=1 * u.h))
    piso = plan_piso(problem, search, 2 * 3600)
    ranked = plan_ranked(problem, search, 2 * 3600)
    p = lambda beams: sum(problem.prob[b.members].sum() for b in beams)  # noqa: E731
    assert p(piso) >= p(ranked)


def test_first_pick_is_the_best_candidate():
    """Lazy evaluation must not change the first choice: compare with scoring every seed in full."""
    problem = synthetic_problem(400, 4, radius_deg=1.0)
    search = BeamSearch(VLA_S, ExposureModel())
    first = plan_piso(problem, search, 1e6)[0]
    tau = search.exposure.on_axis_time_s(problem.distance_mpc)
    from piso.planner import _neighbourhoods, _seeds

    seeds = _seeds(problem, search)
    indptr, indices, _ = _neighbourhoods(search, problem.vec[seeds], problem.vec)
    nbs = [indices[indptr[k]:indptr[k + 1]] for k in range(seeds.size)]
    scores, _, _ = search.evaluate(seeds, nbs, problem.vec, problem.prob, tau,
                                   np.ones(len(problem), bool), np.inf)
    # the search scores in each seed's gnomonic plane (float32); the chosen beam is scored exactly
    assert first.score == pytest.approx(scores.max(), rel=1e-4)


@settings(max_examples=25, deadline=None)
@given(n=st.integers(1, 60), seed=st.integers(0, 10_000), budget_h=st.floats(0.05, 8),
       cap_min=st.one_of(st.none(), st.floats(1, 120)), claim=st.sampled_from(["all", "best"]))
def test_invariants_random(n, seed, budget_h, cap_min, claim):
    problem = synthetic_problem(n, seed, radius_deg=0.5)
    cap = None if cap_min is None else cap_min * u.min
    search = BeamSearch(GaussianBeam(fwhm=14 * u.arcmin, frequency=3 * u.GHz),
                        ExposureModel(cap=cap), claim=claim)
    for select in (plan_piso, plan_ranked):
        check_plan(problem, search, select(problem, search, budget_h * 3600), budget_h * 3600)
