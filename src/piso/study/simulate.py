"""BAYESTAR simulation campaign through ligo.skymap's own tools (paper §4).

Steps, each skipped when its output already exists (so a killed run continues):

1. ``psd.xml.gz`` -- ``bayestar-sample-model-psd`` (design curves by default:
   aLIGOZeroDetHighPower for H1/L1, AdvVirgo for V1, KAGRA design for K1);
2. ``injections.xml.gz`` -- the paper's population (:mod:`piso.study.population`);
3. ``coinc.xml.gz`` -- ``bayestar-realize-coincs`` (gaussian-noise measurement
   errors, single-detector SNR >= 4 in >= 2 detectors, network SNR >= 12);
4. ``truth.csv`` -- one row per detected event: coinc id, injected position,
   distance, inclination, network SNR and its sky map file;
5. ``skymaps/ID.multiorder.fits`` -- ``bayestar-localize-coincs``, one process
   per event (it has no event-level parallelism), events spread over Dask
   workers. Each map is written in a private temporary folder and renamed into
   place, so a map file is always complete; events with a map are not redone.

On a Dask cluster the output folder must be on a filesystem shared by the workers.
"""

import csv
import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ..errors import PisoError
from .population import Population, read_injections, write_population

__all__ = [
    "DESIGN_PSDS",
    "SimulationSettings",
    "localize_event",
    "pending_events",
    "prepare_simulation",
    "read_truth",
    "simulate",
]

DESIGN_PSDS = {"H1": "aLIGOZeroDetHighPower", "L1": "aLIGOZeroDetHighPower", "V1": "AdvVirgo",
               "K1": "KAGRA"}

TRUTH_COLUMNS = ("file", "coinc_event_id", "simulation_id", "ra_deg", "dec_deg", "distance_mpc",
                 "inclination_rad", "snr")


@dataclass
class SimulationSettings:
    """Everything the simulated events depend on (recorded in ``simulation.json``)."""

    population: Population = field(default_factory=Population)
    network: tuple = ("H1", "L1", "V1")
    psd: str = "design"
    """``design`` or a LIGO-LW PSD file."""
    snr_threshold: float = 4.0
    net_snr_threshold: float = 12.0
    min_triggers: int = 2
    measurement_error: str = "gaussian-noise"
    realize_seed: int = 2
    localize_max_distance_mpc: float | None = None
    """Distance prior limit of the localization (default: BAYESTAR's SNR=4 horizon)."""
    hosts: str | None = None
    """Catalog file: put the sources in its galaxies drawn by ``host_weight`` (truth gets ``host_id``)."""
    host_weight: str = "mass"
    localize_f_high: float | None = None
    """PSD ``--f-max`` (the template sample rate follows). None: 2048 Hz, the validated default."""

    def to_dict(self):
        d = asdict(self)
        d["network"] = list(self.network)
        return d


def _run(cmd, log, env=None):
    with open(log, "a") as fh:
        fh.write("$ " + " ".join(map(str, cmd)) + "\n")
        fh.flush()
        r = subprocess.run(list(map(str, cmd)), stdout=fh, stderr=subprocess.STDOUT, env=env,
                           check=False)
    if r.returncode:
        raise PisoError(f"{cmd[0]} failed (exit {r.returncode}); see {log}")


def _tool(name):
    exe = shutil.which(name)
    if exe is None:
        cand = Path(sys.executable).with_name(name)
        if cand.exists():
            return str(cand)
        raise PisoError(f"{name} not found: install ligo.skymap (pip install ligo.skymap lalsuite)")
    return exe


def _atomic_write(path, text):
    from ..fileio import write_files

    write_files({Path(path): text}, force=True)


TRUTH_REQUIRED = ("file", "coinc_event_id", "ra_deg", "dec_deg", "distance_mpc")
"""Columns a campaign needs in a ``truth.csv``."""

_TRUTH_INT = ("coinc_event_id", "simulation_id")
_TRUTH_TEXT = ("file", "host_id")


