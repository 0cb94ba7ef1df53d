"""NNLS ordering: valid paths, never worse than NN, near Held–Karp, deadlines kept."""

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from piso.ordering import best_path_exact, nnls_order, path_cost, timeline
from piso.slew import great_circle_deg

FAST = settings(max_examples=40, deadline=None, derandomize=True)


def sky_cost(seed, n, size=20.0):
    """Great-circle degrees between ``n`` random points in a ``size``° patch."""
    rng = np.random.default_rng(seed)
    ra, dec = rng.uniform(0, size, n), rng.uniform(-size / 2, size / 2, n)
    return great_circle_deg(ra[:, None], dec[:, None], ra[None], dec[None])


def loop_finish(order, tc, dur, rel, t0=0.0):
    """Finish times by the plain recursion, to check :func:`timeline`."""
    out, t, prev = [], t0, None
    for k in order:
        arrive = t if prev is None else t + tc[prev, k]
        t = max(arrive, rel[k]) + dur[k]
        out.append(t)
        prev = k
    return np.array(out)


def test_held_karp_matches_brute_force():
    for seed in range(5):
        c = sky_cost(seed, 7)
        c[0, 3] += 5.0  # asymmetric too
        best = min(path_cost(c, (0,) + p) for p in itertools.permutations(range(1, 7)))
        order, total = best_path_exact(c, 0)
        assert order[0] == 0 and sorted(order) == list(range(7))
        assert total == pytest.approx(best) == pytest.approx(path_cost(c, order))
        free = min(path_cost(c, p) for p in itertools.permutations(range(7)))
        assert best_path_exact(c)[1] == pytest.approx(free)


@FAST
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 10), data=st.data())
def test_path_valid_and_local_search_never_worse(seed, n, data):
    c = sky_cost(seed, n)
    start = data.draw(st.integers(0, n - 1))
    nn, _ = nnls_order(c, start, local_search="none", n_starts=1)
    ls1, _ = nnls_order(c, start, n_starts=1)
    full, dropped = nnls_order(c, start)
    for order in (nn, ls1, full):
        assert order[0] == start
        assert sorted(order) == list(range(n))  # every pointing exactly once
    assert dropped.size == 0
    eps = 1e-9 * (1 + path_cost(c, nn))
    assert path_cost(c, ls1) <= path_cost(c, nn) + eps
    assert path_cost(c, full) <= path_cost(c, ls1) + eps
    if n > 1:
        _, opt = best_path_exact(c, start)
        assert path_cost(c, full) >= opt - eps


@FAST
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(3, 40))
def test_asymmetric_costs_never_worse_than_nn(seed, n):
    # checks the inner-edge terms of reversed segments in the 2-opt/Or-opt deltas
    rng = np.random.default_rng(seed)
    c = sky_cost(seed, n) + rng.uniform(0, 3, (n, n))
    np.fill_diagonal(c, 0)
    nn, _ = nnls_order(c, 0, local_search="none", n_starts=1)
    for ls in ("2opt", "oropt", "2opt+oropt"):
        order, _ = nnls_order(c, 0, local_search=ls, n_starts=1)
        assert sorted(order) == list(range(n))
        assert path_cost(c, order) <= path_cost(c, nn) + 1e-9


def test_within_three_percent_of_optimum():
    """Distribution over 300 random 4–10 point sets (printed with ``-s``)."""
    rng = np.random.default_rng(20190101)
    excess, excess_nn = [], []
    for _ in range(300):
        n = int(rng.integers(4, 11))
        c = sky_cost(int(rng.integers(2**32)), n)
        _, opt = best_path_exact(c, 0)
        excess.append(path_cost(c, nnls_order(c, 0)[0]) / opt - 1)
        excess_nn.append(path_cost(c, nnls_order(c, 0, local_search="none", n_starts=1)[0]) / opt - 1)
    excess, excess_nn = np.array(excess), np.array(excess_nn)
    print(f"\nNNLS over optimum: mean {excess.mean():.3%}, p95 {np.percentile(excess, 95):.3%}, "
          f"max {excess.max():.2%}, optimal {np.mean(excess < 1e-9):.0%}, "
          f"within 3% {np.mean(excess <= 0.03):.1%}; NN alone: mean {excess_nn.mean():.2%}, "
          f"within 3% {np.mean(excess_nn <= 0.03):.1%}")
    assert np.mean(excess <= 0.03) >= 0.98
    assert excess.mean() <= 0.005
    assert excess.mean() < excess_nn.mean()


def test_300_points():
    c = sky_cost(7, 300, size=30.0)
    nn, _ = nnls_order(c, 0, local_search="none", n_starts=1)
    order, dropped = nnls_order(c, 0)
    assert sorted(order) == list(range(300)) and dropped.size == 0
    assert path_cost(c, order) < 0.95 * path_cost(c, nn)


