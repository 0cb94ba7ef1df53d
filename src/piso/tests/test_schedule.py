"""Timelines on the real sky: VLA, a GW170817-like field, December 2026."""

import re
from itertools import pairwise

import astropy.units as u
import numpy as np
import pytest
from astropy.coordinates import AltAz, SkyCoord, get_sun
from astropy.time import Time

from piso.plan import GALAXY_FIELDS, Plan, Pointing
from piso.schedule import ScheduleSettings, observable_mask, schedule_plan
from piso.telescopes import get_telescope
from piso.visibility import rise_set

VLA = get_telescope("vla")
RA0, DEC0 = 197.45, -23.38
START = Time("2026-12-14T11:00:00")  # 10:00 UTC is before the field rises (10:43)
MS = 1e-3


class _Row:
    """A scan seen as the rows the tests read (name, position, exposure, probability, extra)."""

    def __init__(self, scan):
        self.name, self.ra_deg, self.dec_deg = scan.name, scan.ra_deg, scan.dec_deg
        self.exposure_s, self.probability = scan.exposure_s, scan.probability
        self.extra = dict(scan.to_dict(), lst_start_h=scan.lst_start)


def _rows(plan):
    """The timeline of a scheduled plan, one row per scan."""
    return [_Row(s) for s in plan.scans]


def _pointing(name, ra, dec, exposure=240.0, probability=0.01):
    gal = {k: np.array([]) for k in GALAXY_FIELDS}
    gal["id"] = np.array([], dtype=str)
    return Pointing(name, float(ra), float(dec), float(exposure), probability, probability, gal,
                    extra={"note": "kept"})


def make_plan(n=20, method="piso", extra=(), seed=0, exposure=240.0):
    rng = np.random.default_rng(seed)
    pts = [_pointing(f"P{i:02d}", RA0 + rng.uniform(-4, 4), DEC0 + rng.uniform(-4, 4), exposure,
                     0.05 - 0.002 * i) for i in range(n)]
    pts += [_pointing(name, ra, dec, exposure, 1e-3) for name, ra, dec in extra]
    return Plan(pts, {"method": method, "budget_s": 3600.0, "band": "S"})


def _sun_radec(t):
    s = get_sun(t)
    return s.ra.deg, s.dec.deg


SUN_RA, SUN_DEC = _sun_radec(START)
EXTRA = [("SOUTH", RA0, -70.0), ("SUN", SUN_RA + 1.0, SUN_DEC)]


def _utc(text):
    return Time(text, format="isot", scale="utc")


def _astropy_altaz(ra, dec, times):
    frame = AltAz(obstime=times, location=VLA.location)
    c = SkyCoord(ra * u.deg, dec * u.deg).transform_to(frame)
    return c.az.deg, c.alt.deg


@pytest.fixture(scope="module")
def schedules():
    plan = make_plan(extra=EXTRA)
    out = {}
    for sib in (True, False):
        out[sib] = schedule_plan(plan, VLA, ScheduleSettings(start=START, slew_in_budget=sib),
                                 budget_s=3600 * u.s)
    return plan, out


def test_field_is_up_at_start():
    _, el = _astropy_altaz(RA0, DEC0, START)
    assert el > VLA.elevation_limit.to_value(u.deg)


@pytest.mark.parametrize("sib", [True, False])
def test_timeline_is_consistent(schedules, sib):
    _, plan = schedules
    plan = plan[sib]
    pts = _rows(plan)
    assert len(pts) >= 10
    assert _utc(pts[0].extra["start_utc"]) == START or (
        abs((_utc(pts[0].extra["start_utc"]) - START).sec - pts[0].extra["slew_s"]
            - pts[0].extra["wait_s"]) < MS)
    assert pts[0].extra["slew_deg"] == 0 and pts[0].extra["slew_s"] == 0
    for prev, p in pairwise(pts):
        gap = (_utc(p.extra["start_utc"]) - _utc(prev.extra["stop_utc"])).sec
        assert gap == pytest.approx(p.extra["slew_s"] + p.extra["wait_s"], abs=MS)
    for p in pts:
        dur = (_utc(p.extra["stop_utc"]) - _utc(p.extra["start_utc"])).sec
        assert dur == pytest.approx(p.exposure_s, abs=MS)
    assert plan.summary["end_utc"] == pts[-1].extra["stop_utc"]
    assert all(p.extra["note"] == "kept" for p in plan.pointings)
    assert plan.summary["total_slew_s"] == pytest.approx(sum(p.extra["slew_s"] for p in pts))


