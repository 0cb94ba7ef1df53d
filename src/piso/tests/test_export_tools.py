"""The exports judged by the observatories' own tools, on plans of shared sky maps.

* MeerKAT: SARAO's astrokat simulates the observation YAML offline (``astrokat-observe.py
  --yaml``): every scan of the plan must be tracked, in order, for at least its planned time;
  ``katpoint.Catalogue`` parses the CSV (aliases, tags, flux models).
* ATCA: ``cabb_scheduler`` reads the ``.sch`` back: every scan, its CalCode, scan type and the
  CABB frequency set-up; the ``.mos`` companion schedule has its Mosaic scans.
* VLA: the SCT text has one source line per distinct source.

The tools are snapshots in ``../shared/reference/tools`` (test judges only, unpacked into a
temporary folder); these tests skip when that folder or katpoint is missing.
"""

import os
import re
import subprocess
import sys
import tarfile

import astropy.units as u
import numpy as np
import pytest

from piso.export import render_schedule, schedule_table
from piso.export._common import kinds as kinds_of

from .conftest import shared_data_dir

TOOLS = shared_data_dir().parent / "reference" / "tools"
MAPS = ("S190425z_bayestar.fits.gz", "S230518hbayestar.multiorder.fits", "S200105ae.fits.gz")


@pytest.fixture(scope="module")
def tools(tmp_path_factory):
    if not TOOLS.is_dir():
        pytest.skip(f"observatory tools not found at {TOOLS}")
    for mod in ("katpoint", "ephem", "future", "yaml", "requests"):
        pytest.importorskip(mod)
    root = tmp_path_factory.mktemp("tools")
    for name in ("astrokat-ebafe30.tar.gz", "cabb-schedule-api-7068629.tar.gz"):
        with tarfile.open(TOOLS / name) as tar:
            tar.extractall(root, filter="data")
    return root


_PLANS = {}


def plan_of(skymaps, name, telescope, band):
    """A calibrated, scheduled PISO plan of a shared map (1.5 h block, 800 synthetic galaxies)."""
    key = (name, telescope, band)
    if key not in _PLANS:
        from piso.calibrators.select import CalibratorSettings
        from piso.catalogs.synthetic import uniform_in_volume
        from piso.localization import Localization
        from piso.pipeline import PlanRequest, observe, prepare, resolve_start
        from piso.schedule import ScheduleSettings

        path = skymaps / name
        cat = uniform_in_volume(Localization.read(path), 800, seed=7)
        inputs = prepare(PlanRequest(skymap=path, catalog=cat, telescope=telescope, band=band,
                                     time_budget=1.5 * u.h))
        start, _ = resolve_start("auto", inputs)
        settings = ScheduleSettings(start=start, calibrators=CalibratorSettings(band=band))
        _PLANS[key] = observe(inputs, "piso", settings)
    return _PLANS[key]


# --- MeerKAT: astrokat and katpoint ------------------------------------------------------------

_TRACK = re.compile(r"Initialising Track (.+) (\S+) for ([\d.]+) sec")
_DONE = re.compile(r"Tracked (\S+) for (\d+) seconds")


def astrokat_scans(log):
    """(name, seconds tracked) of every scan astrokat simulated, in order."""
    out, pending = [], None
    for line in log.splitlines():
        m = _TRACK.search(line)
        if m:
            pending = m.group(2)
            continue
        m = _DONE.search(line)
        if m and pending is not None and m.group(1) == pending:
            out.append((pending, int(m.group(2))))
            pending = None
    return out


