"""The piso command line: the example runs, bad input ends with one line and exit 2."""

import json
import subprocess
import sys

import numpy as np
import pytest
from astropy.table import Table

from piso.cli import main
from piso.plan import Plan


def run_cli(*args, cwd=None):
    """Run ``piso`` in a subprocess (as a user would) and return (status, stdout, stderr)."""
    proc = subprocess.run([sys.executable, "-c", "from piso.cli import entry_point; entry_point()", *args],
                          capture_output=True, text=True, cwd=cwd, timeout=300)
    return proc.returncode, proc.stdout, proc.stderr


def test_example_runs_and_writes_both_formats(tmp_path):
    status, out, err = run_cli("plan", "--example", "--method", "both", "-o", str(tmp_path / "plan.json"))
    assert status == 0, err
    assert "comparison" in out and "Traceback" not in err
    doc = json.loads((tmp_path / "plan.json").read_text())
    assert doc["summary"]["method"] == "piso"
    for key in ("method", "time_budget_s", "time_used_s", "probability", "n_pointings", "n_galaxies",
                "telescope", "band", "skymap", "catalog"):
        assert key in doc["summary"]
    first = next(p for p in doc["pointings"] if p.get("kind", "target") == "target")
    for key in ("ra_deg", "dec_deg", "exposure_s", "probability", "galaxies"):
        assert key in first
    assert set(first["galaxies"][0]) >= {"id", "ra_deg", "dec_deg", "distance_mpc", "offset_arcmin",
                                         "beam_response", "probability"}
    ids = {g["id"] for p in doc["pointings"] for g in p["galaxies"]}
    assert "NGC4993" in ids  # the host of GW170817 is covered
    ranked = Plan.read(tmp_path / "plan.ranked.json")
    assert ranked.method == "ranked"
    totals = [sum(g["probability"] for g in p["galaxies"]) for p in doc["pointings"]]
    np.testing.assert_allclose(totals, [p["probability"] for p in doc["pointings"]])


def test_ecsv_round_trip_and_units(tmp_path):
    assert main(["plan", "--example", "-q", "-o", str(tmp_path / "plan.ecsv")]) == 0
    t = Table.read(tmp_path / "plan.ecsv")
    assert t["exposure_s"].unit == "s" and t["ra_deg"].unit == "deg"
    plan = Plan.read(tmp_path / "plan.ecsv")
    again = Plan.read(tmp_path / "plan.ecsv")
    assert plan.probability == pytest.approx(t.meta["summary"]["probability"])
    assert [p.n_galaxies for p in plan.pointings] == list(t.meta["pointings"]["n_galaxies"])
    assert again.n_galaxies == plan.n_galaxies
    assert all(k in ("target", "phase", "flux", "bandpass") for k in t["kind"])
    np.testing.assert_allclose(np.sum(t["exposure_s"][t["kind"] == "target"]), plan.time_used_s)


def test_no_overwrite_without_force(tmp_path):
    out = tmp_path / "plan.json"
    out.write_text("my notes")
    status, _, err = run_cli("plan", "--example", "-o", str(out))
    assert status == 2 and "exists" in err and "--force" in err
    assert out.read_text() == "my notes"
    status, _, _ = run_cli("plan", "--example", "-q", "-o", str(out), "--force")
    assert status == 0 and json.loads(out.read_text())["pointings"]


def one_line_error(status, err, *needles):
    lines = [x for x in err.strip().splitlines() if "error" in x]
    assert status == 2, err
    assert "Traceback" not in err
    assert len(lines) == 1, err
    for needle in needles:
        assert needle in lines[0], lines[0]