@pytest.mark.parametrize("sib", [True, False])
def test_slews_follow_the_cable_wrap(schedules, sib):
    """Each slew_s is SlewModel.slew_time from where the last scan ended."""
    _, plan = schedules
    model = VLA.slew_model()
    pts = _rows(plan[sib])
    for p in pts:
        for key in ("az_start_deg", "az_end_deg"):
            assert model.az_min <= p.extra[key] <= model.az_max
    for prev, p in pairwise(pts):
        t, az = model.slew_time(prev.extra["az_end_deg"], prev.extra["el_end_deg"],
                                p.extra["az_start_deg"], p.extra["el_start_deg"])
        assert p.extra["slew_s"] == pytest.approx(t, abs=1.0)
        assert az == pytest.approx(p.extra["az_start_deg"], abs=1e-3)


@pytest.mark.parametrize("sib", [True, False])
def test_elevation_above_limit_during_every_scan(schedules, sib):
    _, plan = schedules
    limit = VLA.elevation_limit.to_value(u.deg)
    for p in _rows(plan[sib]):
        t0, t1 = _utc(p.extra["start_utc"]), _utc(p.extra["stop_utc"])
        times = t0 + (t1 - t0) * np.linspace(0, 1, 5)
        az, el = _astropy_altaz(p.ra_deg, p.dec_deg, times)
        assert np.all(el >= limit)
        # the reported az/el agree with astropy's AltAz to 1 arcmin
        assert p.extra["el_start_deg"] == pytest.approx(el[0], abs=1 / 60)
        assert p.extra["el_end_deg"] == pytest.approx(el[-1], abs=1 / 60)
        for key, a in (("az_start_deg", az[0]), ("az_end_deg", az[-1])):
            d = (p.extra[key] - a + 180) % 360 - 180
            assert abs(d) * np.cos(np.radians(el[0])) < 1 / 60


def test_budget_both_modes(schedules):
    _, plan = schedules
    budget = 3600.0
    wall = plan[True].summary
    assert wall["slew_in_budget"] is True
    used = wall["total_exposure_s"] + wall["total_slew_s"] + wall["idle_s"]
    assert used <= budget + MS
    assert (_utc(wall["end_utc"]) - _utc(wall["start_utc"])).sec <= budget + MS
    apart = plan[False].summary
    assert apart["slew_in_budget"] is False
    assert apart["total_exposure_s"] + apart["idle_s"] <= budget + MS
    assert apart["total_exposure_s"] >= wall["total_exposure_s"]
    # 15 x 240 s fill the hour with slews outside it; inside it, fewer fit
    assert apart["total_exposure_s"] == pytest.approx(budget)
    assert wall["n_scheduled"] < apart["n_scheduled"]
    for s in (wall, apart):
        assert s["left_out"].get("budget spent", 0) > 0
        assert s["time_freed_s"] == pytest.approx(240.0 * len(s["left_out_pointings"]))
        assert s["n_scheduled"] + len(s["left_out_pointings"]) == 22
        assert s["band"] == "S" and s["method"] == "piso"  # other keys kept


def test_unobservable_reported(schedules):
    _, plan = schedules
    s = plan[True].summary
    assert s["left_out"]["unobservable: below declination limit"] == 1
    assert s["left_out"]["unobservable: never rises"] == 1  # not within the block
    why = {d["name"]: d["reason"] for d in s["left_out_pointings"]}
    assert why["SOUTH"] == "unobservable: below declination limit"
    assert why["SUN"] == "unobservable: never rises"
    names = {p.name for p in plan[True].pointings}
    assert not names & {"SOUTH", "SUN"}


def test_sun_too_close():
    # the Sun's neighbourhood rises at ~14 UTC, inside a 5 h block
    plan = make_plan(n=2, extra=EXTRA[1:])
    out = schedule_plan(plan, VLA, ScheduleSettings(start=START), budget_s=5 * 3600)
    assert out.summary["left_out"] == {"unobservable: sun too close": 1}
    assert [d["name"] for d in out.summary["left_out_pointings"]] == ["SUN"]


