"""The observing block as one timeline model (issue 10): whole pointings, the cut by value,
one plan-file contract, the paper's start rule with calibrators, no import cycles."""

import ast
import json
from pathlib import Path

import astropy.units as u
import numpy as np
import pytest
from astropy.time import Time
from hypothesis import given, settings
from hypothesis import strategies as st

from piso.plan import GALAXY_FIELDS, Plan, Pointing
from piso.schedule import ScheduleSettings, schedule_plan, split_exposure
from piso.telescopes import get_telescope

VLA = get_telescope("vla")
START = Time("2026-12-14T11:00:00")
RA0, DEC0 = 197.45, -23.38
SRC = Path(__file__).resolve().parents[1]


# --- no import cycles -------------------------------------------------------------------

def _imports(root):
    """Module -> piso modules it imports, module level *and* inside functions (ast walk)."""
    mods = {}
    for f in root.rglob("*.py"):
        if "tests" in f.relative_to(root).parts:
            continue
        parts = list(f.relative_to(root.parent).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        mods[".".join(parts[:-1] if is_pkg else parts)] = (f, is_pkg)
    graph = {}
    for name, (f, is_pkg) in mods.items():
        pkg = name if is_pkg else name.rsplit(".", 1)[0]
        out = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                out |= {a.name for a in node.names if a.name in mods}
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")[:len(pkg.split(".")) - node.level + 1]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                if mod in mods:  # `from PKG import x` runs PKG/__init__ first: a dependency on PKG too
                    out.add(mod)
                out |= {f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in mods}
        graph[name] = out - {name}
    return graph


def _cycles(graph):
    index, low, stack, on, found, counter = {}, {}, [], set(), [], [0]

    def visit(v):  # Tarjan's strongly connected components
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return found


def test_no_import_cycles_even_inside_functions():
    graph = _imports(SRC)
    assert "piso.schedule" in graph and "piso.calibrators.schedule" in graph["piso.schedule"]
    assert _cycles(graph) == []
    # the checker finds a cycle when there is one
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == [["a", "b", "c"]]


# --- whole seconds ----------------------------------------------------------------------

@given(st.integers(60, 200_000), st.integers(1, 40))
@settings(max_examples=200, deadline=None)
def test_split_exposure_whole_seconds(total, parts):
    got = split_exposure(total, parts)
    assert len(got) == parts and sum(got) == total
    assert all(x == int(x) for x in got) and max(got) - min(got) <= 1


# --- the cut by value -------------------------------------------------------------------

def _pointing(name, ra, dec, exposure, probability):
    gal = {k: np.array([]) for k in GALAXY_FIELDS}
    gal["id"] = np.array([], dtype=str)
    return Pointing(name, float(ra), float(dec), float(exposure), probability, probability, gal)


def _overrunning_plan(seed=5, n=24):
    """Pointings in a 2-degree field (slews nearly equal) with values per second far apart."""
    rng = np.random.default_rng(seed)
    exposure = rng.choice([300.0, 600.0, 900.0], n)
    rate = 2.0 ** -rng.permutation(n)  # probability per second: all distinct, factor 2 apart
    return Plan([_pointing(f"P{i:02d}", RA0 + rng.uniform(-1, 1), DEC0 + rng.uniform(-1, 1), exposure[i],
                           float(rate[i] * exposure[i])) for i in range(n)],
                {"method": "piso", "band": "S", "telescope": "vla"})


def _tail_cut(plan, budget):
    """Independent tail cut: the block timed without end, then whole pointings up to the budget."""
    full = schedule_plan(plan, VLA, ScheduleSettings(start=START), budget_s=100 * budget)
    stop = {s.pointing: (Time(s.stop_utc) - START).sec for s in full.scans}
    return sum(p.probability for p in full.pointings if stop[p.name] <= budget + 1e-6)


@pytest.mark.parametrize("calibrators", [False, True])
def test_cut_drops_least_value_per_second(calibrators):
    from piso.calibrators.select import CalibratorSettings

    plan = _overrunning_plan()
    budget = 0.45 * sum(p.exposure_s for p in plan.pointings)
    cs = CalibratorSettings(config="D", cycle_s=1800.0) if calibrators else None
    out = schedule_plan(plan, VLA, ScheduleSettings(start=START, calibrators=cs), budget_s=budget)
    s = out.summary
    kept = {p.name for p in out.pointings}
    cut = [d["name"] for d in s["left_out_pointings"] if d["reason"] == "budget spent"]
    assert cut and kept and len(kept) + len(cut) == len(plan.pointings)
    rate = {p.name: p.probability / p.exposure_s for p in plan.pointings}
    # every pointing cut is worth less per second than every pointing kept, but for fillers:
    # a cut pointing may come back where it fits, so compare the best cut with the kept ones
    # it would have had to displace (those worth less than it must be fillers after it)
    worst_kept = min(rate[k] for k in kept)
    best_cut = max(rate[c] for c in cut)
    displaced = [k for k in kept if rate[k] < best_cut]
    assert best_cut < worst_kept or all(
        plan.pointings[[p.name for p in plan.pointings].index(k)].exposure_s
        <= min(plan.pointings[[p.name for p in plan.pointings].index(c)].exposure_s for c in cut
               if rate[c] > rate[k]) for k in displaced)
    # the block fits, every pointing is whole
    assert (Time(s["end_utc"]) - START).sec <= budget + 1e-6
    _check_whole(out)
    if not calibrators:
        assert out.probability >= _tail_cut(plan, budget) - 1e-12


def _check_whole(plan):
    """Every pointing's target scans add up to its exposure (whole seconds), parts 1..n."""
    by = {}
    for s in plan.scans:
        assert s.kind in ("target", "phase", "flux", "bandpass")
        assert s.exposure_s == int(s.exposure_s) and s.exposure_s > 0
        if s.kind == "target":
            by.setdefault(s.pointing, []).append(s)
    assert set(by) == {p.name for p in plan.pointings}
    for p in plan.pointings:
        parts = by[p.name]
        assert sum(s.exposure_s for s in parts) == pytest.approx(p.exposure_s)
        assert [s.part for s in parts] == list(range(1, len(parts) + 1))
        assert all(s.n_parts == len(parts) for s in parts)
        # every claimed galaxy is reached by the pointing's total exposure
        assert np.all(np.asarray(p.galaxies["time_needed_s"], float) <= p.exposure_s + 1e-6)


# --- plan files ---------------------------------------------------------------------------
# (the real-map blocks -- whole, reached, within budget, summary = tables, the start rule,
# growing with the budget -- are checked on every shared map in test_block_all_maps.py)

def test_old_json_plans_still_read(tmp_path):
    """Version 1 JSON (one row per scan under "pointings", split parts sharing a name)."""
    gal = {"id": "g1", "ra_deg": 1.0, "dec_deg": 2.0, "distance_mpc": 40.0, "offset_arcmin": 1.0,
           "beam_response": 0.9, "probability": 0.3, "time_needed_s": 500.0}
    rows = [{"name": "J0001+0001", "ra_deg": 0.3, "dec_deg": 1.0, "exposure_s": 90.0, "probability": 0.0,
             "beam_probability": 0.0, "kind": "phase", "start_utc": "2026-01-01T00:00:00.000",
             "stop_utc": "2026-01-01T00:01:30.000", "galaxies": []}]
    for i in range(2):
        rows.append({"name": "P001", "ra_deg": 1.0, "dec_deg": 2.0, "exposure_s": 300.0, "probability": 0.15,
                     "beam_probability": 0.1, "kind": None, "start_utc": f"2026-01-01T00:0{2 + 6 * i}:00.000",
                     "stop_utc": f"2026-01-01T00:0{7 + 6 * i}:00.000", "galaxies": [gal] if i == 0 else []})
    path = tmp_path / "old.json"
    path.write_text(json.dumps({"summary": {"method": "piso"}, "pointings": rows}))
    plan = Plan.read(path)
    assert [p.name for p in plan.pointings] == ["P001"]
    assert plan.pointings[0].exposure_s == 600.0 and plan.probability == pytest.approx(0.3)
    assert [s.kind for s in plan.scans] == ["phase", "target", "target"]


def test_auto_start_maximises_observable_probability(skymaps):
    """``observable_probability`` equals the astropy-based ``observable_mask`` count, and
    ``--start auto`` takes the earliest start within 95 % of the best of the next day."""
    from astropy.time import TimeDelta

    from piso.catalogs.synthetic import uniform_in_volume
    from piso.localization import Localization
    from piso.pipeline import AUTO_SHARE, PlanRequest, observable_probability, prepare, resolve_start
    from piso.visibility import observable_window

    path = skymaps / "S230518hbayestar.multiorder.fits"
    if not path.exists():
        pytest.skip("map missing")
    cat = uniform_in_volume(Localization.read(path), 5000, seed=2)
    inputs = prepare(PlanRequest(skymap=str(path), catalog=cat, time_budget=4 * u.h))
    pr = inputs.problem
    ra, dec = inputs.catalog.ra_deg[pr.index], inputs.catalog.dec_deg[pr.index]
    need = np.maximum(inputs.exposure.on_axis_time_s(pr.distance_mpc), inputs.exposure.minimum_s)
    now = Time("2026-12-15T00:00:00")
    offsets = np.arange(0.0, 86400.0, 3 * 3600.0)
    fast = observable_probability(inputs, offsets, now)
    for off, p in zip(offsets, fast):
        t0 = now + TimeDelta(off, format="sec")
        win = observable_window(inputs.telescope, ra, dec, t0, t0 + TimeDelta(4 * 3600, format="sec"))
        mask = win.observable & (win.duration.to_value(u.s) >= need)
        # the fast count ignores the Sun only
        assert p == pytest.approx(pr.prob[mask].sum(), abs=0.01 * pr.prob.sum())
    start, how = resolve_start("auto", inputs)
    off = (start - Time.now()).sec
    grid = observable_probability(inputs, np.arange(0.0, 86400.0, 900.0), Time.now(), weighted=True)
    got = observable_probability(inputs, [max(off, 0.0)], Time.now(), weighted=True)[0]
    assert got >= AUTO_SHARE * grid.max() - 1e-9 and "auto" in how or "now" in how


# --- the calibrator cache (issue 12) ---------------------------------------------------------

def test_calibrator_cache_gives_the_same_block():
    """The per-block calibrator cache changes nothing: a block timed with a cold cache and
    again with a warm one has the same scans."""
    from piso.calibrators import schedule as cal_schedule
    from piso.calibrators.select import CalibratorSettings

    plan = _overrunning_plan(n=12)
    sset = ScheduleSettings(start=START, calibrators=CalibratorSettings(config="D", cycle_s=1800.0))
    budget = 0.6 * sum(p.exposure_s for p in plan.pointings)
    cal_schedule._BLOCK_CACHE.clear()
    cold = schedule_plan(plan, VLA, sset, budget_s=budget)
    assert cal_schedule._BLOCK_CACHE  # filled
    warm = schedule_plan(plan, VLA, sset, budget_s=budget)
    key = lambda p: [(x.name, x.kind, x.start_utc, x.stop_utc, x.slew_s) for x in p.scans]  # noqa: E731
    assert key(cold) == key(warm) and any(x.kind == "phase" for x in cold.scans)

