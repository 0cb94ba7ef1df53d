"""Shared pieces of the exporters: checks, sexagesimal text, names, safe writes."""

import math
import re
from datetime import datetime, timezone

import numpy as np

from ..errors import PisoError
from ..fileio import write_files  # noqa: F401  (used by the format modules)

KINDS = ("target", "phase", "flux", "bandpass")
REQUIRED = ("name", "ra_deg", "dec_deg", "kind", "exposure_s")

# Sidereal seconds per solar second (IAU 1982 GMST rate).
SIDEREAL_RATE = 1.00273790935


# --- reading the schedule -------------------------------------------------------------------


def check_schedule(schedule, fmt, telescopes=None):
    """Check the columns and values every exporter relies on.

    Parameters
    ----------
    schedule : `~astropy.table.Table`
        The schedule (one row per scan, in observing order).
    fmt : str
        Export format, for the messages.
    telescopes : tuple of str, optional
        Telescopes the format is meant for; a different ``meta['telescope']`` is an error.

    Raises
    ------
    PisoError
        If a column is missing, a value is out of range, or the telescope does not match.
    """
    if not hasattr(schedule, "colnames"):
        raise PisoError(f"{fmt}: the schedule must be an astropy Table, not {type(schedule).__name__}")
    missing = [c for c in REQUIRED if c not in schedule.colnames]
    if missing:
        raise PisoError(f"{fmt}: schedule has no column(s) {', '.join(missing)}")
    if len(schedule) == 0:
        raise PisoError(f"{fmt}: the schedule has no scans")
    telescope = str(schedule.meta.get("telescope") or "").lower()
    if telescopes and telescope and telescope not in telescopes:
        raise PisoError(f"{fmt}: the schedule is for {telescope!r}; this format is for {'/'.join(telescopes)}")
    bad = sorted({k for k in kinds(schedule) if k not in KINDS})
    if bad:
        raise PisoError(f"{fmt}: column kind has {', '.join(map(repr, bad))}; allowed: {', '.join(KINDS)}")
    ra, dec, exposure = (np.asarray(schedule[c], float) for c in ("ra_deg", "dec_deg", "exposure_s"))
    if not np.all(np.isfinite(ra)):
        raise PisoError(f"{fmt}: column ra_deg has non-finite values")
    if not np.all(np.isfinite(dec) & (np.abs(dec) <= 90)):
        raise PisoError(f"{fmt}: column dec_deg has values outside [-90, 90]")
    if not np.all(np.isfinite(exposure) & (exposure > 0)):
        raise PisoError(f"{fmt}: column exposure_s must be positive and finite")


def kinds(schedule):
    """The ``kind`` column as lowercase str."""
    return [(k.decode() if isinstance(k, bytes) else str(k)).strip().lower() for k in schedule["kind"]]


def optional(schedule, name):
    """Column ``name`` as a list, None where absent, masked, NaN or empty."""
    if name not in schedule.colnames:
        return [None] * len(schedule)
    col = schedule[name]
    mask = np.ma.getmaskarray(col) if hasattr(col, "mask") else np.zeros(len(col), bool)
    out = []
    for value, masked in zip(col, mask):
        if masked or value is None:
            out.append(None)
        elif isinstance(value, (bytes, np.bytes_)):
            out.append(value.decode().strip() or None)
        elif isinstance(value, str):
            out.append(value.strip() or None)
        elif isinstance(value, (float, np.floating)) and not math.isfinite(value):
            out.append(None)
        else:
            out.append(value.item() if hasattr(value, "item") else value)
    return out


def parse_utc(text):
    """ISO 8601 text as an aware UTC datetime (naive means UTC), or None."""
    if text is None or str(text).strip() == "":
        return None
    try:
        t = datetime.fromisoformat(str(text).strip())
    except ValueError:
        raise PisoError(f"cannot read {text!r} as an ISO 8601 time") from None
    return t.replace(tzinfo=timezone.utc) if t.tzinfo is None else t.astimezone(timezone.utc)


def start_time(schedule):
    """Plan start: ``meta['start_utc']``, else the first scan's ``start_utc``, else None."""
    first = optional(schedule, "start_utc")[0]
    return parse_utc(schedule.meta.get("start_utc") or first)


