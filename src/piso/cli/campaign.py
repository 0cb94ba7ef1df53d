"""``piso campaign``: PISO vs galaxy-ranked for every simulated event (paper §5-§6)."""

import json
import sys
from pathlib import Path

import astropy.units as u

from ._options import Formatter, quantity

DESCRIPTION = """\
Plan every simulated event (folders made by piso simulate, or any folder with a
truth.csv listing sky maps and true positions) with PISO and with the galaxy-ranked
baseline, with the same settings, and write one row per event: 90% area, distance,
volume, galaxies in the region, and per method pointings, galaxies, probability
covered, total slew (great circle; PISO in NNLS order from its most probable pointing,
ranked in rank order; outside the time budget, as in the paper), time used, and
whether the true host was claimed. Only events whose 90% region lies above --dec-min
are planned (the paper: Dec > -40 deg for the VLA).

Every event is a Dask task (a LocalCluster by default, --scheduler for a cluster whose
workers see the same files); each writes OUT/events/NAME.json atomically, so a killed
run continues where it stopped and never leaves a partial row. OUT/campaign.ecsv,
OUT/table2.ecsv/.md, OUT/summary.json and OUT/figures/*.png are rebuilt at the end.

examples:
  piso campaign campaign/ --catalog synthetic:n50 --telescope vla --band S --time 7.5h -o results/
  piso campaign campaign/ -o results/ --incompleteness --flanking 0.25
  piso campaign campaign/ -o results/ --scheduler tcp://HOST:8786
"""


def add_parser(sub):
    p = sub.add_parser("campaign", help="PISO vs galaxy-ranked over simulated events",
                       description=DESCRIPTION, formatter_class=Formatter)
    p.add_argument("folders", nargs="+", help="simulation folders (with truth.csv)")
    p.add_argument("-o", "--output", required=True, help="results folder (created; resumable)")
    g = p.add_argument_group("plans")
    g.add_argument("--catalog", default="synthetic:n50",
                   help="synthetic:n50 (the paper's complete catalog), synthetic:density=X, or a file")
    g.add_argument("--telescope", default="vla")
    g.add_argument("--band", default="S")
    g.add_argument("--time", type=quantity(u.s, "--time"), default="7.5h", help="time on source")
    g.add_argument("--ref-time", type=quantity(u.s, "--ref-time"), default="240s")
    g.add_argument("--ref-distance", type=quantity(u.Mpc, "--ref-distance"), default="200Mpc")
    g.add_argument("--cutoff", type=float, default=0.1, help="beam power cut (10%%: 11' at 3 GHz)")
    g.add_argument("--weight", default="mass")
    g.add_argument("--level", type=float, default=0.9)
    g.add_argument("--dec-min", type=float, default=-40.0,
                   help="plan only events whose whole 90%% region is north of this (deg)")
    g.add_argument("--seed", type=int, default=0, help="seed of the synthetic catalogs")
    g.add_argument("--objective", choices=["rate", "rate-unweighted", "probability"],
                   help="PISO beam objective (default: piso plan's; see piso plan --help)")
    g.add_argument("--claim", choices=["all", "best"], help="PISO claim rule (default: piso plan's)")
    g.add_argument("--incompleteness", action="store_true",
                   help="also plan without the lower-luminosity half of each region's galaxies (§6)")
    g.add_argument("--flanking", type=float, default=0.0,
                   help="with --incompleteness: share of the budget for flanking fields")
    r = p.add_argument_group("running")
    r.add_argument("--scheduler", help="Dask scheduler address (tcp://HOST:8786) or scheduler file")
    r.add_argument("--workers", type=int, default=2,
                   help="local Dask worker processes (0: plan in this process, without Dask)")
    r.add_argument("--threads", action="store_true", help="local workers as threads, not processes")
    r.add_argument("--limit", type=int, help="plan at most this many new events now")
    r.add_argument("--no-figures", action="store_true")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run)
    return p


def settings_from_args(args):
    from ..study.campaign import CampaignSettings

    extra = {k: getattr(args, k) for k in ("objective", "claim") if getattr(args, k)}
    return CampaignSettings(
        **extra, catalog=args.catalog, telescope=args.telescope, band=args.band,
        time_budget_s=float(args.time.to_value(u.s)), reference_time_s=float(args.ref_time.to_value(u.s)),
        reference_distance_mpc=float(args.ref_distance.to_value(u.Mpc)), cutoff=args.cutoff,
        weight=args.weight, level=args.level, dec_min=args.dec_min, seed=args.seed,
        incompleteness=args.incompleteness, flanking=args.flanking)


def write_outputs(outdir, table, figures=True):
    """Table 2 (ECSV + Markdown), summary.json and the figures, from a campaign table."""
    from ..fileio import to_plain
    from ..study.figures import make_figures
    from ..study.tables import summary_numbers, table2, table2_markdown

    import io

    from ..fileio import write_files

    out = Path(outdir)
    written = []
    summary = summary_numbers(table)
    texts = {out / "summary.json": json.dumps(to_plain(summary), indent=1) + "\n"}
    if summary.get("n_events", 0):
        for base, suffix in (("ranked", ""), ("rankc", "_rankc")):
            if f"{base}_probability" not in table.colnames:
                continue
            t2 = table2(table, baseline=base)
            buf = io.StringIO()
            t2.write(buf, format="ascii.ecsv")
            texts[out / f"table2{suffix}.ecsv"] = buf.getvalue()
            texts[out / f"table2{suffix}.md"] = table2_markdown(t2)
    written += write_files(texts, force=True)  # atomically, each file whole
    if figures and len(table):
        written += make_figures(out, table)
    return summary, [str(p) for p in written]


def run(args):
    from ..errors import PisoError
    from ..study.campaign import run_campaign
    from ..study.catalogs import parse_catalog_spec

    settings = settings_from_args(args)
    parse_catalog_spec(settings.catalog)  # refuse a bad spec before starting workers
    if not 0 <= args.flanking < 1:
        raise PisoError(f"--flanking must be in [0, 1), got {args.flanking}")

    def log(msg):
        print(f"piso campaign: {msg}", file=sys.stderr, flush=True)

    res = run_campaign(args.folders, args.output, settings, scheduler=args.scheduler,
                       workers=args.workers, processes=not args.threads, progress=not args.quiet,
                       limit=args.limit, log=log)
    summary, written = write_outputs(args.output, res["table"], figures=not args.no_figures)
    print(f"{len(res['table'])} events in {args.output}/campaign.ecsv "
          f"({res['planned_now']} planned now in {res['wall_s']:.0f} s; "
          f"{summary.get('n_events', 0)} observable)")
    if summary.get("n_events"):
        for b in ("ranked", "rankc"):
            if f"{b}_piso_ge" in summary:
                print(f"vs {b}: PISO >= {b} in {summary[f'{b}_piso_ge']} of {summary['n_events']}; "
                      f"probability gain {summary[f'{b}_gain_pts_min']:.1f} to "
                      f"{summary[f'{b}_gain_pts_max']:.1f} points (median "
                      f"{summary[f'{b}_gain_pts_median']:.1f}); median slew ratio {b}/PISO "
                      f"{summary[f'{b}_slew_ratio_median']:.1f}")
    for w in written:
        print(f"wrote {w}")
    return 1 if res["failed"] else 0
