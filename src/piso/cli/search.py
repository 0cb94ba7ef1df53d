"""``piso plan`` as a search campaign: several epochs (``--epochs``), several telescopes (``--telescope`` repeated).

``cli/plan.py`` adds the options with :func:`add_search_options` and calls
:func:`dispatch` first thing in its ``run``: a plain one-telescope, one-epoch
plan goes on as before; anything else is planned here with
:func:`piso.search.plan_search`.
"""

import os
import re
import sys
from pathlib import Path

import astropy.units as u

from ..errors import PisoError
from ..fileio import to_plain, write_files

__all__ = ["add_search_options", "dispatch", "run_search"]

# formats that belong to one telescope; the others are written for every telescope
_FORMAT_TELESCOPE = {"vla-opt": "vla", "meerkat-astrokat": "meerkat", "atca-sched": "atca", "atca-mosaic": "atca"}


def add_search_options(parser):
    """The search options (a group of ``piso plan``)."""
    g = parser.add_argument_group(
        "search campaign (several epochs and/or several telescopes; --telescope NAME[:BAND[:TIME]] repeated)")
    g.add_argument("--epochs", nargs="+", metavar="DELAY",
                   help="observe the same pointings at these delays after the merger, e.g. 3d 14d 60d 150d "
                        "(each epoch scheduled on its own date, starting within a day of it; --start is not used)")
    g.add_argument("--epoch-depth", nargs="+", metavar="FACTOR",
                   help="exposure factor per epoch relative to the first (e.g. 1 1 2 4; one value: all later "
                        "epochs); the rms falls by sqrt(FACTOR)")
    g.add_argument("--merger-time", help="merger time (UTC) for --epochs; none: the sky map's DATE-OBS")
    g.add_argument("--network-strategy", default="sequential", choices=["sequential", "independent"],
                   help="several telescopes: sequential = each galaxy claimed by at most one telescope "
                        "(sequential assignment, then improvement passes); independent = each planned alone")
    g.add_argument("--network-order", default="auto", choices=["auto", "all", "value"],
                   help="order of the sequential assignment: all = try every order, keep the best; value = "
                        "decreasing probability of each telescope planned alone; auto = all for up to 3 telescopes")
    g.add_argument("--treasuremap", metavar="PATH",
                   help="write every plan's pointings as GW Treasure Map 'planned' pointings (JSON)")
    g.add_argument("--gwtm-graceid", help="event id for the Treasure Map; none: from the map's file name or OBJECT")
    g.add_argument("--gwtm-instrument", action="append", default=[], metavar="NAME=ID",
                   help="Treasure Map instrument id of a telescope, e.g. vla=NN (needed to post)")
    g.add_argument("--gwtm-post", action="store_true",
                   help="also POST the pointings to the Treasure Map (token in $GWTM_API_TOKEN)")
    g.add_argument("--gwtm-url", default=None, help="pointings URL for --gwtm-post; none: https://treasuremap.space/api/v1/pointings")
    return g


def dispatch(args):
    """Run a search if the arguments ask for one (exit status), else None after normalising ``--telescope``."""
    tels = args.telescope if isinstance(args.telescope, list) else [args.telescope or "vla"]
    tels = tels or ["vla"]
    if len(tels) > 1 or getattr(args, "epochs", None) or getattr(args, "treasuremap", None):
        args.telescope = tels
        return run_search(args)
    from ..search.network import parse_telescope

    spec = parse_telescope(tels[0])
    args.telescope = spec.name
    if spec.band:
        args.band = spec.band
    if spec.time is not None:
        args.time = spec.time
    return None


def _graceid(args, inputs):
    if args.gwtm_graceid:
        return args.gwtm_graceid
    name = Path(str(inputs.request.skymap)).name
    for word in ("bayestar", "lalinference", "bilby", "publicationsamples", "multiorder", "skymap"):
        name = re.sub(word, ".", name, flags=re.IGNORECASE)
    m = re.search(r"((?:S|GW|MS)\d{6}[a-z]{0,3})(?![a-z])", name)
    if m:
        return m.group(1)
    return str(inputs.localization.meta.get("objid") or "")


