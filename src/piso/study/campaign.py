"""The simulation campaign: PISO and galaxy-ranked plans for every simulated event (paper §5).

Each event is one Dask task (:func:`run_event`): read its sky map, skip it if its
90 % region reaches below ``dec_min`` (the paper keeps Dec > -40 deg for the VLA),
draw its catalog (:mod:`piso.study.catalogs`), make both plans with the same
settings, measure slews and whether the host was found, optionally run the
incompleteness study (:mod:`piso.study.incompleteness`), and write
``OUT/events/NAME.json`` atomically (temporary file + rename). :func:`gather`
builds ``OUT/campaign.ecsv`` (one row per event) from those files only, so a
killed run leaves no partial row and a new run skips the events already written.

Slew: the paper's figure is the great-circle path length, outside the time
budget. PISO: the NNLS order (:func:`piso.ordering.nnls_order`) starting from
the most probable pointing (no site clock is simulated, so no setting times);
galaxy-ranked: the rank order.
"""

import json
import os
import time
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path

import astropy.units as u
import numpy as np

from ..errors import PisoError
from ._dask import dask_client, progress_iter

__all__ = [
    "METHODS",
    "CampaignSettings",
    "Event",
    "find_events",
    "gather",
    "run_campaign",
    "run_event",
]

def _plan_default(name):
    from ..pipeline import PlanRequest

    return PlanRequest.__dataclass_fields__[name].default


METHODS = ("piso", "ranked", "rankc")
"""``piso`` and ``ranked`` from :func:`piso.pipeline.run`; ``rankc`` is the galaxy-ranked baseline
with each beam's time set by its central galaxy (:mod:`piso.study.baselines`)."""


@dataclass
class CampaignSettings:
    """Plan settings shared by every event (the paper's VLA S-band defaults)."""

    catalog: str = "synthetic:n50"
    telescope: str = "vla"
    band: str = "S"
    time_budget_s: float = 7.5 * 3600
    reference_time_s: float = 240.0
    reference_distance_mpc: float = 200.0
    cutoff: float = 0.1
    weight: str = "mass"
    level: float = 0.9
    dec_min: float = -40.0
    seed: int = 0
    objective: str = field(default_factory=lambda: _plan_default("objective"))
    """PISO beam objective (:mod:`piso.placement`; default: that of :class:`piso.pipeline.PlanRequest`)."""
    claim: str = field(default_factory=lambda: _plan_default("claim"))
    """PISO claim rule (:mod:`piso.placement`; default: that of :class:`piso.pipeline.PlanRequest`)."""
    incompleteness: bool = False
    flanking: float = 0.0
    """Share of the budget for flanking fields in the incompleteness study (0: none)."""
    nnls_seconds: float = 10.0
    """Time limit of the NNLS local search (large enough to converge, for reproducibility)."""

    def request(self, skymap, catalog):
        from ..pipeline import PlanRequest

        return PlanRequest(skymap=skymap, catalog=catalog, telescope=self.telescope, band=self.band,
                           cutoff=self.cutoff, time_budget=self.time_budget_s * u.s,
                           reference_time=self.reference_time_s * u.s,
                           reference_distance=self.reference_distance_mpc * u.Mpc,
                           weight=self.weight, level=self.level, objective=self.objective,
                           claim=self.claim)


@dataclass
class Event:
    name: str
    skymap: str
    truth: dict

    @property
    def key(self):
        return zlib.crc32(self.name.encode())


def find_events(folders):
    """Events with a sky map in each folder's ``truth.csv`` (``piso simulate`` output or alike).

    Returns (events, n_listed): events whose map file exists, and the number listed.
    """
    from .simulate import read_truth

    events, listed = [], 0
    for folder in folders:
        folder = Path(folder)
        rows = read_truth(folder)
        listed += len(rows)
        for r in rows:
            path = folder / str(r["file"])
            if path.exists():
                events.append(Event(name=f"{folder.resolve().name}-{int(r['coinc_event_id'])}",
                                    skymap=str(path), truth=r))
    names = [e.name for e in events]
    if len(set(names)) != len(names):
        raise PisoError("two input folders have the same name; rename one")
    return events, listed


