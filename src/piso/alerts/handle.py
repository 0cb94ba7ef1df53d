"""What piso does with one notice: criteria, then a plan per telescope in a new folder.

Every notice handled gets its own folder ``OUT/SUPEREVENT/NN-ALERTTYPE/`` (``NN``
counts the notices of that event: ``01-PRELIMINARY``, ``02-INITIAL``, ...), made
with an exclusive ``mkdir`` so that no earlier notice's plans are ever overwritten.
It holds ``notice.json`` (the notice without its sky map), ``skymap.multiorder.fits``,
for each telescope the plan ``LABEL.ecsv``, the exports and the console report
``LABEL.txt``, and ``result.txt``: one line saying what was done or which criterion
failed. ``OUT/SUPEREVENT/state.json`` records the event's notices and whether it was
retracted; ``OUT/ledger.jsonl`` records every notice handled (by content hash), so
that the same notice given again, or redelivered to a restarted listener, is not
planned twice.

Plans are made by the ``piso plan`` command itself (:func:`piso.cli.plan.run`),
with the telescope's options from the configuration file, so an alert plan is
exactly the plan that command makes.
"""

import contextlib
import io
import json
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import astropy.units as u

from ..errors import PisoError
from ..fileio import write_files
from .criteria import AlertConfig, TelescopeSetup, check_notice, check_skymap, observable_fraction

__all__ = ["Outcome", "Ledger", "handle_notice", "plan_argv", "check_setups", "EXPORT_SUFFIX"]

EXPORT_SUFFIX = {"vla-opt": "vla-opt.txt", "meerkat-astrokat": "astrokat.yaml", "atca-sched": "sch",
                 "atca-mosaic": "mos", "csv": "schedule.csv", "json": "schedule.json", "ecsv": "schedule.ecsv"}
"""File name suffix of each export format in a notice folder (``LABEL.SUFFIX``)."""

_SAFE_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")


@dataclass
class Outcome:
    """What was done with one notice."""

    status: str
    """``planned``, ``skipped`` (a criterion failed or no usable map), ``retracted``,
    ``duplicate`` (handled before) or ``error``."""
    line: str
    """One line for the user."""
    folder: Path | None = None
    """The notice's folder, if one was made."""
    plans: list = field(default_factory=list)
    """Plan files written."""


class Ledger:
    """Notices already handled under one output folder (``OUT/ledger.jsonl``, append-only)."""

    def __init__(self, out):
        self.path = Path(out) / "ledger.jsonl"
        self.entries = {}
        if self.path.exists():
            for n, text in enumerate(self.path.read_text(encoding="utf-8").splitlines(), 1):
                try:
                    rec = json.loads(text)
                    self.entries[rec["key"]] = rec
                except (json.JSONDecodeError, KeyError, TypeError):
                    # a line cut by a crash: ignore it (that notice is handled again)
                    continue

    def seen(self, key):
        """The ledger record of a notice handled before (not counting errors), or None."""
        rec = self.entries.get(key)
        return rec if rec and rec.get("status") != "error" else None

    def add(self, record):
        import os

        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(json.dumps(record, sort_keys=True) + "\n")
            f.flush()
            os.fsync(f.fileno())
        self.entries[record["key"]] = record


class _PlanArgsError(Exception):
    pass


def _plan_parser():
    import argparse

    from ..cli import plan as plan_cli

    class Raising(argparse.ArgumentParser):
        def error(self, message):
            raise _PlanArgsError(message)

    top = Raising(prog="piso", add_help=False)
    sub = top.add_subparsers(parser_class=Raising)
    return plan_cli.add_parser(sub)


def plan_argv(setup: TelescopeSetup, skymap, catalog, folder, *, extra=()):
    """``piso plan`` arguments for one telescope of a notice folder."""
    folder = Path(folder)
    argv = [str(skymap)]
    if catalog is not None and "catalog" not in setup.options:
        argv += ["--catalog", str(catalog)]
    argv += setup.argv() + list(extra) + ["-o", str(folder / f"{setup.label}.ecsv")]
    for fmt in setup.exports:
        if fmt not in EXPORT_SUFFIX:
            raise PisoError(f"{setup.label}: unknown export format {fmt!r}; choose from {', '.join(sorted(EXPORT_SUFFIX))}")
        argv += ["--export", fmt, str(folder / f"{setup.label}.{EXPORT_SUFFIX[fmt]}")]
    return argv


def _parse(setup, argv):
    try:
        return _plan_parser().parse_args(argv)
    except _PlanArgsError as exc:
        raise PisoError(f"telescope {setup.label}: piso plan options: {exc}") from None


