"""``piso plot``: sky view and cumulative curves of a plan (paper Figs. 4 and 5)."""

from ..errors import PisoError
from ._options import Formatter

DESCRIPTION = """\
Draw a plan written by `piso plan -o`: the sky view (probability, 90 % contour, beams,
slew path, first pointing marked; paper Fig. 5) and the cumulative probability against
galaxies observed and cumulative slew against pointings (paper Fig. 4).

examples:
  piso plot plan.ecsv --sky sky.png --cumulative cum.png
  piso plot plan.ecsv --compare plan.ranked.ecsv --cumulative cum.png
"""


def add_parser(sub):
    p = sub.add_parser("plot", help="plot a plan", description=DESCRIPTION, formatter_class=Formatter)
    p.add_argument("plan", help="plan file (.ecsv or .json) from piso plan -o")
    p.add_argument("--compare", help="a second plan (e.g. the galaxy-ranked one) to overlay")
    p.add_argument("--skymap", help="sky map to draw (default: the one named in the plan)")
    p.add_argument("--sky", help="write the sky view here (.png or .pdf)")
    p.add_argument("--cumulative", help="write the cumulative curves here (.png or .pdf)")
    p.add_argument("--force", action="store_true", help="overwrite existing files")
    p.set_defaults(run=run)
    return p


def run(args):
    from ..localization import Localization
    from ..plan import Plan
    from ..plot import plot_cumulative, plot_sky, save

    if not (args.sky or args.cumulative):
        raise PisoError("nothing to draw: give --sky FILE and/or --cumulative FILE")
    plan = Plan.read(args.plan)
    other = Plan.read(args.compare) if args.compare else None
    if args.sky:
        path = args.skymap or plan.summary.get("skymap")
        try:
            loc = Localization.read(path) if path else None
        except PisoError:
            if args.skymap:
                raise
            loc = None
            print(f"piso: warning: cannot read the plan's sky map {path}; drawing without it (use --skymap)")
        save(plot_sky(plan, loc, other=other), args.sky, force=args.force)
        print(f"wrote {args.sky}")
    if args.cumulative:
        save(plot_cumulative([plan] + ([other] if other else [])), args.cumulative, force=args.force)
        print(f"wrote {args.cumulative}")
    return 0