def read_truth(folder):
    """Rows of ``FOLDER/truth.csv`` as dicts (numbers converted), checked.

    Raises
    ------
    PisoError
        Naming the file, line and column: no such file, not text, a missing column,
        a non-number in a numeric column, a position or distance out of range, a
        duplicated event id or a short row.
    """
    path = Path(folder) / "truth.csv"
    if not path.is_file():
        if Path(folder).is_file():
            raise PisoError(f"{folder}: not a folder (give the folder holding truth.csv)")
        raise PisoError(f"{path}: no such file (make it with piso simulate)")
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise PisoError(f"{path}: corrupt truth table (not text)") from None
    reader = csv.DictReader(text.splitlines())
    names = reader.fieldnames or []
    missing = [c for c in TRUTH_REQUIRED if c not in names]
    if missing:
        raise PisoError(f"{path}: missing column(s) {', '.join(missing)} (has {', '.join(names) or 'none'})")
    rows, seen = [], set()
    for line, r in enumerate(reader, start=2):
        if None in r or any(v is None for v in r.values()):
            raise PisoError(f"{path}: line {line}: {len(names)} fields expected (cut short or corrupt)")
        out = {}
        for k, v in r.items():
            if k in _TRUTH_TEXT:
                out[k] = v
                continue
            try:
                out[k] = int(v) if k in _TRUTH_INT else float(v)
            except (TypeError, ValueError):
                if k in TRUTH_REQUIRED or k in _TRUTH_INT:
                    raise PisoError(f"{path}: line {line}: column {k}: {v!r} is not "
                                    f"{'an integer' if k in _TRUTH_INT else 'a number'}") from None
                out[k] = v
        for k, lo, hi in (("ra_deg", 0, 360), ("dec_deg", -90, 90), ("distance_mpc", 0, float("inf"))):
            if not lo <= out[k] <= hi or (k == "distance_mpc" and out[k] == 0):
                raise PisoError(f"{path}: line {line}: column {k}: {r[k]!r} is out of range")
        if not out["file"].strip():
            raise PisoError(f"{path}: line {line}: column file is empty")
        if out["coinc_event_id"] in seen:
            raise PisoError(f"{path}: line {line}: coinc_event_id {out['coinc_event_id']} appears twice")
        seen.add(out["coinc_event_id"])
        rows.append(out)
    return rows


def same_settings(old, new):
    """Whether a folder's recorded settings are ``new`` (a setting added since counts as its default)."""
    old = dict(old)
    defaults = SimulationSettings.__dataclass_fields__
    for key, value in new.items():
        if key not in old and key in defaults and defaults[key].default == value:
            old[key] = value
    return old == new


KNOWN_DETECTORS = ("H1", "L1", "V1", "K1", "I1", "G1", "T1", "E1", "E2", "E3", "C1")
"""Detector prefixes (LAL's); design PSDs are known for those in :data:`DESIGN_PSDS`."""

PRODUCTS = "products.json"
"""Checksums of the folder's products, recorded when each is written."""


def check_settings(settings: SimulationSettings):
    """Refuse settings that cannot work before anything is written (naming the option)."""
    net = list(settings.network)
    if not net:
        raise PisoError("--network: give at least one detector")
    for ifo in net:
        if ifo not in KNOWN_DETECTORS:
            raise PisoError(f"--network {ifo}: unknown detector; choose from {', '.join(KNOWN_DETECTORS)}")
        if settings.psd == "design" and ifo not in DESIGN_PSDS:
            raise PisoError(f"--network {ifo}: no design PSD is known for it (known: "
                            f"{', '.join(DESIGN_PSDS)}); give --psd FILE.xml.gz")
    dup = sorted({i for i in net if net.count(i) > 1})
    if dup:
        raise PisoError(f"--network: {', '.join(dup)} given twice")
    if len(net) < settings.min_triggers:
        raise PisoError(f"--min-triggers {settings.min_triggers} needs at least that many detectors "
                        f"in --network (got {len(net)})")
    if settings.psd != "design" and not Path(settings.psd).is_file():
        raise PisoError(f"--psd {settings.psd}: no such file (or give 'design')")
    if settings.hosts and not Path(settings.hosts).is_file():
        raise PisoError(f"--hosts {settings.hosts}: no such catalog file")
    p = settings.population
    if p.n < 1:
        raise PisoError(f"--n must be at least 1, got {p.n}")
    if not 0 <= p.min_distance_mpc < p.max_distance_mpc:
        raise PisoError(f"--min-distance {p.min_distance_mpc:g} Mpc must be below --max-distance "
                        f"{p.max_distance_mpc:g} Mpc")
    if not (p.mass1 > 0 and p.mass2 > 0):
        raise PisoError(f"--mass: masses must be positive, got {p.mass1:g} {p.mass2:g}")