def check_setups(config: AlertConfig, extra=()):
    """Refuse bad telescope options before any notice arrives."""
    if not config.telescopes:
        raise PisoError("no telescope to plan for: give --telescope or [[telescope]] tables in the config file")
    for setup in config.telescopes:
        args = _parse(setup, plan_argv(setup, "skymap.fits", config.catalog, ".", extra=extra))
        if not args.catalog:
            raise PisoError(f"telescope {setup.label}: no galaxy catalog: give --catalog or "
                            "catalog = ... in [alerts] of the config file")


class _Tee(io.TextIOBase):
    def __init__(self, *streams):
        self.streams = streams

    def write(self, text):
        for s in self.streams:
            s.write(text)
        return len(text)

    def flush(self):
        for s in self.streams:
            s.flush()


def _event_folder(out, superevent_id):
    if not _SAFE_ID.match(superevent_id or ""):
        raise PisoError(f"superevent id {superevent_id!r} is not a GraceDB id (letters, digits, - and _)")
    return Path(out) / superevent_id


def _new_folder(event_dir, alert_type):
    """``NN-ALERTTYPE`` with NN one more than any notice folder there; never an existing one."""
    event_dir.mkdir(parents=True, exist_ok=True)
    taken = [int(m.group(1)) for p in event_dir.iterdir() if (m := re.match(r"^(\d+)-", p.name))]
    n = max(taken, default=0) + 1
    while True:
        folder = event_dir / f"{n:02d}-{alert_type}"
        try:
            folder.mkdir()
            return folder
        except FileExistsError:
            n += 1


def _load_state(path, superevent_id):
    if path.exists():
        try:
            return json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise PisoError(f"{path}: damaged event state file ({exc}); move it away to start afresh") from None
    return {"superevent_id": superevent_id, "retracted": False, "notices": []}


def _skymap_bytes(notice, config):
    """(bytes, what) of the map to plan on, or (None, reason)."""
    if notice.combined_skymap is not None and config.criteria.use_combined_skymap:
        return notice.combined_skymap, "the combined GW + external sky map"
    if notice.skymap is not None:
        return notice.skymap, "the notice's sky map"
    if notice.skymap_url:
        from .fetch import download

        path = download(notice.skymap_url)
        return path.read_bytes(), f"the sky map at {notice.skymap_url}"
    return None, notice.skymap_problem or "the notice has no sky map"


def _plan_one(setup, skymap, config, folder, extra, stream):
    from ..cli import plan as plan_cli
    from ..plan import Plan

    args = _parse(setup, plan_argv(setup, skymap, config.catalog, folder, extra=extra))
    report = io.StringIO()
    with contextlib.redirect_stdout(_Tee(stream, report)):
        print(f"## {setup.label}: piso plan {' '.join(plan_argv(setup, skymap.name, config.catalog, '.', extra=extra))}")
        plan_cli.run(args)
    write_files({folder / f"{setup.label}.txt": report.getvalue()})
    path = Path(args.output)
    try:
        s = Plan.read(path).summary
        return path, (f"{setup.label} {s['n_pointings']} pointings, P={float(s['probability']):.3f}")
    except (PisoError, KeyError, TypeError, ValueError):  # another plan layout (e.g. several epochs)
        return path, f"{setup.label} planned ({path.name})"


def _start_time(extra, setup):
    """The plan's start for the observability criterion: ``--start`` if given as a time, else now."""
    from astropy.time import Time

    text = setup.options.get("start")
    if "--start" in extra:
        text = list(extra)[list(extra).index("--start") + 1]
    if text is None or str(text).lower() in ("now", "auto"):
        return Time.now()
    try:
        return Time(str(text), scale="utc")
    except ValueError:
        raise PisoError(f"--start: cannot read {text!r} as a time") from None