def _ids(pairs):
    out = {}
    for text in pairs:
        name, _, value = str(text).partition("=")
        try:
            out[name.strip().lower()] = int(value)
        except ValueError:
            raise PisoError(f"--gwtm-instrument: cannot read {text!r}; use NAME=ID with an integer id") from None
    return out


def _name(path, *labels):
    path = Path(path)
    tags = "".join(f".{t}" for t in labels if t)
    return path.with_name(f"{path.stem}{tags}{path.suffix}")


def run_search(args):
    """``piso plan`` with several epochs and/or telescopes."""
    from ..calibrators.cli import settings_from_args
    from ..export import FORMATS
    from ..pipeline import resolve_start
    from ..schedule import ScheduleSettings
    from ..search import merger_time, network_requests, parse_epochs, parse_telescope, plan_search, prepare_network
    from ._request import request_from_args

    if args.method == "both":
        raise PisoError("a search plans one method: give --method piso or --method ranked")
    if args.no_schedule:
        raise PisoError("a search schedules every epoch: drop --no-schedule")
    specs = [parse_telescope(t) for t in args.telescope]
    if args.epoch_depth and not args.epochs:
        raise PisoError("--epoch-depth needs --epochs")
    epochs = parse_epochs(args.epochs, args.epoch_depth) if args.epochs else None
    for fmt, _ in args.export:
        if fmt not in FORMATS:
            raise PisoError(f"--export: unknown format {fmt!r}; choose from {', '.join(sorted(FORMATS))}")
    args.telescope = specs[0].name  # request_from_args reads one telescope; network_requests sets each
    base = request_from_args(args)
    requests = network_requests(base, specs)
    labels = [s.label for s in specs]
    ep_labels = [e.label for e in epochs] if epochs else [""]
    multi_tel = len(specs) > 1
    # every output path, checked before the work
    outputs = {}
    for i, lab in enumerate(labels):
        for e, el in enumerate(ep_labels):
            tl = lab if multi_tel else ""
            if args.output:
                p = Path(args.output)
                if p.suffix.lower() not in (".ecsv", ".json"):
                    raise PisoError(f"{p}: -o takes a .ecsv or .json plan file (telescope formats: --export)")
                outputs.setdefault((i, e), []).append(("plan", _name(p, tl, el)))
            for fmt, path in args.export:
                owner = _FORMAT_TELESCOPE.get(fmt)
                if owner is None or owner == specs[i].name.lower() or not multi_tel:
                    outputs.setdefault((i, e), []).append((fmt, _name(path, tl, el)))
    extra_paths = []
    if args.output:
        extra_paths.append(_name(args.output, "search").with_suffix(".json"))
    if args.treasuremap:
        extra_paths.append(Path(args.treasuremap))
    for path in [p for v in outputs.values() for _, p in v] + extra_paths:
        if path.exists() and not args.force:
            raise PisoError(f"{path} exists; use --force to overwrite")
        if not path.parent.is_dir():
            raise PisoError(f"folder {path.parent} does not exist (for {path})")
    ids = _ids(args.gwtm_instrument)
    token = os.environ.get("GWTM_API_TOKEN", "") if args.gwtm_post else ""
    if args.gwtm_post and not token:
        raise PisoError("--gwtm-post: set $GWTM_API_TOKEN to your Treasure Map API token")

    inputs = prepare_network(requests)
    merger = merger_time(inputs[0].localization, args.merger_time) if epochs else None
    out = sys.stdout
    settings = []
    for x, r in zip(inputs, requests):
        start = None
        if not epochs:
            start, how = resolve_start(args.start, x)
            print(f"# {x.telescope.name}: block starts {start.utc.isot[:19]} UTC ({how})", file=out)
        settings.append(ScheduleSettings(start=start if start is not None else merger,
                                         slew_in_budget=args.slew_in_budget, order_by=args.order_by,
                                         calibrators=settings_from_args(args, band=r.band)))
    result = plan_search(inputs, settings, epochs=epochs, merger=merger, method=args.method,
                         strategy=args.network_strategy,
                         order=None if args.network_order == "auto" else args.network_order)
    print_search(result, out)

    from ..export import render_schedule, schedule_table

    texts = {}
    for (i, e), items in outputs.items():
        plan = result.plans[i][e]
        for fmt, path in items:
            if fmt == "plan":
                texts[path] = plan.to_json() if path.suffix.lower() == ".json" else plan.to_ecsv()
            else:
                texts.update(render_schedule(schedule_table(plan), fmt, path))
    if args.output:
        import json

        texts[extra_paths[0]] = json.dumps(to_plain(result.summary), indent=1, allow_nan=False) + "\n"
    body = None
    if args.treasuremap or args.gwtm_post:
        from ..export import treasuremap

        body = treasuremap.render([p for row in result.plans for p in row], _graceid(args, inputs[0]),
                                  instrument_ids=ids, snr=base.snr)
        if args.treasuremap:
            texts[Path(args.treasuremap)] = body
    for written in write_files(texts, force=args.force):
        print(f"wrote {written}", file=out)
    if args.gwtm_post:
        from ..export import treasuremap

        answer = treasuremap.post(body, token, url=args.gwtm_url or treasuremap.DEFAULT_URL)
        print(f"# Treasure Map answered: {answer}", file=out)
    return 0


