"""Setting deadlines in the selection: windows in the block, the deadline book, and plans
whose beams can all be observed before they set (checked by an independent EDF schedule)."""

import heapq

import astropy.units as u
import numpy as np
import pytest
from astropy.coordinates import AltAz, SkyCoord
from astropy.time import Time
from hypothesis import given, settings, strategies as st

from piso.deadlines import BlockWindows, DeadlineBook, galaxy_windows
from piso.exposure import ExposureModel
from piso.placement import BeamSearch
from piso.planner import plan_piso, plan_ranked

from .test_planner import VLA_S, check_plan, synthetic_problem


def edf_feasible(jobs):
    """Whether ``jobs`` [(release, deadline, length)] fit on one machine, interruptions allowed:
    earliest deadline first among the released jobs (exact for this problem, Horn 1974)."""
    jobs = sorted(jobs)
    t, i, heap = 0.0, 0, []
    while i < len(jobs) or heap:
        if not heap:
            t = max(t, jobs[i][0])
        while i < len(jobs) and jobs[i][0] <= t + 1e-9:
            heapq.heappush(heap, [jobs[i][1], jobs[i][2]])
            i += 1
        d, left = heap[0]
        nxt = jobs[i][0] if i < len(jobs) else np.inf
        run = min(left, nxt - t)
        t += run
        heap[0][1] -= run
        if heap[0][1] <= 1e-9:
            heapq.heappop(heap)
            if t > d + 1e-6:
                return False
    return True


def rounded(release, deadline, step, horizon):
    """The window the book uses: release up, deadline down to the grid (horizon kept)."""
    r = np.ceil(release / step - 1e-9) * step
    d = horizon if deadline >= horizon else np.floor(deadline / step + 1e-9) * step
    return min(r, horizon), min(d, horizon)


jobs_st = st.lists(st.tuples(st.floats(0, 7200), st.floats(0, 7200), st.floats(1, 1800)), min_size=1, max_size=25)


@settings(max_examples=60, deadline=None)
@given(jobs=jobs_st, step=st.sampled_from([60.0, 300.0, 900.0]), overhead=st.sampled_from([0.0, 10.0]),
       share=st.sampled_from([0.0, 0.08]), horizon=st.floats(1800, 7200))
def test_book_accepts_exactly_the_feasible_sets(jobs, step, overhead, share, horizon):
    """A job is booked iff the booked set plus it is feasible on the book's (rounded) windows;
    what is booked is then feasible on the true windows too."""
    book = DeadlineBook(horizon, step_s=step, overhead_s=overhead, overhead_share=share)
    booked, booked_true = [], []
    length = lambda p: p * (1 + share) + overhead  # noqa: E731
    for a, b, p in jobs:
        r, d = min(a, b), max(a, b)
        rr, dd = rounded(r, d, step, horizon)
        trial = booked + [(rr, dd, length(p))]
        ok = rr < dd and edf_feasible(trial)
        assert book.fits(r, d, p) == ok, (trial, book.slack_s(r, d))
        if ok:
            # the slack is the longest job that still fits (up to float rounding)
            s = book.slack_s(r, d)
            assert edf_feasible(booked + [(rr, dd, length(s) - 1e-6)])
            assert not edf_feasible(booked + [(rr, dd, length(s) + 1e-3)])
            before = book.slack.copy()
            book.add(r, d, p)
            assert np.all(book.slack <= before)
            booked.append((rr, dd, length(p)))
            booked_true.append((r, min(d, horizon), length(p)))
    assert edf_feasible(booked_true)
    r = np.array([min(a, b) for a, b, _ in jobs])
    d = np.array([max(a, b) for a, b, _ in jobs])
    many = book.slack_many_s(r, d)
    one = np.array([book.slack_s(x, y) for x, y in zip(r, d)])
    np.testing.assert_array_equal(many, one)


