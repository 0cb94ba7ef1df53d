"""The timeline's fast paths (issue 12) give the reference results: the scalar slew and
cable-wrap choice are the array formulas, the scan memo changes no scan, the calibrator
candidate cache changes no block."""

import numpy as np
import pytest
from astropy.time import Time
from hypothesis import given, settings
from hypothesis import strategies as st

from piso.plan import GALAXY_FIELDS, Plan, Pointing
from piso.schedule import ScheduleSettings, schedule_plan
from piso.telescopes import get_telescope

VLA = get_telescope("vla")
START = Time("2026-12-14T11:00:00")
RA0, DEC0 = 197.45, -23.38


def _overrunning_plan(seed=5, n=16):
    """Pointings in a 2-degree field with values per second far apart (cut by value)."""
    rng = np.random.default_rng(seed)
    exposure = rng.choice([300.0, 600.0, 900.0], n)
    rate = 2.0 ** -rng.permutation(n)
    gal = {k: np.array([]) for k in GALAXY_FIELDS}
    gal["id"] = np.array([], dtype=str)
    pts = [Pointing(f"P{i:02d}", float(RA0 + rng.uniform(-1, 1)), float(DEC0 + rng.uniform(-1, 1)),
                    float(exposure[i]), float(rate[i] * exposure[i]), float(rate[i] * exposure[i]), dict(gal))
           for i in range(n)]
    return Plan(pts, {"method": "piso", "band": "S", "telescope": "vla"})


def _approach_reference(m, mid, az_track, el0, cur, slack=0.0):
    """The cable-wrap side chosen with numpy arrays (the formula before the scalar path)."""
    wrap = lambda a, b: (np.asarray(b, float) - np.asarray(a, float) + 180.0) % 360.0 - 180.0  # noqa: E731
    steps = np.concatenate([[0.0], np.cumsum(wrap(az_track[:-1], az_track[1:]))])
    cands = az_track[0] % 360.0 + 360.0 * np.arange(-3, 4)
    if np.isfinite(m.az_min):
        ok = (cands + steps.min() >= m.az_min - 1e-9) & (cands + steps.max() <= m.az_max + 1e-9)
        if not ok.any():
            ok = (cands >= m.az_min) & (cands <= m.az_max)
        cands = cands[ok]
    if cur is None:
        az0 = cands[np.argmin(np.abs(cands - mid))]
        return float(az0), float(az0 + steps[-1]), 0.0
    t = np.atleast_1d(m.move_time(cands - cur[0], np.full(cands.size, el0 - cur[1])))
    i = int(np.argmin(t))
    if slack > 0:
        hidden = np.flatnonzero(t <= max(slack, t[i]) + 1e-9)
        i = int(hidden[np.argmin(np.abs(cands[hidden] - cur[0]))])
    return float(cands[i]), float(cands[i] + steps[-1]), float(t[i])


@settings(max_examples=80, deadline=None)
@given(st.floats(0, 360), st.floats(-3, 3), st.integers(2, 12), st.floats(-90, 450), st.floats(8, 89),
       st.floats(8, 89), st.booleans(), st.floats(0, 400), st.sampled_from(["vla", "meerkat"]))
def test_approach_is_the_array_formula(az0, rate, n, cur_az, cur_el, el0, has_cur, slack, name):
    from piso.observing.timeline import Antenna

    m = get_telescope(name).slew_model()
    ant = Antenna(m)
    track = (az0 + rate * np.arange(n)) % 360.0
    cur = (float(np.clip(cur_az, m.az_min, m.az_max)), cur_el) if has_cur else None
    assert ant.approach(track, el0, cur, slack) == _approach_reference(m, ant.mid, track, el0, cur, slack)


@pytest.mark.parametrize("calibrators", [False, True])
def test_scan_memo_gives_the_same_block(calibrators, monkeypatch):
    """Timing every scan again (no memo) gives the same scans as the memoised timeline."""
    from piso.calibrators.select import CalibratorSettings
    from piso.observing import timeline

    plan = _overrunning_plan(n=16)
    cs = CalibratorSettings(config="D", cycle_s=1800.0) if calibrators else None
    sset = ScheduleSettings(start=START, calibrators=cs)
    budget = 0.5 * sum(p.exposure_s for p in plan.pointings)
    monkeypatch.setattr("piso.ordering._time", _NoClock())  # the ordering's result: not time-limited
    fast = schedule_plan(plan, VLA, sset, budget_s=budget)
    monkeypatch.setattr(timeline, "MEMO", False)
    ref = schedule_plan(plan, VLA, sset, budget_s=budget)
    key = lambda p: [(x.name, x.kind, x.start_utc, x.stop_utc, x.slew_s, x.wait_s, x.az_start_deg,  # noqa: E731
                      x.el_end_deg) for x in p.scans]
    assert key(fast) == key(ref) and fast.summary["left_out"] == ref.summary["left_out"]
    assert fast.summary["cut_iterations"] and len(fast.pointings) < len(plan.pointings)


class _NoClock:
    """A clock that never moves: the ordering runs to its kick and patience limits."""

    @staticmethod
    def perf_counter():
        return 0.0


def test_calibrator_candidate_cache_gives_the_same_block():
    """Blocks timed with the candidate and block caches cold and warm have the same scans."""
    from piso.calibrators import schedule as cal_schedule
    from piso.calibrators.select import CalibratorSettings

    plan = _overrunning_plan(n=12)
    sset = ScheduleSettings(start=START, calibrators=CalibratorSettings(config="D", cycle_s=1800.0))
    budget = 0.6 * sum(p.exposure_s for p in plan.pointings)
    key = lambda p: [(x.name, x.kind, x.start_utc, x.stop_utc, x.slew_s) for x in p.scans]  # noqa: E731
    got = []
    for cold in (True, False):
        if cold:
            cal_schedule._BLOCK_CACHE.clear()
            cal_schedule._CAND_CACHE.clear()
        got.append(schedule_plan(plan, VLA, sset, budget_s=budget))
        assert cal_schedule._CAND_CACHE
    assert key(got[0]) == key(got[1]) and any(x.kind == "phase" for x in got[0].scans)
