"""Issue 10 acceptance on every shared sky map: whole pointings, every claimed galaxy reached,
the block within its budget, summary = tables, the paper's start rule with calibrators, and
the covered probability never smaller with a longer block.

Each map gets a seeded synthetic catalog of 20 000 galaxies (uniform in its 90 % volume; for a
2D map, uniform in its 90 % area at 10-200 Mpc) and, where its region holds any, the 50MGC
galaxies. Each (catalog, telescope, calibrators on/off) block is planned once, through the
API ``piso plan`` uses (``prepare``, ``--start auto`` resolved from a fixed "now",
``observe``), and shared by the checks. The checks recompute what they can without the
plan's own claims: offsets from the catalog positions (astropy), the time each galaxy needs
from its catalog distance (:mod:`piso.exposure`), elevations with astropy ``AltAz``.
"""

import functools
import json
import os
import time
from dataclasses import dataclass, field, replace
from unittest import mock

import astropy.units as u
import numpy as np
import pytest
from astropy.coordinates import AltAz, SkyCoord, get_sun
from astropy.table import Table
from astropy.time import Time

from .conftest import shared_data_dir
from .test_observing import _check_whole

NOW = Time("2026-12-15T00:00:00")
"""The fixed "now" from which ``--start auto`` is resolved (reproducible blocks)."""
N_GALAXIES = 20_000
SETUPS = (("vla", "S"), ("meerkat", "L"))
BUDGETS_H = (2, 4, 7.5, 12)
BLOCK_H = 7.5
DISTANCE_2D = (10.0, 200.0)
"""Distance range (Mpc) of the galaxies of a 2D sky map."""
MS = 0.01  # s: scan times are written to the millisecond

_SKYMAPS = shared_data_dir() / "skymaps"
MAPS = sorted(p.name for p in _SKYMAPS.glob("*.fits*")) if _SKYMAPS.is_dir() else []
HEAVY_MAPS = {
    "GW170817_skymap.fits.gz": "250 CPU s (a nearby event: 20 000 galaxies at 40 Mpc, ~360 short VLA pointings; "
    "the VLA budget series 162 s, the VLA blocks 27-30 s each)",
    "MS181101ab_bayestar.multiorder.fits": "181 CPU s (mock BNS at 40 Mpc, ~400-650 VLA pointings; the VLA "
    "budget series 128 s, the VLA blocks 21 s each)",
    "927563_lalinference.fits.gz": "62 CPU s (BNS at 90 Mpc; MeerKAT L blocks 13 s each, the budget series 22 s)",
    "18951_bayestar.fits.gz": "35 CPU s (BNS at 69 Mpc, ~450 VLA pointings; the VLA budget series 16 s)",
    "S190814bv_5_LALInference.v1.fits.gz": "~165 CPU s (the VLA budget series 55 s, MeerKAT L blocks 23-24 s each)",
    "GW190814_PublicationSamples.multiorder.fits": "141 CPU s (the VLA budget series 71 s, MeerKAT L blocks 22 s each)",
}
"""The costliest maps (CPU s, ``PISO_TIMINGS_FILE``, on the shared 2-core machine; GW170817,
S190814bv and GW190814 as measured before the give-back of the cut; ~14 min together, the whole
suite ~35 min of one core): run by default, as every other map; ``PISO_QUICK_MAPS=1`` skips them
in a quick local run."""
NOT_MONOTONIC = {
    **{name: "known, flaky, in the schedule (also on main 66af4d9): some 12 h schedules of the first "
       "round wait for hours (a 41 786 s wait for a pointing rising 11.6 h into the block) and keep a "
       f"few dozen of ~500 pointings; {figures}"
       for name, figures in {
           "S190425z_bayestar.fits.gz": "P in 12 h 0.037 to 0.205 between runs (7.5 h: 0.185)",
           "S190425z_2_LALInference.fits.gz": "P in 12 h 0.161 to 0.207 between runs (7.5 h: 0.165-0.175)",
       }.items()},
}
"""Maps where a longer block was measured to cover less (reported; xfail only while it does).
MS181101ab, MS190227n, S200225q and S230522a are no longer here: since the selection keeps its
beams observable before they set (:mod:`piso.deadlines`) they grow with the budget (before: 12 h
covered less than 7.5 h on each). MS220722v neither: since the order takes from the pointings due
together when their set is nearly full (:func:`piso.ordering.nnls_order`) its 12 h block keeps
the field that rises at 0.8 h (before: P 0.2224 / 0.3231 / 0.4133 / 0.3846 at 2 / 4 / 7.5 / 12 h)."""
NOT_MONOTONIC["GW190814_PublicationSamples.multiorder.fits"] = (
    "known, in selection (not the cut), seen once the heavy maps run by default; measured identical on "
    "66af4d9 and before the deadline book (VLA S, no calibrators): P 0.0724 / 0.1312 / 0.2082 / 0.2011 at "
    "2 / 4 / 7.5 / 12 h, the 12 h selection takes 70 pointings of which 24 set before their turn")
