"""Shared command-line option parsing (quantities with units)."""

import argparse

import astropy.units as u

from ..errors import PisoError
from ..units import parse_quantity


def quantity(unit, name):
    """An argparse ``type`` reading a quantity such as ``7.5h``; errors become PisoError later."""

    def parse(text):
        try:
            return parse_quantity(text, unit, name=name)
        except PisoError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = f"quantity in {u.Unit(unit)}"
    return parse


class Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Help that shows defaults and keeps the description's line breaks."""
