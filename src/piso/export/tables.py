"""The schedule as a plain table: formats ``csv``, ``json`` and ``ecsv``.

* ``csv``: the columns as they are, one row per scan (no metadata); also the generic format
  for telescopes without a known submission format (uGMRT, FACTS section 4.5).
* ``json``: ``{"summary": meta, "pointings": [one object per row]}``; NaN and masked values
  are ``null``.
* ``ecsv``: astropy ECSV with units (deg, s, hourangle) and the metadata in the header.
"""

import io
import json

import astropy.units as u
from astropy.table import Table

from ..fileio import to_plain
from ._common import check_schedule, write_files

UNITS = {"ra_deg": u.deg, "dec_deg": u.deg, "exposure_s": u.s, "slew_s": u.s, "lst_start": u.hourangle}


def render_json(schedule):
    """``{"summary": meta, "pointings": [rows]}`` as indented JSON text."""
    check_schedule(schedule, "json")
    rows = []
    for row in schedule:
        rows.append({c: to_plain(row[c]) for c in schedule.colnames})
    doc = {"summary": to_plain(dict(schedule.meta)), "pointings": rows}
    return json.dumps(doc, indent=2, allow_nan=False) + "\n"


def render_csv(schedule):
    """The columns as CSV text."""
    check_schedule(schedule, "csv")
    out = io.StringIO()
    Table(schedule, copy=True).write(out, format="ascii.csv")
    return out.getvalue()


def render_ecsv(schedule):
    """ECSV text with units on the known columns (columns already with units keep theirs)."""
    check_schedule(schedule, "ecsv")
    table = Table(schedule, copy=True)
    for name, unit in UNITS.items():
        if name in table.colnames and table[name].unit is None:
            table[name].unit = unit
    out = io.StringIO()
    table.write(out, format="ascii.ecsv")
    return out.getvalue()


RENDER = {"csv": render_csv, "json": render_json, "ecsv": render_ecsv}


def write(schedule, path, fmt, *, force=False):
    """Write ``schedule`` as ``fmt`` (csv, json or ecsv) to ``path``; returns ``[path]``."""
    return write_files(files(schedule, path, fmt), force=force)


def files(schedule, path, fmt):
    """``{path: text}`` of the table in ``fmt``."""
    return {path: RENDER[fmt](schedule)}
