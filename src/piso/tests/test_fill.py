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


def _sim_inputs(shared_data, event, n):
    """Inputs of a shared simulated map with ``n`` synthetic galaxies in its 90 % volume (7.5 h)."""
    from piso.catalogs.synthetic import uniform_in_volume
    from piso.localization import Localization
    from piso.pipeline import PlanRequest, prepare

    path = shared_data / "simulated" / f"bns_hlv_design_{event}.multiorder.fits.gz"
    if not path.exists():
        pytest.skip(f"{path.name} missing")
    return prepare(PlanRequest(skymap=str(path), catalog=uniform_in_volume(Localization.read(path), n, seed=1),
                               time_budget=7.5 * u.h))


def _block(shared_data, event, n):
    from piso.calibrators.select import CalibratorSettings
    from piso.pipeline import observe_auto, resolve_start
    from piso.schedule import ScheduleSettings

    inputs = _sim_inputs(shared_data, event, n)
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


def _use_from_scans(plan):
    """Share of the block on source or calibrators (with set-up), from the scans alone."""
    on = sum(x.exposure_s + x.setup_s for x in plan.scans)
    return on / plan.summary["budget_s"]


@pytest.mark.parametrize("event", [0, 24])
def test_auto_block_is_used_and_spare_time_keeps_the_invariants(shared_data, event):
    """--start auto: >= 90 % of the block on source or calibrators, the figure recomputed from the
    scans (#0; #24, whose region is up only ~6 h, over the block that ends when it sets). The
    spare-time step keeps every invariant: whole pointings, every claimed galaxy reached, inside
    the block, summary = tables, only exposure added."""
    inputs, sett, plan = _block(shared_data, event, 1500 if event == 0 else 5000)
    budget = plan.summary["budget_s"]
    _check_block(plan, sett.start, budget)
    s = plan.summary
    spare = s["spare_time"]
    assert _use(plan) == pytest.approx(_use_from_scans(plan)) and _use(plan) >= 0.9, (spare, _use(plan))
    planned = sum(float(p.extra.get("planned_exposure_s", p.exposure_s)) for p in plan.pointings)
    assert s["total_exposure_s"] == pytest.approx(sum(p.exposure_s for p in plan.pointings))
    # deepened (spare time, efficiency rule): only exposure added to what was planned
    assert s["total_exposure_s"] - planned >= spare["extra_exposure_s"] - 1.0
    from piso.pipeline import START_WAIT_S, opening_wait_s

    assert opening_wait_s(plan) < START_WAIT_S or s["auto_start_moved_s"] == 0  # moved, or moving did not help


def _altitudes(inputs, t0, hours, step_s=600.0):
    """Elevation (deg) of the region's galaxies every ``step_s`` from ``t0`` over ``hours``, by
    astropy's AltAz (no refraction), shape (times, galaxies); and the times (s from t0)."""
    from astropy.coordinates import AltAz, SkyCoord
    from astropy.time import TimeDelta

    pr, cat = inputs.problem, inputs.catalog
    dt = np.arange(0.0, hours * 3600.0 + 1.0, step_s)
    times = t0 + TimeDelta(dt, format="sec")
    sky = SkyCoord(cat.ra_deg[pr.index] * u.deg, cat.dec_deg[pr.index] * u.deg)
    frame = AltAz(obstime=times[:, None], location=inputs.telescope.location)
    return sky[None, :].transform_to(frame).alt.deg, dt


def _inside_dec(inputs):
    tel, pr, cat = inputs.telescope, inputs.problem, inputs.catalog
    dec = cat.dec_deg[pr.index]
    return (dec >= u.Quantity(tel.dec_min).to_value(u.deg)) & (dec <= u.Quantity(tel.dec_max).to_value(u.deg))


