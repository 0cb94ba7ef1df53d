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
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def read_truth(folder):
    """Rows of ``FOLDER/truth.csv`` as dicts (numbers converted)."""
    path = Path(folder) / "truth.csv"
    if not path.is_file():
        raise PisoError(f"{path}: no such file (make it with piso simulate)")
    rows = []
    with open(path) as fh:
        for r in csv.DictReader(fh):
            out = {}
            for k, v in r.items():
                try:
                    if k in ("file", "host_id"):
                        out[k] = v
                    else:
                        out[k] = int(v) if k in ("coinc_event_id", "simulation_id") else float(v)
                except (TypeError, ValueError):
                    out[k] = v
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


def prepare_simulation(outdir, settings: SimulationSettings, log=print):
    """Steps 1-4 (each skipped if done); returns the truth rows."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "skymaps").mkdir(exist_ok=True)
    logfile = out / "simulate.log"
    meta = out / "simulation.json"
    doc = settings.to_dict()
    if meta.exists():
        if not same_settings(json.loads(meta.read_text()), doc):
            raise PisoError(f"{out} holds a simulation with other settings ({meta}); "
                            "use another folder or the same options")
    else:
        _atomic_write(meta, json.dumps(doc, indent=1) + "\n")
    psd = out / "psd.xml.gz"
    if not psd.exists():
        if settings.psd == "design":
            args = []
            for ifo in settings.network:
                if ifo not in DESIGN_PSDS:
                    raise PisoError(f"--psd design: no design curve known for {ifo}; give a PSD file")
                args += [f"--{ifo}", DESIGN_PSDS[ifo]]
            if settings.localize_f_high:
                args += ["--f-max", settings.localize_f_high]
            tmp = out / ".psd.tmp.xml.gz"
            log(f"psd: bayestar-sample-model-psd {' '.join(map(str, args))}")
            _run([_tool("bayestar-sample-model-psd"), "-o", tmp, *args], logfile)
            os.replace(tmp, psd)
        else:
            if not Path(settings.psd).is_file():
                raise PisoError(f"--psd {settings.psd}: no such file")
            shutil.copyfile(settings.psd, psd)
    inj = out / "injections.xml.gz"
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
        log(f"injections: {settings.population.n} binaries written to {inj}")
    coinc = out / "coinc.xml.gz"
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
        log(f"coincs: done in {time.perf_counter() - t0:.0f} s")
    truth = out / "truth.csv"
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
        log(f"truth: {len(lines) - 1} of {settings.population.n} injections detected")
    return read_truth(out)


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
    truth = prepare_simulation(outdir, settings, log=log)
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
                    _, wall = fut.result()
                    walls.append(wall)
                except PisoError as exc:
                    failed.append(str(exc))
                    log(f"warning: {exc}")
    return {"detected": len(truth), "localized": len(truth) - len(pending_events(outdir)),
            "localized_now": len(walls), "failed_now": len(failed),
            "mean_localize_s": (sum(walls) / len(walls)) if walls else None,
            "wall_s": time.perf_counter() - t0}