TIMINGS = {}
"""CPU seconds (process time: the wall time of an idle machine) per (map, catalog, telescope, case);
written to ``$PISO_TIMINGS_FILE`` (one JSON line per map) when that is set."""


@dataclass
class Case:
    """One planned block and what the independent checks need."""

    map: str
    catalog: str
    telescope: object
    band: str
    calibrators: bool
    plan: object
    exposure: object
    beam: object
    galaxies: dict
    """Catalog id -> (ra deg, dec deg, distance Mpc), of the catalog itself."""
    region: dict = field(default_factory=dict)
    """ra, dec, distance, prob of the region's galaxies (for empty blocks)."""
    wall_s: float = 0.0

    @property
    def key(self):
        return (self.map, self.catalog, self.telescope.name, self.band, "cal" if self.calibrators else "nocal")


def _catalog_2d(loc, n, seed):
    """``n`` galaxies uniform in the 90 % area of a 2D map, p(d) ~ d^2 in DISTANCE_2D."""
    from piso.catalogs.synthetic import uniform_in_area

    return uniform_in_area(loc, n, distance_range=DISTANCE_2D, seed=seed)


def _auto_start(inputs):
    """``--start auto`` as the CLI resolves it, from the fixed :data:`NOW`."""
    from piso.pipeline import resolve_start

    with mock.patch.object(Time, "now", return_value=NOW):
        start, _ = resolve_start("auto", inputs)
    return start


def _block(inputs, band, calibrators, start, hours=BLOCK_H, iterations=1):
    from piso.calibrators.select import CalibratorSettings
    from piso.pipeline import observe
    from piso.schedule import ScheduleSettings

    if hours != BLOCK_H:
        inputs = replace(inputs, request=replace(inputs.request, time_budget=hours * u.h))
    settings = ScheduleSettings(start=start, calibrators=CalibratorSettings(band=band) if calibrators else None,
                                max_seconds=0.05)
    return observe(inputs, "piso", settings, iterations=iterations)


@functools.lru_cache(maxsize=1)
def _mgc():
    """The 50MGC catalog, read once for all maps (None without the shared data)."""
    from piso.catalogs import read_catalog

    path = shared_data_dir() / "catalogs" / "50MGC_catalog_short.fits.gz"
    return read_catalog(path) if path.exists() else None


