"""Reliability under bad input and faults (issue 16).

The contract: every failure of a command ends with one ``piso: error:`` line naming the
file, column or value and exit status 2 (a traceback only with ``--debug``/``PISO_DEBUG=1``);
state made earlier is validated before it is trusted; a killed run leaves nothing that a
rerun does not clean up or resume, and ends with the same result as an uninterrupted one.

Every case is built here: truncations at several byte offsets, corrupt JSON, runs killed
with SIGKILL at random moments (forked children, so that no import time is paid per kill),
concurrent writers.
"""

import gzip
import importlib
import io
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
import pytest

from piso import fileio
from piso.cli import main
from piso.errors import PisoError

DATA = Path(__file__).parent / "data"
SIMULATED = DATA / "simulated"
PISO_ARGV = [sys.executable, "-c", "from piso.cli import entry_point; entry_point()"]
PISO = " ".join(f"'{a}'" for a in PISO_ARGV)


# ------------------------------------------------------------------ helpers


def run_main(*argv, env=None):
    """``piso ARGV`` in this process: (status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    old = dict(os.environ)
    os.environ.update(env or {})
    try:
        with redirect_stdout(out), redirect_stderr(err):
            try:
                status = main(list(map(str, argv)))
            except SystemExit as exc:
                status = exc.code
    finally:
        os.environ.clear()
        os.environ.update(old)
    return status, out.getvalue(), err.getvalue()


def one_error(status, err, *needles):
    """Exit 2, no traceback, exactly one ``piso: error:`` line holding every needle."""
    lines = [x for x in err.splitlines() if x.startswith("piso: error:")]
    assert status == 2, err
    assert "Traceback" not in err, err
    assert len(lines) == 1, err
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def forked(fn, kill_after=None):
    """Run ``fn()`` in a forked child; SIGKILL it after ``kill_after`` s.

    Returns the wait status; a child that fails (rather than being killed) fails the test
    with its traceback.
    """
    import tempfile
    import traceback

    report = tempfile.NamedTemporaryFile(prefix="piso-child-", suffix=".txt", delete=False).name
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        code = 0
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)
            os.dup2(devnull, 2)
            fn()
        except BaseException:
            Path(report).write_text(traceback.format_exc())
            code = 3
        os._exit(code)
    if kill_after is not None:
        time.sleep(kill_after)
        os.kill(pid, signal.SIGKILL)  # a child that already ended is a zombie: no error
    _, status = os.waitpid(pid, 0)
    text = Path(report).read_text()
    os.unlink(report)
    assert not text, text
    return status


def tree(folder):
    """Relative paths of every file below ``folder``."""
    return sorted(str(p.relative_to(folder)) for p in Path(folder).rglob("*") if p.is_file())


def strays(folder):
    return [p for p in tree(folder) if ".tmp" in Path(p).name or p.endswith(fileio.TXN_SUFFIX)
            or "/.tmp-" in p or Path(p).name.startswith(".tmp")]


@pytest.fixture(scope="module")
def multiorder(tmp_path_factory):
    """A plain (not gzipped) multi-order BAYESTAR map made by piso simulate."""
    path = tmp_path_factory.mktemp("maps") / "0.multiorder.fits"
    path.write_bytes(gzip.decompress((SIMULATED / "0.multiorder.fits.gz").read_bytes()))
    return path


# ------------------------------------------------------------------ the command line


@pytest.mark.parametrize("args, needle", [
    (["--time", "7.5"], "--time"),             # a number without a unit (once a 0 h block)
    (["--time", "-1h"], "--time"),             # negative values reach the parser as values
    (["--cap", "-5min"], "--cap"),
    (["--frequency", "-3GHz"], "--frequency"),
    (["--frequency", "3"], "--frequency"),
    (["--frequency", "30GHz"], "2 GHz to 4 GHz"),  # outside VLA S band: names the band's range
    (["--time", "1e20h"], "--time"),           # once an ErfaError traceback
    (["--time", "nanh"], "--time"),
    (["--min-exposure", "2h", "--time", "1h"], "--min-exposure"),
    (["--cap", "1min", "--min-exposure", "2min"], "--cap"),
    (["--ref-time", "240"], "--ref-time"),
    (["--level", "1.5"], "--level"),
])
def test_bad_values_are_one_line_errors(args, needle):
    one_error(*run_main("plan", "--example", "-q", *args)[::2], needle)


def test_negative_value_is_read_as_a_value_not_an_option():
    line = one_error(*run_main("plan", "--example", "--time", "-1h")[::2], "-1h")
    assert "expected one argument" not in line


@pytest.mark.parametrize("argv, needle", [
    (["catalog", "ingest", "SRC", "--out", "OUT", "--chunk-rows", "0"], "--chunk-rows"),
    (["catalog", "ingest", "SRC", "--out", "OUT", "--max-rows", "0"], "--max-rows"),
    (["catalog", "ingest", "DIR", "--out", "OUT"], "is a folder"),
    (["simulate", "--network", "XX", "-o", "OUT"], "--network XX"),
    (["simulate", "--network", "H1", "H1", "-o", "OUT"], "--network"),
    (["simulate", "--max-distance", "225", "-o", "OUT"], "--max-distance"),
    (["campaign", "DIR", "-o", "OUT"], "truth.csv"),
    (["plan", "--example", "--catalog", "DIR", "-q"], "is a folder"),
    (["plot", "OUT/missing.ecsv", "--sky", "DIR/sky.png"], "missing.ecsv"),
    (["report", "SRC", "-o", "OUT/x.html"], "OUT"),
    (["alert", "OUT/missing.json"], "missing.json"),
    (["listen", "--config", "OUT/missing.toml"], "missing.toml"),
    (["campaign", "DIR", "-o", "OUT", "--time", "-2h"], "--time"),
])
def test_other_commands_one_line_and_nothing_left(tmp_path, argv, needle):
    src = tmp_path / "cat.csv"
    src.write_text("ra,dec,distance\n10,20,100\n")
    (tmp_path / "dir").mkdir()
    subs = {"SRC": src, "DIR": tmp_path / "dir", "OUT": tmp_path / "out"}
    argv = [str(subs.get(a, a)).replace("OUT/", f"{tmp_path / 'out'}/").replace("DIR/", f"{tmp_path / 'dir'}/")
            for a in argv]
    needle = needle.replace("OUT", str(tmp_path / "out"))
    one_error(*run_main(*argv)[::2], needle)
    assert not (tmp_path / "out").exists()  # a refused command leaves no state behind


def test_simulate_bad_option_leaves_nothing_that_blocks_the_corrected_command(tmp_path):
    """The settings are checked before simulation.json is written; a folder with no product yet
    takes the corrected settings."""
    from piso.cli.simulate import settings_from_args
    sim = importlib.import_module("piso.study.simulate")

    out = tmp_path / "sim"
    one_error(*run_main("simulate", "--network", "H1", "XX", "-o", out)[::2], "--network XX")
    assert not (out / "simulation.json").exists()
    # a run that failed in its first step (psd) left only settings: a new option is accepted
    out.mkdir()
    (out / "simulation.json").write_text(json.dumps({"network": ["H1", "L1"]}))
    import argparse

    from piso.cli import _Parser

    p = _Parser(prog="piso")
    from piso.cli import simulate as cli_sim

    args = cli_sim.add_parser(p.add_subparsers()).parse_args(["-o", str(out), "--n", "3"])
    sim._settings_record(out, settings_from_args(args), print)
    assert json.loads((out / "simulation.json").read_text())["population"]["n"] == 3
    assert isinstance(args, argparse.Namespace)


def test_unexpected_exception_one_line_and_debug_traceback(monkeypatch):
    from piso.cli import plot

    def boom(args):
        raise ValueError("something deep\nwent wrong")

    monkeypatch.setattr(plot, "run", boom)
    monkeypatch.setattr(plot, "add_parser", _wrap(plot.add_parser, boom))
    line = one_error(*run_main("plot", "x.ecsv")[::2], "ValueError", "something deep went wrong")
    assert "--debug" in line
    with pytest.raises(ValueError):
        main(["--debug", "plot", "x.ecsv"])
    with pytest.raises(ValueError):
        os.environ["PISO_DEBUG"] = "1"
        try:
            main(["plot", "x.ecsv"])
        finally:
            del os.environ["PISO_DEBUG"]


def _wrap(add_parser, run):
    def add(sub):
        p = add_parser(sub)
        p.set_defaults(run=run)
        return p

    return add


def test_broken_pipe_is_quiet(tmp_path, glade_source):
    """``piso catalog info STORE | head -2`` prints two lines and no Broken pipe error."""
    store = tmp_path / "store"
    _ingest(glade_source, store)
    cmd = f"{PISO} catalog info {store} | head -2"
    proc = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True,
                          env=dict(os.environ, PYTHONPATH=str(Path(__file__).parents[2])), timeout=120)
    assert len(proc.stdout.splitlines()) == 2
    assert "Broken pipe" not in proc.stderr and "error" not in proc.stderr, proc.stderr


# ------------------------------------------------------------------ truncated and corrupt files


@pytest.mark.parametrize("fraction", [0.0005, 0.004, 0.0095, 0.3, 0.7, 0.999])
def test_truncated_fits_at_several_offsets(multiorder, tmp_path, fraction):
    from piso.localization import Localization

    data = multiorder.read_bytes()
    cut = tmp_path / "cut.multiorder.fits"
    cut.write_bytes(data[: max(1, int(fraction * len(data)))])
    with pytest.raises(PisoError, match="truncated or corrupt FITS file"):
        Localization.read(cut)
    gz = tmp_path / "cut.fits.gz"
    packed = gzip.compress(data)
    gz.write_bytes(packed[: max(1, int(fraction * len(packed)))])
    with pytest.raises(PisoError, match="truncated or corrupt"):
        Localization.read(gz)


def test_truncated_gzip_that_still_inflates_is_caught(multiorder, tmp_path):
    """The end of a gzip member (CRC + length) cut off: zlib inflates every byte of the data,
    the gzip trailer check still catches it."""
    packed = gzip.compress(multiorder.read_bytes())
    gz = tmp_path / "cut.fits.gz"
    gz.write_bytes(packed[:-6])
    assert len(__import__("zlib").decompressobj(31).decompress(packed[:-6])) == multiorder.stat().st_size
    with pytest.raises(PisoError, match="truncated or corrupt"):
        fileio.check_fits(gz)
    with pytest.raises(PisoError, match="truncated or corrupt gzip"):
        fileio.verify_gzip(gz)
    fileio.check_fits(multiorder)  # the whole file passes


def test_plan_on_truncated_map_names_it(multiorder, tmp_path):
    cut = tmp_path / "map.fits"
    cut.write_bytes(multiorder.read_bytes()[:5000])
    one_error(*run_main("plan", cut, "--example", "-q")[::2], "map.fits", "truncated or corrupt FITS")


def test_duplicate_galaxies(tmp_path, caplog):
    from piso.catalogs import read_catalog

    path = tmp_path / "dup.csv"
    path.write_text("id,ra,dec,distance\na,10,20,100\nb,11,20,100\na,10,20,100\nc,11,20,100\nd,12,1,50\n")
    with caplog.at_level("WARNING"):
        cat = read_catalog(path)
    assert sorted(cat.id) == ["a", "b", "d"]
    assert "2 duplicated galaxy row(s) dropped" in caplog.text
    path.write_text("id,ra,dec,distance\na,10,20,100\na,12,20,100\n")
    with pytest.raises(PisoError, match="id 'a'"):
        read_catalog(path)


def test_no_message_suggests_an_argument_without_a_cli_form(tmp_path, caplog):
    from piso.catalogs import read_catalog

    path = tmp_path / "nodist.csv"
    path.write_text("ra,dec,distance\n10,20,\n11,20,100\n")
    with caplog.at_level("WARNING"):
        read_catalog(path)
    assert "missing_distance" not in caplog.text and "drop_invalid" not in caplog.text
    path.write_text("ra,dec,distance\n400,20,100\n")
    with pytest.raises(PisoError) as exc:
        read_catalog(path)
    assert "drop_invalid" not in str(exc.value) and "--drop-invalid" not in str(exc.value)


# ------------------------------------------------------------------ the store


@pytest.fixture(scope="module")
def glade_source(tmp_path_factory):
    from piso.catalogs.synthetic_glade import write_synthetic_glade_plus

    return write_synthetic_glade_plus(tmp_path_factory.mktemp("glade") / "GLADE+.txt", 2000, seed=4)


INGEST = dict(chunk_rows=500, max_rows=1000, progress=False)


def _ingest(source, out):
    """An ingest, or its rerun as a user would do it after a kill (a finished store stays as it is)."""
    from piso.catalogs.store import ingest

    try:
        return ingest(source, out, **INGEST)
    except PisoError as exc:
        if "is a complete catalog store" not in str(exc):
            raise


def _store_content(out):
    from piso.catalogs.store import open_store

    store = open_store(out)
    cat = store.query()
    order = np.argsort(cat.id)
    return ([np.asarray(cat.id)[order].tolist()]
            + [np.asarray(getattr(cat, f))[order].tolist() for f in ("ra_deg", "dec_deg", "distance_mpc")]
            + [store.manifest["rows"], sorted(map(tuple, store.manifest["partitions"]))])


def test_truncated_partition_is_reported(glade_source, tmp_path):
    from piso.catalogs.store import open_store

    out = tmp_path / "store"
    _ingest(glade_source, out)
    part = sorted((out / "dataset").rglob("*.parquet"))[0]
    part.write_bytes(part.read_bytes()[: part.stat().st_size // 2])
    with pytest.raises(PisoError, match="truncated or corrupt store partition"):
        open_store(out).query()


def test_ingest_failing_on_first_chunk_leaves_nothing_and_a_second_writer_is_refused(glade_source, tmp_path):
    from piso.catalogs.store import ingest

    bad = tmp_path / "bad.csv"
    bad.write_text("ra,dec,distance\n10,20,100\n")
    out = tmp_path / "store"
    with pytest.raises(PisoError):
        ingest(bad, out, columns={"ra": "nope"}, progress=False)
    assert not out.exists()
    out.mkdir()
    with fileio.lock(out / ".lock", "catalog ingest"):
        with pytest.raises(PisoError, match="another piso catalog ingest is writing here"):
            _ingest(glade_source, out)
    _ingest(glade_source, out)  # the corrected command (and the lock is gone with its holder)
    assert not strays(out)


def test_truncated_gzip_source_is_reported(glade_source, tmp_path):
    src = tmp_path / "GLADE+.txt.gz"
    src.write_bytes(gzip.compress(Path(glade_source).read_bytes())[:-100])
    one_error(*run_main("catalog", "ingest", src, "--out", tmp_path / "s", "-q")[::2], "truncated or corrupt gzip")


def _kill_chains(run, content, ref, tmp_path, *, seed, chains, kills_per_chain):
    """``run(ref)`` uninterrupted, then chains of ``run(out)`` killed at random moments and a
    final rerun: each chain ends with ``content`` and the files of the uninterrupted run, no
    stray file; at least 20 kills in all."""
    t0 = time.perf_counter()
    assert forked(lambda: run(ref)) == 0
    full = time.perf_counter() - t0
    expected, files = content(ref), tree(ref)
    rng = random.Random(seed)
    kills = 0
    for chain in range(chains):
        out = tmp_path / f"run{chain}"
        for _ in range(kills_per_chain):
            forked(lambda: run(out), kill_after=rng.uniform(0.05, full))
            kills += 1
        assert forked(lambda: run(out)) == 0
        assert content(out) == expected
        assert tree(out) == files and not strays(out)
    assert kills >= 20


def test_kill_and_resume_ingest(glade_source, tmp_path):
    """>= 20 SIGKILLs at random moments; every chain of kills then a rerun ends with the store an
    uninterrupted ingest makes, and no stray file."""
    ref = tmp_path / "ref"
    _ingest(glade_source, tmp_path / "warm")  # every module imported before the forks
    _kill_chains(lambda out: _ingest(glade_source, out), _store_content, ref, tmp_path,
                 seed=16, chains=5, kills_per_chain=4)


# ------------------------------------------------------------------ plan outputs


def test_concurrent_plan_outputs_exclusive_create(tmp_path):
    """Writers of the same -o at the same moment: exactly one wins, the others fail cleanly."""
    target = tmp_path / "plan.json"
    go = time.time() + 0.5

    def writer(k):
        def fn():
            while time.time() < go:
                pass
            fileio.write_files({target: json.dumps({"writer": k}) * 1000})
        return fn

    pids = []
    for k in range(6):
        pid = os.fork()
        if pid == 0:  # pragma: no cover
            try:
                writer(k)()
                code = 0
            except PisoError:
                code = 5
            except BaseException:
                code = 3
            os._exit(code)
        pids.append(pid)
    codes = [os.waitstatus_to_exitcode(os.waitpid(p, 0)[1]) for p in pids]
    assert sorted(codes) == [0] + [5] * 5, codes
    assert json.loads(target.read_text()[: target.read_text().index("}") + 1])["writer"] in range(6)
    assert tree(tmp_path) == ["plan.json"]


def test_pair_is_written_whole_or_not_at_all(tmp_path):
    """``--method both`` writes two files; a run killed between them is completed by the next."""
    a, b = tmp_path / "plan.json", tmp_path / "plan.ranked.json"

    def killed_after_first_link():
        real = fileio._link

        def link(tmp, path):
            real(tmp, path)
            os.kill(os.getpid(), signal.SIGKILL)

        fileio._link = link
        fileio.write_files({a: "A", b: "B"})

    forked(killed_after_first_link)
    assert a.exists() and not b.exists()  # the state the kill left
    forked(lambda: (fileio._write_tmp(tmp_path / "other.ecsv", "x"), os.kill(os.getpid(), signal.SIGKILL)))
    (tmp_path / ".plan.json.4194305-00ff00ff.piso-new").write_text("")  # killed before its lock (dead pid)
    assert len(tree(tmp_path)) == 6  # a (and its temp file), the record, b's temp file, the other's, that
    with pytest.raises(PisoError, match="exists"):  # what piso plan does first: finish, sweep, refuse
        fileio.check_targets([a, b])
    assert tree(tmp_path) == [a.name, b.name] and (a.read_text(), b.read_text()) == ("A", "B")
    rng = random.Random(3)
    for k in range(20):
        force = bool(k % 2)
        if not force:
            for p in (a, b):
                p.unlink(missing_ok=True)
        big = str(k) * 2_000_000
        forked(lambda: fileio.write_files({a: big, b: big}, force=force), kill_after=rng.uniform(0, 0.05))
        fileio.clean_stale(a)
        assert set(tree(tmp_path)) <= {a.name, b.name}, tree(tmp_path)
        new = [p.exists() and p.read_text() == big for p in (a, b)]
        assert new[0] == new[1], (k, new)  # both files are this run's, or neither


# ------------------------------------------------------------------ the campaign


@pytest.fixture()
def sim_folder(tmp_path):
    """Two precomputed piso-simulate maps and their truth rows (no BAYESTAR run)."""
    folder = tmp_path / "sim"
    folder.mkdir()
    lines = (SIMULATED / "truth.csv").read_text().splitlines()
    for name in ("0.multiorder.fits.gz", "1.multiorder.fits.gz"):
        shutil.copy(SIMULATED / name, folder / name)
    (folder / "truth.csv").write_text("\n".join(lines[:3]) + "\n")
    return folder


def _settings():
    from piso.study.campaign import CampaignSettings

    return CampaignSettings(time_budget_s=1800.0, nnls_seconds=2.0)


def _campaign(folder, out, log=lambda m: None):
    from piso.study.campaign import run_campaign

    # workers=0: in this process, without Dask (whose threads do not survive a fork)
    return run_campaign([folder], out, _settings(), workers=0, progress=False, log=log)


def _rows(out):
    from astropy.table import Table

    t = Table.read(Path(out) / "campaign.ecsv")
    keep = [c for c in t.colnames if "wall_s" not in c]
    return sorted(tuple(str(v) for v in row) for row in t[keep])


def test_campaign_redoes_corrupt_state_and_reports_bad_inputs(sim_folder, tmp_path):
    out = tmp_path / "out"
    _campaign(sim_folder, out)
    expected = _rows(out)
    event = sorted((out / "events").glob("*.json"))[0]
    text = event.read_text()
    for cut in (0, 1, len(text) // 3, len(text) - 3):  # empty, and cut at several offsets
        event.write_text(text[:cut])
        res = _campaign(sim_folder, out)
        assert res["planned_now"] == 1 and _rows(out) == expected
    (out / "campaign.json").write_text("{")  # corrupt settings: recovered from the event files
    assert _campaign(sim_folder, out)["planned_now"] == 0 and _rows(out) == expected
    with pytest.raises(PisoError, match="other settings"):
        from piso.study.campaign import CampaignSettings, run_campaign

        run_campaign([sim_folder], out, CampaignSettings(time_budget_s=60.0), workers=0,
                     progress=False, log=lambda m: None)
    truth = sim_folder / "truth.csv"
    good = truth.read_text()
    truth.write_text(good.replace("distance_mpc", "dist"))
    with pytest.raises(PisoError, match="missing column.*distance_mpc"):
        _campaign(sim_folder, out)
    truth.write_text(good.replace("117.9769", "far"))
    with pytest.raises(PisoError, match="line 2: column distance_mpc: 'far'"):
        _campaign(sim_folder, out)
    truth.write_text(good)
    with fileio.lock(out / ".lock", "campaign"):
        with pytest.raises(PisoError, match="another piso campaign is writing here"):
            _campaign(sim_folder, out)


def test_campaign_corrupt_map_is_one_warning_without_dask_noise(sim_folder, tmp_path):
    m = sim_folder / "1.multiorder.fits.gz"
    m.write_bytes(m.read_bytes()[:3000])
    proc = subprocess.run([*PISO_ARGV, "campaign", str(sim_folder), "-o", str(tmp_path / "o"),
                           "--threads", "--workers", "1", "--no-figures", "-q", "--time", "30min"],
                          capture_output=True, text=True, timeout=300,
                          env=dict(os.environ, PYTHONPATH=str(Path(__file__).parents[2])))
    err = proc.stderr
    assert proc.returncode == 1, err  # one event failed, the other was planned
    assert "Traceback" not in err and "Compute Failed" not in err, err
    warned = [x for x in err.splitlines() if "failed" in x]
    assert len(warned) == 1 and "truncated or corrupt" in warned[0], err


def test_kill_and_resume_campaign(sim_folder, tmp_path):
    """>= 20 SIGKILLs at random moments; each chain ends with the table of an uninterrupted run."""
    from piso.study.campaign import find_events, run_event

    ref = tmp_path / "ref"
    run_event(find_events([sim_folder])[0][0], _settings())  # imports all a child needs

    _kill_chains(lambda out: _campaign(sim_folder, out), _rows, ref, tmp_path,
                 seed=61, chains=4, kills_per_chain=5)


# ------------------------------------------------------------------ the simulation's products


def test_simulation_maps_checked_before_trusted(multiorder, tmp_path):
    sim = importlib.import_module("piso.study.simulate")

    out = tmp_path / "sim"
    (out / "skymaps").mkdir(parents=True)
    rows = [{"coinc_event_id": 0}, {"coinc_event_id": 1}, {"coinc_event_id": 2}]
    data = multiorder.read_bytes()
    sim.map_path(out, 0).write_bytes(data)
    sim.map_path(out, 1).write_bytes(data[: len(data) // 2])  # truncated: made again
    notes = []
    products = sim._Products(out)
    sim._check_maps(out, rows, products, notes.append)
    assert sim.map_path(out, 0).exists() and not sim.map_path(out, 1).exists()
    assert len(notes) == 1 and "1.multiorder.fits" in notes[0]
    assert sim.pending_events.__name__  # the pending list is then those without a map
    # the read-back check recorded a checksum: a same-size corruption is caught too
    flipped = bytearray(data)
    flipped[-100] ^= 0xFF
    sim.map_path(out, 0).write_bytes(bytes(flipped))
    sim._check_maps(out, rows, sim._Products(out), notes.append)
    assert not sim.map_path(out, 0).exists()


def test_simulation_corrupt_settings_reported(tmp_path):
    sim = importlib.import_module("piso.study.simulate")

    out = tmp_path / "sim"
    out.mkdir()
    (out / "psd.xml.gz").write_bytes(gzip.compress(b"<psd/>"))
    (out / "simulation.json").write_text('{"population": ')
    with pytest.raises(PisoError, match="simulation.json: corrupt"):
        sim._settings_record(out, sim.SimulationSettings(), print)
    truth = out / "truth.csv"
    truth.write_text("file,coinc_event_id,ra_deg,dec_deg\n")
    with pytest.raises(PisoError, match="missing column"):
        sim.read_truth(out)


def test_simulation_leftovers_of_a_killed_run_are_removed(tmp_path):
    sim = importlib.import_module("piso.study.simulate")
    out = tmp_path / "sim"
    (out / "skymaps" / ".tmp-7-123-456").mkdir(parents=True)
    (out / "skymaps" / ".tmp-7-123-456" / "localize.log").write_text("half")
    for name in (".psd.tmp.xml.gz", ".truth.csv.99-abcd.piso-tmp", "skymaps/.7.multiorder.fits.1.tmp"):
        (out / name).write_text("x")
    (out / "keep.txt").write_text("mine")
    sim._clean_leftovers(out)
    assert tree(out) == ["keep.txt"]


def test_simulation_products_checksummed(tmp_path):
    """A coinc file cut short (once an EOFError) or a truth table cut to its header (once 0 events
    counted) is not trusted: its checksum no longer matches, so it is made again."""
    sim = importlib.import_module("piso.study.simulate")
    out = tmp_path / "sim"
    out.mkdir()
    coinc, truth = out / "coinc.xml.gz", out / "truth.csv"
    coinc.write_bytes(gzip.compress(b"<LIGO_LW>" + b"x" * 10000 + b"</LIGO_LW>"))
    truth.write_text((SIMULATED / "truth.csv").read_text())
    products = sim._Products(out)
    products.record(coinc.name, truth.name)
    assert products.intact(coinc.name, fileio.verify_gzip) and products.intact(truth.name, print)
    coinc.write_bytes(coinc.read_bytes()[:-20])
    truth.write_text(truth.read_text().splitlines()[0] + "\n")
    again = sim._Products(out)
    assert not again.intact(coinc.name, fileio.verify_gzip)
    assert not again.intact(truth.name, lambda p: sim.read_truth(p.parent))
    # without a recorded checksum the read-back check decides
    (out / sim.PRODUCTS).unlink()
    assert not sim._Products(out).intact(coinc.name, fileio.verify_gzip)