def test_auto_block_ends_when_the_region_sets(shared_data, tmp_path):
    """#24's region is up ~6 h a day at the VLA: no 7.5 h block keeps it up. The auto block ends
    at its last scan (or when its last galaxy sets) and says so: block length = requested - given
    back, the scans end inside it, and by astropy's AltAz no galaxy the block left uncovered is
    above the elevation limit from then to the requested end (the block use recomputed from the
    scans over the block as it ended); the longest time the region is up from any start of the next
    24 h (brute force on AltAz, 10 min steps) is what the summary reports, and short of 7.5 h."""
    inputs, sett, plan = _block(shared_data, 24, 1000)
    s = plan.summary
    be = s["block_end"]
    assert be["requested_s"] == 7.5 * 3600 and s["budget_s"] == be["block_s"] == be["requested_s"] - be["returned_s"]
    assert be["returned_s"] >= 300 and "given back" in be["note"]
    from piso.cli.report import summary_rows

    rows = dict(summary_rows(plan))
    assert "given back" in rows and "region is up only" in rows["given back"]
    # the plan files keep it, and the plots draw the block as it ended
    from piso import planview
    from piso.plan import Plan

    for ext in ("json", "ecsv"):
        path = tmp_path / f"p.{ext}"
        plan.write(path)
        back = Plan.read(path)
        assert back.summary["block_end"]["returned_s"] == pytest.approx(be["returned_s"])
        t0, t1 = planview.block_edges(back)
        assert (t1 - t0).to_value(u.s) == pytest.approx(s["budget_s"], abs=1e-3)
    assert max((Time(x.stop_utc) - sett.start).to_value(u.s) for x in plan.scans) <= s["budget_s"] + 1e-3
    assert abs((Time(s["block_end_utc"]) - sett.start).to_value(u.s) - s["budget_s"]) < 1e-3
    lim = u.Quantity(inputs.telescope.elevation_limit).to_value(u.deg)
    alt, dt = _altitudes(inputs, sett.start, 7.5, 300.0)
    inside = _inside_dec(inputs)
    after = dt > s["budget_s"] + 60.0
    assert after.any()
    up_after = ((alt[after] > lim) & inside).any(axis=0)
    # the block ends at its last scan (the spare-time step deepened what it could): what is still
    # up after it is only galaxies the block covered, none it left uncovered
    claimed = np.isin(np.asarray(inputs.catalog.id)[inputs.problem.index].astype(str),
                      np.concatenate([np.asarray(p.galaxies["id"]).astype(str) for p in plan.pointings]))
    assert inputs.problem.prob[up_after & ~claimed].sum() <= 1e-3 * inputs.problem.prob.sum()
    last_scan = max((Time(x.stop_utc) - sett.start).to_value(u.s) for x in plan.scans)
    assert s["budget_s"] == pytest.approx(np.ceil(last_scan), abs=1.0) or inputs.problem.prob[up_after].sum() <= \
        1e-3 * inputs.problem.prob.sum()
    assert _use(plan) == pytest.approx(_use_from_scans(plan))
    # the region's span (first rise to last set, any galaxy) for each start in the next 24 h
    alt, dt = _altitudes(inputs, sett.start, 24 + 7.5, 600.0)
    up = ((alt > lim) & inside).any(axis=1)
    spans = []
    for a in np.arange(0.0, 86400.0, 900.0):
        w = (dt >= a) & (dt <= a + 7.5 * 3600)
        t = dt[w][up[w]]
        spans.append(t.max() - t.min() if t.size else 0.0)
    assert max(spans) < 7.5 * 3600 - 1800
    assert be["region_up_longest_s"] == pytest.approx(max(spans), abs=1800.0)
    assert be["region_up_s"] == pytest.approx(spans[0], abs=1800.0)


def test_auto_start_against_a_brute_force_scan_of_starts(skymaps):
    """On a real map, each start of the next 24 h (15 min steps) scored by brute force on astropy
    AltAz (10 min samples): each galaxy counts with its probability x the share of the block it is
    up when that is at least its own time. The auto start scores within 95 % of the best start
    (less the sampling error), and no earlier start near the best has the region up at once
    (galaxies with 10 % of the probability observable in its block up within 15 min)."""
    from piso.catalogs.synthetic import uniform_in_volume
    from piso.localization import Localization
    from piso.pipeline import AUTO_SHARE, AUTO_STEP_S, LEAD_SHARE, PlanRequest, prepare, resolve_start

    path = skymaps / "S230518hbayestar.multiorder.fits"
    if not path.exists():
        pytest.skip("map missing")
    block = 7.5 * 3600
    inputs = prepare(PlanRequest(skymap=str(path), catalog=uniform_in_volume(Localization.read(path), 600, seed=3),
                                 time_budget=block * u.s))
    pr = inputs.problem
    need = np.maximum(inputs.exposure.on_axis_time_s(pr.distance_mpc), inputs.exposure.minimum_s)
    lim = u.Quantity(inputs.telescope.elevation_limit).to_value(u.deg)
    alt, dt = _altitudes(inputs, NOW, 24 + 7.5, 600.0)
    up = (alt > lim) & _inside_dec(inputs)
    score, lead = [], []
    for a in np.arange(0.0, 86400.0, AUTO_STEP_S):
        w = (dt >= a) & (dt < a + block)
        u_ = up[w]
        # longest run of samples up inside the block, per galaxy (600 s per sample)
        run, best = np.zeros(u_.shape[1]), np.zeros(u_.shape[1])
        for row in u_:
            run = np.where(row, run + 600.0, 0.0)
            best = np.maximum(best, run)
        ok = best >= need
        score.append(float((pr.prob * ok * np.minimum(best, block) / block).sum()))
        first = np.where(u_.any(axis=0), np.argmax(u_, axis=0) * 600.0, np.inf)
        p_ok = pr.prob[ok].sum()
        lead.append(pr.prob[ok & (first <= AUTO_STEP_S)].sum() >= LEAD_SHARE * p_ok if p_ok > 0 else False)
    score = np.array(score)
    start, how = resolve_start("auto", inputs, now=NOW)
    off = (start - NOW).to_value(u.s)
    k = int(np.floor(off / AUTO_STEP_S))
    tol = 600.0 / block * pr.prob.sum()  # one sample of up time per galaxy
    assert max(score[k], score[min(k + 1, score.size - 1)]) >= AUTO_SHARE * score.max() - 2 * tol, (how, score)
    for j in range(max(0, k - 1)):
        if score[j] >= AUTO_SHARE * score.max() + 2 * tol:
            assert not lead[j], (j, how)  # an earlier start near the best would have waited