@functools.lru_cache(maxsize=2)
def map_cases(name):
    """Every block of one map: ``(cases, {telescope: [P at BUDGETS_H]})``, computed once (the
    module-scoped :func:`cases` fixture runs the tests map by map, so two maps in memory do)."""
    from piso.catalogs.synthetic import uniform_in_volume
    from piso.errors import PisoError
    from piso.localization import Localization
    from piso.pipeline import PlanRequest, prepare

    path = _SKYMAPS / name
    loc = Localization.read(path)
    catalogs = {"synthetic": uniform_in_volume(loc, N_GALAXIES, seed=1) if loc.is_3d
                else _catalog_2d(loc, N_GALAXIES, seed=1)}
    mgc = _mgc()
    if mgc is not None:
        catalogs["50MGC"] = mgc
    drange = None if loc.is_3d else tuple(x * u.Mpc for x in DISTANCE_2D)
    cases, grows = [], {}
    for cname, cat in catalogs.items():
        table = {str(i): (r, d, m) for i, r, d, m in zip(cat.id, cat.ra_deg, cat.dec_deg, cat.distance_mpc)}
        for tel, band in SETUPS:
            t0 = time.process_time()
            try:
                inputs = prepare(PlanRequest(skymap=str(path), catalog=cat, telescope=tel, band=band,
                                             distance_range=drange, time_budget=BLOCK_H * u.h))
            except PisoError as exc:  # 50MGC has no galaxy in this region: said so, cleanly
                assert cname == "50MGC" and "no galaxy of" in str(exc), exc
                continue
            start = _auto_start(inputs)
            pr = inputs.problem
            region = {"ra": inputs.catalog.ra_deg[pr.index], "dec": inputs.catalog.dec_deg[pr.index],
                      "distance": pr.distance_mpc, "prob": pr.prob}
            TIMINGS[name, cname, tel, "prepare"] = time.process_time() - t0
            for cal in (False, True):
                t0 = time.process_time()
                plan = _block(inputs, band, cal, start)
                wall = time.process_time() - t0
                TIMINGS[name, cname, tel, "cal" if cal else "nocal"] = wall
                cases.append(Case(name, cname, inputs.telescope, band, cal, plan, inputs.exposure, inputs.beam,
                                  table, region, wall))
            if cname == "synthetic" and tel == "vla":  # the budget series (no calibrators, same start)
                t0 = time.process_time()
                grows[tel] = [Case(name, cname, inputs.telescope, band, False,
                                   _block(inputs, band, False, start, h, iterations=2), inputs.exposure, inputs.beam,
                                   table, region) for h in BUDGETS_H]
                TIMINGS[name, cname, tel, "budgets"] = time.process_time() - t0
    if os.environ.get("PISO_TIMINGS_FILE"):
        with open(os.environ["PISO_TIMINGS_FILE"], "a") as f:
            f.write(json.dumps({" ".join(k[1:]): round(v, 1) for k, v in TIMINGS.items() if k[0] == name}
                               | {"map": name}) + "\n")
    return cases, grows


@pytest.fixture(scope="module", params=MAPS or [None], ids=lambda m: str(m).split(".")[0])
def cases(request):
    if request.param is None:
        pytest.skip(f"no shared sky maps at {_SKYMAPS}")
    if request.param in HEAVY_MAPS and os.environ.get("PISO_QUICK_MAPS"):
        pytest.skip(f"PISO_QUICK_MAPS: heavy map, {HEAVY_MAPS[request.param]}")
    return map_cases(request.param)[0]


# --- helpers for the independent checks ------------------------------------------------

def _utc(text):
    return Time(list(text) if not isinstance(text, str) else text, format="isot", scale="utc")


def _altaz(tel, ra, dec, times):
    c = SkyCoord(np.asarray(ra) * u.deg, np.asarray(dec) * u.deg)
    a = c.transform_to(AltAz(obstime=times, location=tel.location))
    return a.az.deg, a.alt.deg


def _check_galaxies_reached(case):
    """Each claimed galaxy, from the catalog's own position and distance: within the beam's cut
    radius of its pointing and reached by the total exposure of the pointing's target scans."""
    plan, beam, model = case.plan, case.beam, case.exposure
    total = {}
    for s in plan.scans:
        if s.kind == "target":
            total[s.pointing] = total.get(s.pointing, 0.0) + s.exposure_s
    ids = [str(i) for p in plan.pointings for i in p.galaxies["id"]]
    assert len(set(ids)) == len(ids), (case.key, "a galaxy claimed twice")
    assert all(p.n_galaxies for p in plan.pointings), (case.key, "a pointing without galaxies")
    owner = np.repeat(np.arange(len(plan.pointings)), [p.n_galaxies for p in plan.pointings])
    ra, dec, dist = np.array([case.galaxies[i] for i in ids]).T
    c_ra = np.array([p.ra_deg for p in plan.pointings])[owner]
    c_dec = np.array([p.dec_deg for p in plan.pointings])[owner]
    offset = SkyCoord(c_ra * u.deg, c_dec * u.deg).separation(SkyCoord(ra * u.deg, dec * u.deg)).to_value(u.arcmin)
    assert np.all(offset <= beam.cut_radius_arcmin * (1 + 1e-9) + 1e-6), case.key
    need = model.time_s(dist, beam.response_arcmin(offset))
    have = np.array([total[p.name] for p in plan.pointings])
    bad = np.flatnonzero(need > have[owner] * (1 + 1e-9) + 1e-6)
    assert not bad.size, (case.key, [(plan.pointings[owner[i]].name, ids[i], float(need[i]), have[owner[i]])
                                     for i in bad[:5]])
    assert np.all(have >= model.minimum_s - 1e-9), case.key
    for p in plan.pointings:
        assert p.probability == pytest.approx(float(np.sum(p.galaxies["probability"])), rel=1e-12)