def _region_dec_range(loc, level):
    import astropy_healpix as ah

    cells = np.asarray(loc.credible_area_cells(level))
    if cells.dtype == bool:
        cells = np.flatnonzero(cells)
    order = loc.order[cells].astype(np.int64)
    ipix = loc.uniq[cells].astype(np.int64) - 4 * (np.int64(1) << (2 * order))
    dec = np.empty(cells.size)
    for o in np.unique(order):
        sel = order == o
        _, lat = ah.healpix_to_lonlat(ipix[sel], 2 ** int(o), order="nested")
        dec[sel] = lat.to_value(u.deg)
    p = loc.probability()[cells]
    return float(dec.min()), float(dec.max()), p, dec


def _slew(plan, method, seconds):
    from ..ordering import nnls_order, path_cost
    from ..slew import great_circle_deg

    ps = plan.pointings
    if len(ps) < 2:
        return 0.0, list(range(len(ps)))
    ra = np.array([p.ra_deg for p in ps])
    dec = np.array([p.dec_deg for p in ps])
    cost = great_circle_deg(ra[:, None], dec[:, None], ra[None, :], dec[None, :])
    if method != "piso":
        order = np.arange(len(ps))
    else:
        start = int(np.argmax([p.probability for p in ps]))
        order, _dropped = nnls_order(cost, start=start, max_seconds=seconds)
        order = np.asarray(order, dtype=int)
    return path_cost(cost, order), [int(i) for i in order]


def _curves(plan, order):
    """Fig. 4 curves: cumulative galaxies/probability in selection order, slew in observing order."""
    from ..slew import great_circle_deg

    ps = plan.pointings
    ra = np.array([ps[i].ra_deg for i in order])
    dec = np.array([ps[i].dec_deg for i in order])
    legs = great_circle_deg(ra[:-1], dec[:-1], ra[1:], dec[1:]) if len(ps) > 1 else np.zeros(0)
    return {"n_galaxies": np.cumsum([p.n_galaxies for p in ps]).tolist(),
            "probability": np.cumsum([p.probability for p in ps]).tolist(),
            "exposure_s": [p.exposure_s for p in ps],
            "slew_deg": np.concatenate([[0.0], np.cumsum(legs)]).tolist(),
            "ra_deg": ra.tolist(), "dec_deg": dec.tolist()}


def _atomic_json(path, doc):
    from ..fileio import write_files

    write_files({Path(path): json.dumps(doc, allow_nan=True) + "\n"}, force=True)


def _valid_event(path, settings=None):
    """The event document in ``path`` if it is complete (and made with ``settings``), else None."""
    from ..fileio import read_json

    try:
        doc = read_json(path, "campaign event file")
    except (PisoError, OSError):
        return None
    if not (isinstance(doc, dict) and isinstance(doc.get("row"), dict) and "event" in doc["row"]
            and isinstance(doc.get("curves"), dict) and isinstance(doc.get("settings"), dict)):
        return None
    if doc["row"]["event"] != Path(path).stem:
        return None
    if settings is not None and doc["settings"] != asdict(settings):
        return None
    return doc


def event_path(outdir, name):
    return Path(outdir) / "events" / f"{name}.json"


