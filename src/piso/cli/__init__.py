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


#: The tools: name -> (module in piso.cli, one-line help). ``piso --help`` shows these without
#: importing any tool module (nor astropy); a tool's module is imported only when it runs.
#: A new tool needs a line here (test_speed checks the help against the module's own).
_TOOLS = {
    "plan": ("plan", "plan pointings for one event"),
    "plot": ("plot", "plot a plan"),
    "report": ("html_report", "HTML report of a plan"),
    "catalog": ("catalog", "ingest a galaxy catalog into a store; describe a store"),
    "simulate": ("simulate", "simulate and localize BNS events with BAYESTAR"),
    "campaign": ("campaign", "PISO vs galaxy-ranked over simulated events"),
    "alert": ("alert", "plan from an IGWN alert notice"),
    "listen": ("listen", "plan IGWN alerts from GCN Kafka as they arrive"),
}


def _tools(names=None):
    """Tool modules by tool name (all, or those in ``names``)."""
    import importlib

    return {n: importlib.import_module(f"{__name__}.{_TOOLS[n][0]}") for n in (_TOOLS if names is None else names)}


def _add_parsers(sub, argv):
    """The tool named in ``argv`` gets its full parser, the others a stub with their one-line help."""
    wanted = next((a for a in argv if not a.startswith("-")), None)
    for name, module in _tools([wanted] if wanted in _TOOLS else []).items():
        module.add_parser(sub)
    for name, (_, text) in _TOOLS.items():
        if name != wanted:
            sub.add_parser(name, help=text, add_help=False)


def _one_line_warnings(message, category, filename, lineno, file=None, line=None):
    text = " ".join(str(message).split())
    print(f"piso: warning: {text}", file=sys.stderr)


class _Parser(argparse.ArgumentParser):
    """Argument errors on one line (``piso plan: error: ...``), exit status 2."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def main(argv=None):
    """Run the ``piso`` command line; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = _Parser(
        prog="piso",
        description="Plan galaxy-targeted radio searches for gravitational-wave counterparts "
                    "(PISO: Pointing, Integration-time and Slew Optimisation; Rana & Mooley 2019).")
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"piso {__version__}")
    sub = parser.add_subparsers(dest="tool", metavar="TOOL", parser_class=_Parser)
    sub.required = True
    _add_parsers(sub, argv)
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