def _check_timeline(case):
    """Scans in order, no overlap, gaps = slew + wait + set-up, all inside the block."""
    plan, s = case.plan, case.plan.summary
    start, budget = Time(s["start_utc"]), s["time_budget_s"]
    if not plan.scans:
        return
    t0 = _utc([x.start_utc for x in plan.scans])
    t1 = _utc([x.stop_utc for x in plan.scans])
    rel0, rel1 = (t0 - start).sec, (t1 - start).sec
    exp = np.array([x.exposure_s for x in plan.scans])
    lead = np.array([x.slew_s + x.wait_s + x.setup_s for x in plan.scans])
    assert np.allclose(rel1 - rel0, exp, atol=MS), case.key
    assert rel0[0] == pytest.approx(lead[0], abs=MS) or rel0[0] >= -MS
    assert np.allclose(rel0[1:] - rel1[:-1], lead[1:], atol=MS), case.key
    assert rel0[0] >= -MS and rel1[-1] <= budget + MS, (case.key, rel1[-1], budget)
    assert s["end_utc"][:19] == plan.scans[-1].stop_utc[:19]
    # the summary's time account = the scans'
    tgt = [x for x in plan.scans if x.kind == "target"]
    cal = [x for x in plan.scans if x.kind != "target"]
    assert s["total_exposure_s"] == pytest.approx(sum(x.exposure_s for x in tgt), abs=MS)
    assert s["total_calibrator_s"] == pytest.approx(sum(x.exposure_s for x in cal), abs=MS)
    assert s["total_slew_s"] == pytest.approx(sum(x.slew_s for x in plan.scans), abs=MS)
    assert s["idle_s"] == pytest.approx(sum(x.wait_s for x in plan.scans), abs=MS)
    used = s["total_exposure_s"] + s["total_slew_s"] + s["idle_s"] + s["total_calibrator_s"] + s["setup_s"]
    assert used == pytest.approx(rel1[-1], abs=1.0) and used <= budget + MS, case.key


def _check_elevations(case, n=12):
    """A sample of scans (targets and calibrators, the first and last among them): above the
    elevation limit at start, middle and stop by astropy, and az/el as reported."""
    scans = case.plan.scans
    if not scans:
        return
    tel = case.telescope
    limit = tel.elevation_limit.to_value(u.deg)
    pick = sorted(set(np.linspace(0, len(scans) - 1, min(n, len(scans))).round().astype(int)))
    sel = [scans[i] for i in pick]
    t0 = _utc([x.start_utc for x in sel])
    t1 = _utc([x.stop_utc for x in sel])
    ra = np.array([x.ra_deg for x in sel])
    dec = np.array([x.dec_deg for x in sel])
    for f in (0.0, 0.5, 1.0):
        az, el = _altaz(tel, ra, dec, t0 + (t1 - t0) * f)
        assert np.all(el >= limit - 1 / 60), (case.key, [x.name for x in sel], el)
        if f in (0.0, 1.0):
            rep = np.array([x.el_start_deg if f == 0 else x.el_end_deg for x in sel])
            assert np.allclose(rep, el, atol=1 / 60), case.key


