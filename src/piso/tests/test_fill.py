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


@pytest.mark.parametrize("event,physical", [(0, False), (24, True)])
def test_auto_block_is_used_and_spare_time_keeps_the_invariants(shared_data, event, physical):
    """--start auto: >= 90 % of the block on source or calibrators (#0); on #24, whose region is
    up only ~6 h of the 7.5 h block, the block is used but for the time after its last pointing
    has set and the slews (within 5 %). The spare-time step keeps every invariant: whole
    pointings, every claimed galaxy reached, inside the block, summary = tables, only exposure added."""
    inputs, sett, plan = _block(shared_data, event, 1500)
    budget = 7.5 * 3600
    _check_block(plan, sett.start, budget)
    s = plan.summary
    spare = s["spare_time"]
    if physical:
        assert spare["after_last_set_s"] > 0.1 * budget
        lost = (spare["after_last_set_s"] + s["total_slew_s"]) / budget
        assert _use(plan) >= 1 - lost - 0.05, (spare, _use(plan))
        assert spare["n_deepened"] > 0 and spare["spare_left_s"] < spare["spare_s"]
    else:
        assert _use(plan) >= 0.9, (spare, _use(plan))
    planned = sum(float(p.extra.get("planned_exposure_s", p.exposure_s)) for p in plan.pointings)
    assert s["total_exposure_s"] == pytest.approx(planned + spare["extra_exposure_s"])
    from piso.pipeline import START_WAIT_S, opening_wait_s

    assert opening_wait_s(plan) < START_WAIT_S or s["auto_start_moved_s"] == 0  # moved, or moving did not help


def test_auto_start_does_not_wait_for_the_region(shared_data):
    """#24 rises hours after 'now': the auto start is near the best of the day (>= 95 %) and, by
    astropy's windows (piso.visibility.observable_window), galaxies with >= 10 % of the
    probability observable in the block are up within 15 min of its start; the earliest start
    near the best (what the old rule took) would have waited over an hour."""
    from astropy.time import TimeDelta

    from piso.catalogs.synthetic import uniform_in_volume
    from piso.localization import Localization
    from piso.pipeline import (AUTO_SHARE, AUTO_STEP_S, LEAD_SHARE, PlanRequest, observable_probability, prepare,
                               resolve_start)
    from piso.visibility import observable_window

    path = shared_data / "simulated" / "bns_hlv_design_24.multiorder.fits.gz"
    if not path.exists():
        pytest.skip("map missing")
    inputs = prepare(PlanRequest(skymap=str(path), catalog=uniform_in_volume(Localization.read(path), 1000, seed=1),
                                 time_budget=7.5 * u.h))
    start, how = resolve_start("auto", inputs, now=NOW)
    grid = observable_probability(inputs, np.arange(0.0, 86400.0, AUTO_STEP_S), NOW, weighted=True)
    off = (start - NOW).to_value(u.s)
    assert observable_probability(inputs, [off], NOW, weighted=True)[0] >= AUTO_SHARE * grid.max() - 1e-9
    pr, cat = inputs.problem, inputs.catalog

    def up_soon(t0):
        win = observable_window(inputs.telescope, cat.ra_deg[pr.index], cat.dec_deg[pr.index], t0,
                                t0 + TimeDelta(7.5 * 3600, format="sec"))
        need = np.maximum(inputs.exposure.on_axis_time_s(pr.distance_mpc), 60.0)
        ok = win.observable & (win.duration.to_value(u.s) >= need)
        lead = np.ma.filled((win.start - t0).to_value(u.s), np.inf)
        return pr.prob[ok & (lead <= AUTO_STEP_S)].sum() / pr.prob[ok].sum()

    assert up_soon(start) >= LEAD_SHARE * 0.9, how
    earliest = NOW + TimeDelta(AUTO_STEP_S * np.flatnonzero(grid >= AUTO_SHARE * grid.max())[0], format="sec")
    assert (start - earliest).to_value(u.h) > 1 and up_soon(earliest) == 0.0
