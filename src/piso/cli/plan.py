"""``piso plan``: galaxy-targeted pointings, their times and order for one GW event."""

import argparse
import sys

import astropy.units as u

from ..errors import PisoError
from ..fileio import write_files
from ._options import Formatter, quantity

DESCRIPTION = """\
Plan a galaxy-targeted radio search for the counterpart of a gravitational-wave event
with PISO (Rana & Mooley 2019): weight the catalog galaxies by the 3D localization,
place primary beams (cut at a power point) to trade probability against integration
time, and choose beams until the time budget is spent.

Each galaxy a pointing claims is reached to the limiting luminosity: its time is
t = t_ref (d / d_ref)^4 / b(offset)^2 (default: 240 s reaches the limit at 200 Mpc on
axis, the paper's VLA S-band setup: 20 uJy rms, 4 sigma).

examples:
  piso plan --example
  piso plan S230518h.multiorder.fits --catalog glade+.txt --telescope vla --band S --time 7.5h -o plan.ecsv
  piso plan MAP.fits --catalog cat.csv --columns ra=RAJ2000,dec=DEJ2000,distance=Dist --weight lum_b
  piso plan MAP.fits --catalog cat.fits --method both        # PISO and galaxy-ranked side by side
"""


def add_parser(sub):
    p = sub.add_parser("plan", help="plan pointings for one event", description=DESCRIPTION,
                       formatter_class=Formatter)
    p.add_argument("skymap", nargs="?", help="HEALPix FITS sky map (flat or multi-order, may be gzipped), "
                   "an https:// URL of one, or a GraceDB superevent id (S230518h: its newest map)")
    p.add_argument("--example", action="store_true",
                   help="use the bundled GW170817 sky map and 50MGC catalog")
    g = p.add_argument_group("galaxies")
    g.add_argument("--catalog", help="galaxy catalog: GLADE+ text file, or ECSV/CSV/FITS/HDF5/Parquet table")
    g.add_argument("--columns", help="column mapping, e.g. ra=RAJ2000,dec=DEJ2000,distance=Dist,mass=Mstar")
    g.add_argument("--weight", default="mass",
                   help="galaxy weight: mass, lum_b, lum_k, sfr, uniform or e.g. '2*sfr+1*mass'")
    g.add_argument("--missing-weight", default="median", choices=["median", "min", "zero", "drop"],
                   help="weight of a galaxy with no value for it")
    g.add_argument("--level", type=float, default=0.9, help="credible level of the volume searched")
    g.add_argument("--distance-range", nargs=2, type=quantity(u.Mpc, "--distance-range"),
                   metavar=("MIN", "MAX"), help="galaxy distance range (needed for a 2D sky map), e.g. 40Mpc 200Mpc")
    t = p.add_argument_group("telescope")
    t.add_argument("--telescope", default="vla", help="vla, meerkat, atca, ugmrt, or a profile .toml/.yaml")
    t.add_argument("--band", default="S", help="observing band (e.g. S, L, 16cm, B4)")
    t.add_argument("--frequency", type=quantity(u.GHz, "--frequency"),
                   help="beam frequency (default: band centre), e.g. 3GHz")
    t.add_argument("--beam", help="beam model instead of the band's: vla, meerkat, atca, ugmrt, "
                   "gaussian:fwhm=14arcmin, table:beam.csv")
    t.add_argument("--cutoff", type=float, default=0.1, help="power level at which the beam is cut")
    e = p.add_argument_group("time")
    e.add_argument("--time", type=quantity(u.s, "--time"), default="7.5h",
                   help="time on source available (target-of-opportunity time)")
    e.add_argument("--ref-time", type=quantity(u.s, "--ref-time"), default="240s",
                   help="time that reaches the luminosity limit on axis at --ref-distance")
    e.add_argument("--ref-distance", type=quantity(u.Mpc, "--ref-distance"), default="200Mpc",
                   help="distance at which --ref-time reaches the limit")
    e.add_argument("--luminosity", type=quantity(u.erg / u.s / u.Hz, "--luminosity"),
                   help="limiting luminosity (e.g. 3.8e27erg/s/Hz): the reference time then comes "
                        "from the band's sensitivity and --snr")
    e.add_argument("--snr", type=float, default=4.0, help="detection threshold (sigma) with --luminosity")
    e.add_argument("--cap", type=quantity(u.s, "--cap"), help="longest time for one pointing, e.g. 30min")
    e.add_argument("--min-exposure", type=quantity(u.s, "--min-exposure"), default="60s",
                   help="shortest scan")
    s = p.add_argument_group("method")
    s.add_argument("--method", default="piso", choices=["piso", "ranked", "both"],
                   help="PISO, the galaxy-ranked baseline, or both side by side")
    s.add_argument("--objective", default="rate", choices=["rate", "rate-unweighted", "probability"],
                   help="beam objective: rate = beam probability (response-weighted, paper Eq. 3) per "
                        "second; rate-unweighted = probability per second; probability = most probable beam")
    s.add_argument("--claim", default="best", choices=["all", "best"],
                   help="best: a beam claims the galaxies worth their time, leaving slow ones to a later beam; all: every galaxy it can reach (the paper)")
    s.add_argument("--shift-radius", type=quantity(u.arcmin, "--shift-radius"),
                   help="largest shift of a beam centre from its seed galaxy (default: the cut radius)")
    b = p.add_argument_group("observing block")
    b.add_argument("--start", default="auto",
                   help="block start: an ISO time in UTC (2026-12-14T03:00), 'now', or 'auto' = now if "
                        "half of the region's probability is up, else the next time it is")
    b.add_argument("--no-schedule", action="store_true",
                   help="only choose the pointings (no order, visibility or slews)")
    b.add_argument("--slew-in-budget", action=argparse.BooleanOptionalAction, default=True,
                   help="count slews (and waits) inside --time, as a real block does; "
                        "--no-slew-in-budget is the paper's accounting (slews on top)")
    b.add_argument("--order-by", default="time", choices=["time", "sky"],
                   help="minimise slew seconds (az/el rates) or degrees on the sky (the paper's figure)")
    from ..calibrators.cli import add_calibrator_options

    add_calibrator_options(p.add_argument_group("calibrators (scheduled blocks)"))
    o = p.add_argument_group("output")
    o.add_argument("-o", "--output", help="plan file, .ecsv or .json (with --method both the "
                   "ranked plan goes to NAME.ranked.SUFFIX)")
    o.add_argument("--export", nargs=2, action="append", metavar=("FORMAT", "PATH"), default=[],
                   help="also write the schedule for the telescope: vla-opt (SCT source list), "
                        "meerkat-astrokat (YAML + CSV), atca-sched (.sch), atca-mosaic (.mos), csv, json, ecsv")
    o.add_argument("--force", action="store_true", help="overwrite existing output files")
    o.add_argument("-q", "--quiet", action="store_true", help="print only the summary")
    p.set_defaults(run=run)
    return p