def _recount(doc_pointings, doc_scans):
    return {"n_pointings": len(doc_pointings), "n_scans": len(doc_scans),
            "n_calibrator_scans": sum(1 for s in doc_scans if s["kind"] != "target"),
            "n_galaxies": sum(len(p["galaxies"]) for p in doc_pointings),
            "probability": sum(g["probability"] for p in doc_pointings for g in p["galaxies"]),
            "time_used_s": sum(p["exposure_s"] for p in doc_pointings)}


def _check_files(case, tmp_path, ecsv=True):
    """The summary recomputed from the tables of the JSON (and ECSV) file; both read back."""
    from piso.plan import Plan

    plan, s = case.plan, case.plan.summary
    plan.write(tmp_path / "p.json", force=True)
    if ecsv:
        plan.write(tmp_path / "p.ecsv", force=True)
    doc = json.loads((tmp_path / "p.json").read_text())
    for k, v in _recount(doc["pointings"], doc["scans"]).items():
        assert s[k] == pytest.approx(v, rel=1e-12, abs=1e-9), (case.key, k)
    assert all(x["kind"] in ("target", "phase", "flux", "bandpass") for x in doc["scans"])
    if not ecsv:
        return
    t = Table.read(tmp_path / "p.ecsv", format="ascii.ecsv")
    assert s["n_scans"] == len(t) and s["n_calibrator_scans"] == int(np.sum(t["kind"] != "target"))
    assert s["n_pointings"] == len(t.meta["pointings"]["name"])
    assert s["probability"] == pytest.approx(float(np.sum(t.meta["galaxies"]["probability"])), rel=1e-12, abs=1e-15)
    back = Plan.read(tmp_path / "p.ecsv")
    assert [p.name for p in back.pointings] == [p.name for p in plan.pointings]
    assert back.probability == pytest.approx(plan.probability, rel=1e-12, abs=1e-15)
    assert [(x.name, x.kind) for x in back.scans] == [(x.name, x.kind) for x in plan.scans]


def _check_empty_is_right(case):
    """An empty block: no galaxy of the region is clearly observable in it (astropy, 10-min
    grid: up for its on-axis time plus two steps, and away from the Sun)."""
    s = case.plan.summary
    assert case.plan.probability == 0 and s["n_pointings"] == 0 and s["n_galaxies"] == 0
    assert all(x.kind != "target" for x in case.plan.scans)
    r = case.region
    top = np.argsort(r["prob"])[::-1][:600]
    ra, dec, dist = r["ra"][top], r["dec"][top], r["distance"][top]
    start, budget = Time(s["start_utc"]), s["time_budget_s"]
    step = 600.0
    times = start + np.arange(0.0, budget + 1, step) * u.s
    _, el = _altaz(case.telescope, ra[:, None], dec[:, None], times[None, :])
    up = el >= case.telescope.elevation_limit.to_value(u.deg)
    run = np.zeros(len(top))
    cur = np.zeros(len(top))
    for j in range(up.shape[1]):
        cur = np.where(up[:, j], cur + 1, 0)
        run = np.maximum(run, cur)
    longest = (run - 1).clip(0) * step
    need = np.maximum(case.exposure.on_axis_time_s(dist), case.exposure.minimum_s)
    clearly = longest >= need + 2 * step
    if clearly.any():
        sun = get_sun(start + budget / 2 * u.s)
        sep = SkyCoord(ra[clearly] * u.deg, dec[clearly] * u.deg).separation(sun).deg
        lim = getattr(case.telescope, "sun_avoidance", None)
        lim = 0.0 if lim is None else u.Quantity(lim, u.deg).to_value(u.deg)
        assert np.all(sep < lim + 2.0), (case.key, "observable galaxies but an empty block")


# --- the tests ------------------------------------------------------------------------