def handle_notice(notice, config: AlertConfig, *, allow_mock=True, again=False, extra=(), stream=None) -> Outcome:
    """Apply the criteria to one decoded notice and, if they pass, plan every telescope.

    Parameters
    ----------
    notice : `~piso.alerts.notice.Notice`
    config : `~piso.alerts.criteria.AlertConfig`
    allow_mock : bool
        Plan mock events when the config does not say (``piso alert``: yes; ``piso listen``: no).
    again : bool
        Handle a notice already in the ledger again (into a new folder).
    extra : sequence of str
        More ``piso plan`` arguments for every telescope (e.g. ``--start``).
    stream : file, optional
        Where the plans' console reports go (default standard output).

    Returns
    -------
    Outcome
    """
    stream = sys.stdout if stream is None else stream
    out = Path(config.out)
    ledger = Ledger(out)
    prior = ledger.seen(notice.key)
    if prior and not again:
        return Outcome("duplicate", f"{notice.superevent_id} {notice.alert_type}: already handled in "
                                    f"{prior.get('folder')} ({prior.get('status')}); not planned again (--again does)")
    event_dir = _event_folder(out, notice.superevent_id)
    state_path = event_dir / "state.json"
    state = _load_state(state_path, notice.superevent_id)
    folder = _new_folder(event_dir, notice.alert_type)
    write_files({folder / "notice.json": json.dumps(notice.summary(), indent=2, default=str) + "\n"})
    try:
        status, plans, lines, map_hash = _decide_and_plan(notice, config, state, folder, allow_mock, extra, stream)
    except PisoError as exc:  # e.g. a sky map that is not a valid HEALPix map: recorded, tried again later
        status, plans, lines, map_hash = "error", [], [" ".join(str(exc).split())], None
    name = f"{notice.superevent_id}/{folder.name}"
    line = f"{name}: {status}: {'; '.join(lines)}"
    write_files({folder / "result.txt": line + "\n"})
    if notice.alert_type == "RETRACTION":
        state["retracted"] = True
        state["retracted_by"] = folder.name
    state["notices"].append({"folder": folder.name, "alert_type": notice.alert_type,
                             "time_created": notice.time_created, "status": status, "key": notice.key,
                             "skymap_sha256": map_hash})
    write_files({state_path: json.dumps(state, indent=2) + "\n"}, force=True)
    from astropy.time import Time

    ledger.add({"key": notice.key, "superevent_id": notice.superevent_id, "alert_type": notice.alert_type,
                "time_created": notice.time_created, "folder": str(folder), "status": status, "line": line,
                "handled": Time.now().isot[:19]})
    return Outcome(status, line, folder, plans)


def _decide_and_plan(notice, config, state, folder, allow_mock, extra, stream):
    """(status, plan paths, reasons/results, sky map hash)."""
    import hashlib

    from ..localization import Localization

    if notice.alert_type == "RETRACTION":
        return "retracted", [], [f"{notice.superevent_id} was retracted; nothing planned"
                                 + (" (its earlier plans are kept)" if state["notices"] else "")], None
    if state.get("retracted"):
        return "skipped", [], [f"{notice.superevent_id} was retracted before ({state.get('retracted_by')})"], None
    verdict = check_notice(notice, config.criteria, allow_mock=allow_mock)
    if not verdict.ok:
        return "skipped", [], [verdict.reason], None
    data, what = _skymap_bytes(notice, config)
    if data is None:
        return "skipped", [], [f"no usable sky map in this {notice.alert_type} notice: {what}"], None
    map_hash = hashlib.sha256(data).hexdigest()
    skymap = folder / "skymap.multiorder.fits"
    write_files({skymap: data})
    loc = Localization.read(skymap)
    verdict = check_skymap(loc, config.criteria)
    if not verdict.ok:
        return "skipped", [], [verdict.reason], map_hash
    facts = verdict.facts
    same = [n["folder"] for n in state["notices"] if n.get("skymap_sha256") == map_hash]
    head = (f"{what}{f' (the same map as {same[-1]})' if same else ''}, 90% area {facts['area_90_deg2']:.0f} deg2"
            + (f", distance {facts['distmean_mpc']:.0f} Mpc" if facts["distmean_mpc"] else ""))
    ev_time = notice.event_time
    if ev_time is not None:
        from astropy.time import Time

        head += f", {(Time.now() - ev_time).to_value(u.d):.1f} d after merger"
    lines, plans, errors = [head], [], 0
    crit = config.criteria
    for setup in config.telescopes:
        if crit.min_observable is not None:
            from ..telescopes import get_telescope

            frac = observable_fraction(loc, get_telescope(setup.telescope), _start_time(extra, setup),
                                       crit.observable_within)
            if frac < crit.min_observable:
                lines.append(f"{setup.label} skipped: {100 * frac:.0f}% of the 90% region is observable within "
                             f"{crit.observable_within:.0f} (min_observable {100 * crit.min_observable:.0f}%)")
                continue
        try:
            path, text = _plan_one(setup, skymap, config, folder, extra, stream)
        except PisoError as exc:
            errors += 1
            lines.append(f"{setup.label} error: {' '.join(str(exc).split())}")
            continue
        plans.append(path)
        lines.append(text)
    if plans:
        return "planned", plans, lines, map_hash
    return ("error" if errors else "skipped"), plans, lines, map_hash
