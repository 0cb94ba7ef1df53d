"""``piso plan``: galaxy-targeted pointings, their times and order for one GW event."""

import argparse
import sys

import astropy.units as u

from ..errors import PisoError
from ..fileio import check_targets, write_files
from ._options import Formatter, quantity
from ._request import request_from_args  # noqa: F401 (re-exported: piso.cli.plan.request_from_args)

DESCRIPTION = """\
Plan a galaxy-targeted radio search for the counterpart of a gravitational-wave event
with PISO (Rana & Mooley 2019): weight the catalog galaxies by the 3D localization,
place primary beams (cut at a power point) to trade probability against integration
time, and choose beams until the time budget is spent.

Each galaxy a pointing claims is reached to the limiting luminosity: its time is
t = t_ref (d / d_ref)^4 / b(offset)^2. One physical limit for every telescope: t_ref reaches
the paper's luminosity (4 sigma of 20 uJy at 200 Mpc, 3.83e27 erg/s/Hz at 3 GHz), scaled to
the band with --spectral-index, with the band's own sensitivity: 240 s on the VLA at S band,
its own t_ref on every other band (printed with its source tag).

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
    t.add_argument("--telescope", action="append", help="vla, meerkat, atca, ugmrt, or a profile .toml/.yaml "
                   "(default vla); NAME[:BAND[:TIME]], repeat for a search with several telescopes")
    t.add_argument("--band", default="S", help="observing band (e.g. S, L, 16cm, B4)")
    t.add_argument("--frequency", type=quantity(u.GHz, "--frequency"),
                   help="beam frequency (default: band centre), e.g. 3GHz")
    t.add_argument("--beam", help="beam model instead of the band's: vla, meerkat, atca, ugmrt, "
                   "gaussian:fwhm=14arcmin, table:beam.csv")
    t.add_argument("--cutoff", type=float, default=0.1, help="power level at which the beam is cut")
    e = p.add_argument_group("time")
    e.add_argument("--time", type=quantity(u.s, "--time"), default="7.5h",
                   help="time on source available (target-of-opportunity time)")
    e.add_argument("--ref-time", type=quantity(u.s, "--ref-time"),
                   help="time that reaches the limit on axis at --ref-distance (overrides the luminosity "
                        "limit; default: from --luminosity and the band's sensitivity, 240 s on the VLA at S)")
    e.add_argument("--ref-distance", type=quantity(u.Mpc, "--ref-distance"), default="200Mpc",
                   help="distance at which --ref-time reaches the limit")
    e.add_argument("--luminosity", type=quantity(u.erg / u.s / u.Hz, "--luminosity"),
                   help="limiting luminosity at 3 GHz (default: the paper's 3.83e27erg/s/Hz, 4 x 20 uJy at "
                        "200 Mpc); scaled to the band with --spectral-index, it gives the reference time "
                        "from the band's sensitivity and --snr")
    e.add_argument("--snr", type=float, default=4.0, help="detection threshold (sigma) with --luminosity")
    e.add_argument("--spectral-index", type=float, default=-0.7,
                   help="afterglow spectral index alpha (S ~ nu^alpha) from 3 GHz to the band")
    e.add_argument("--cap", type=quantity(u.s, "--cap"), help="longest time for one pointing, e.g. 30min")
    e.add_argument("--min-exposure", type=quantity(u.s, "--min-exposure"), default="60s",
                   help="shortest scan")
    s = p.add_argument_group("method")
    s.add_argument("--method", default="piso", choices=["piso", "ranked", "ranked-slowest", "both"],
                   help="PISO; ranked = the paper's galaxy-ranked baseline (beams on galaxies in decreasing "
                        "probability, each its central galaxy's time); ranked-slowest = each beam the time of "
                        "the slowest galaxy it reaches; both = PISO and ranked side by side")
    s.add_argument("--objective", default="rate", choices=["rate", "rate-unweighted", "probability"],
                   help="beam objective: rate = beam probability (response-weighted, paper Eq. 3) per "
                        "second; rate-unweighted = probability per second; probability = most probable beam")
    s.add_argument("--claim", default="best", choices=["all", "best"],
                   help="best: a beam claims the galaxies worth their time, leaving slow ones to a later beam; all: every galaxy it can reach (the paper)")
    s.add_argument("--shift-radius", type=quantity(u.arcmin, "--shift-radius"),
                   help="largest shift of a beam centre from its seed galaxy (default: the cut radius)")
    b = p.add_argument_group("observing block")
    b.add_argument("--start", default="auto",
                   help="block start: an ISO time in UTC (2026-12-14T03:00), 'now', or 'auto' = the earliest "
                        "start in the next 24 h reaching 95%% of the best probability observable (weighted by "
                        "the share of the block each galaxy is up) that does not wait for the region to rise")
    b.add_argument("--spare-time", default="deepen", choices=["deepen", "none"],
                   help="time the block has left once its pointings are placed: deepen = longer exposures "
                        "for the pointings of most probability (fainter luminosity limit, reported per "
                        "pointing); none = leave it free (the summary says how much)")
    b.add_argument("--scan-efficiency", type=float, default=0.9, metavar="E",
                   help="with --start auto and --spare-time deepen, when slews take more than 1-E of the block: "
                        "every pointing exposed >= E/(1-E) x the mean slew + settle (at most 5%% of the "
                        "probability given up; 0 = off; default 0.9)")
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
    o.add_argument("--project", help="project code written into the telescope files (e.g. ATCA C3456; "
                   "default: the format's placeholder)")
    o.add_argument("--observer", help="observer name written into the telescope files")
    o.add_argument("--event-name", help="event name in the plan and the telescope files (default: the "
                   "superevent id in the sky map's file name or header, e.g. S230518h)")
    o.add_argument("--force", action="store_true", help="overwrite existing output files")
    o.add_argument("-q", "--quiet", action="store_true", help="print only the summary")
    from .search import add_search_options

    add_search_options(p)
    p.set_defaults(run=run)
    return p


def _outputs(path, methods):
    from pathlib import Path

    if path is None:
        return {}
    path = Path(path)
    if path.suffix.lower() not in (".ecsv", ".json"):
        raise PisoError(f"{path}: -o takes a .ecsv or .json plan file (telescope formats: --export)")
    out = {methods[0]: path}
    if len(methods) > 1:
        out[methods[1]] = path.with_name(f"{path.stem}.{methods[1]}{path.suffix}")
    return out


def run(args):
    from .search import dispatch

    if (status := dispatch(args)) is not None:  # several epochs or telescopes: piso.search
        return status
    from ..pipeline import observe, prepare, resolve_start, run as run_method
    from .report import print_comparison, print_plan

    methods = ["piso", "ranked"] if args.method == "both" else [args.method]
    outputs = _outputs(args.output, methods)
    exports = _exports(args.export, methods, args.no_schedule)
    from ..export import check_distinct_paths

    written = check_distinct_paths([(f"-o {p}", [p]) for p in outputs.values()] + [
        (f"--export {fmt} {path}" + (" (ranked plan)" if m == "ranked" else ""), files)
        for m, fmt, path, files in exports])
    # refuse before the work, not after (leftovers of a killed earlier run are cleaned first)
    check_targets(written, force=args.force)
    if not 0 <= args.scan_efficiency < 1:
        raise PisoError(f"--scan-efficiency must be in [0, 1), got {args.scan_efficiency}")
    inputs = prepare(request_from_args(args))
    out = sys.stdout
    print(limit_line(inputs), file=out)
    if args.no_schedule:
        plans = {m: run_method(inputs, m) for m in methods}
    else:
        from ..schedule import ScheduleSettings

        start, how = resolve_start(args.start, inputs)
        from ..calibrators.cli import settings_from_args

        settings = ScheduleSettings(start=start, slew_in_budget=args.slew_in_budget, order_by=args.order_by,
                                    calibrators=settings_from_args(args))
        plans = {}
        if str(args.start).lower() == "auto":  # moved past an opening wait (pipeline.observe_auto)
            from ..pipeline import observe_auto

            plans[methods[0]], settings = observe_auto(inputs, methods[0], settings, spare_time=args.spare_time,
                                                       efficiency=args.scan_efficiency)
            if settings.start != start:
                how += f"; moved {(settings.start - start).to_value(u.min):.0f} min later: the block waited " \
                       "for its first target"
        print(f"# block starts {settings.start.utc.isot[:19]} UTC ({how}), {args.time.to(u.h):.2f} long", file=out)
        plans.update({m: observe(inputs, m, settings, spare_time=args.spare_time) for m in methods if m not in plans})
        if not args.quiet:
            for m in methods:
                if plans[m].summary.get("spare_time", {}).get("note"):
                    print(f"# {plans[m].summary['spare_time']['note']}"
                          + (f" ({m})" if len(methods) > 1 else ""), file=out)
        for m in methods:  # the efficiency rule and a block that ends early (pipeline.observe_auto)
            for key in ("scan_efficiency", "block_end"):
                note = plans[m].summary.get(key, {}).get("note")
                if note and (key == "block_end" or not args.quiet):
                    print(f"# {note}" + (f" ({m})" if len(methods) > 1 else ""), file=out)
    from ..export import event_name

    for m in methods:
        plans[m].summary["event"] = args.event_name or event_name(inputs.request.skymap, inputs.localization.meta)
        if not args.no_schedule and not getattr(args, "no_calibrators", False):
            from ..calibrators.select import calibration_line, calibration_summary
            from ..export import schedule_table as _table

            plans[m].summary["calibration"] = cal = calibration_summary(
                _table(plans[m]), inputs.telescope, getattr(args, "config", None), args.time.to_value(u.s))
            print(calibration_line(cal) + (f" ({m})" if len(methods) > 1 else ""), file=out)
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

        tables = {m: schedule_table(plans[m]) for m in methods}
        for t in tables.values():
            t.meta.update({k: v for k, v in (("project", args.project), ("observer", args.observer)) if v})
        for m, fmt, path, _ in exports:
            if fmt in ("json", "ecsv"):  # the one plan-file contract, as -o writes it
                texts[path] = plans[m].to_json() if fmt == "json" else plans[m].to_ecsv()
            else:
                texts.update(render_schedule(tables[m], fmt, path))
    for m, path in outputs.items():
        texts[path] = plans[m].to_json() if path.suffix.lower() == ".json" else plans[m].to_ecsv()
    for written in write_files(texts, force=args.force):
        print(f"wrote {written}", file=out)
    return 0


def limit_line(inputs):
    """One line: the reference time, how it was set and the source tag of the sensitivity."""
    e, r = inputs.exposure, inputs.request
    head = (f"# limit: t_ref = {e.reference_time.to_value(u.s):.1f} s at "
            f"{e.reference_distance.to_value(u.Mpc):g} Mpc on axis ({inputs.telescope.name} {r.band})")
    lim = _limit_of(inputs)
    if "luminosity_erg_s_hz" not in lim:
        return head + ", given by --ref-time"
    return (head + f": L = {lim['luminosity_erg_s_hz']:.3g} erg/s/Hz at 3 GHz, alpha {lim['spectral_index']:g}"
            f" -> {lim['luminosity_at_band_erg_s_hz']:.3g} at the band, {lim['snr']:g} sigma of "
            f"{lim['rms_at_reference_time_ujy']:.1f} uJy ({lim['rms_sqrt_time_ujy_s05']:g} uJy s^1/2: "
            f"{lim['sensitivity_source']})")


def _limit_of(inputs):
    from ..pipeline import _limit

    return _limit(inputs)


def _exports(pairs, methods, no_schedule):
    """(method, format, path, files written) per export; with --method both the ranked plan's
    go to NAME.ranked.SUFFIX."""
    from pathlib import Path

    from ..export import FORMATS, export_paths

    out = []
    for fmt, path in pairs:
        if fmt not in FORMATS:
            raise PisoError(f"--export: unknown format {fmt!r}; choose from {', '.join(sorted(FORMATS))}")
        if no_schedule and fmt not in ("csv", "json", "ecsv"):
            raise PisoError(f"--export {fmt} needs a schedule: drop --no-schedule")
        path = Path(path)
        for m in methods:
            p = path if m == methods[0] else path.with_name(f"{path.stem}.{m}{path.suffix}")
            out.append((m, fmt, p, export_paths(fmt, p)))
    return out