@pytest.mark.parametrize("name", MAPS)
def test_astrokat_simulates_every_scan(tools, skymaps, tmp_path, name):
    import katpoint
    import yaml

    plan = plan_of(skymaps, name, "meerkat", "L")
    table = schedule_table(plan)
    assert len(table) >= 5 and "phase" in kinds_of(table)
    files = render_schedule(table, "meerkat-astrokat", tmp_path / "plan.yaml")
    for path, text in files.items():
        path.write_text(text)
    env = dict(os.environ, PYTHONPATH=str(tools / "astrokat"))
    run = subprocess.run([sys.executable, str(tools / "astrokat" / "scripts" / "astrokat-observe.py"),
                          "--yaml", str(tmp_path / "plan.yaml")], capture_output=True, text=True, env=env,
                         cwd=tmp_path, timeout=120)
    log = run.stdout + run.stderr
    assert run.returncode == 0, log[-2000:]
    assert "outside LST range" not in log
    doc = yaml.safe_load((tmp_path / "plan.yaml").read_text())
    planned = [dict(p.split("=", 1) for p in line.split(", "))
               for line in doc["observation_loop"][0]["target_list"]]
    got = astrokat_scans(log)
    # every scan of the plan, in the plan's order, for at least its planned time on source
    assert len(got) >= len(planned) == len(table)
    for (gname, secs), want in zip(got, planned):
        assert gname == want["name"].split("|")[0].strip()
        assert secs >= float(want["duration"]) - 1
    # astrokat's own tags: the flux calibrator is its bandpass, flux and delay calibrator
    tags = {want["name"].split("|")[0].strip(): set(want["tags"].split()) for want in planned}
    for row, kind in zip(table, kinds_of(table)):
        key = next(k for k in tags if k.endswith(str(row["name"])))
        assert {"flux": {"bpcal", "fluxcal", "delaycal"}, "phase": {"gaincal"},
                "target": {"target"}}[kind] <= tags[key]
    # katpoint parses the catalogue: one target per source, positions as planned, flux models
    cat = katpoint.Catalogue(open(tmp_path / "plan.csv"))
    lines = [ln for ln in (tmp_path / "plan.csv").read_text().splitlines() if not ln.startswith("#")]
    assert len(cat.targets) == len(lines) == len(tags)
    freq_mhz = 1284.0
    with_model = {ln.split(",")[0].split("|")[0].strip() for ln in lines if "(" in ln}
    for t in cat.targets:
        assert set(t.tags[1:]) == tags[t.name]
        if "target" not in t.tags:
            assert t.aliases, t.name  # J2000 name | B1950 alias, as in astrokat's catalogues
        if t.name in with_model or "fluxcal" in t.tags:  # (a list source of unknown flux has none)
            assert np.isfinite(t.flux_density(freq_mhz)) and t.flux_density(freq_mhz) > 0.05, t.name
    if "J1939-6342" in by_name_of(cat):  # PKS 1934-638 is about 15 Jy at L band (Reynolds 1994)
        assert by_name_of(cat)["J1939-6342"].flux_density(freq_mhz) == pytest.approx(15.0, abs=0.4)
    by_name = {t.name: t for t in cat.targets}
    for row in table:
        t = next(v for k, v in by_name.items() if k.endswith(str(row["name"])))
        ra, dec = t.radec()
        assert abs(np.degrees(float(ra)) - row["ra_deg"] + 180) % 360 - 180 == pytest.approx(0, abs=1e-4)
        assert np.degrees(float(dec)) == pytest.approx(row["dec_deg"], abs=1e-4)


def by_name_of(cat):
    return {t.name: t for t in cat.targets}


# --- ATCA: cabb_scheduler ----------------------------------------------------------------------

_READ = """
import json, sys
import cabb_scheduler as c
s = c.schedule(); s.disableAutoCalibrators(); n = s.read(sys.argv[1])
print(json.dumps([n, [[x.getSource(), x.getCalCode(), x.getScanType(), x.getScanLength(), x.IF1().getFreq(),
                       x.IF2().getFreq(), x.getProject(), x.getObserver()] for x in s.scans]]))
"""


def cabb_read(tools, path):
    import json

    env = dict(os.environ, PYTHONPATH=str(tools / "cabb-schedule-api" / "python"), PYTHONWARNINGS="ignore")
    run = subprocess.run([sys.executable, "-c", _READ, str(path)], capture_output=True, text=True, env=env,
                         timeout=60)
    assert run.returncode == 0, run.stderr[-2000:]
    n, scans = json.loads(run.stdout.strip().splitlines()[-1])
    return n, scans