def test_bad_inputs(tmp_path, catalogs, skymaps):
    cat = str(catalogs / "50MGC_catalog_short.fits.gz")
    sky = str(skymaps / "S230518hbayestar.multiorder.fits")
    one_line_error(*run_cli("plan", str(tmp_path / "nope.fits"), "--catalog", cat)[::2], "nope.fits")
    text = tmp_path / "notamap.fits"
    text.write_text("hello")
    one_line_error(*run_cli("plan", str(text), "--catalog", cat)[::2], "notamap.fits")
    # a catalog without positions
    bad = tmp_path / "cat.csv"
    Table({"x": [1.0], "y": [2.0]}).write(bad)
    one_line_error(*run_cli("plan", sky, "--catalog", str(bad))[::2], "cat.csv")
    # NaN and negative distances
    bad = tmp_path / "dist.csv"
    Table({"ra": [10.0, 11.0], "dec": [1.0, 2.0], "distance": [np.nan, -5.0]}).write(bad)
    one_line_error(*run_cli("plan", sky, "--catalog", str(bad))[::2], "dist.csv")
    # zero and nonsense budgets
    one_line_error(*run_cli("plan", "--example", "--time", "0h")[::2], "--time")
    one_line_error(*run_cli("plan", "--example", "--time", "7.5 parsecs")[::2], "--time")
    # empty region: GW170817's volume holds none of these galaxies
    far = tmp_path / "far.csv"
    Table({"ra": [10.0, 200.0], "dec": [1.0, 50.0], "distance": [500.0, 600.0]}).write(far)
    one_line_error(*run_cli("plan", "--example", "--catalog", str(far))[::2], "far.csv", "mass")
    one_line_error(*run_cli("plan", "--example", "--catalog", str(far), "--weight", "uniform")[::2], "credible volume")
    one_line_error(*run_cli("plan", "--example", "--telescope", "hubble")[::2], "hubble")
    one_line_error(*run_cli("plan", "--example", "--band", "Z")[::2], "Z")
    one_line_error(*run_cli("plan", "--example", "-o", str(tmp_path / "plan.txt"))[::2], "plan.txt")


def test_two_dimensional_map_needs_distances(skymaps, catalogs):
    sky = str(skymaps / "bayestar_gstlal_C01.fits.gz")
    cat = str(catalogs / "50MGC_catalog_short.fits.gz")
    status, _, err = run_cli("plan", sky, "--catalog", cat)
    one_line_error(status, err, "distance")
    status, out, err = run_cli("plan", sky, "--catalog", cat, "--distance-range", "10Mpc", "50Mpc", "-q",
                               "--no-schedule")
    assert status == 0, err
    assert "warning" in err and "no distance information" in err
    assert "Traceback" not in err


def test_scheduled_plan_has_the_observing_fields(tmp_path):
    """Issue 3 contract: per-pointing times, az/el and slews; summary totals; exports written."""
    out = tmp_path / "plan.json"
    status, stdout, err = run_cli("plan", "--example", "--start", "2026-12-14T11:00", "-q", "-o", str(out),
                                  "--export", "vla-opt", str(tmp_path / "plan.txt"),
                                  "--export", "atca-sched", str(tmp_path / "plan.sch"))
    assert status == 2 and "atca" in err  # a VLA plan is not an ATCA schedule
    assert not out.exists()
    status, stdout, err = run_cli("plan", "--example", "--start", "2026-12-14T11:00", "-q", "-o", str(out),
                                  "--export", "vla-opt", str(tmp_path / "plan.txt"))
    assert status == 0, err
    doc = json.loads(out.read_text())
    s = doc["summary"]
    for key in ("start_utc", "total_slew_deg", "total_slew_s", "slew_in_budget", "left_out"):
        assert key in s
    assert s["slew_in_budget"] is True
    assert s["time_used_s"] + s["total_slew_s"] + s["idle_s"] <= s["time_budget_s"] + 1e-6
    from astropy.time import Time

    stops = None
    for p in doc["scans"]:
        for key in ("start_utc", "stop_utc", "slew_deg", "slew_s", "az_start_deg", "el_start_deg",
                    "az_end_deg", "el_end_deg", "set_utc"):
            assert key in p
        assert p["el_start_deg"] >= 8 and p["el_end_deg"] >= 8  # VLA elevation limit
        start, stop = Time(p["start_utc"]), Time(p["stop_utc"])
        assert abs((stop - start).sec - p["exposure_s"]) < 1e-3
        if stops is not None:
            assert abs((start - stops).sec - p["slew_s"] - p.get("wait_s", 0)) < 1e-3
        stops = stop
    lines = [x for x in (tmp_path / "plan.txt").read_text().splitlines() if x and x[0] not in "#*"]
    assert len(lines) == len({p["name"] for p in doc["scans"]}) and all(x.count(";") == 10 for x in lines)
    kinds = [p["kind"] for p in doc["scans"]]
    assert "phase" in kinds and kinds.count("target") == s["n_scans"] - s["n_calibrator_scans"]
    assert s["n_pointings"] == len(doc["pointings"]) == len({p["pointing"] for p in doc["scans"] if p["pointing"]})
    assert s["time_used_s"] + s["total_slew_s"] + s["idle_s"] + s["total_calibrator_s"] + s["setup_s"] \
        <= s["time_budget_s"] + 1e-6


