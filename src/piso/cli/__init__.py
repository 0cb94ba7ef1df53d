"""The ``piso`` command: one sub-command per tool (``piso plan``, ``piso plot``, ...).

Any failure ends with a one-line ``piso: error: ...`` on stderr and exit status 2,
never a traceback (``--debug`` or ``PISO_DEBUG=1`` shows it); warnings are one line
each, repeated ones are folded. A closed output pipe (``piso ... | head``) ends quietly.
"""

import argparse
import logging
import os
import re
import sys
import warnings

from ..errors import PisoError

__all__ = ["main"]

EXIT_BAD_INPUT = 2
"""Exit status for bad input (a file, column or value) and for any other failure."""

_NEGATIVE = re.compile(r"^-(?:\d|\.\d|inf\b|nan\b)", re.IGNORECASE)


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


class _Warnings:
    """One line per warning; a warning repeated (same kind, numbers aside) is shown once."""

    def __init__(self):
        self.seen = {}

    def __call__(self, message, category, filename, lineno, file=None, line=None):
        text = " ".join(str(message).split())
        key = (category.__name__, re.sub(r"[-+]?\d[\d.:eE+-]*", "#", text))
        if category.__name__ == "ErfaWarning":  # 'dubious year' from every ERFA call: fold them all
            key = ("ErfaWarning",)
            text = (f"{text} (a time outside the leap-second and Earth-orientation tables: "
                    "results there are approximate; further ERFA warnings not shown)")
        self.seen[key] = self.seen.get(key, 0) + 1
        if self.seen[key] == 1:
            print(f"piso: warning: {text}", file=sys.stderr)


def _message(exc):
    return " ".join(str(exc).split())


class _Parser(argparse.ArgumentParser):
    """Argument errors on one line (``piso: error: ...``), exit status 2; negative values are values."""

    def error(self, message):
        # argparse says "argument --time: --time: ..." when our type names the option itself
        message = re.sub(r"argument ([^:\s]+): (-[\w-]+): ",
                         lambda m: f"{m[2]}: " if m[2] in m[1].split("/") else m[0], message)
        self.exit(EXIT_BAD_INPUT, f"piso: error: {message} (see {self.prog} --help)\n")

    def _parse_optional(self, arg_string):
        if _NEGATIVE.match(arg_string):  # "-1h", "-5min", "-3GHz": a value, never an option
            return None
        return super()._parse_optional(arg_string)


def _debug(argv):
    if os.environ.get("PISO_DEBUG", "").strip() not in ("", "0"):
        return True, argv
    if "--debug" in argv:
        return True, [a for a in argv if a != "--debug"]
    return False, argv


def _quiet_pipe():
    """After a closed pipe (``| head``): point stdout at /dev/null so the exit flush stays quiet."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


def main(argv=None):
    """Run the ``piso`` command line; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug, argv = _debug(argv)
    parser = _Parser(
        prog="piso",
        description="Plan galaxy-targeted radio searches for gravitational-wave counterparts "
                    "(PISO: Pointing, Integration-time and Slew Optimisation; Rana & Mooley 2019).",
        epilog="--debug (or PISO_DEBUG=1) before or after the tool shows the traceback of a failure.")
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"piso {__version__}")
    sub = parser.add_subparsers(dest="tool", metavar="TOOL", parser_class=_Parser)
    sub.required = True
    _add_parsers(sub, argv)
    warnings.showwarning = _Warnings()
    logging.basicConfig(level=logging.INFO, format="piso: note: %(message)s", stream=sys.stderr,
                        force=True)
    logging.getLogger("astropy").setLevel(logging.ERROR)
    try:
        args = parser.parse_args(argv)
        if not debug:
            _quiet_libraries()
        from ._options import check_args

        check_args(args)
        return args.run(args) or 0
    except SystemExit:
        raise
    except BrokenPipeError:
        _quiet_pipe()
        return 0 if not debug else 141
    except KeyboardInterrupt:
        print("piso: interrupted", file=sys.stderr)
        return 130
    except BaseException as exc:
        if debug:
            raise
        print(f"piso: error: {_describe(exc)}", file=sys.stderr)
        return getattr(exc, "exit_code", EXIT_BAD_INPUT) if isinstance(exc, PisoError) else EXIT_BAD_INPUT


def _describe(exc):
    """The one line for a failure: a PisoError's message; for anything else, what and where to look."""
    if isinstance(exc, PisoError):
        return _message(exc)
    if isinstance(exc, OSError) and getattr(exc, "filename", None):
        why = exc.strerror or _message(exc)
        return f"{exc.filename}: {why}"
    if isinstance(exc, (OSError, MemoryError)):
        return _message(exc) or type(exc).__name__
    kind = f"{type(exc).__module__}.{type(exc).__qualname__}".removeprefix("builtins.")
    if kind.startswith("erfa."):
        return (f"a time is outside the range the astronomy library (ERFA) supports: {_message(exc)}; "
                "check --start and --time")
    text = _message(exc)
    return (f"unexpected {kind}{': ' + text if text else ''} "
            "(a bug or an unusual input; rerun with --debug for the traceback)")


def _quiet_libraries():
    """Library chatter that would follow our one-line messages (Dask's worker tracebacks)."""
    for name in ("distributed", "distributed.worker", "distributed.scheduler", "distributed.nanny",
                 "distributed.core", "distributed.client", "distributed.utils_perf",
                 "distributed.comm", "tornado"):
        logging.getLogger(name).setLevel(logging.CRITICAL)


def entry_point():
    try:
        status = main()
        sys.stdout.flush()
    except BrokenPipeError:
        _quiet_pipe()
        status = 0
    sys.exit(status)