def test_nnls_first_sets_first_and_beats_rank_order():
    plan = make_plan(n=20, seed=4)
    kw = {"budget_s": 6 * 3600}
    piso = schedule_plan(plan, VLA, ScheduleSettings(start=START, order_by="sky"), **kw)
    rank = schedule_plan(plan, VLA, ScheduleSettings(start=START), keep_order=True, **kw)
    assert len(piso.pointings) == len(rank.pointings) == 20
    assert piso.summary["ordering"] == "nnls" and rank.summary["ordering"] == "rank"
    assert [p.name for p in rank.pointings] == [p.name for p in plan.pointings]
    assert piso.summary["total_slew_deg"] < 0.6 * rank.summary["total_slew_deg"]
    vis = rise_set(VLA, [p.ra_deg for p in plan.pointings], [p.dec_deg for p in plan.pointings],
                   START)
    first = plan.pointings[int(np.argmin(vis.set.jd))].name
    assert piso.pointings[0].name == first


def test_ranked_plan_keeps_rank_order_skipping_unobservable():
    plan = make_plan(n=12, method="ranked", extra=EXTRA)
    plan.pointings.insert(3, plan.pointings.pop())  # the Sun one among the ranks
    out = schedule_plan(plan, VLA, ScheduleSettings(start=START), budget_s=2 * 3600)
    got = [p.name for p in out.pointings]
    want = [p.name for p in plan.pointings if p.name not in ("SOUTH", "SUN")]
    assert got == want[:len(got)] and len(got) >= 10


def test_waits_for_rise_and_drops_what_sets():
    rise = rise_set(VLA, RA0, DEC0, Time("2026-12-14T09:00:00")).rise
    plan = make_plan(n=0, extra=[("A", RA0, DEC0), ("B", RA0 + 0.5, DEC0)])
    start = rise - 20 * u.min
    out = schedule_plan(plan, VLA, ScheduleSettings(start=start), budget_s=3600)
    first = _rows(out)[0]
    assert first.extra["wait_s"] > 0
    assert abs((_utc(first.extra["start_utc"]) - start).sec - first.extra["wait_s"]) < MS
    assert out.summary["idle_s"] >= first.extra["wait_s"]
    _, el = _astropy_altaz(first.ra_deg, first.dec_deg, _utc(first.extra["start_utc"]))
    assert el >= VLA.elevation_limit.to_value(u.deg) - 1 / 60  # refraction-free model, 1'
    no_wait = schedule_plan(plan, VLA, ScheduleSettings(start=start, rise_wait=False),
                            budget_s=3600)
    assert no_wait.pointings == [] and no_wait.summary["left_out"] == {
        "unobservable: not up at start": 2}
    # a block that starts 6 min before the field sets: one 240 s scan fits
    set_t = rise_set(VLA, RA0, DEC0, START).set
    near = make_plan(n=0, extra=[(f"L{i}", RA0 + 0.2 * i, DEC0) for i in range(3)])
    late = schedule_plan(near, VLA,
                         ScheduleSettings(start=set_t - 6 * u.min), budget_s=3600)
    assert late.summary["left_out"] == {"sets before it can be observed": 2}
    assert [p.name for p in late.pointings] == ["L0"]  # the first to set goes first
    for p in _rows(late):
        assert _utc(p.extra["stop_utc"]) <= _utc(p.extra["set_utc"])


def test_initial_position_slew():
    plan = make_plan(n=5)
    out = schedule_plan(plan, VLA, ScheduleSettings(start=START, initial_az=0 * u.deg,
                                                    initial_el=90 * u.deg), budget_s=3600)
    first = _rows(out)[0].extra
    assert first["slew_s"] > 60  # from the zenith down to ~15 deg elevation
    assert (_utc(first["start_utc"]) - START).sec == pytest.approx(first["slew_s"], abs=MS)
    t, _ = VLA.slew_model().slew_time(0.0, 90.0, first["az_start_deg"], first["el_start_deg"])
    assert first["slew_s"] == pytest.approx(t, abs=1.0)


def test_observable_mask():
    mask = observable_mask(VLA, [RA0, RA0, SUN_RA], [DEC0, -70.0, SUN_DEC], START,
                           START + 2 * u.h, min_duration=240 * u.s)
    assert mask.tolist() == [True, False, False]


