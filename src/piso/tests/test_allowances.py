"""Selection allowances (issue 12): the overheads a block will spend, estimated before the
selection (:func:`piso.deadlines.estimate_allowances`), and the re-plan rounds of
:func:`piso.pipeline.observe` they make (mostly) unnecessary."""

import astropy.units as u
import numpy as np
import pytest
from astropy.time import Time
from hypothesis import given, settings, strategies as st

from piso.deadlines import Allowances, BlockWindows, DeadlineBook

START = Time("2026-12-14T12:30:00")


@pytest.fixture(scope="module")
def example_block():
    """The bundled GW170817 + 50MGC example in a 2 h VLA S block with calibrators."""
    from piso.calibrators.select import CalibratorSettings
    from piso.pipeline import PlanRequest, example_paths, observe, prepare
    from piso.schedule import ScheduleSettings

    inputs = prepare(PlanRequest(*example_paths(), time_budget=2 * u.h))
    sett = ScheduleSettings(start=START, calibrators=CalibratorSettings(config="D"))
    return inputs, sett, observe(inputs, "piso", sett, spare_time="none")


def test_rounds_are_reported_and_consistent(example_block):
    """Every round is in the summary with its allowances; the plan kept is the best round; the
    rounds stop for the reason the last one gives; the block fits."""
    from piso.observing.timeline import BUDGET
    from piso.pipeline import REPLAN_MIN_STEP

    inputs, sett, plan = example_block
    s = plan.summary
    rounds = s["replan_iterations"]
    assert 1 <= len(rounds) <= 4
    assert all("stop" not in r for r in rounds[:-1]) and "stop" in rounds[-1]
    assert plan.probability == pytest.approx(max(r["probability"] for r in rounds), rel=1e-12)
    assert s["block_used_s"] <= s["budget_s"] + 1e-6
    stop = rounds[-1]["stop"]
    if stop == "cut by value to the block":
        assert rounds[-1]["n_cut_budget"] > 0
    if stop.startswith("everything fitted"):
        assert rounds[-1]["n_cut_budget"] == 0
    if stop == "everything fitted, little time free":
        assert rounds[-1]["free_s"] <= REPLAN_MIN_STEP * s["budget_s"]
    for prev, r in zip(rounds, rounds[1:]):  # a round after one that fitted with time free: larger
        assert prev["n_cut_budget"] == 0 and r["selection_budget_s"] > prev["selection_budget_s"]
    assert s.get("left_out", {}).get(BUDGET, 0) == rounds[np.argmax([r["probability"] for r in rounds])][
        "n_cut_budget"]
    a = s["selection_allowances"]
    assert a["per_pointing_s"] > 0 and a["fixed_s"] >= 60.0  # slews and visits; at least the set-up


def test_the_estimate_is_near_what_the_schedule_spends(example_block):
    """The allowances estimated before the selection are within a factor 2 of the overheads the
    schedule of the plan then spends besides exposure and waits (per pointing, same split)."""
    _, _, plan = example_block
    r = plan.summary["replan_iterations"][0]
    assert r["n_pointings"] > 0
    assert 0.5 <= r["measured_per_pointing_s"] / r["allowance_per_pointing_s"] <= 2.0, r


def test_the_old_allowance_was_far_below(example_block):
    """Before: 7.65 s per pointing (a 0.5 deg x 0.5 deg slew) and 6.5 % for the calibrators;
    the measured overhead is far above it, which is why the old loop re-planned."""
    _, _, plan = example_block
    r = plan.summary["replan_iterations"][0]
    old = 7.65 + 0.065 * r["exposure_s"] / r["n_pointings"]
    new = r["allowance_per_pointing_s"] + r["allowance_share"] * r["exposure_s"] / r["n_pointings"]
    measured = r["measured_per_pointing_s"] + r["measured_share"] * r["exposure_s"] / r["n_pointings"]
    assert abs(new - measured) < abs(old - measured)


def test_reserved_time_counts_in_the_whole_block():
    """A reservation (set-up, flux scan) takes its time from the whole block only."""
    book = DeadlineBook(3600.0, step_s=300.0)
    book.reserve(600.0)
    assert book.slack_s(0.0, 3600.0) == pytest.approx(3000.0)
    assert book.slack_s(0.0, 1800.0) == pytest.approx(1800.0)
    assert not book.fits(0.0, 3600.0, 3001.0)


@settings(max_examples=60)
@given(st.lists(st.tuples(st.floats(0, 7000), st.floats(0, 7200), st.floats(10, 900)), min_size=1, max_size=12),
       st.lists(st.tuples(st.floats(-100, 7300), st.floats(-100, 7300)), min_size=1, max_size=30))
def test_unreachable_by_cells_is_the_slack_test(beams, windows):
    """:meth:`BlockWindows.unreachable` (cells found once) marks exactly the galaxies whose own
    window's slack is below their need, as :meth:`DeadlineBook.slack_s` gives it one by one."""
    w = BlockWindows(np.array([a for a, _ in windows]), np.array([b for _, b in windows]), 7200.0,
                     overhead_s=30.0, overhead_share=0.05, fixed_s=120.0)
    book = w.book()
    rows = np.arange(len(w))
    need = np.full(rows.size, 200.0)
    for r, d, e in beams:
        w.unreachable(book, rows, need)  # the cells are cached on the first call
        if book.fits(r, d, e):
            book.add(r, d, e)
    got = set(w.unreachable(book, rows, need).tolist())
    want = {i for i in rows if book.slack_s(w.rise_s[i], w.set_s[i]) < need[i] - 1e-9}
    assert got == want


def test_allowances_total():
    a = Allowances(per_pointing_s=40.0, share=0.1, fixed_s=500.0)
    assert a.total_s(1000.0, 10) == pytest.approx(500.0 + 1100.0 + 400.0)