def _sha256(path):
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class _Products:
    """The checksums of a simulation folder's products (``products.json``)."""

    def __init__(self, out):
        from ..fileio import read_json

        self.out, self.path = Path(out), Path(out) / PRODUCTS
        try:
            doc = read_json(self.path, "checksum list") if self.path.exists() else {}
            self.sums = dict(doc) if isinstance(doc, dict) else {}
        except PisoError:
            self.sums = {}  # lost: every product gets the read-back check instead

    def record(self, *names):
        for name in names:
            self.sums[str(name)] = _sha256(self.out / name)
        _atomic_write(self.path, json.dumps(self.sums, indent=0, sort_keys=True) + "\n")

    def intact(self, name, read_back):
        """Whether product ``name`` is whole: its recorded checksum, else ``read_back(path)`` succeeds."""
        path = self.out / name
        if not path.is_file():
            return False
        want = self.sums.get(str(name))
        if want is not None:
            return _sha256(path) == want
        try:
            read_back(path)
        except (PisoError, OSError, EOFError, ValueError):
            return False
        self.record(name)
        return True


def _redo(path, log, why="corrupt or cut short"):
    log(f"warning: {path} is {why}; making it again")
    Path(path).unlink(missing_ok=True)


def _clean_leftovers(out):
    """Temporary files and folders of a killed run (the caller holds the folder's lock)."""
    for tmp in [*out.glob(".*.tmp*"), *out.glob(".*.piso-tmp"), *(out / "skymaps").glob(".*.tmp"),
                *(out / "skymaps").glob(".*.piso-tmp")]:
        tmp.unlink(missing_ok=True)
    for tmp in (out / "skymaps").glob(".tmp-*"):
        shutil.rmtree(tmp, ignore_errors=True)


def _settings_record(out, settings, log):
    """Check (or write) ``simulation.json``; a folder with no product yet takes the new settings."""
    from ..fileio import read_json

    meta = out / "simulation.json"
    doc = settings.to_dict()
    started = any((out / n).exists() for n in ("psd.xml.gz", "injections.xml.gz", "coinc.xml.gz", "truth.csv"))
    if meta.exists() and started:
        try:
            old = read_json(meta, "simulation settings file")
        except PisoError as exc:
            raise PisoError(f"{exc}; the folder's products cannot be trusted without it: "
                            "use another -o folder (or remove this one)") from None
        if not isinstance(old, dict) or not same_settings(old, doc):
            raise PisoError(f"{out} holds a simulation with other settings ({meta}); "
                            "use another folder or the same options")
    else:
        _atomic_write(meta, json.dumps(doc, indent=1) + "\n")


