"""User-facing errors.

A :class:`PisoError` is a problem with what the user gave (a file, a column,
a value). The command-line tools print its message on one line and exit with
status 2, without a traceback.
"""


class PisoError(Exception):
    """Bad input: the message names the file, column or value at fault."""

    exit_code = 2


class PisoWarning(UserWarning):
    """A result is usable but less reliable than usual (e.g. a 2D-only sky map)."""