def test_efficiency_rule_holds_on_every_scan_and_says_what_it_costs(shared_data):
    """The efficiency rule on #14 (a mosaic of short scans, slews ~12 % of the block): every target
    scan belongs to a pointing exposed >= k x the block's mean slew before a target scan
    (recomputed from the scans), at most 5 % of the probability given up against the same block
    without the rule, more time on source or calibrators, and the block stays whole and reached."""
    from piso.calibrators.select import CalibratorSettings
    from piso.observing.fill import EFFICIENCY_MAX_LOSS, SCAN_EFFICIENCY
    from piso.pipeline import observe
    from piso.schedule import ScheduleSettings

    inputs = _sim_inputs(shared_data, 14, 5000)
    # no time-limited local search: the same order in both blocks, whatever the machine's load
    sett = ScheduleSettings(start=Time("2026-12-15T19:00:00"), calibrators=CalibratorSettings(band="S"),
                            max_seconds=0.0)
    off = observe(inputs, "piso", sett, spare_time="none")
    on = observe(inputs, "piso", sett, efficiency=SCAN_EFFICIENCY)
    eff = on.summary["scan_efficiency"]
    assert eff["applied"] and eff["n_lengthened"] > 0, eff
    _check_block(on, sett.start, 7.5 * 3600)
    tslew = [x.slew_s for x in on.scans if x.kind == "target"]
    assert eff["overhead_s"] == pytest.approx(np.mean(tslew))
    exp = {p.name: p.exposure_s for p in on.pointings}
    for x in on.scans:
        if x.kind == "target":
            assert exp[x.pointing] >= eff["k"] * np.mean(tslew) - 0.5
    assert eff["probability_before"] == pytest.approx(off.probability)
    assert on.probability == pytest.approx(eff["probability_after"])
    assert on.probability >= (1 - EFFICIENCY_MAX_LOSS) * off.probability
    assert _use(on) > _use(off)
    assert str(round(100 * (on.probability - off.probability) / off.probability, 1)) in eff["note"]


def test_auto_start_does_not_wait_for_the_region(shared_data):
    """#24 rises hours after 'now': the auto start is near the best of the day (>= 95 %) and, by
    astropy's windows (piso.visibility.observable_window), galaxies with >= 10 % of the
    probability observable in the block are up within 15 min of its start; the earliest start
    near the best (what the old rule took) would have waited over an hour."""
    from astropy.time import TimeDelta

    from piso.pipeline import (AUTO_SHARE, AUTO_STEP_S, LEAD_SHARE, observable_probability,
                               resolve_start)
    from piso.visibility import observable_window

    inputs = _sim_inputs(shared_data, 24, 1000)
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


# --- the efficiency rule on synthetic blocks ---------------------------------------------------