def run_event(event: Event, settings: CampaignSettings, outdir=None):
    """Plan one event with both methods; returns (and writes, with ``outdir``) its row."""
    import warnings

    from ..localization import Localization
    from ..pipeline import prepare, run
    from .catalogs import event_catalog, parse_catalog_spec

    t0 = time.perf_counter()
    loc = Localization.read(event.skymap)
    tr = event.truth
    dec_lo, dec_hi, _, _ = _region_dec_range(loc, settings.level)
    row = {"event": event.name, "skymap": str(event.skymap),
           "coinc_event_id": int(tr.get("coinc_event_id", -1)),
           "true_ra_deg": float(tr["ra_deg"]), "true_dec_deg": float(tr["dec_deg"]),
           "true_distance_mpc": float(tr["distance_mpc"]), "snr": float(tr.get("snr", np.nan)),
           "region_dec_min_deg": dec_lo, "region_dec_max_deg": dec_hi,
           "observable": bool(dec_lo > settings.dec_min), "planned": False}
    mean, std = loc.distance_summary()
    row.update(area_deg2=float(loc.area(settings.level).to_value(u.deg**2)),
               volume_mpc3=float(loc.credible_volume(settings.level).to_value(u.Mpc**3)),
               distance_mean_mpc=float(mean.to_value(u.Mpc)),
               distance_std_mpc=float(std.to_value(u.Mpc)))
    curves = {}
    if row["observable"]:
        spec = parse_catalog_spec(settings.catalog, seed=settings.seed)
        catalog, host = event_catalog(spec, loc, tr, event.key)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                inputs = prepare(settings.request(event.skymap, catalog))
        except PisoError as exc:  # e.g. no galaxy in the region
            row.update(planned=False, note=" ".join(str(exc).split()), wall_s=time.perf_counter() - t0)
            doc = {"row": row, "curves": {}, "settings": asdict(settings)}
            if outdir is not None:
                _atomic_json(event_path(outdir, event.name), doc)
            return doc
        row["planned"] = True
        in_region = inputs.problem.index
        row.update(catalog_galaxies=len(catalog), n_galaxies_region=len(in_region),
                   region_probability=float(inputs.probabilities.region_probability),
                   host_in_region=bool(host is not None and host in set(in_region.tolist())),
                   host_probability=float(inputs.probabilities.probability[host]) if host is not None
                   else np.nan)
        plans = {}
        for m in METHODS:
            t1 = time.perf_counter()
            if m == "rankc":
                from .baselines import placed_to_plan, plan_ranked_central

                plan = placed_to_plan(inputs, plan_ranked_central(
                    inputs.problem, inputs.search, settings.time_budget_s), m)
            else:
                plan = run(inputs, "ranked-slowest" if m == "ranked" else m)  # campaign "ranked": slowest-galaxy time
            plans[m] = plan
            s = plan.summary
            slew, order = _slew(plan, m, settings.nnls_seconds)
            claimed = set()
            for p in plan.pointings:
                claimed.update(p.galaxies["id"].tolist())
            n_claimed_rows = sum(p.n_galaxies for p in plan.pointings)
            row.update({f"{m}_n_pointings": int(s["n_pointings"]),
                        f"{m}_n_galaxies": int(s["n_galaxies"]),
                        f"{m}_n_unique_galaxies": len(claimed),
                        f"{m}_probability": float(s["probability"]),
                        f"{m}_time_used_s": float(s["time_used_s"]),
                        f"{m}_slew_deg": float(slew),
                        f"{m}_host_found": bool(host is not None and
                                                str(catalog.id[host]) in claimed),
                        f"{m}_wall_s": time.perf_counter() - t1})
            assert n_claimed_rows == s["n_galaxies"]
            curves[m] = _curves(plan, order)
        row["probability_gain"] = row["piso_probability"] - row["ranked_probability"]
        row["probability_gain_rankc"] = row["piso_probability"] - row["rankc_probability"]
        if settings.incompleteness:
            from .incompleteness import flanking_fields, half_catalog_study

            t1 = time.perf_counter()
            inc = half_catalog_study(inputs, plans["piso"])
            inputs_half = inc.pop("_inputs")
            inc.pop("_plan")
            row.update(inc)
            if settings.flanking > 0:
                row.update(flanking_fields(inputs, inputs_half, fraction=settings.flanking))
            row["inc_wall_s"] = time.perf_counter() - t1
    row["wall_s"] = time.perf_counter() - t0
    doc = {"row": row, "curves": curves, "settings": asdict(settings)}
    if outdir is not None:
        _atomic_json(event_path(outdir, event.name), doc)
    return doc


def _check_settings(outdir, settings, log=print):
    from ..fileio import read_json

    meta = Path(outdir) / "campaign.json"
    doc = asdict(settings)
    old = None
    if meta.exists():
        try:
            old = read_json(meta, "campaign settings file")
            if not isinstance(old, dict):
                raise PisoError(f"{meta}: corrupt campaign settings file (not an object)")
        except PisoError as exc:
            # the settings are also in every event file: take them from there, or start afresh
            others = [d["settings"] for d in map(_valid_event, sorted((Path(outdir) / "events").glob("*.json")))
                      if d is not None]
            old = others[0] if others else None
            log(f"warning: {exc}; {'recovered from the event files' if old else 'written again'}")
            if old is None or old == doc:
                _atomic_json(meta, doc)
                return
    if old is not None:
        if old != doc:
            diff = sorted(k for k in set(old) | set(doc) if old.get(k) != doc.get(k))
            raise PisoError(f"{outdir} holds a campaign with other settings ({', '.join(diff)}); "
                            "use another -o folder or the same options")
    else:
        _atomic_json(meta, doc)


