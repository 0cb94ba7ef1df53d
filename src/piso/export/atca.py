"""ATCA: CABB schedule file (``.sch``), format ``atca-sched``.

The file is a run of ``$SCAN*V5`` ... ``$SCANEND`` blocks of ``Key=Value`` lines, written as
the ``cabb_scheduler`` library writes them (``examples/atca_example.sch``): the first block
has every key, in the library's order; each later block has only the keys whose value
differs from the previous scan.

* ``ScanType=Dwell``: ScanLength is time on source and caobs adds the drive time to it.
  PISO exposures are times on source (slews are accounted separately), so Dwell keeps the
  integration the planner asked for; ``Normal`` would eat the slew out of it.
* ``ScanLength`` is ``HH:MM:SS``, the exposure rounded up to whole seconds.
* ``CalCode=C`` for calibrators (every kind but ``target``), blank for targets, written on
  **every** scan: ``cabb_scheduler`` (and so the ATCA web scheduler) does not carry CalCode over
  from the previous scan, so a calibrator after a calibrator would otherwise read back as a target.
* RA ``hh:mm:ss.ss`` and Dec ``dd:mm:ss.s`` (no ``+`` for north) as in the example: rounding
  errors are at most 0.075 arcsec in RA (0.005 s of time) and 0.05 arcsec in Dec.
* ``Freq-1``/``Freq-2`` (MHz): ``meta['setup_mhz']`` if given, else the band's CABB set-up from
  the ATCA profile as ATCA users name the bands (16cm 2100/2100, 4cm 5500/9000, C 5500/5500,
  X 9000/9000, 15mm 17000/19000, 7mm 33000/35000, 3mm 93000/95000), else ``meta['frequency_mhz']``.
* ``Project`` is ``meta['project']`` (default ``C999``, the library's placeholder; ``piso plan
  --project``), ``Observer`` ``meta['observer']``, ``Date`` the plan's UTC date (dd/mm/yyyy; else
  the library default). ``Time`` stays ``00:00:00`` (``TimeCode=LST``), the library default: every
  later scan inherits it, so a real time could make caobs hold each scan for it.
* ``Comment`` carries the event and the scan kind (and, on the first scan, the planned LST
  start, for the observer).

Unverified: caobs source-name length (10 characters used), whether it wants more digits in
RA/Dec, and what a non-zero ``Time`` does.
"""

import math

from ..errors import PisoError
from ._common import (
    ceil_seconds,
    check_schedule,
    clean_text,
    format_dec,
    format_ra,
    hms_duration,
    kinds,
    optional,
    source_names,
    start_time,
    write_files,
)

MAX_NAME = 10

#: Keys of a first block, in cabb_scheduler's order.
KEYS = (
    "Source", "RA", "Dec", "Epoch", "CalCode", "ScanLength", "ScanType", "Pointing", "Observer",
    "Project", "Time", "TimeCode", "Date", "Averaging", "Environment", "PointingOffset1",
    "PointingOffset2", "TVChan", "Cmd", "CatVel", "FreqConfig", "Comment", "Wrap",
    "Freq-1", "Freq-2", "ChnBW-1", "ChnBW-2",
    *(f"Zoom{z}-1" for z in range(1, 17)),
    *(f"Zoom{z}-2" for z in range(1, 17)),
)  # fmt: skip


def frequencies(meta):
    """(Freq-1, Freq-2) in MHz from ``meta``; see the module docstring."""
    setup = meta.get("setup_mhz")
    if setup is None:
        band = str(meta.get("band") or "").strip()
        try:
            from ..telescopes import get_telescope

            setup = get_telescope("atca").band(band).setup_mhz if band else None
        except PisoError:
            setup = None
    freq = setup if setup is not None else meta.get("frequency_mhz")
    if freq is not None:
        pair = list(freq) if isinstance(freq, (list, tuple)) else [freq, freq]
        if len(pair) != 2 or not all(math.isfinite(float(f)) and float(f) > 0 for f in pair):
            raise PisoError(f"atca-sched: frequency set-up {freq!r} must be one or two positive numbers (MHz)")
        return tuple(int(round(float(f))) for f in pair)
    raise PisoError(f"atca-sched: no frequency set-up for band {meta.get('band')!r} (bands: 16cm, 4cm, C, X, "
                    "15mm, 7mm, 3mm) and no frequency_mhz in the schedule")


def scans(schedule):
    """The full ``{key: value}`` of every scan, in order (before the changed-keys rule)."""
    check_schedule(schedule, "atca-sched", telescopes=("atca",))
    meta = schedule.meta
    names, _ = source_names(schedule, maxlen=MAX_NAME)
    kind = kinds(schedule)
    f1, f2 = frequencies(meta)
    t0, lst0 = start_time(schedule), optional(schedule, "lst_start")[0]
    event = clean_text(meta.get("event") or "", drop="=")
    common = {
        "Epoch": "J2000",
        "ScanType": "Dwell",
        "Pointing": "Global",
        "Observer": clean_text(meta.get("observer") or "", drop="="),
        "Project": clean_text(meta.get("project") or "C999", drop="="),
        "Time": "00:00:00",
        "TimeCode": "LST",
        "Date": f"{t0:%d/%m/%Y}" if t0 is not None else "24/01/2017",
        "Averaging": "1",
        "Environment": "0",
        "PointingOffset1": "0.000",
        "PointingOffset2": "0.000",
        "TVChan": "null",
        "Cmd": "",
        "CatVel": "",
        "FreqConfig": "null",
        "Wrap": "Closest",
        "Freq-1": str(f1),
        "Freq-2": str(f2),
        "ChnBW-1": "1",
        "ChnBW-2": "1",
        **{k: "0" for k in KEYS if k.startswith("Zoom")},
    }
    out = []
    for i in range(len(schedule)):
        scan = dict(common)
        scan.update(
            Source=names[i],
            RA=format_ra(schedule["ra_deg"][i], 2),
            Dec=format_dec(schedule["dec_deg"][i], 1, plus=False),
            CalCode="" if kind[i] == "target" else "C",
            ScanLength=hms_duration(ceil_seconds(schedule["exposure_s"][i])),
            Comment=" ".join(x for x in (event, kind[i]) if x),
        )
        if i == 0 and lst0 is not None:
            scan["Comment"] += f" plan start LST {hms_duration(round(lst0 * 3600) % 86400)}"
        out.append({k: scan[k] for k in KEYS})
    return out


ALWAYS = ("Source", "CalCode", "ScanLength", "ScanType")
"""Keys written on every scan (cabb_scheduler does not copy CalCode from the previous scan)."""


def render_scans(scans_):
    """``.sch`` text of full scans: the first block in full, later ones with the changed keys
    (and :data:`ALWAYS`)."""
    lines, previous = [], None
    for scan in scans_:
        lines.append("$SCAN*V5")
        lines += [f"{k}={v}" for k, v in scan.items()
                  if previous is None or previous[k] != v or k in ALWAYS]
        lines.append("$SCANEND")
        previous = scan
    return "\n".join(lines) + "\n\n"  # cabb_scheduler ends the file with a blank line


def render(schedule):
    """The ``.sch`` text of ``schedule``."""
    return render_scans(scans(schedule))


def files(schedule, path):
    """``{path: text}`` of the CABB schedule."""
    return {path: render(schedule)}


def write(schedule, path, *, force=False):
    """Write the CABB schedule to ``path``; returns ``[path]``."""
    return write_files(files(schedule, path), force=force)