def _hms(text):
    h, m, s = (int(x) for x in str(text).split(":"))
    return 3600 * h + 60 * m + s


@pytest.mark.parametrize("name", MAPS)
def test_cabb_scheduler_reads_every_scan(tools, skymaps, tmp_path, name):
    plan = plan_of(skymaps, name, "atca", "16cm")
    table = schedule_table(plan)
    table.meta.update(project="C3456", observer="Rana")
    kinds = kinds_of(table)
    assert len(table) >= 3 and "phase" in kinds
    for path, text in render_schedule(table, "atca-sched", tmp_path / "plan.sch").items():
        path.write_text(text)
    n, scans = cabb_read(tools, tmp_path / "plan.sch")
    assert n == len(scans) == len(table)
    for scan, row, kind in zip(scans, table, kinds):
        source, calcode, stype, length, f1, f2, project, observer = scan
        assert calcode == ("" if kind == "target" else "C"), (source, kind)
        assert stype == "Dwell" and _hms(length) >= row["exposure_s"] - 1e-6
        assert (f1, f2) == (2100, 2100) and project == "C3456" and observer == "Rana"
    # the same block at 4 cm: the usual 5500/9000 MHz set-up
    table.meta["band"] = "4cm"
    (tmp_path / "plan4.sch").write_text(render_schedule(table, "atca-sched", tmp_path / "plan4.sch")[tmp_path / "plan4.sch"])
    _, scans4 = cabb_read(tools, tmp_path / "plan4.sch")
    assert {(s[4], s[5]) for s in scans4} == {(5500, 9000)}
    # the mosaic form: calibrators as they were, each run of targets one Mosaic scan of the .mos
    table.meta["band"] = "16cm"
    files = render_schedule(table, "atca-mosaic", tmp_path / "plan.mos")
    for path, text in files.items():
        path.write_text(text)
    n_m, mscans = cabb_read(tools, tmp_path / "plan.sch")
    runs = sum(1 for i, k in enumerate(kinds) if k == "target" and (i == 0 or kinds[i - 1] != "target"))
    assert n_m == len(mscans) == len(table) - kinds.count("target") + runs
    assert sum(s[2] == "Mosaic" for s in mscans) == runs
    assert all(s[0] == "plan" and s[1] == "" for s in mscans if s[2] == "Mosaic")
    assert all(s[1] == "C" for s in mscans if s[2] != "Mosaic")
    fields = [ln.split() for ln in (tmp_path / "plan.mos").read_text().splitlines() if not ln.startswith("#")]
    assert [f[3] for f in fields] == [f"$plan_{i + 1}" for i in range(kinds.count("target"))]
    # the Mosaic scans last as long as their fields' cycles (time on source + drive)
    cycles = sum(int(f[2]) for f in fields)
    assert sum(_hms(s[3]) for s in mscans if s[2] == "Mosaic") == 10 * cycles
    on_source = sum(float(r["exposure_s"]) for r, k in zip(table, kinds) if k == "target")
    assert 10 * cycles >= on_source


# --- VLA: the SCT source list ---------------------------------------------------------------------

@pytest.mark.parametrize("name", MAPS)
def test_vla_sct_lists_every_source(skymaps, tmp_path, name):
    plan = plan_of(skymaps, name, "vla", "S")
    table = schedule_table(plan)
    text = render_schedule(table, "vla-opt", tmp_path / "plan.txt")[tmp_path / "plan.txt"]
    lines = [ln for ln in text.splitlines() if ln and not ln.startswith(("#", "*"))]
    assert all(ln.count(";") == 10 for ln in lines)
    sources = {(str(r["name"]), round(float(r["ra_deg"]), 6)) for r in table}
    assert len(lines) == len(sources)