def run_campaign(folders, outdir, settings: CampaignSettings, *, scheduler=None, workers=2,
                 processes=True, progress=True, limit=None, log=print):
    """Plan every event not yet done, on a Dask cluster, then gather the table.

    ``workers=0`` (without ``scheduler``) plans the events in this process, one after
    the other, without Dask.

    Returns a dict: counts, wall time, and the table (:func:`gather`).
    """
    from ..fileio import lock

    t0 = time.perf_counter()
    out = Path(outdir)
    if out.exists() and not out.is_dir():
        raise PisoError(f"-o {out}: exists and is not a folder")
    events, listed = find_events(folders)  # bad input folders fail before anything is written
    (out / "events").mkdir(parents=True, exist_ok=True)
    with lock(out / ".lock", "campaign"):
        _clean_leftovers(out)
        _check_settings(out, settings, log=log)
        todo, redo = [], 0
        for e in events:
            path = event_path(out, e.name)
            if path.exists() and _valid_event(path, settings) is not None:
                continue
            if path.exists():  # corrupt or cut short: never counted as done
                redo += 1
                path.unlink()
            todo.append(e)
        if redo:
            log(f"warning: {redo} event file(s) corrupt or incomplete; planning them again")
        if limit is not None:
            todo = todo[: int(limit)]
        log(f"{len(events)} events with a sky map ({listed} listed); {len(events) - len(todo)} done, "
            f"{len(todo)} to plan")
        failed = []
        if todo and not scheduler and int(workers) == 0:  # in this process, one after the other
            for e in todo:
                try:
                    run_event(e, settings, str(out))
                except Exception as exc:
                    failed.append(e.name)
                    log(f"warning: event {e.name} failed: {_one_line(exc)}")
        elif todo:
            with dask_client(scheduler, workers, threads_per_worker=1, processes=processes) as client:
                futs = [client.submit(run_event, e, settings, str(out), key=f"plan-{e.name}-{os.getpid()}",
                                      pure=False) for e in todo]
                names = {f.key: e.name for f, e in zip(futs, todo)}
                for fut in progress_iter(futs, "campaign", progress):
                    if fut.status == "error":
                        failed.append(names[fut.key])
                        log(f"warning: event {names[fut.key]} failed: {_one_line(fut.exception())}")
                    else:
                        fut.release()
        table = gather(out, [e.name for e in events])
    return {"events": len(events), "listed": listed, "planned_now": len(todo) - len(failed),
            "failed": failed, "wall_s": time.perf_counter() - t0, "table": table}


def _one_line(exc):
    text = " ".join(str(exc).split())
    return text if isinstance(exc, PisoError) else f"{type(exc).__name__}: {text}"


def _clean_leftovers(out):
    """Temporary files of a killed run (we hold the folder's lock: none is live)."""
    for folder in (out, out / "events"):
        for tmp in list(folder.glob(".*.tmp")) + list(folder.glob(".*.tmp.ecsv")) + list(folder.glob(".*.piso-tmp")):
            tmp.unlink(missing_ok=True)


def read_events(outdir, names=None):
    """The per-event documents written so far (``names``: only those)."""
    docs = []
    for path in sorted((Path(outdir) / "events").glob("*.json")):
        if names is not None and path.stem not in names:
            continue
        doc = _valid_event(path)
        if doc is None:
            raise PisoError(f"{path}: corrupt campaign event file; run piso campaign again to redo it")
        docs.append(doc)
    return docs


def gather(outdir, names=None):
    """``OUT/campaign.ecsv`` from the per-event files (written atomically); returns the table."""
    from astropy.table import Table

    docs = read_events(outdir, None if names is None else set(names))
    rows = [d["row"] for d in docs]
    keys = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    cols = {}
    for k in keys:
        vals = [r.get(k) for r in rows]
        sample = next((v for v in vals if v is not None), None)
        if isinstance(sample, bool):
            cols[k] = np.array([bool(v) if v is not None else False for v in vals])
        elif isinstance(sample, (int, float)):
            cols[k] = np.array([np.nan if v is None else v for v in vals], dtype=float)
            if all(isinstance(v, int) and not isinstance(v, bool) for v in vals):
                cols[k] = cols[k].astype(int)
        else:
            cols[k] = np.array(["" if v is None else str(v) for v in vals])
    t = Table(cols)
    units = {"_deg2": u.deg**2, "_mpc3": u.Mpc**3, "_mpc": u.Mpc, "_deg": u.deg, "_s": u.s}
    for k in t.colnames:
        for suffix, unit in units.items():
            if k.endswith(suffix) and t[k].dtype.kind == "f":
                t[k].unit = unit
                break
    if docs:
        t.meta["settings"] = docs[0]["settings"]
    import io

    from ..fileio import write_files

    buf = io.StringIO()
    t.write(buf, format="ascii.ecsv")
    write_files({Path(outdir) / "campaign.ecsv": buf.getvalue()}, force=True)
    return t