def test_windows_match_astropy_altaz():
    """Each window is the first stretch above the elevation limit in the block (astropy AltAz,
    2-min grid), from the next rise and time up per day of :func:`piso.visibility.rise_set`."""
    from piso.telescopes import get_telescope
    from piso.visibility import rise_set

    tel = get_telescope("vla")
    start, block = Time("2026-12-15T12:00:00"), 12 * 3600.0
    rng = np.random.default_rng(3)
    ra, dec = rng.uniform(0, 360, 40), rng.uniform(-40, 89, 40)
    vis = rise_set(tel, ra, dec, start)
    rise = np.ma.filled((vis.rise - start).to_value(u.s), np.inf)
    length = np.where(vis.always_up, np.inf, vis.time_up.to_value(u.s))
    w0, w1 = galaxy_windows(rise, length, block)
    step = 120.0
    t = np.arange(0, block + 1, step)
    alt = SkyCoord(ra[:, None] * u.deg, dec[:, None] * u.deg).transform_to(
        AltAz(obstime=start + t[None, :] * u.s, location=tel.location)).alt.deg
    up = alt >= tel.elevation_limit.to_value(u.deg)
    kinds = set()
    for k in range(ra.size):
        if w1[k] <= w0[k]:
            assert not up[k, t > 60].any(), k  # not up in the block (after its first minute)
            kinds.add("never")
            continue
        assert up[k, (t > w0[k] + 60) & (t < w1[k] - 60)].all(), k
        assert not up[k, t < w0[k] - 60].any(), k  # not up before it (the first window)
        after = (t > w1[k] + 60) & (t < w1[k] + 1800)
        assert not up[k, after].any(), k  # it sets at the end (or the block ends)
        kinds.add(("up" if w0[k] == 0 else "rises") + ("" if w1[k] == block else ", sets"))
    assert {"rises, sets", "up, sets", "up"} <= kinds, kinds


def _setting_problem(n=600, seed=1, early_s=3600.0, block_s=5 * 3600):
    """Galaxies west of RA 150 set ``early_s`` into the block; the others are up all of it."""
    problem = synthetic_problem(n, seed, radius_deg=1.0)
    ra = np.degrees(np.arctan2(problem.vec[:, 1], problem.vec[:, 0])) % 360
    set_s = np.where(ra < 150.0, early_s, block_s)
    problem.windows = BlockWindows(np.zeros(n), set_s, block_s, overhead_s=8.0)
    return problem


def _jobs(problem, beams):
    w = problem.windows
    return [(*w.of(b.members), b.exposure_s + w.overhead_s) for b in beams]


@pytest.mark.parametrize("select", [plan_piso, plan_ranked])
def test_selection_can_be_observed_before_it_sets(select):
    """With windows, the beams chosen can be observed one after the other before each sets;
    without the book (the old selection: each beam fits its own window only) they cannot."""
    problem = _setting_problem()
    block = problem.windows.block_s
    search = BeamSearch(VLA_S, ExposureModel(cap=1 * u.h))
    beams = select(problem, search, block)
    check_plan(problem, search, beams, block)
    jobs = _jobs(problem, beams)
    assert edf_feasible(jobs)
    early = sum(p for r, d, p in jobs if d <= 3600.0)
    assert 0.8 * 3600 < early <= 3600.0  # the early-setting part is used, not overbooked
    old = type(problem)(problem.index, problem.vec, problem.prob, problem.distance_mpc,
                        window_s=np.minimum(problem.windows.set_s, block))
    assert not edf_feasible(_jobs(problem, select(old, search, block)))


@settings(max_examples=10, deadline=None)
@given(n=st.integers(5, 150), seed=st.integers(0, 10_000), budget_h=st.floats(0.2, 6),
       cut_h=st.floats(0.1, 6), rises=st.booleans())
def test_random_windows_always_feasible(n, seed, budget_h, cut_h, rises):
    problem = synthetic_problem(n, seed, radius_deg=0.7)
    block = budget_h * 3600
    rng = np.random.default_rng(seed)
    set_s = np.where(rng.uniform(size=n) < 0.5, cut_h * 3600, block)
    rise_s = np.where(rises & (rng.uniform(size=n) < 0.3), rng.uniform(0, block, n), 0.0)
    problem.windows = BlockWindows(rise_s, np.maximum(set_s, rise_s), block, overhead_s=5.0)
    search = BeamSearch(VLA_S, ExposureModel(cap=1 * u.h))
    for select in (plan_piso, plan_ranked):
        beams = select(problem, search, block)
        check_plan(problem, search, beams, block)
        assert edf_feasible(_jobs(problem, beams))
