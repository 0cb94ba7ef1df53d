"""VLA: source list for the OPT Source Catalog Tool (SCT), format ``vla-opt``.

One data line per source (OPT manual, "SCT: Importing Source Lists")::

    sourceName;groupNames;coordSystem;epoch;longitude;latitude;refFrame;convention;velocity;calibrator;

Every data line has ten semicolons, the trailing one included. An optional first line
``* name`` (no semicolons) names the catalog, and ``#`` lines are comments. The scan order,
exposures and start times go into comment lines, which the SCT ignores, so that the
observer can build the scheduling block (the OPT scan-list syntax is not known to us).

Unverified (FACTS section 8.4): the value set of the ``calibrator`` field. Targets leave
it empty; calibrators get ``true``, our best guess. ``refFrame``, ``convention`` and
``velocity`` are left empty (continuum). Check the first import in the SCT.
"""

from .. import __version__
from ._common import (
    check_schedule,
    clean_text,
    format_dec,
    format_ra,
    kinds,
    optional,
    source_names,
    write_files,
)

#: Longest source name written. The SCT limit is not documented to us; VLA calibrator
#: names are 10 characters, and 16 fits ``PISO_`` plus a galaxy name.
MAX_NAME = 16

#: Calibrator-field value for calibrators (unverified, see the module docstring).
CALIBRATOR_FLAG = "true"

#: Prefix of target names, so they stand out from calibrators in the SCT.
TARGET_PREFIX = "PISO_"


def render(schedule):
    """The SCT source-list text of ``schedule``.

    Each source appears once (a calibrator visited several times is one line); the comment
    block after the sources lists every scan in order.

    Parameters
    ----------
    schedule : `~astropy.table.Table`
        Schedule in observing order (see :func:`piso.export.export_schedule`).

    Returns
    -------
    str
    """
    check_schedule(schedule, "vla-opt", telescopes=("vla",))
    meta = schedule.meta
    event = clean_text(meta.get("event") or "")
    names, first = source_names(schedule, maxlen=MAX_NAME, target_prefix=TARGET_PREFIX)
    kind = kinds(schedule)

    catalog = clean_text(f"{event or 'piso'}_PISO").replace(" ", "_")
    lines = [
        f"* {catalog}",
        f"# piso {__version__}: VLA OPT Source Catalog Tool (SCT) source list.",
        "# Syntax (ten semicolons per line, the trailing one included):",
        "#   sourceName;groupNames;coordSystem;epoch;longitude;latitude;refFrame;convention;velocity;calibrator;",
        "# groupNames = event, scan kind. ICRS/J2000 sexagesimal positions.",
        f"# UNVERIFIED: calibrators carry calibrator={CALIBRATOR_FLAG!r}; the SCT value set for this "
        "field was not checked. Targets leave it empty.",
    ]
    for key in ("telescope", "band", "frequency_mhz", "project", "observer", "start_utc"):
        if meta.get(key) not in (None, ""):
            lines.append(f"# {key}: {clean_text(meta[key], drop=';')}")

    for i in range(len(schedule)):
        if not first[i]:
            continue
        groups = ",".join(g for g in (event, kind[i]) if g)
        flag = "" if kind[i] == "target" else CALIBRATOR_FLAG
        fields = [
            names[i],
            groups,
            "Equatorial",
            "J2000",
            format_ra(schedule["ra_deg"][i], 3),
            format_dec(schedule["dec_deg"][i], 2),
            "",
            "",
            "",
            flag,
        ]
        lines.append(";".join(fields) + ";")

    lines += _scan_comments(schedule, names, kind)
    return "\n".join(lines) + "\n"


def _scan_comments(schedule, names, kind):
    """Comment lines listing every scan: the plan the observer types into the SB."""
    start, stop = optional(schedule, "start_utc"), optional(schedule, "stop_utc")
    lst, slew = optional(schedule, "lst_start"), optional(schedule, "slew_s")
    prob = optional(schedule, "probability")
    out = [
        "#",
        "# Scan order for the scheduling block (comments; the SCT ignores them).",
        "# exposure_s is time on source; slew_s the drive before the scan.",
        "# scan source           kind      exposure_s  slew_s  lst_start  start_utc                stop_utc"
        "                 probability",
    ]
    for i in range(len(schedule)):
        cells = [
            f"{i + 1:4d}",
            f"{names[i]:<16s}",
            f"{kind[i]:<9s}",
            f"{float(schedule['exposure_s'][i]):10.1f}",
            f"{slew[i]:7.1f}" if slew[i] is not None else f"{'-':>7s}",
            f"{lst[i]:9.4f}" if lst[i] is not None else f"{'-':>9s}",
            f"{start[i] or '-':<24s}",
            f"{stop[i] or '-':<24s}",
            f"{prob[i]:.4g}" if prob[i] is not None else "-",
        ]
        out.append("# " + " ".join(cells))
    return out


def files(schedule, path):
    """``{path: text}`` of the SCT source list."""
    return {path: render(schedule)}


def write(schedule, path, *, force=False):
    """Write the SCT source list to ``path``; returns ``[path]``."""
    return write_files(files(schedule, path), force=force)