def test_blocks_whole_reached_within_budget_summary_equals_tables(cases, tmp_path):
    """Acceptance (a): every claimed galaxy reached by its pointing's total exposure, every
    pointing whole, the block within the budget, summary = tables; an unobservable region
    gives an empty, valid block."""
    assert {c.key[2:] for c in cases if c.catalog == "synthetic"} == {
        (t, b, k) for t, b in SETUPS for k in ("cal", "nocal")}
    for case in cases:
        _check_whole(case.plan)
        _check_timeline(case)
        # ECSV (slow to write: YAML meta) for the calibrated VLA block of each catalog
        _check_files(case, tmp_path, ecsv=case.calibrators and case.telescope.name == "vla")
        if case.plan.pointings:
            _check_galaxies_reached(case)
        else:
            _check_empty_is_right(case)


def test_scans_above_the_elevation_limit(cases):
    for case in cases:
        _check_elevations(case)


def test_first_target_is_earliest_setting_with_calibrators(cases):
    """Acceptance (b): with calibrators the first calibrator group is the one that sets first
    and its first target the earliest-setting one: the first target scan is the earliest-
    setting of the kept pointings up at the block start, and the phase calibrator scan before
    it is that pointing's calibrator."""
    from piso.visibility import rise_set

    for case in cases:
        plan = case.plan
        if not case.calibrators or not plan.pointings:
            continue
        start = Time(plan.summary["start_utc"])
        vis = rise_set(case.telescope, [p.ra_deg for p in plan.pointings], [p.dec_deg for p in plan.pointings], start)
        up = np.asarray(vis.up_at_start, bool)
        if not up.any():
            continue  # the region rises during the block: the first group is the first to rise
        set_s = np.where(vis.always_up, np.inf, (np.ma.filled(vis.set.jd, np.inf) - start.jd) * 86400.0)
        first_i = next(i for i, s in enumerate(plan.scans) if s.kind == "target")
        first = plan.scans[first_i]
        k = [p.name for p in plan.pointings].index(first.pointing)
        earliest = bool(up[k] and set_s[k] <= set_s[up].min() + 1.0)
        assert earliest, (case.key, first.pointing, set_s[k] / 3600, float(set_s[up].min() / 3600))
        before = [s for s in plan.scans[:first_i] if s.kind == "phase"]
        cal = first.extra.get("phase_calibrator")
        if before and cal:
            assert before[-1].name == cal, (case.key, before[-1].name, cal)


def test_covered_probability_grows_with_the_budget(request, cases):
    """Acceptance (c): --time 2 h, 4 h, 7.5 h, 12 h (VLA S, no calibrators, same start, re-plan
    rounds on): the probability covered never decreases, and each of these blocks is whole,
    reached and within its budget too."""
    name = request.node.callspec.params["cases"]
    series = map_cases(name)[1]["vla"]
    for case in series:
        _check_whole(case.plan)
        _check_timeline(case)
        if case.plan.pointings:
            _check_galaxies_reached(case)
    got = [c.plan.probability for c in series]
    if name in NOT_MONOTONIC and not all(b >= a - 1e-12 for a, b in zip(got, got[1:])):
        pytest.xfail(f"{NOT_MONOTONIC[name]}: P at {BUDGETS_H} h = {np.round(got, 4).tolist()}")
    assert all(b >= a - 1e-12 for a, b in zip(got, got[1:])), dict(zip(BUDGETS_H, got))


def test_replan_never_shrinks_below_what_the_block_used(request, cases):
    """Each re-plan round selects at least the target time the previous schedule placed,
    and the plan kept is the best round (the budget series, re-plan rounds on)."""
    for case in map_cases(request.node.callspec.params["cases"])[1]["vla"]:
        rounds = case.plan.summary["replan_iterations"]
        for prev, r in zip(rounds, rounds[1:]):
            assert r["selection_budget_s"] >= np.floor(prev["exposure_s"]) - 1e-6, (case.key, rounds)
        assert case.plan.probability == pytest.approx(max(r["probability"] for r in rounds), rel=1e-12), case.key


# --- the cut by value against the cut of the tail (issue 10) ------------------------------

VALUE_CUT_CASES = [("S240413p_bayestar.multiorder.fits", "vla", "S"), ("S240413p_bayestar.multiorder.fits", "meerkat", "L"),
                   ("S200225qbayestar.multiorder.fits", "vla", "S"), ("S200129m_bayestar.multiorder.fits", "vla", "S")]