@pytest.mark.parametrize("suffix", [".json", ".ecsv"])
def test_round_trip_keeps_schedule_fields(schedules, tmp_path, suffix):
    _, plan = schedules
    plan = plan[True]
    path = tmp_path / f"plan{suffix}"
    plan.write(path)
    back = Plan.read(path)
    assert [p.name for p in back.pointings] == [p.name for p in plan.pointings]
    keys = ("start_utc", "stop_utc", "lst_start_h", "slew_deg", "slew_s", "az_start_deg",
            "el_start_deg", "az_end_deg", "el_end_deg", "set_utc", "wait_s")
    assert [s.name for s in back.scans] == [s.name for s in plan.scans]
    for a, b in zip(_rows(plan), _rows(back)):
        for k in keys:
            if isinstance(a.extra[k], str):
                assert str(b.extra[k]) == a.extra[k]
            else:
                assert float(b.extra[k]) == pytest.approx(a.extra[k], rel=1e-12, abs=1e-12)
    for k in ("start_utc", "end_utc", "total_slew_deg", "total_slew_s", "slew_in_budget",
              "idle_s", "left_out", "left_out_pointings", "time_freed_s"):
        assert back.summary[k] == plan.summary[k]


# --- calibrator scans -------------------------------------------------------------------

from piso.calibrators import CalibratorSettings, read_vla_list  # noqa: E402
from piso.calibrators.select import acceptable  # noqa: E402


def _kind(p):
    return p.extra.get("kind", "target")


@pytest.fixture(scope="module")
def cal_schedules():
    rng = np.random.default_rng(7)
    pts = [_pointing(f"T{i:02d}", RA0 + rng.uniform(-12, 12), DEC0 + rng.uniform(-8, 8), 240.0, 0.01)
           for i in range(40)]
    pts.append(_pointing("LONG", RA0, DEC0, 1500.0, 0.2))  # longer than a 15 min cycle: split
    plan = Plan(pts, {"method": "piso", "band": "S", "telescope": "vla", "event": "TEST"})
    out = {}
    for sib in (True, False):
        for ordering in ("clustered", "global"):
            cs = CalibratorSettings(config="D", cycle_s=900.0, ordering=ordering)
            out[sib, ordering] = schedule_plan(plan, VLA, ScheduleSettings(start=START, slew_in_budget=sib,
                                                                           calibrators=cs), budget_s=4 * 3600)
    return plan, out


CAL_KEYS = [(True, "clustered"), (False, "clustered"), (True, "global")]


@pytest.mark.parametrize("key", CAL_KEYS)
def test_calibrator_timeline_is_consistent(cal_schedules, key):
    plan = cal_schedules[1][key]
    pts = _rows(plan)
    kinds = [_kind(p) for p in pts]
    assert kinds[0] == "flux" and kinds[-1] == "phase" and "target" in kinds
    first = pts[0].extra
    assert first["setup_s"] == 60.0
    assert (_utc(first["start_utc"]) - START).sec == pytest.approx(
        first["setup_s"] + first["slew_s"] + first["wait_s"], abs=MS)
    for prev, p in pairwise(pts):
        gap = (_utc(p.extra["start_utc"]) - _utc(prev.extra["stop_utc"])).sec
        assert gap == pytest.approx(p.extra["slew_s"] + p.extra["wait_s"], abs=MS)
    for p in pts:
        assert (_utc(p.extra["stop_utc"]) - _utc(p.extra["start_utc"])).sec == pytest.approx(p.exposure_s, abs=MS)
    s = plan.summary
    assert s["total_calibrator_s"] == pytest.approx(sum(p.exposure_s for p in pts if _kind(p) != "target"))
    assert s["total_exposure_s"] == pytest.approx(sum(p.exposure_s for p in pts if _kind(p) == "target"))
    budget = 4 * 3600
    if key[0]:
        assert (_utc(s["end_utc"]) - START).sec <= budget + MS
    else:
        assert s["total_exposure_s"] + s["total_calibrator_s"] + s["idle_s"] + s["setup_s"] <= budget + MS
    n_in = sum(1 for p in pts if _kind(p) == "target")
    n_long = sum(1 for p in pts if p.name == "LONG")
    assert n_long in (0, 3)  # LONG: 1500 s > 0.75 cycle, 3 parts, all or none (whole pointings)
    assert len(plan.pointings) + len(s["left_out_pointings"]) == 41
    assert n_in == len(plan.pointings) + (2 if n_long else 0)


@pytest.mark.parametrize("key", CAL_KEYS)
def test_every_target_within_cycle_of_phase_calibrator(cal_schedules, key):
    pts = _rows(cal_schedules[1][key])
    phase = [i for i, p in enumerate(pts) if _kind(p) == "phase"]
    for i, p in enumerate(pts):
        if _kind(p) != "target":
            continue
        before = max(j for j in phase if j < i)
        after = min(j for j in phase if j > i)
        assert pts[before].name == pts[after].name == p.extra["phase_calibrator"]
        span = (_utc(pts[after].extra["start_utc"]) - _utc(pts[before].extra["stop_utc"])).sec
        assert span <= 900.0 + MS
        assert all(_kind(pts[j]) == "target" for j in range(before + 1, after))