def _fake_schedule(budget_s, slew_s):
    """A stand-in for schedule_plan: each target scan costs ``slew_s`` before it; the pointings
    of most probability per second of block are kept while they fit, in the plan's order."""
    from piso.observing.scans import Scan
    from piso.plan import Plan

    def schedule(plan):
        ps = list(plan.pointings)
        value = sorted(range(len(ps)), key=lambda i: -ps[i].probability / (ps[i].exposure_s + slew_s))
        keep, used = set(), 0.0
        for i in value:
            if used + ps[i].exposure_s + slew_s <= budget_s:
                keep.add(i)
                used += ps[i].exposure_s + slew_s
        kept = [p for i, p in enumerate(ps) if i in keep]
        scans = [Scan(name=p.name, kind="target", ra_deg=p.ra_deg, dec_deg=p.dec_deg, exposure_s=p.exposure_s,
                      pointing=p.name, slew_s=slew_s, probability=p.probability) for p in kept]
        summary = dict(plan.summary, budget_s=budget_s, total_slew_s=slew_s * len(kept), total_calibrator_s=0.0,
                       total_exposure_s=float(sum(p.exposure_s for p in kept)), block_used_s=used, idle_s=0.0)
        return Plan(pointings=kept, summary=summary, scans=scans)

    return schedule


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(1e-4, 0.05), st.integers(20, 150)), min_size=2, max_size=40),
       st.integers(5, 25), st.floats(0.5, 1.5))
def test_efficiency_rule_invariants(rows, slew_s, fill):
    """Whatever it does, the rule never shortens a pointing nor adds one; when it keeps its block
    every pointing is >= k x the block's mean slew, the block has more time on source and at
    most EFFICIENCY_MAX_LOSS of the probability is given up; else the block is the one given."""
    from piso.observing.fill import EFFICIENCY_MAX_LOSS, scan_efficiency
    from piso.plan import Plan, Pointing

    ps = [Pointing(name=f"P{i:03d}", ra_deg=0.0, dec_deg=0.0, exposure_s=float(t), probability=p,
                   beam_probability=p, galaxies={"id": np.array(["g"]), "time_needed_s": np.array([float(t)])})
          for i, (p, t) in enumerate(rows)]
    budget = fill * sum(p.exposure_s + slew_s for p in ps)
    schedule = _fake_schedule(budget, float(slew_s))
    plan = schedule(Plan(pointings=ps, summary={}))
    if not plan.pointings:
        return
    got, info = scan_efficiency(plan, schedule)
    before = {p.name: p.exposure_s for p in plan.pointings}
    orig = {p.name: p.exposure_s for p in ps}
    assert {p.name for p in got.pointings} <= set(orig)
    assert all(p.exposure_s >= orig[p.name] for p in got.pointings)
    if got is plan:
        assert info["probability_after"] == pytest.approx(plan.probability)
        if info.get("applied"):
            assert all(t >= info["k"] * slew_s - 1e-6 for t in before.values())  # held already
        return
    assert info["applied"] and info["holds"]
    assert all(p.exposure_s >= info["k"] * slew_s - 0.5 for p in got.pointings)
    assert got.probability >= (1 - EFFICIENCY_MAX_LOSS) * plan.probability - 1e-12
    assert got.summary["total_exposure_s"] > plan.summary["total_exposure_s"]
    assert info["probability_after"] == pytest.approx(got.probability)


def test_efficiency_rule_by_selection_on_a_slew_bound_mosaic(shared_data):
    """#20 with --start auto (a mosaic of short scans, slews > 10 % of the block): the block is
    selected again with a longer shortest exposure and then has >= 90 % of the block on source or
    calibrators (more than the first block), recomputed from the scans, at most
    EFFICIENCY_MAX_LOSS of the probability of the first block (before any efficiency rule) given
    up; every pointing is at least that exposure, the summary's settings say so, and the block is
    whole, reached and inside its budget."""
    from piso.calibrators.select import CalibratorSettings
    from piso.observing.fill import EFFICIENCY_MAX_LOSS
    from piso.pipeline import block_use, observe_auto, resolve_start
    from piso.schedule import ScheduleSettings

    inputs = _sim_inputs(shared_data, 20, 5000)
    start, _ = resolve_start("auto", inputs, now=NOW)
    plan, sett = observe_auto(inputs, "piso", ScheduleSettings(start=start, calibrators=CalibratorSettings(band="S")))
    s = plan.summary
    eff = s["scan_efficiency"]
    kept = [t for t in eff["reselected"] if t["kept"]]
    assert kept, eff["reselected"]
    floor = kept[-1]["min_exposure_s"]
    assert floor > inputs.exposure.minimum_s
    _check_block(plan, sett.start, s["budget_s"])
    assert all(p.exposure_s >= floor for p in plan.pointings)
    assert s["settings"]["min_exposure_s"] == pytest.approx(floor)
    assert _use_from_scans(plan) == pytest.approx(block_use(s))
    assert block_use(s) >= 0.9 and block_use(s) > eff["block_use_first"]
    assert kept[-1]["block_use"] == pytest.approx(block_use(s))
    assert plan.probability == pytest.approx(kept[-1]["probability"])
    assert plan.probability >= (1 - EFFICIENCY_MAX_LOSS) * eff["probability_first"]
