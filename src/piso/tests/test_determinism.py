"""The block does not depend on the machine: the ordering stops on an effort, not the clock.

Also: the dropped-pointing insertion (all places at once, by path slack) against a full
timeline check of every place, and the walk of a calibrated block that does not wait for a
target while others rise sooner.
"""

import itertools

import astropy.units as u
import numpy as np
import pytest
from astropy.time import Time

import piso.ordering as ordering
from piso.calibrators import CalibratorSettings
from piso.ordering import _insert_dropped, nnls_order, path_cost, timeline
from piso.plan import GALAXY_FIELDS, Plan, Pointing
from piso.schedule import ScheduleSettings, schedule_plan
from piso.slew import great_circle_deg
from piso.telescopes import get_telescope
from piso.visibility import rise_set

VLA = get_telescope("vla")
START = Time("2026-12-14T11:00:00")


def _timed(seed, n, size=25.0):
    """Sky degrees as slew seconds, scans of 60-300 s, releases and deadlines over ~2 h."""
    rng = np.random.default_rng(seed)
    ra, dec = rng.uniform(0, size, n), rng.uniform(-size / 2, size / 2, n)
    c = great_circle_deg(ra[:, None], dec[:, None], ra[None], dec[None])
    tc = 3.0 * c + 10.0 * (c > 0)
    dur = rng.uniform(60, 300, n)
    rel = np.where(rng.random(n) < 0.3, rng.uniform(0, 3600, n), 0.0)
    dl = np.where(rng.random(n) < 0.5, rel + dur + rng.uniform(600, 7200, n), np.inf)
    return c, dict(deadline=dl, duration=dur, time_cost=tc, release=rel)


class _SlowClock:
    """A clock that runs ``step`` seconds at every reading: a machine that much slower."""

    def __init__(self, step):
        self.t, self.step = 0.0, step

    def __call__(self):
        self.t += self.step
        return self.t


@pytest.mark.parametrize("seed,n", [(1, 60), (2, 150)])
def test_order_does_not_depend_on_the_machine_speed(seed, n, monkeypatch):
    c, kw = _timed(seed, n)
    first, d1 = nnls_order(c, **kw)
    meter = ordering._LAST
    assert not meter.timed_out and meter.limit == ordering.EFFORT_PER_POINT * n
    assert meter.work <= meter.limit + 7  # a look begun (up to 6 feasibility checks) is finished
    again, d2 = nnls_order(c, **kw)
    # the same call on a machine where every clock reading costs 1 ms (far slower than this
    # one, still inside the 10 s safety net): the same order
    monkeypatch.setattr(ordering._time, "perf_counter", _SlowClock(1e-3))
    slow, d3 = nnls_order(c, **kw)
    assert not ordering._LAST.timed_out
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(first, slow)
    np.testing.assert_array_equal(d1, d3)
    # and the effort was used: better than the nearest-neighbour path with its local search only
    plain, d0 = nnls_order(c, kicks=0, **kw)
    if len(d0) == len(d1):
        assert path_cost(c, first) <= path_cost(c, plain) + 1e-9


def test_effort_is_what_limits_the_search():
    c, kw = _timed(3, 120)
    small, _ = nnls_order(c, effort=50, **kw)
    assert ordering._LAST.work <= 50 + 6  # a unit may finish the look it began
    big, _ = nnls_order(c, effort=10_000, **kw)
    assert path_cost(c, big) <= path_cost(c, small) + 1e-9


def _insert_reference(order, dropped, cost, tc, dur, rel, dl, t0):
    """Cheapest feasible insertion by timing the whole path for every place (the former code)."""
    order = np.asarray(order, dtype=np.intp)
    still = []
    for k in sorted(dropped, key=lambda k: dl[k]):
        n = order.size
        p = np.arange(n)
        nxt = order[np.minimum(p + 1, n - 1)]
        add = cost[order, k] + np.where(p < n - 1, cost[k, nxt] - cost[order, nxt], 0.0)
        for q in np.argsort(add, kind="stable"):
            cand = np.concatenate([order[:q + 1], [k], order[q + 1:]])
            if np.all(timeline(cand, tc, dur, rel, t0) <= dl[cand] + 1e-9):
                order = cand
                break
        else:
            still.append(k)
    return order, still


