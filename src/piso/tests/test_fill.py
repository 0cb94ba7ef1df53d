"""The spare-time step (piso.observing.fill) and block use with --start auto (issue 10)."""

import astropy.units as u
import numpy as np
import pytest
from astropy.time import Time
from hypothesis import given, settings
from hypothesis import strategies as st

from piso.observing.fill import deepen_exposures

# --- the allocation -------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(1e-4, 1.0), st.integers(60, 3000), st.integers(0, 20000)),
                min_size=1, max_size=12),
       st.integers(0, 40000))
def test_deepen_only_adds_within_caps_and_the_extra(rows, extra):
    p, t0, cap = (np.array(x, float) for x in zip(*rows))
    t = deepen_exposures(p, t0, float(extra), cap)
    assert np.all(t >= t0) and np.all(t - t0 <= cap + 1e-9)
    assert np.sum(t - t0) <= extra + 1e-6
    assert np.all(t == np.round(t))  # whole seconds (t0 are whole)
    # nothing left on the table: either the extra is given (to the second per pointing) or every cap is full
    assert np.sum(t - t0) >= min(extra, cap.sum()) - p.size - 1e-6


def test_deepen_is_the_optimum_of_sum_p_sqrt_t():
    """Against scipy's SLSQP on max sum p sqrt(t/t0), t0 <= t <= t0 + cap, sum(t - t0) <= extra."""
    from scipy.optimize import minimize

    rng = np.random.default_rng(3)
    for _ in range(5):
        n = 6
        p = rng.uniform(0.01, 0.3, n)
        t0 = rng.uniform(60, 900, n).round()
        cap = rng.uniform(0, 4000, n).round()
        extra = float(rng.uniform(500, 6000))

        def f(x):
            return -np.sum(p * np.sqrt((t0 + x) / t0))

        res = minimize(f, np.full(n, min(extra / n, cap.min())), method="SLSQP", bounds=list(zip(np.zeros(n), cap)),
                       constraints=[{"type": "ineq", "fun": lambda x: extra - x.sum()}], options={"ftol": 1e-12})
        t = deepen_exposures(p, t0, extra, cap)
        assert f(t - t0) <= res.fun + 1e-3 * abs(res.fun) * 1e-2 + n * np.max(p / (2 * t0)), (t - t0, res.x)


# --- on the shared simulated maps ------------------------------------------------------------

NOW = Time("2026-12-15T11:30:00")


def _block(shared_data, event, n):
    from piso.calibrators.select import CalibratorSettings
    from piso.catalogs.synthetic import uniform_in_volume
    from piso.localization import Localization
    from piso.pipeline import PlanRequest, observe_auto, prepare, resolve_start
    from piso.schedule import ScheduleSettings

    path = shared_data / "simulated" / f"bns_hlv_design_{event}.multiorder.fits.gz"
    if not path.exists():
        pytest.skip(f"{path.name} missing")
    cat = uniform_in_volume(Localization.read(path), n, seed=1)
    inputs = prepare(PlanRequest(skymap=str(path), catalog=cat, time_budget=7.5 * u.h))
    start, _ = resolve_start("auto", inputs, now=NOW)
    sett = ScheduleSettings(start=start, calibrators=CalibratorSettings(band="S"), max_seconds=0.3)
    plan, sett = observe_auto(inputs, "piso", sett)
    return inputs, sett, plan


def _use(plan):
    s = plan.summary
    return (s["total_exposure_s"] + s["total_calibrator_s"] + s["setup_s"]) / s["budget_s"]


def _check_block(plan, start, budget_s):
    """Whole pointings, every claimed galaxy reached, inside the block, summary = tables."""
    by = {}
    for s in plan.scans:
        assert s.exposure_s == int(s.exposure_s) and s.exposure_s > 0
        if s.kind == "target":
            by.setdefault(s.pointing, []).append(s)
    assert set(by) == {p.name for p in plan.pointings}
    for p in plan.pointings:
        assert sum(s.exposure_s for s in by[p.name]) == pytest.approx(p.exposure_s)
        assert [s.part for s in by[p.name]] == list(range(1, len(by[p.name]) + 1))
        assert np.all(np.asarray(p.galaxies["time_needed_s"], float) <= p.exposure_s + 1e-6)
        if "planned_exposure_s" in p.extra:  # deepened: only more exposure, depth as stated
            assert p.exposure_s > p.extra["planned_exposure_s"]
            assert p.extra["depth_factor"] == pytest.approx(np.sqrt(p.extra["planned_exposure_s"] / p.exposure_s))
    end = max(Time(s.stop_utc) for s in plan.scans)
    assert (end - start).to_value(u.s) <= budget_s + 1e-3
    s = plan.summary
    assert s["n_pointings"] == len(plan.pointings) and s["n_scans"] == len(plan.scans)
    assert s["probability"] == pytest.approx(sum(p.probability for p in plan.pointings))
    assert s["n_galaxies"] == sum(p.n_galaxies for p in plan.pointings)
    assert s["total_exposure_s"] == pytest.approx(sum(x.exposure_s for x in plan.scans if x.kind == "target"))
    used = sum(x.exposure_s + x.slew_s + x.wait_s + x.setup_s for x in plan.scans)
    assert used == pytest.approx(s["block_used_s"], abs=2.0)


@pytest.mark.parametrize("event", [12, 24])
def test_auto_block_is_used_and_spare_time_keeps_the_invariants(shared_data, event):
    """--start auto: >= 90 % of the block on source or calibrators, or the shortfall is the
    time after the region has set plus the slews (physical); deepening keeps every invariant
    and the same pointings and probability as the block without it."""
    from piso.observing.fill import use_spare_time

    inputs, sett, plan = _block(shared_data, event, 1500)
    budget = 7.5 * 3600
    _check_block(plan, sett.start, budget)
    s = plan.summary
    spare = s["spare_time"]
    lost_physically = (spare.get("after_last_set_s", 0.0) + s["total_slew_s"]) / budget
    assert _use(plan) >= min(0.9, 1 - lost_physically - 0.1), (s["spare_time"], _use(plan))
    # the block without the spare-time step: same pointings and probability, less on source
    import copy

    plain = copy.deepcopy(plan)
    for p in plain.pointings:
        p.exposure_s = float(p.extra.get("planned_exposure_s", p.exposure_s))
    if spare["n_deepened"]:
        assert spare["extra_exposure_s"] > 0
        assert s["total_exposure_s"] == pytest.approx(sum(p.exposure_s for p in plain.pointings)
                                                      + spare["extra_exposure_s"])
    again = use_spare_time(plan, inputs.telescope, sett, budget_s=budget, mode="none")
    assert again.probability == plan.probability