def _timed_problem(seed, n):
    rng = np.random.default_rng(seed)
    c = sky_cost(seed, n)
    tc = 6.0 + c / (40 / 60)  # VLA-like seconds
    dur = rng.uniform(60, 300, n)
    total = dur.sum() + tc.mean() * n
    dl = rng.uniform(0.2, 1.2, n) * total
    rel = np.where(rng.random(n) < 0.3, rng.uniform(0, 0.5, n) * total, -np.inf)
    return c, tc, dur, dl, rel


def test_timeline_matches_recursion():
    _, tc, dur, _, rel = _timed_problem(3, 30)
    order = np.random.default_rng(0).permutation(30)
    np.testing.assert_allclose(timeline(order, tc, dur, rel, 17.0),
                               loop_finish(order, tc, dur, rel, 17.0), rtol=1e-12)


@FAST
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 40))
def test_deadlines_kept(seed, n):
    c, tc, dur, dl, rel = _timed_problem(seed, n)
    impossible = np.maximum(rel, 0) + dur > dl
    order, dropped = nnls_order(c, deadline=dl, duration=dur, time_cost=tc, release=rel)
    assert sorted(np.concatenate([order, dropped])) == list(range(n))  # none lost
    finish = loop_finish(order, tc, dur, rel)
    assert np.all(finish <= dl[order] + 1e-6)  # every scan ends in time
    assert set(np.flatnonzero(impossible)) <= set(dropped)
    if order.size:  # first: the earliest deadline among those that can start at once
        can = ~impossible & (np.maximum(rel, 0) == 0)
        if can.any():
            assert dl[order[0]] == dl[can].min()


def test_urgent_pointing_goes_first():
    # 1 is far but sets soon: NN would go 0 -> 2 -> 3 -> 1 and miss it
    c = np.array([[0, 10, 1, 2], [10, 0, 9, 8], [1, 9, 0, 1], [2, 8, 1, 0]], float)
    dur = np.full(4, 100.0)
    dl = np.array([np.inf, 230.0, np.inf, np.inf])
    order, dropped = nnls_order(c, 0, deadline=dl, duration=dur, time_cost=c)
    assert order[1] == 1 and dropped.size == 0
    assert np.all(loop_finish(order, c, dur, np.full(4, -np.inf)) <= dl[order])


def test_bad_start_and_options():
    c = sky_cost(1, 4)
    with pytest.raises(ValueError):
        nnls_order(c, 0, deadline=[10, 1e9, 1e9, 1e9], duration=[100] * 4)
    with pytest.raises(ValueError):
        nnls_order(c, local_search="3opt")
    with pytest.raises(ValueError):
        nnls_order(c, deadline=[1e9] * 4)  # no durations
    assert nnls_order(np.zeros((0, 0)))[0].size == 0


@settings(max_examples=15, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(4, 40), timed=st.booleans())
def test_kicks_never_worse_and_reproducible(seed, n, timed):
    """The iterated local search keeps only improvements, keeps deadlines, and repeats itself."""
    if timed:
        c, tc, dur, dl, rel = _timed_problem(seed, n)
        kw = dict(deadline=dl, duration=dur, time_cost=tc, release=rel)
    else:
        c, kw = sky_cost(seed, n), {}
    plain, d0 = nnls_order(c, kicks=0, max_seconds=30, **kw)
    ils, d1 = nnls_order(c, max_seconds=30, **kw)
    again, _ = nnls_order(c, max_seconds=30, **kw)
    assert len(d1) <= len(d0)
    if len(d1) == len(d0):
        assert path_cost(c, ils) <= path_cost(c, plain) + 1e-9 * (1 + path_cost(c, plain))
    np.testing.assert_array_equal(ils, again)
    if timed:
        assert np.all(loop_finish(ils, tc, dur, rel) <= dl[ils] + 1e-6)


def test_kicks_help_on_many_points():
    c = sky_cost(11, 150, size=30.0)
    plain, _ = nnls_order(c, 0, kicks=0)
    ils, _ = nnls_order(c, 0, max_seconds=2.0)
    assert path_cost(c, ils) < 0.99 * path_cost(c, plain)


def test_within_three_percent_of_lkh():
    elkai = pytest.importorskip("elkai")
    n = 200
    c = sky_cost(5, n, size=30.0)
    # LKH-3 open path from 0: a dummy node joined to 0 at no cost, far from the others
    scale = 1e5 / c.max()
    m = np.zeros((n + 1, n + 1), dtype=np.int64)
    m[:n, :n] = np.rint(c * scale)
    m[n, :n] = m[:n, n] = int(c.max() * scale * n)
    m[n, 0] = m[0, n] = 0
    tour = elkai.DistanceMatrix(m.tolist()).solve_tsp(runs=5)[:-1]
    k = tour.index(n)
    path = tour[k + 1:] + tour[:k]
    path = path if path[0] == 0 else path[::-1]
    order, _ = nnls_order(c, 0, max_seconds=2.0)  # ~1.01 in 1 s unloaded; slack for a busy machine
    assert path_cost(c, order) <= 1.03 * path_cost(c, path)
