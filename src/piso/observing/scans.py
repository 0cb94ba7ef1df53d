"""One scan of an observing block: the unit of the timeline model.

Pure data, no astronomy: :mod:`piso.plan` (files), :mod:`piso.export` (telescope formats)
and :mod:`piso.observing.timeline` (which makes them) share it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["Scan", "KINDS", "SCAN_FIELDS", "SCAN_UNITS"]

KINDS = ("target", "phase", "flux", "bandpass")
"""Scan kinds. A flux calibrator scan that also calibrates the bandpass has kind ``flux``
and ``intents`` ``flux,bandpass``."""

SCAN_UNITS = {
    "ra_deg": "deg", "dec_deg": "deg", "exposure_s": "s", "slew_s": "s", "slew_deg": "deg",
    "wait_s": "s", "setup_s": "s", "az_start_deg": "deg", "el_start_deg": "deg", "az_end_deg": "deg",
    "el_end_deg": "deg", "lst_start": "hourangle", "phase_calibrator_sep_deg": "deg",
    "calibrator_flux_jy": "Jy", "probability": "", "start_utc": "", "stop_utc": "",
}
"""Unit of every quantity field of a scan (``""``: dimensionless or text/time)."""


@dataclass
class Scan:
    """One scan: a target pointing (or one part of it) or a calibrator visit."""

    name: str
    """Pointing id (``P001``) for a target scan, the calibrator's name otherwise."""
    kind: str
    """One of :data:`KINDS`."""
    ra_deg: float
    dec_deg: float
    exposure_s: float
    """Time on source (whole seconds): ``stop - start``."""
    pointing: str = ""
    """Pointing id of a target scan ("" for a calibrator)."""
    part: int = 1
    """Which part of its pointing (a long pointing is split between phase-calibrator visits)."""
    n_parts: int = 1
    start_utc: str = ""
    """ISO 8601 UTC start ("" when not scheduled)."""
    stop_utc: str = ""
    slew_s: float = 0.0
    """Slew before the scan (seconds; settle included)."""
    slew_deg: float = 0.0
    """Great-circle distance from the previous scan (degrees; 0 for the first)."""
    wait_s: float = 0.0
    """Idle time before the scan (waiting for the source to rise)."""
    setup_s: float = 0.0
    """Set-up time before the scan (the block's first scan)."""
    az_start_deg: float = float("nan")
    """Azimuth at the start, unwrapped (the cable-wrap side chosen)."""
    el_start_deg: float = float("nan")
    az_end_deg: float = float("nan")
    el_end_deg: float = float("nan")
    lst_start: float = float("nan")
    """Local apparent sidereal time at the start (hours)."""
    probability: float = 0.0
    """Probability of the pointing carried by this scan (the pointing's on its last part, else 0),
    so that the scans add up to the plan's probability."""
    n_galaxies: int = 0
    """Galaxies of the pointing (on its last part, else 0)."""
    extra: dict = field(default_factory=dict)
    """Calibrator details (``intents``, ``calibrator_code``, ``calibrator_flux_jy``, ...),
    ``phase_calibrator`` and ``phase_calibrator_sep_deg`` of a target, ``set_utc``."""

    @property
    def is_target(self):
        return self.kind == "target"

    def to_dict(self):
        d = {k: getattr(self, k) for k in SCAN_FIELDS}
        d.update(self.extra)
        return d


SCAN_FIELDS = ("name", "kind", "pointing", "part", "n_parts", "ra_deg", "dec_deg", "exposure_s", "start_utc",
               "stop_utc", "slew_s", "slew_deg", "wait_s", "setup_s", "az_start_deg", "el_start_deg",
               "az_end_deg", "el_end_deg", "lst_start", "probability", "n_galaxies")
"""Fields of a scan in the order the plan files write them."""
