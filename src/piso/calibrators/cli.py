"""Command-line options for calibrator scans (for ``piso plan``; the lead wires them in).

    from ..calibrators.cli import add_calibrator_options, settings_from_args
    add_calibrator_options(p.add_argument_group("calibrators"))
    ...
    settings = ScheduleSettings(..., calibrators=settings_from_args(args))
"""

import astropy.units as u

from ..errors import PisoError
from ..units import parse_quantity
from .select import CalibratorSettings


def _seconds(text, name):
    return float(parse_quantity(text, u.s, name=name).to_value(u.s))


def add_calibrator_options(group):
    """Add the calibrator options to an argparse group."""
    group.add_argument("--no-calibrators", action="store_true",
                       help="targets only: no flux/bandpass or phase-calibrator scans")
    group.add_argument("--config", help="VLA array configuration A, B, C, D (or BnA...): calibrator "
                       "quality codes and the phase cycle are taken for it (default: C/D; the summary "
                       "says in which configurations the calibrators chosen are good)")
    group.add_argument("--phase-cycle", help="longest time between phase-calibrator scans, e.g. 15min "
                       "(default per telescope, band and VLA configuration: 30 min at VLA L/S in C/D)")
    group.add_argument("--phase-cal", help="force this phase calibrator (name or alias) for all targets")
    group.add_argument("--flux-cal", help="force this flux/bandpass calibrator (e.g. 3C286, 1934-638)")
    group.add_argument("--flux-at", default="auto", choices=["auto", "start", "end", "both", "none"],
                       help="where the flux/bandpass scan goes (auto: start if one is up, else end)")
    group.add_argument("--phase-scan", help="phase-calibrator scan length, e.g. 90s")
    group.add_argument("--flux-scan", help="flux/bandpass scan length, e.g. 7min")
    group.add_argument("--setup-time", help="set-up time before the first scan, e.g. 60s")
    group.add_argument("--cal-min-flux", type=float, help="faintest phase calibrator (Jy) at the band")
    group.add_argument("--cal-ordering", default="clustered", choices=["clustered", "global"],
                       help="clustered: targets grouped around their phase calibrator (default); "
                            "global: calibrator-blind order with visits inserted")
    return group


def settings_from_args(args, band=None):
    """A `CalibratorSettings` from the parsed options, or None with ``--no-calibrators``."""
    if getattr(args, "no_calibrators", False):
        return None
    kw = {}
    for opt, key in (("phase_cycle", "cycle_s"), ("phase_scan", "phase_scan_s"), ("flux_scan", "flux_scan_s"),
                     ("setup_time", "setup_s")):
        v = getattr(args, opt, None)
        if v is not None:
            kw[key] = _seconds(v, "--" + opt.replace("_", "-"))
    try:
        return CalibratorSettings(
            band=band or getattr(args, "band", None), config=getattr(args, "config", None),
            phase_calibrator=getattr(args, "phase_cal", None), flux_calibrator=getattr(args, "flux_cal", None),
            flux_at=getattr(args, "flux_at", "auto"), min_flux_jy=getattr(args, "cal_min_flux", None),
            ordering=getattr(args, "cal_ordering", "clustered"), **kw)
    except PisoError as exc:
        raise PisoError(f"calibrator options: {exc}") from None
