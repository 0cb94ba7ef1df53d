"""``piso report``: one self-contained HTML page of a plan, to read before submitting the block."""

from ..errors import PisoError
from ._options import Formatter

DESCRIPTION = """\
Write one HTML file that needs nothing else (figures embedded, no network): the plan's
summary, sky view, elevation timeline and cumulative curves, sortable tables of the
target pointings and of every scan, the calibrators, the warnings and the unverified
facts the plan rests on, and links to the export files (relative paths; by default the
files beside the plan that share its name, e.g. plan.txt next to plan.ecsv).

examples:
  piso report plan.ecsv -o report.html
  piso report plan.ecsv --compare plan.ranked.ecsv --exports plan.txt plan.yaml -o report.html
  piso report epoch1.ecsv epoch2.ecsv -o epochs.html
"""


def add_parser(sub):
    p = sub.add_parser("report", help="HTML report of a plan", description=DESCRIPTION,
                       formatter_class=Formatter)
    p.add_argument("plan", nargs="+", help="plan file(s) (.ecsv or .json) from piso plan -o")
    p.add_argument("-o", "--output", required=True, help="the HTML file to write")
    p.add_argument("--compare", help="a second plan (e.g. the galaxy-ranked one) to compare with")
    p.add_argument("--skymap", help="sky map to draw (default: the one named in the plan)")
    p.add_argument("--exports", nargs="*", default=None, metavar="FILE",
                   help="export files to link to (default: files beside the plan sharing its name)")
    p.add_argument("--dpi", type=int, default=100, help="resolution of the embedded figures")
    p.add_argument("--force", action="store_true", help="overwrite an existing report")
    p.set_defaults(run=run)
    return p


def run(args):
    from pathlib import Path

    from ..html_report import find_exports, write_html_report
    from ..plan import Plan
    from .plot import read_localization

    out = Path(args.output)
    if out.suffix.lower() not in (".html", ".htm"):
        raise PisoError(f"{out}: the report is an .html file")
    if out.exists() and not args.force:
        raise PisoError(f"{out} exists; use --force to overwrite")
    if not out.resolve().parent.is_dir():
        raise PisoError(f"folder {out.parent} does not exist (for {out})")
    if not 10 <= args.dpi <= 600:
        raise PisoError(f"--dpi must be between 10 and 600, not {args.dpi}")
    plans = [Plan.read(p) for p in args.plan]
    other = Plan.read(args.compare) if args.compare else None
    if args.exports is None:
        skip = {Path(p).resolve() for p in args.plan + ([args.compare] if args.compare else [])}
        exports = [f for p in args.plan for f in find_exports(p, out) if f.resolve() not in skip]
    else:
        exports = [Path(f) for f in args.exports]
        missing = [str(f) for f in exports if not f.is_file()]
        if missing:
            raise PisoError(f"--exports: no such file {missing[0]}")
    loc = read_localization(args.skymap, True) if args.skymap else None
    write_html_report(out, plans, other=other, localization=loc, exports=exports, dpi=args.dpi,
                      force=args.force)
    print(f"wrote {out}")
    return 0
