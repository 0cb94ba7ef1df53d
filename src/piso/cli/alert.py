"""``piso alert``: from one IGWN notice to plans for each telescope."""

import argparse
import shlex
import sys

from ..errors import PisoError
from ._options import Formatter

DESCRIPTION = """\
Read one IGWN alert notice (the JSON that GCN sends on Kafka topic igwn.gwalert, an
Avro notice, or a VOEvent whose sky map is fetched by URL), validate it against the
igwn-gwalert-schema, apply the trigger criteria of the config file and, if they pass,
plan every configured telescope with `piso plan` into OUT/SUPEREVENT/NN-ALERTTYPE/
(a new folder for each notice; earlier plans are never overwritten).

A RETRACTION marks the event retracted (OUT/SUPEREVENT/state.json) and plans nothing;
a notice without a usable sky map (e.g. an early warning without one) is skipped with
the reason; a notice that fails a criterion says which, on one line (also in the
folder's result.txt). The same notice given twice is planned once (OUT/ledger.jsonl).

Without --config, the plan options given here make one telescope's plan and no
criterion is applied beyond the defaults: CBC alerts only (Burst alerts carry no
distance), mock events (MS...) planned.

examples:
  piso alert --write-config piso.toml
  piso alert MS181101ab-preliminary.json --config piso.toml
  piso alert MS181101ab-preliminary.json --catalog glade+ --telescope vla --band S --time 2h -o alerts
  curl ... | piso alert - --config piso.toml
"""


def add_parser(sub):
    p = sub.add_parser("alert", help="plan from an IGWN alert notice", description=DESCRIPTION,
                       formatter_class=Formatter)
    p.add_argument("notice", nargs="?", help="notice file (JSON, Avro or VOEvent XML), or - for standard input")
    p.add_argument("--config", help="TOML file: criteria, telescopes, catalog, output folder")
    p.add_argument("--write-config", metavar="PATH", help="write an example config file and stop")
    g = p.add_argument_group("plan options (override the config file; --telescope replaces its telescopes)")
    g.add_argument("--catalog", help="galaxy catalog file or store")
    g.add_argument("--telescope", help="vla, meerkat, atca, ugmrt, or a profile .toml/.yaml")
    g.add_argument("--band", help="observing band (piso plan's default: S)")
    g.add_argument("--time", help="time on source, e.g. 2h")
    g.add_argument("--start", help="block start: ISO time in UTC, now, or auto (piso plan's default)")
    g.add_argument("--no-calibrators", action="store_true", help="plan targets only")
    g.add_argument("--export", action="append", default=[], metavar="FORMAT",
                   help="telescope format to write beside the plan (vla-opt, meerkat-astrokat, atca-sched, ...)")
    g.add_argument("--plan-options", default="", metavar="'OPTIONS'",
                   help="more piso plan options for every telescope, quoted, e.g. '--cap 30min --method both'")
    o = p.add_argument_group("output")
    o.add_argument("-o", "--out", help="output folder OUT (default: [alerts] out of the config, else ./alerts)")
    o.add_argument("-q", "--quiet", action="store_true", help="print only each plan's summary")
    o.add_argument("--again", action="store_true", help="plan a notice again that was handled before")
    o.add_argument("--allow-mock", action=argparse.BooleanOptionalAction, default=None,
                   help="plan mock/test events (MS.../TS...); default yes here unless the config says no")
    p.set_defaults(run=run)
    return p


def config_from_args(args):
    """The alert configuration: the config file, then the command-line options on top."""
    from pathlib import Path

    from ..alerts.criteria import AlertConfig, TelescopeSetup, load_config

    config = load_config(args.config) if args.config else AlertConfig()
    if args.out:
        config.out = Path(args.out)
    if args.catalog:
        config.catalog = args.catalog
    if args.telescope or not config.telescopes:
        opts = {"telescope": args.telescope or "vla"}
        if args.band:
            opts["band"] = args.band
        config.telescopes = [TelescopeSetup.from_dict({**opts, "export": list(args.export)})]
    else:
        for t in config.telescopes:
            if args.band:
                t.options["band"] = args.band
            t.exports = tuple(dict.fromkeys(t.exports + tuple(args.export)))
    for t in config.telescopes:
        if args.time:
            t.options["time"] = args.time
        if args.no_calibrators:
            t.options["no_calibrators"] = True
    if args.allow_mock is not None:
        config.criteria.allow_mock = args.allow_mock
    return config


def plan_extra(args):
    try:
        extra = shlex.split(args.plan_options)
    except ValueError as exc:
        raise PisoError(f"--plan-options: {exc}") from None
    if args.start:
        extra += ["--start", args.start]
    if args.quiet:
        extra += ["--quiet"]
    return extra


def run(args):
    from ..alerts.criteria import EXAMPLE_CONFIG
    from ..alerts.handle import check_setups, handle_notice
    from ..alerts.notice import read_notice

    if args.write_config:
        from ..fileio import write_files

        for path in write_files({args.write_config: EXAMPLE_CONFIG}):
            print(f"wrote {path}")
        return 0
    if not args.notice:
        raise PisoError("give a NOTICE file (or - for standard input), or --write-config PATH")
    config = config_from_args(args)
    extra = plan_extra(args)
    notice = read_notice(args.notice)
    check_setups(config, extra)
    outcome = handle_notice(notice, config, allow_mock=True, again=args.again, extra=extra)
    if outcome.status == "error":
        print(f"piso: error: {outcome.line}", file=sys.stderr)
        return 2
    print(outcome.line)
    return 0