def _hm(seconds):
    m = int(round(float(seconds) / 60))
    return f"{m // 60:d}h{m % 60:02d}m"


def print_search(result, out):
    """The campaign summary as text."""
    s = result.summary
    n_ep = len(s["epochs"])
    head = f"# search {s['event']}: {len(s['telescopes'])} telescope(s), {n_ep} epoch(s)"
    if s["merger_utc"]:
        head += f", merger {s['merger_utc'][:19]} UTC"
    if len(s["telescopes"]) > 1:
        head += f"; {s['strategy']}" + (f" (order {', '.join(s['order'])})" if s["strategy"] == "sequential" else "")
    print(head, file=out)
    print(f"  {'telescope':10s} {'band':5s} {'block':>6s} {'t_ref':>7s} {'pointings':>9s} {'galaxies':>8s} "
          f"{'probability':>11s}  observable at every epoch", file=out)
    for t in s["telescopes"]:
        o = t["observable_every_epoch"]
        print(f"  {t['telescope']:10s} {t['band']:5s} {_hm(t['block_s']):>6s} {t['reference_time_s']:6.0f}s "
              f"{t['n_pointings']:9d} {t['n_galaxies']:8d} {t['probability']:11.4f}  "
              f"{o['n_galaxies']} galaxies, p = {o['probability']:.4f}", file=out)
    print(f"  {'epoch':6s} {'depth':>5s} {'telescope':10s} {'start (UTC)':19s} {'+days':>6s} {'on source':>9s} "
          f"{'pointings':>9s} {'probability':>11s}  missing", file=out)
    for ep in s["epochs"]:
        for d in ep["telescopes"]:
            days = d["start_days_after_merger"]
            miss = {}
            for m in d["missing"]:
                miss[m["reason"]] = miss.get(m["reason"], 0) + 1
            extra = f"; block +{_hm(d['extended_s'])}" if d["extended_s"] else ""
            print(f"  {ep['label'] or '-':6s} {ep['depth']:5.3g} {d['telescope']:10s} {str(d['start_utc'])[:19]:19s} "
                  f"{'' if days is None else f'{days:6.2f}':>6s} {_hm(d['time_on_source_s']):>9s} "
                  f"{d['n_pointings']:4d}/{d['of']:<4d} {d['probability']:11.4f}  "
                  + (", ".join(f"{k}: {v}" for k, v in miss.items()) or "-") + extra, file=out)
    print(f"  probability covered (first epoch, all telescopes): {s['probability']:.4f}; "
          f"observed at every epoch: {s['probability_every_epoch']:.4f}; "
          f"time on source, all epochs: {_hm(s['time_on_source_s'])}", file=out)
    ov = s["overlap"]
    print(f"  galaxies claimed by two telescopes: {ov['n_galaxies']} (probability {ov['probability_shared']:.4f})",
          file=out)
    ind = s.get("independent")
    if ind:
        per = ", ".join(f"{k} {v:.4f}" for k, v in ind["per_telescope"].items())
        print(f"  planned independently: {per}; sum {ind['probability_sum']:.4f}, covered "
              f"{ind['probability_union']:.4f} ({ind['n_galaxies']} galaxies twice, "
              f"{ind['probability_counted_twice']:.4f} counted twice); sharing gains "
              f"{ind['gain_of_sharing']:+.4f}", file=out)
