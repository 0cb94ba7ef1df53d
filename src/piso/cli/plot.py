"""``piso plot``: sky view, cumulative curves and elevation timeline of a plan (paper Figs. 4 and 5)."""

from ..errors import PisoError
from ._options import Formatter, quantity

DESCRIPTION = """\
Draw plans written by `piso plan -o`:

  --sky        zoomed on the target pointings: probability per deg2 (colour bar), labelled
               50/90 % contours, beams at true size, slew path with direction and scan
               numbers, first target, calibrators (labelled at the edge when outside the
               zoom), galaxies, and a whole-sky panel (paper Fig. 5)
  --cumulative probability against elapsed block time and target pointings, slew against
               scans (paper Fig. 4)
  --timeline   elevation of every scan against UTC and LST with slews, waits, the elevation
               limit and the block edges; one panel per plan file (e.g. one per epoch)

examples:
  piso plot plan.ecsv --sky sky.png --cumulative cum.png --timeline time.png
  piso plot plan.ecsv --compare plan.ranked.ecsv --sky sky.png --contour 50 90 --dpi 200
  piso plot plan.ecsv --sky sky.png --zoom-radius 3deg --center '197.45 -23.38'
  piso plot epoch1.ecsv epoch2.ecsv epoch3.ecsv --timeline epochs.png
"""


def add_parser(sub):
    p = sub.add_parser("plot", help="plot a plan", description=DESCRIPTION, formatter_class=Formatter)
    p.add_argument("plan", nargs="+", help="plan file(s) (.ecsv or .json) from piso plan -o; the sky "
                                           "view draws the first, the timeline one panel each")
    p.add_argument("--compare", help="a second plan (e.g. the galaxy-ranked one) to overlay")
    p.add_argument("--skymap", help="sky map to draw (default: the one named in the plan)")
    p.add_argument("--sky", help="write the sky view here (.png, .pdf or .svg)")
    p.add_argument("--cumulative", help="write the cumulative curves here")
    p.add_argument("--timeline", help="write the elevation timeline here")
    p.add_argument("--zoom-radius", type=quantity("deg", "--zoom-radius"),
                   help="radius of the sky view, e.g. 3deg (default: fit the target pointings)")
    p.add_argument("--center", help="centre of the sky view, 'RA DEC' in deg or e.g. '13h09m -23d23m' "
                                    "(default: the middle of the targets)")
    p.add_argument("--allsky", action="store_true", help="draw the whole sky (Mollweide) instead of zooming")
    p.add_argument("--contour", type=float, nargs="+", default=[50.0, 90.0], metavar="PERCENT",
                   help="credible levels to outline")
    p.add_argument("--no-overview", action="store_true", help="no whole-sky panel beside a zoomed view")
    p.add_argument("--dpi", type=int, default=150, help="resolution of PNG files")
    p.add_argument("--force", action="store_true", help="overwrite existing files")
    p.set_defaults(run=run)
    return p


def read_localization(path, explicit):
    """The sky map to draw, or None with a warning when the plan's own map cannot be read."""
    from ..localization import Localization

    if not path:
        return None
    try:
        return Localization.read(path)
    except PisoError:
        if explicit:
            raise
        import sys

        print(f"piso: warning: cannot read the plan's sky map {path}; drawing without it (use --skymap)",
              file=sys.stderr)
        return None


def run(args):
    from ..plan import Plan
    from ..plot import plot_cumulative, plot_sky, plot_timeline, save

    if not (args.sky or args.cumulative or args.timeline):
        raise PisoError("nothing to draw: give --sky FILE, --cumulative FILE and/or --timeline FILE")
    if not 10 <= args.dpi <= 1200:
        raise PisoError(f"--dpi must be between 10 and 1200, not {args.dpi}")
    from pathlib import Path

    for out in (args.sky, args.cumulative, args.timeline):  # refuse before any drawing
        if out and Path(out).exists() and not args.force:
            raise PisoError(f"{out} exists; use --force to overwrite")
        if out and not Path(out).resolve().parent.is_dir():
            raise PisoError(f"folder {Path(out).parent} does not exist (for {out})")
    plans = [Plan.read(p) for p in args.plan]
    other = Plan.read(args.compare) if args.compare else None
    everything = plans + ([other] if other else [])
    if args.sky:
        loc = read_localization(args.skymap or plans[0].summary.get("skymap"), bool(args.skymap))
        zoom = "allsky" if args.allsky else (args.zoom_radius.to_value("deg") if args.zoom_radius is not None
                                             else "auto")
        fig = plot_sky(plans[0], loc, other=other, zoom=zoom, center=args.center, contours=args.contour,
                       overview=not args.no_overview)
        save(fig, args.sky, force=args.force, dpi=args.dpi)
        print(f"wrote {args.sky}")
    if args.cumulative:
        save(plot_cumulative(everything), args.cumulative, force=args.force, dpi=args.dpi)
        print(f"wrote {args.cumulative}")
    if args.timeline:
        save(plot_timeline(everything), args.timeline, force=args.force, dpi=args.dpi)
        print(f"wrote {args.timeline}")
    return 0