@pytest.mark.parametrize("seed", range(12))
def test_insertion_by_slack_matches_a_full_check_of_every_place(seed):
    rng = np.random.default_rng(seed)
    n = 40
    c, kw = _timed(seed, n)
    tc, dur, rel, dl = kw["time_cost"], kw["duration"], kw["release"], kw["deadline"].copy()
    # a feasible path of half of them (deadlines loosened where needed), the rest to insert
    order = np.concatenate([[0], rng.permutation(np.arange(1, n))[: n // 2]])
    f = timeline(order, tc, dur, rel, 0.0)
    dl[order] = np.maximum(dl[order], f + rng.uniform(0, 400, order.size))
    dropped = [k for k in range(n) if k not in set(order.tolist())]
    got, still = _insert_dropped(order, dropped, c, tc, dur, rel, dl, 0.0, np.inf)
    want, still_ref = _insert_reference(order, dropped, c, tc, dur, rel, dl, 0.0)
    np.testing.assert_array_equal(got, want)
    assert sorted(still) == sorted(still_ref)
    assert np.all(timeline(got, tc, dur, rel, 0.0) <= dl[got] + 1e-6)


def _pointing(name, ra, dec, exposure=240.0, probability=0.01):
    gal = {k: np.array([]) for k in GALAXY_FIELDS}
    gal["id"] = np.array([], dtype=str)
    return Pointing(name, float(ra), float(dec), float(exposure), probability, probability, gal)


def _scans(plan):
    return [(s.name, s.kind, round(float(s.exposure_s)), s.to_dict()["start_utc"]) for s in plan.scans]


def test_calibrated_block_is_reproducible_on_a_slower_machine(monkeypatch):
    rng = np.random.default_rng(4)
    pts = [_pointing(f"T{i:02d}", 200 + rng.uniform(-15, 15), -20 + rng.uniform(-10, 10),
                     rng.uniform(120, 600), 0.01) for i in range(60)]
    plan = Plan(pts, {"method": "piso", "band": "S", "telescope": "vla"})
    sett = ScheduleSettings(start=START, calibrators=CalibratorSettings(config="D", cycle_s=900.0))
    a = schedule_plan(plan, VLA, sett, budget_s=4 * 3600)
    b = schedule_plan(plan, VLA, sett, budget_s=4 * 3600)
    monkeypatch.setattr(ordering._time, "perf_counter", _SlowClock(2e-5))
    slow = schedule_plan(plan, VLA, sett, budget_s=4 * 3600)
    assert _scans(a) == _scans(b) == _scans(slow)
    assert a.summary["total_slew_s"] == slow.summary["total_slew_s"]


def _ra_rising_at(hours, dec):
    """A right ascension whose field rises ``hours`` after START at the VLA."""
    ra = np.arange(0.0, 360.0, 0.5)
    v = rise_set(VLA, ra, np.full(ra.size, dec), START)
    r = np.ma.filled((v.rise - START).to_value(u.h), np.nan)
    r = np.where(v.up_at_start, np.nan, r)
    return float(ra[np.nanargmin(np.abs(r - hours))])


def test_calibrated_walk_does_not_wait_for_a_later_group():
    """Nothing up after the first targets: the block waits for the group that rises first."""
    dec = 10.0
    ra_b, ra_c = _ra_rising_at(1.0, dec), _ra_rising_at(3.5, dec)
    rng = np.random.default_rng(1)
    pts = [_pointing(f"A{i}", 218 + rng.uniform(-1, 1), dec + rng.uniform(-1, 1)) for i in range(2)]
    for tag, ra0 in (("B", ra_b), ("C", ra_c)):
        pts += [_pointing(f"{tag}{i}", ra0 + 0.5 + rng.uniform(0, 1.5), dec + rng.uniform(-1.5, 1.5))
                for i in range(8)]
    plan = Plan(pts, {"method": "piso", "band": "S", "telescope": "vla"})
    out = schedule_plan(plan, VLA, ScheduleSettings(start=START, calibrators=CalibratorSettings(config="D")),
                        budget_s=7 * 3600)
    names = [s.name for s in out.scans if s.kind == "target"]
    assert {n[0] for n in names} == {"A", "B", "C"}
    first_b = min(i for i, n in enumerate(names) if n[0] == "B")
    last_b = max(i for i, n in enumerate(names) if n[0] == "B")
    first_c = min(i for i, n in enumerate(names) if n[0] == "C")
    assert last_b < first_c, names  # every B target before the first C target
    # and the block starts B soon after B rises (not after C rises)
    b_start = Time(next(s for s in out.scans if s.name == names[first_b]).to_dict()["start_utc"])
    assert (b_start - START).to_value(u.h) < 1.0 + 0.5


def test_replan_rounds_stop_with_a_reason_and_repeat_themselves():
    """pipeline.observe: at most ``iterations`` rounds, the best kept, why they stopped said,
    and the same block twice (the ordering's effort, not the clock, bounds it)."""
    from piso.pipeline import REPLAN_MIN_GAIN, PlanRequest, example_paths, observe, prepare

    # a 25 min block with calibrators: the selection books the overheads it will cause
    inputs = prepare(PlanRequest(*example_paths(), time_budget=25 * u.min))
    sett = ScheduleSettings(start=Time("2026-12-14T12:30:00"), calibrators=CalibratorSettings(config="D"))
    plans = [observe(inputs, "piso", sett, iterations=4, spare_time="none") for _ in range(2)]
    rounds = plans[0].summary["replan_iterations"]
    assert 1 <= len(rounds) <= 4
    assert plans[0].probability == pytest.approx(max(r["probability"] for r in rounds), rel=1e-12)
    stop = rounds[-1]["stop"]
    assert stop in {"no better than the best round", "the next budget is the same", "converged",
                    "most rounds", "everything fitted", "everything fitted, little time free",
                    "cut by value to the block"}
    assert all("stop" not in r for r in rounds[:-1])
    if stop == "converged":
        assert len(rounds) >= 2 and rounds[-1]["probability"] < (1 + REPLAN_MIN_GAIN) * max(
            r["probability"] for r in rounds[:-1])
    assert _scans(plans[0]) == _scans(plans[1])
    assert plans[0].summary["replan_iterations"] == plans[1].summary["replan_iterations"]
