"""ATCA: mosaic pointing file (``.mos``) for caobs, format ``atca-mosaic``.

One line per target (ATCA Users Guide, "How do I schedule a mosaic observation?")::

    d(RA) d(DEC) INT $FIELD

* d(RA) is a *coordinate* offset in degrees of polar rotation from the reference position
  (+15 means +1 h at any declination), so ``RA = RA_ref + d(RA)`` exactly; it is wrapped
  into [-180, 180). d(DEC) is in degrees. Both have 6 decimals (0.0036 arcsec in Dec).
* The reference position is the first target (it gets 0 0); it is given in the header and
  is the RA/Dec of the schedule scan (``Source=<file stem>``, ``ScanType=Mosaic``).
* INT is the number of integration cycles: the exposure over the cycle time, rounded up.
  The cycle time is ``meta['cycle_time_s']``, default 10 s (the CABB default cycle).
* ``$`` observes the fields in the listed order. Field names have at most 9 characters.
* Only targets go in; calibrators are separate scans in the ``.sch``.
* The file name must be lowercase and end in ``.mos``; at most 2048 fields.

Unverified: whether caobs accepts ``#`` comment lines (used as in the reference example)
and 6-decimal offsets.
"""

import math
from pathlib import Path

import numpy as np

from ..errors import PisoError
from ._common import check_schedule, format_dec, format_ra, kinds, source_names, write_files

MAX_FIELDS = 2048
MAX_NAME = 9
DEFAULT_CYCLE_S = 10.0


def check_path(path):
    """Raise PisoError unless the file name is lowercase and ends in ``.mos``."""
    name = Path(path).name
    if name != name.lower() or not name.endswith(".mos") or name == ".mos":
        raise PisoError(f"{path}: an ATCA mosaic file name must be lowercase and end in .mos")


def fields(schedule):
    """Targets as (name, dra_deg, ddec_deg, n_cycles) and the reference (ra, dec) in degrees."""
    check_schedule(schedule, "atca-mosaic", telescopes=("atca",))
    cycle = float(schedule.meta.get("cycle_time_s") or DEFAULT_CYCLE_S)
    if not cycle > 0:
        raise PisoError(f"atca-mosaic: cycle_time_s must be positive, not {cycle!r}")
    is_target = np.array([k == "target" for k in kinds(schedule)])
    targets = schedule[is_target]
    if len(targets) == 0:
        raise PisoError("atca-mosaic: the schedule has no targets")
    if len(targets) > MAX_FIELDS:
        raise PisoError(f"atca-mosaic: {len(targets)} targets; a mosaic file holds at most {MAX_FIELDS}")
    names, _ = source_names(targets, maxlen=MAX_NAME, allowed=r"A-Za-z0-9_+\-")
    ra, dec = np.asarray(targets["ra_deg"], float), np.asarray(targets["dec_deg"], float)
    ref = (ra[0] % 360, dec[0])
    dra = (ra - ref[0] + 180) % 360 - 180
    ddec = dec - ref[1]
    ncyc = [max(1, math.ceil(float(t) / cycle - 1e-9)) for t in targets["exposure_s"]]
    return list(zip(names, dra, ddec, ncyc)), ref


def render(schedule, mosname="piso"):
    """The ``.mos`` text of ``schedule``; ``mosname`` is the file stem for the schedule scan."""
    rows, (ra0, dec0) = fields(schedule)
    cycle = float(schedule.meta.get("cycle_time_s") or DEFAULT_CYCLE_S)
    lines = [
        "# ATCA mosaic file (caobs). One line per pointing: d(RA) d(DEC) INT $FIELD",
        '# d(RA) = RA offset in "degrees of polar rotation" from the schedule scan\'s RA/Dec '
        "(d(RA)=+15 -> +1h at any dec);",
        f"# d(DEC) in degrees; INT = integration cycles per pointing ({cycle:g} s cycle, rounded up); "
        "$ = observe in listed order; field names <= 9 chars.",
        f"# File name must be all lowercase and end in .mos; schedule scan: Source={mosname}, "
        f"ScanType=Mosaic, RA={format_ra(ra0, 2)}, Dec={format_dec(dec0, 1, plus=False)}.",
        f"# Reference position: {format_ra(ra0, 3)} {format_dec(dec0, 2)} (J2000)"
        f" = {ra0:.8f} {dec0:+.8f} deg",
    ]
    lines += [f"{dra:11.6f} {ddec:11.6f} {n:5d}  ${name}" for name, dra, ddec, n in rows]
    return "\n".join(lines) + "\n"


def write(schedule, path, *, force=False):
    """Write the mosaic file to ``path`` (lowercase, ``.mos``); returns ``[path]``."""
    return write_files(files(schedule, path), force=force)


def files(schedule, path):
    """``{path: text}`` of the mosaic file (the name is checked first)."""
    check_path(path)
    return {path: render(schedule, mosname=Path(path).stem)}
