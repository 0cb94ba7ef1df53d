"""The order loses no pointing to its deadline when the earliest-deadline-first order keeps all
(issue 10: a longer block must not cover less because the nearest neighbour served the pointings
up all block first and let those setting sooner go)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from piso.ordering import nnls_order, path_cost

from .test_ordering import loop_finish

SOME = settings(max_examples=60, deadline=None, derandomize=True)


def edf_feasible_problem(seed, n, share_up, rise_s, tight):
    """Pointings in two fields (one up all block, one rising at ``rise_s``) whose deadlines the
    earliest-deadline-first order from the earliest-deadline pointing meets, by construction:
    drawn deadlines raised where needed to that order's finish times. The rising field's
    pointings are due together; ``tight``: the share of the others with that deadline too,
    the rest have none."""
    rng = np.random.default_rng(seed)
    up = rng.random(n) < share_up
    up[0] = True
    ra = np.where(up, rng.uniform(0, 4, n), rng.uniform(30, 34, n))
    dec = rng.uniform(-2, 2, n)
    c = np.hypot(ra[:, None] - ra[None], dec[:, None] - dec[None])
    tc = 6.0 + 20.0 * c  # slew seconds: settle + 20 s per degree
    np.fill_diagonal(tc, 0.0)
    dur = rng.uniform(60, 600, n)
    rel = np.where(up, 0.0, rise_s)
    # the rising field's pointings are due together (they set close in time), some of the others too
    due = rng.uniform(0.2, 1.0) * dur.sum()
    drawn = np.where(~up | (rng.random(n) < tight), due + rng.uniform(0, 0.05 * dur.sum(), n), np.inf)
    drawn[0] = -1.0  # the first: the earliest deadline, up at once (the paper's start)
    edf = np.lexsort((rel, drawn))
    finish = loop_finish(edf, tc, dur, rel)
    dl = np.empty(n)
    # nondecreasing along the EDF order, so EDF by the final deadlines is the same order
    dl[edf] = np.maximum.accumulate(np.maximum(drawn[edf], finish)) + 1e-3 * np.arange(n)
    dl[np.isinf(drawn)] = np.inf
    return c, tc, dur, dl, rel, edf


@SOME
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(3, 60), share_up=st.floats(0.2, 0.8),
       rise_s=st.floats(0, 4000), tight=st.floats(0.3, 1.0))
def test_no_pointing_lost_that_edf_keeps(seed, n, share_up, rise_s, tight):
    c, tc, dur, dl, rel, edf = edf_feasible_problem(seed, n, share_up, rise_s, tight)
    fin = np.isfinite(dl)
    assert np.all(loop_finish(edf, tc, dur, rel)[fin[edf]] <= dl[edf][fin[edf]] + 1e-6)  # EDF keeps all
    order, dropped = nnls_order(c, deadline=dl, duration=dur, time_cost=tc, release=rel)
    assert dropped.size == 0, (dropped, dl[dropped])
    assert order[0] == edf[0]  # the earliest-setting first, as in the paper
    assert sorted(order) == list(range(n))
    assert np.all(loop_finish(order, tc, dur, rel) <= dl[order] + 1e-6)


def test_field_rising_later_is_served_before_it_sets():
    """MS220722v in small: a field up all block beside the start, and one rising after 0.8 h
    that sets between 6.5 and 7 h and needs most of that time: the nearest neighbour alone
    serves the near field first and loses the far one (it did, before the due-together rule);
    the order keeps both, with slews not longer than the EDF order's."""
    rng = np.random.default_rng(7)
    n_a, n_b = 40, 40
    ra = np.concatenate([rng.uniform(0, 3, n_a), rng.uniform(40, 43, n_b)])
    dec = rng.uniform(-1.5, 1.5, n_a + n_b)
    c = np.hypot(ra[:, None] - ra[None], dec[:, None] - dec[None])
    tc = 6.0 + 20.0 * c
    np.fill_diagonal(tc, 0.0)
    dur = np.full(n_a + n_b, 420.0)
    rel = np.concatenate([np.zeros(n_a), np.full(n_b, 0.8 * 3600)])
    dl = np.concatenate([np.full(n_a, 12 * 3600.0), np.linspace(6.5, 7, n_b) * 3600])
    dl[0] = 0.5 * 3600  # the earliest-setting pointing, up at the start
    edf = np.lexsort((rel, dl))
    assert np.all(loop_finish(edf, tc, dur, rel) <= dl[edf])  # EDF keeps all
    order, dropped = nnls_order(c, deadline=dl, duration=dur, time_cost=tc, release=rel)
    assert dropped.size == 0 and order[0] == 0
    assert path_cost(c, order) <= path_cost(c, edf)