def test_chosen_calibrators_are_in_the_list_with_good_codes(cal_schedules):
    vla = read_vla_list()
    for plan in cal_schedules[1].values():
        for p in plan.pointings:
            if _kind(p) == "phase":
                rec = [c for c in vla if c.name == p.name and abs(c.ra_deg - p.ra_deg) < 1e-9]
                assert len(rec) == 1
                ok, code = acceptable(rec[0], "S", "D")
                assert ok and code == p.extra["calibrator_code"]
                assert p.extra["calibrator_flux_jy"] >= 0.2
                assert p.galaxies["id"].size == 0 and p.probability == 0
            elif _kind(p) == "flux":
                assert p.name in ("J1331+3030", "J0542+4951", "J0137+3309", "J0521+1638")


@pytest.mark.parametrize("key", CAL_KEYS)
def test_calibrator_scans_above_elevation_limit(cal_schedules, key):
    limit = VLA.elevation_limit.to_value(u.deg)
    model = VLA.slew_model()
    pts = _rows(cal_schedules[1][key])
    for p in pts:
        t0, t1 = _utc(p.extra["start_utc"]), _utc(p.extra["stop_utc"])
        _, el = _astropy_altaz(p.ra_deg, p.dec_deg, t0 + (t1 - t0) * np.linspace(0, 1, 5))
        assert np.all(el >= limit - 1 / 60)
    for prev, p in pairwise(pts):  # the same slew model to and from calibrators
        t, _ = model.slew_time(prev.extra["az_end_deg"], prev.extra["el_end_deg"],
                               p.extra["az_start_deg"], p.extra["el_start_deg"])
        assert p.extra["slew_s"] == pytest.approx(t, abs=1.0)


def test_clustered_ordering_observes_each_calibrator_group_once(cal_schedules):
    """Clustered: the targets of one phase calibrator are observed together (the antenna never comes
    back to a calibrator group it has left), at no loss of target time against the global order.
    (With the fewest-calibrators choice the global order is often grouped too, so the number of
    calibrator visits is no longer smaller by construction; 21 against 20 here.)"""
    _, out = cal_schedules
    c, g = out[True, "clustered"].summary, out[True, "global"].summary
    assert c["ordering"] == "clustered" and g["ordering"] == "nnls+calibrators"
    phase = [p.name for p in _rows(out[True, "clustered"]) if _kind(p) == "phase"]
    runs = [name for k, name in enumerate(phase) if k == 0 or name != phase[k - 1]]
    assert len(runs) == len(set(runs)) > 1
    assert c["total_exposure_s"] >= g["total_exposure_s"]
    assert c["probability"] >= g["probability"] - 1e-12


def test_long_target_split_in_parts(cal_schedules):
    pts = _rows(cal_schedules[1][True, "clustered"])
    parts = [p for p in pts if p.name == "LONG"]
    assert [p.extra["part"] for p in parts] == [1, 2, 3] and all(p.exposure_s == 500.0 for p in parts)
    assert sum(p.probability for p in parts) == pytest.approx(0.2)  # carried by the last part
    assert parts[-1].probability == pytest.approx(0.2)


@pytest.mark.parametrize("fmt", ["vla-opt", "csv", "json"])
def test_calibrator_schedule_exports_parse_back(cal_schedules, tmp_path, fmt):
    import json

    from astropy.table import Table

    from piso.export import render_schedule, schedule_table

    plan = cal_schedules[1][True, "clustered"]
    table = schedule_table(plan)
    assert set(table["kind"]) == {"target", "phase", "flux"}
    files = render_schedule(table, fmt, tmp_path / f"s.{fmt}")
    text = next(iter(files.values()))
    cal_names = {p.name for p in _rows(plan) if _kind(p) != "target"}
    if fmt == "vla-opt":
        rows = [ln.split(";") for ln in text.splitlines() if ln and not ln.startswith(("#", "*"))]
        assert all(len(r) == 11 for r in rows)
        flagged = {r[0] for r in rows if r[9] == "true"}
        assert flagged == cal_names
        assert all(r[9] == "" for r in rows if r[0] not in cal_names)
    elif fmt == "csv":
        back = Table.read(text, format="ascii.csv")
        assert list(back["kind"]) == [_kind(p) for p in _rows(plan)]
    else:
        back = json.loads(text)["pointings"]
        assert [r["name"] for r in back if r["kind"] != "target"] == [
            p.name for p in _rows(plan) if _kind(p) != "target"]