def request_from_args(args):
    from ..pipeline import PlanRequest, example_paths

    skymap, catalog = args.skymap, args.catalog
    if args.example:
        ex_map, ex_cat = example_paths()
        skymap = skymap or ex_map
        catalog = catalog or ex_cat
    if not skymap:
        raise PisoError("give a SKYMAP (or --example)")
    if not catalog:
        raise PisoError("give a galaxy --catalog (e.g. GLADE+; see the README for where to get it)")
    from ..alerts.fetch import resolve_skymap

    skymap = resolve_skymap(skymap)  # an http(s) URL or GraceDB superevent id: a cached local file
    columns = None
    if args.columns:
        from ..catalogs import parse_column_map

        columns = parse_column_map(args.columns)
    return PlanRequest(
        skymap=skymap, catalog=catalog, columns=columns, telescope=args.telescope, band=args.band,
        frequency=args.frequency, beam=args.beam, cutoff=args.cutoff, time_budget=args.time,
        reference_time=args.ref_time, reference_distance=args.ref_distance,
        luminosity=args.luminosity, snr=args.snr, cap=args.cap, min_exposure=args.min_exposure,
        weight=args.weight, missing=args.missing_weight, level=args.level,
        distance_range=tuple(args.distance_range) if args.distance_range else None,
        objective=args.objective, claim=args.claim, shift_radius=args.shift_radius)


def _outputs(path, methods):
    from pathlib import Path

    if path is None:
        return {}
    path = Path(path)
    if path.suffix.lower() not in (".ecsv", ".json"):
        raise PisoError(f"{path}: -o takes a .ecsv or .json plan file (telescope formats: --export)")
    out = {methods[0]: path}
    if len(methods) > 1:
        out["ranked"] = path.with_name(f"{path.stem}.ranked{path.suffix}")
    return out


def run(args):
    from ..pipeline import observe, prepare, resolve_start, run as run_method
    from .report import print_comparison, print_plan

    methods = ["piso", "ranked"] if args.method == "both" else [args.method]
    outputs = _outputs(args.output, methods)
    exports = _exports(args.export, methods, args.no_schedule)
    for path in list(outputs.values()) + [p for _, p in exports]:  # refuse before the work, not after
        if path.exists() and not args.force:
            raise PisoError(f"{path} exists; use --force to overwrite")
        if not path.parent.is_dir():
            raise PisoError(f"folder {path.parent} does not exist (for {path})")
    inputs = prepare(request_from_args(args))
    out = sys.stdout
    if args.no_schedule:
        plans = {m: run_method(inputs, m) for m in methods}
    else:
        from ..schedule import ScheduleSettings

        start, how = resolve_start(args.start, inputs)
        print(f"# block starts {start.utc.isot[:19]} UTC ({how}), {args.time.to(u.h):.2f} long", file=out)
        from ..calibrators.cli import settings_from_args

        settings = ScheduleSettings(start=start, slew_in_budget=args.slew_in_budget, order_by=args.order_by,
                                    calibrators=settings_from_args(args))
        plans = {m: observe(inputs, m, settings) for m in methods}
    for m in methods:
        if not args.quiet:
            print_plan(plans[m], out, pointings=True, summary=len(methods) == 1)
        elif len(methods) == 1:
            print_plan(plans[m], out, pointings=False)
    if len(methods) > 1:
        print_comparison(plans, out)
    # render everything first, so that a format that refuses the plan leaves no file behind
    texts = {}
    if exports:
        from ..export import render_schedule, schedule_table

        table = schedule_table(plans[methods[0]])
        for fmt, path in exports:
            texts.update(render_schedule(table, fmt, path))
    for m, path in outputs.items():
        texts[path] = plans[m].to_json() if path.suffix.lower() == ".json" else plans[m].to_ecsv()
    for written in write_files(texts, force=args.force):
        print(f"wrote {written}", file=out)
    return 0


def _exports(pairs, methods, no_schedule):
    from pathlib import Path

    from ..export import FORMATS

    out = []
    for fmt, path in pairs:
        if fmt not in FORMATS:
            raise PisoError(f"--export: unknown format {fmt!r}; choose from {', '.join(sorted(FORMATS))}")
        if no_schedule and fmt not in ("csv", "json", "ecsv"):
            raise PisoError(f"--export {fmt} needs a schedule: drop --no-schedule")
        out.append((fmt, Path(path)))
    return out