def total_duration(schedule):
    """Total time in seconds including slews where known.

    From the first ``start_utc`` (less the first ``slew_s``) to the last ``stop_utc`` when both
    exist; otherwise the sum of ``exposure_s`` and ``slew_s`` (where present).
    """
    t0, t1 = parse_utc(optional(schedule, "start_utc")[0]), parse_utc(optional(schedule, "stop_utc")[-1])
    slews = [s or 0.0 for s in optional(schedule, "slew_s")]
    if t0 is not None and t1 is not None and t1 > t0:
        return (t1 - t0).total_seconds() + slews[0]  # the first slew precedes start_utc
    return float(np.sum(np.asarray(schedule["exposure_s"], float)) + np.sum(slews))


def gmst_hours(t):
    """Greenwich mean sidereal time (hours) at UTC datetime ``t``.

    IAU 1982 expression evaluated at UTC (UT1 - UTC < 1 s), good to about a second: enough for
    an LST window, and it needs no IERS table.
    """
    days = (t - datetime(2000, 1, 1, 12, tzinfo=timezone.utc)).total_seconds() / 86400
    return (18.697374558 + 24.06570982441908 * days) % 24


def ceil_seconds(seconds):
    """Round up to whole seconds, ignoring float noise below a microsecond."""
    return int(math.ceil(float(seconds) - 1e-6))


def hms_duration(seconds):
    """Whole seconds as ``HH:MM:SS``."""
    h, rem = divmod(int(seconds), 3600)
    return f"{h:02d}:{rem // 60:02d}:{rem % 60:02d}"


# --- sexagesimal text -----------------------------------------------------------------------


def format_ra(ra_deg, decimals=3):
    """Right ascension as ``hh:mm:ss.sss`` (``decimals`` digits of seconds).

    Rounding is done on an integer count of the last digit, so the text never reads
    ``60.000`` seconds or ``24:00:00`` (that wraps to ``00:00:00``).
    """
    scale = 10**decimals
    ticks = round((float(ra_deg) % 360.0) / 15.0 * 3600.0 * scale) % (24 * 3600 * scale)
    h, rem = divmod(ticks, 3600 * scale)
    m, rem = divmod(rem, 60 * scale)
    s, frac = divmod(rem, scale)
    return f"{h:02d}:{m:02d}:{s:02d}" + (f".{frac:0{decimals}d}" if decimals else "")


def format_dec(dec_deg, decimals=2, plus=True):
    """Declination as ``±dd:mm:ss.ss``; a ``+`` for north only if ``plus``."""
    scale = 10**decimals
    ticks = round(abs(float(dec_deg)) * 3600.0 * scale)
    d, rem = divmod(ticks, 3600 * scale)
    m, rem = divmod(rem, 60 * scale)
    s, frac = divmod(rem, scale)
    sign = "-" if dec_deg < 0 and ticks > 0 else ("+" if plus else "")
    return f"{sign}{d:02d}:{m:02d}:{s:02d}" + (f".{frac:0{decimals}d}" if decimals else "")


# --- names ----------------------------------------------------------------------------------


def source_names(schedule, *, maxlen, target_prefix="", allowed=r"A-Za-z0-9_+\-.", upper=False):
    """One export name per row: sanitised, at most ``maxlen`` characters, unique per source.

    Rows with the same input name and position (a calibrator visited again) share one name;
    different sources whose cleaned names collide get ``_2``, ``_3``... suffixes.

    Returns
    -------
    names : list of str
    first : list of bool
        True on the first row of each source (for catalogues that list a source once).
    """
    bad = re.compile(f"[^{allowed}]")
    by_source, used, names, first = {}, set(), [], []
    for name, ra, dec, kind in zip(schedule["name"], schedule["ra_deg"], schedule["dec_deg"], kinds(schedule)):
        name = name.decode() if isinstance(name, bytes) else str(name)
        key = (name, round(float(ra) % 360, 9), round(float(dec), 9))
        if key in by_source:
            names.append(by_source[key])
            first.append(False)
            continue
        prefix = target_prefix if kind == "target" and not name.startswith(target_prefix) else ""
        base = bad.sub("_", prefix + name.strip()) or "SRC"
        base = (base.upper() if upper else base)[:maxlen]
        candidate, i = base, 1
        while candidate in used:
            i += 1
            candidate = base[: maxlen - len(f"_{i}")] + f"_{i}"
        used.add(candidate)
        by_source[key] = candidate
        names.append(candidate)
        first.append(True)
    return names, first


def clean_text(text, drop=";,"):
    """Free text with the characters in ``drop`` and line breaks replaced by ``_``."""
    return re.sub(f"[{re.escape(drop)}\\r\\n]", "_", str(text)).strip()