def _locked_folder(outdir, settings):
    """Check the settings, make the output folder and hold its lock (a context manager)."""
    from ..fileio import lock

    check_settings(settings)
    out = Path(outdir)
    if out.exists() and not out.is_dir():
        raise PisoError(f"-o {out}: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    return out, lock(out / ".lock", "simulate")


def prepare_simulation(outdir, settings: SimulationSettings, log=print):
    """Steps 1-4 (each skipped if done and intact); returns the truth rows."""
    out, held = _locked_folder(outdir, settings)
    with held:
        return _prepare(out, settings, log)


def _prepare(out, settings, log):
    from ..fileio import verify_gzip

    (out / "skymaps").mkdir(exist_ok=True)
    _clean_leftovers(out)
    _settings_record(out, settings, log)
    products = _Products(out)
    logfile = out / "simulate.log"
    psd = out / "psd.xml.gz"
    if psd.exists() and not products.intact(psd.name, verify_gzip):
        _redo(psd, log)
    if not psd.exists():
        if settings.psd == "design":
            args = []
            for ifo in settings.network:
                args += [f"--{ifo}", DESIGN_PSDS[ifo]]
            if settings.localize_f_high:
                args += ["--f-max", settings.localize_f_high]
            tmp = out / ".psd.tmp.xml.gz"
            log(f"psd: bayestar-sample-model-psd {' '.join(map(str, args))}")
            _run([_tool("bayestar-sample-model-psd"), "-o", tmp, *args], logfile)
            os.replace(tmp, psd)
        else:
            tmp = out / ".psd.tmp.xml.gz"
            shutil.copyfile(settings.psd, tmp)
            os.replace(tmp, psd)
        products.record(psd.name)
    inj = out / "injections.xml.gz"
    if inj.exists() and not products.intact(inj.name, verify_gzip):
        _redo(inj, log)
    if not inj.exists():
        tmp = out / ".injections.tmp.xml.gz"
        hosts = None
        if settings.hosts:
            from ..catalogs import read_catalog

            hosts = read_catalog(settings.hosts)
        cols = write_population(tmp, settings.population, hosts=hosts, host_weight=settings.host_weight)
        if hosts is not None:
            _atomic_write(out / "hosts.csv", "simulation_id,host_id\n" + "".join(
                f"{i},{h}\n" for i, h in enumerate(cols["host_id"])))
        os.replace(tmp, inj)
        products.record(inj.name)
        log(f"injections: {settings.population.n} binaries written to {inj}")
    coinc = out / "coinc.xml.gz"
    if coinc.exists() and not products.intact(coinc.name, lambda p: (verify_gzip(p), read_injections(p))):
        _redo(coinc, log)
        (out / "truth.csv").unlink(missing_ok=True)
    if not coinc.exists():
        p = settings.population
        tmp = out / ".coinc.tmp.xml.gz"
        t0 = time.perf_counter()
        log(f"coincs: bayestar-realize-coincs on {p.n} injections (~0.7 s each)")
        _run([_tool("bayestar-realize-coincs"), "--seed", settings.realize_seed, "-P",
              "--detector", *settings.network, "--f-low", p.f_low, "--waveform", p.waveform,
              "--snr-threshold", settings.snr_threshold,
              "--net-snr-threshold", settings.net_snr_threshold,
              "--min-triggers", settings.min_triggers,
              "--measurement-error", settings.measurement_error,
              "--reference-psd", psd, inj, "-o", tmp], logfile)
        os.replace(tmp, coinc)
        products.record(coinc.name)
        log(f"coincs: done in {time.perf_counter() - t0:.0f} s")
    truth = out / "truth.csv"
    if truth.exists() and not products.intact(truth.name, lambda p: read_truth(p.parent)):
        _redo(truth, log)
    if not truth.exists():
        found = read_injections(coinc)
        host_of = {}
        if (out / "hosts.csv").exists():
            with open(out / "hosts.csv") as fh:
                host_of = {int(r["simulation_id"]): r["host_id"] for r in csv.DictReader(fh)}
        cols = TRUTH_COLUMNS + (("host_id",) if host_of else ())
        lines = [",".join(cols)]
        for i in range(len(found["coinc_event_id"])):
            cid = int(found["coinc_event_id"][i])
            lines.append(",".join([
                f"skymaps/{cid}.multiorder.fits", str(cid), str(int(found["simulation_id"][i])),
                f"{found['ra_deg'][i]:.6f}", f"{found['dec_deg'][i]:.6f}",
                f"{found['distance_mpc'][i]:.4f}", f"{found['inclination_rad'][i]:.5f}",
                f"{found['snr'][i]:.3f}"] + ([str(host_of[int(found["simulation_id"][i])])]
                                             if host_of else [])))
        _atomic_write(truth, "\n".join(lines) + "\n")
        products.record(truth.name)
        log(f"truth: {len(lines) - 1} of {settings.population.n} injections detected")
    rows = read_truth(out)
    _check_maps(out, rows, products, log)
    return rows


def _check_maps(out, rows, products, log):
    """Remove sky maps that are not whole (checksum, else a FITS read-back), so they are made again."""
    from ..fileio import check_fits

    def read_back(path):
        if not check_fits(path)["tables"]:
            raise PisoError(f"{path}: no table")

    for r in rows:
        path = map_path(out, r["coinc_event_id"])
        if path.exists() and not products.intact(path.relative_to(out), read_back):
            _redo(path, log)


def map_path(outdir, coinc_event_id):
    return Path(outdir) / "skymaps" / f"{int(coinc_event_id)}.multiorder.fits"


def pending_events(outdir):
    """Coinc ids of detected events without a sky map yet."""
    return [int(r["coinc_event_id"]) for r in read_truth(outdir)
            if not map_path(outdir, r["coinc_event_id"]).exists()]


def localize_event(outdir, coinc_event_id, settings: SimulationSettings, threads=1):
    """Run ``bayestar-localize-coincs`` for one event; returns (path, wall seconds).

    The map is made in a private temporary folder and renamed into place.
    """
    out = Path(outdir)
    final = map_path(out, coinc_event_id)
    if final.exists():
        return str(final), 0.0
    tmp = out / "skymaps" / f".tmp-{int(coinc_event_id)}-{os.getpid()}-{time.monotonic_ns()}"
    tmp.mkdir(parents=True)
    env = dict(os.environ, OMP_NUM_THREADS=str(int(threads)))
    p = settings.population
    cmd = [_tool("bayestar-localize-coincs"), "--f-low", p.f_low, "--waveform", p.waveform,
           "--coinc-event-id", int(coinc_event_id), "-o", tmp, out / "coinc.xml.gz"]
    if settings.localize_max_distance_mpc:
        cmd[1:1] = ["--max-distance", settings.localize_max_distance_mpc]
    t0 = time.perf_counter()
    try:
        _run(cmd, tmp / "localize.log", env=env)
        made = tmp / f"{int(coinc_event_id)}.fits"
        if not made.exists():
            raise PisoError(f"bayestar-localize-coincs made no map for event {coinc_event_id}")
        os.replace(made, final)
    except PisoError:
        failed = out / "skymaps" / f"failed-{int(coinc_event_id)}.log"
        shutil.copyfile(tmp / "localize.log", failed)
        raise PisoError(f"localization of event {coinc_event_id} failed; see {failed}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return str(final), time.perf_counter() - t0


def simulate(outdir, settings: SimulationSettings, *, scheduler=None, workers=1, threads=1,
             limit=None, progress=True, log=print):
    """Prepare the events and localize every one without a map (``limit``: at most that many now).

    Returns a dict with counts and timings.
    """
    from ._dask import dask_client, progress_iter

    t0 = time.perf_counter()
    out, held = _locked_folder(outdir, settings)
    with held:
        truth = _prepare(out, settings, log)
        products = _Products(out)
        todo = pending_events(outdir)
        if limit is not None:
            todo = todo[:int(limit)]
        done_before = len(truth) - len(pending_events(outdir))
        log(f"localize: {len(todo)} events to do, {done_before} of {len(truth)} already done")
        walls, failed = [], []
        if todo:
            with dask_client(scheduler, workers, threads_per_worker=1, processes=False) as client:
                futs = [client.submit(localize_event, str(outdir), cid, settings, threads,
                                      key=f"localize-{cid}-{os.getpid()}", pure=False) for cid in todo]
                for fut in progress_iter(futs, "localize", progress):
                    try:
                        path, wall = fut.result()
                        products.record(Path(path).relative_to(out))
                        walls.append(wall)
                    except Exception as exc:
                        failed.append(str(exc))
                        text = " ".join(str(exc).split())
                        log(f"warning: {text if isinstance(exc, PisoError) else type(exc).__name__ + ': ' + text}")
    return {"detected": len(truth), "localized": len(truth) - len(pending_events(outdir)),
            "localized_now": len(walls), "failed_now": len(failed),
            "mean_localize_s": (sum(walls) / len(walls)) if walls else None,
            "wall_s": time.perf_counter() - t0}