def test_meerkat_and_atca_calibrator_schedules(tmp_path):
    import yaml

    from piso.export import render_schedule, schedule_table

    for tel, band, fmt, t0 in (("meerkat", "L", "meerkat-astrokat", "2026-12-14T20:00:00"),
                               ("atca", "16cm", "atca-sched", "2026-12-14T12:30:00")):
        t = get_telescope(tel)
        rng = np.random.default_rng(3)
        pts = [_pointing(f"M{i}", 60 + rng.uniform(-5, 5), -50 + rng.uniform(-5, 5), 300.0) for i in range(12)]
        plan = Plan(pts, {"method": "piso", "band": band, "telescope": tel, "event": "TEST"})
        out = schedule_plan(plan, t, ScheduleSettings(start=Time(t0),
                                                      calibrators=CalibratorSettings()), budget_s=3 * 3600)
        kinds = [_kind(p) for p in _rows(out)]
        assert kinds.count("target") == 12 and kinds[-1] == "phase"
        flux = [p.name for p in _rows(out) if _kind(p) == "flux"]
        assert flux and set(flux) <= {"J1939-6342", "J0408-6545", "1934-638", "0407-658"}
        files = render_schedule(schedule_table(out), fmt, tmp_path / ("m.yaml" if tel == "meerkat" else "a.sch"))
        if tel == "meerkat":
            doc = yaml.safe_load(files[tmp_path / "m.yaml"])
            tags = [dict(kv.split("=", 1) for kv in line.split(", "))["tags"]
                    for line in doc["observation_loop"][0]["target_list"]]
            roles = {"target": {"target"}, "phase": {"gaincal"}, "flux": {"bpcal", "fluxcal", "delaycal"}}
            assert all(roles[k] <= set(t.split()) for t, k in zip(tags, kinds))  # astrokat's own tags
        else:
            text = files[tmp_path / "a.sch"]
            blocks = text.split("$SCAN*V5")[1:]
            code = None
            got = []
            for b in blocks:
                m = re.search(r"^CalCode=(.*)$", b, re.M)
                code = m.group(1) if m else code
                got.append(code == "C")
            assert got == [k != "target" for k in kinds]


def test_flux_calibrator_at_end_when_none_up_at_start():
    ra286, dec286 = 202.7845333, 30.5091552
    rise = rise_set(VLA, ra286, dec286, START).rise
    start = rise - 1 * u.h  # 3C286 rises an hour into the block
    # enough targets to fill the block: the end flux scan is reserved inside it
    plan = Plan([_pointing(f"E{i}", ra286 - 40 + 0.5 * i, 30.0) for i in range(40)], {"method": "piso", "band": "S"})
    out = schedule_plan(plan, VLA, ScheduleSettings(start=start, calibrators=CalibratorSettings(
        config="C", flux_calibrator="3C286")), budget_s=2 * 3600)
    kinds = [_kind(p) for p in _rows(out)]
    assert kinds[-1] == "flux" and kinds.count("flux") == 1 and kinds[0] == "phase"
    assert _rows(out)[-1].name == "J1331+3030"
    assert 10 < kinds.count("target") < 40
    assert (_utc(_rows(out)[-1].extra["stop_utc"]) - start).sec <= 2 * 3600 + MS
    forced = schedule_plan(plan, VLA, ScheduleSettings(start=start, calibrators=CalibratorSettings(
        config="C", phase_calibrator="J1331+3030", flux_at="none")), budget_s=2 * 3600)
    names = {p.name for p in forced.pointings if _kind(p) != "target"}
    assert names <= {"J1331+3030"}


def test_calibrators_off_is_the_old_schedule():
    plan = make_plan(n=15)
    a = schedule_plan(plan, VLA, ScheduleSettings(start=START), budget_s=3600)
    b = schedule_plan(plan, VLA, ScheduleSettings(start=START, calibrators=None), budget_s=3600)
    assert [p.name for p in a.pointings] == [p.name for p in b.pointings]
    assert a.summary["total_calibrator_s"] == 0 and a.summary["n_calibrator_scans"] == 0
    assert all(s.kind == "target" and s.setup_s == 0 for s in a.scans)