def test_export_needs_a_schedule(tmp_path):
    status, _, err = run_cli("plan", "--example", "--no-schedule", "--export", "vla-opt", str(tmp_path / "a.txt"))
    one_line_error(status, err, "--no-schedule")


def test_region_that_never_rises_is_reported_not_fatal(skymaps, catalogs):
    """GW150914's southern region at the VLA: an empty schedule that says why."""
    sky = str(skymaps / "bayestar_gstlal_C01.fits.gz")
    cat = str(catalogs / "50MGC_catalog_short.fits.gz")
    status, out, err = run_cli("plan", sky, "--catalog", cat, "--distance-range", "10Mpc", "50Mpc", "-q")
    assert status == 0, err
    assert "never" in err and "not observable" in out


def test_plot_tool_draws_a_real_plan(tmp_path):
    plan = tmp_path / "plan.ecsv"
    assert main(["plan", "--example", "--method", "both", "--start", "2026-12-14T11:00", "-q", "-o", str(plan)]) == 0
    status, out, err = run_cli("plot", str(plan), "--compare", str(tmp_path / "plan.ranked.ecsv"),
                               "--sky", str(tmp_path / "sky.png"), "--cumulative", str(tmp_path / "cum.png"))
    assert status == 0, err
    for name in ("sky.png", "cum.png"):
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    status, _, err = run_cli("plot", str(plan), "--sky", str(tmp_path / "sky.png"))
    one_line_error(status, err, "exists")
    one_line_error(*run_cli("plot", str(tmp_path / "missing.ecsv"), "--sky", "x.png")[::2], "missing.ecsv")


def test_catalog_tool_and_named_store(tmp_path, catalogs):
    env_dir = tmp_path / "stores"
    env_dir.mkdir()
    import os

    env = dict(os.environ, PISO_CATALOG_DIR=str(env_dir))
    run = lambda *a: subprocess.run(  # noqa: E731
        [sys.executable, "-c", "from piso.cli import entry_point; entry_point()", *a],
        capture_output=True, text=True, env=env, timeout=300)
    proc = run("plan", "--example", "--catalog", "glade+", "--no-schedule")
    one_line_error(proc.returncode, proc.stderr, "glade")
    assert "glade.elte.hu" in proc.stderr
    proc = run("catalog", "ingest", str(catalogs / "skyportal_GLADE.txt"), "--out", str(env_dir / "glade+"), "-q")
    assert proc.returncode == 0, proc.stderr
    proc = run("catalog", "info", "glade+")
    assert proc.returncode == 0 and "100" in proc.stdout, proc.stderr
    proc = run("catalog", "ingest", str(catalogs / "skyportal_GLADE.txt"), "--out", str(env_dir / "glade+"), "-q")
    one_line_error(proc.returncode, proc.stderr, "--force")
