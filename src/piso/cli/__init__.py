"""The ``piso`` command: one sub-command per tool (``piso plan``, ``piso plot``, ...).

Bad input ends with a one-line ``piso: error: ...`` on stderr and exit status 2,
never a traceback; warnings are one line each.
"""

import argparse
import logging
import sys
import warnings

from ..errors import PisoError

__all__ = ["main"]

EXIT_BAD_INPUT = 2
"""Exit status for bad input (a file, column or value)."""


def _tools():
    from . import alert, campaign, catalog, html_report, listen, plan, plot, simulate

    return {"plan": plan, "plot": plot, "report": html_report, "catalog": catalog, "simulate": simulate,
            "campaign": campaign, "alert": alert, "listen": listen}


def _one_line_warnings(message, category, filename, lineno, file=None, line=None):
    text = " ".join(str(message).split())
    print(f"piso: warning: {text}", file=sys.stderr)


class _Parser(argparse.ArgumentParser):
    """Argument errors on one line (``piso plan: error: ...``), exit status 2."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def main(argv=None):
    """Run the ``piso`` command line; returns the exit status."""
    tools = _tools()
    parser = _Parser(
        prog="piso",
        description="Plan galaxy-targeted radio searches for gravitational-wave counterparts "
                    "(PISO: Pointing, Integration-time and Slew Optimisation; Rana & Mooley 2019).")
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"piso {__version__}")
    sub = parser.add_subparsers(dest="tool", metavar="TOOL", parser_class=_Parser)
    sub.required = True
    for name, module in tools.items():
        module.add_parser(sub)
    args = parser.parse_args(argv)
    warnings.showwarning = _one_line_warnings
    logging.basicConfig(level=logging.INFO, format="piso: note: %(message)s", stream=sys.stderr,
                        force=True)
    logging.getLogger("astropy").setLevel(logging.ERROR)
    try:
        return args.run(args) or 0
    except PisoError as exc:
        print(f"piso: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("piso: interrupted", file=sys.stderr)
        return 130
    except (OSError, MemoryError) as exc:
        print(f"piso: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


def entry_point():
    sys.exit(main())