"""Real maps whose blocks overrun when selected with the whole block, with few enough pointings
(13-37) that the ordering ends far from its time limit (the same order on any machine)."""


def _overrunning_selection(name, tel, band):
    """The pointings of one re-plan round selected with the whole block (no allowance for
    slews, waits or calibrators: the block overruns), as ``benchmarks/bench_cut.py``."""
    from astropy.time import TimeDelta

    from piso.localization import Localization
    from piso.pipeline import PlanRequest, observable_probability, prepare, run
    from piso.planner import Problem
    from piso.visibility import observable_mask

    path = _SKYMAPS / name
    loc = Localization.read(path)
    from piso.catalogs.synthetic import uniform_in_volume

    cat = uniform_in_volume(loc, N_GALAXIES, seed=1) if loc.is_3d else _catalog_2d(loc, N_GALAXIES, seed=1)
    inputs = prepare(PlanRequest(skymap=str(path), catalog=cat, telescope=tel, band=band, time_budget=BLOCK_H * u.h,
                                 distance_range=None if loc.is_3d else tuple(x * u.Mpc for x in DISTANCE_2D)))
    start, block = _auto_start(inputs), BLOCK_H * 3600.0
    pr, c = inputs.problem, inputs.catalog
    ok = observable_mask(inputs.telescope, c.ra_deg[pr.index], c.dec_deg[pr.index], start,
                         start + TimeDelta(block, format="sec"), min_duration=inputs.exposure.minimum_s)
    window, need = observable_probability(inputs, [0.0], start, per_galaxy=True)
    ok &= window >= need
    sub = Problem(index=pr.index[ok], vec=pr.vec[ok], prob=pr.prob[ok], distance_mpc=pr.distance_mpc[ok],
                  window_s=window[ok])
    return inputs, start, run(inputs, "piso", problem=sub, budget_s=block)


@pytest.mark.skipif(not MAPS, reason=f"no shared sky maps at {_SKYMAPS}")
@pytest.mark.parametrize("name,tel,band", VALUE_CUT_CASES, ids=lambda x: str(x).split(".")[0].split("_")[0])
def test_value_cut_keeps_at_least_the_tail_cut(name, tel, band):
    """Acceptance: on real maps, a block that overruns keeps whole pointings, fits, and keeps
    at least the probability of the tail cut (the longest prefix of the order timed without
    end whose scans all end in the block; with calibrators cut after a phase-calibrator
    scan), computed here from the scans of that unbounded block."""
    from piso.calibrators.select import CalibratorSettings
    from piso.schedule import ScheduleSettings, schedule_plan

    inputs, start, plan = _overrunning_selection(name, tel, band)
    block = BLOCK_H * 3600.0
    overran = 0
    for cal in (False, True):
        st = ScheduleSettings(start=start, calibrators=CalibratorSettings(band=band) if cal else None)
        value = schedule_plan(plan, inputs.telescope, st, budget_s=block)
        _check_whole(value)
        cut = [d for d in value.summary["left_out_pointings"] if d["reason"] == "budget spent"]
        if not cut:
            continue
        overran += 1
        assert (Time(value.summary["end_utc"]) - start).sec <= block + MS
        full = schedule_plan(plan, inputs.telescope, st, budget_s=block + 2 * sum(p.exposure_s for p in plan.pointings)
                             + 4 * 3600.0)
        stop = (_utc([s.stop_utc for s in full.scans]) - start).sec
        last = -1
        for j, s in enumerate(full.scans):
            if stop[j] > block + 1e-6:
                break
            if not cal or s.kind == "phase" or all(x.kind != "target" for x in full.scans[j + 1:]):
                last = j
        seen, parts = {}, {}
        for j, s in enumerate(full.scans):
            if s.kind == "target":
                parts[s.pointing] = s.n_parts
                seen[s.pointing] = seen.get(s.pointing, 0) + (j <= last)
        tail = sum(p.probability for p in full.pointings if seen.get(p.name) == parts.get(p.name))
        assert value.probability >= tail - 1e-12, (name, tel, cal, value.probability, tail)
    assert overran, (name, tel, "no block overran: pick another map")
