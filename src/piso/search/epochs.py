"""Epochs of a search: the same pointings re-observed days to months after the merger.

Radio afterglows of neutron-star mergers rise over weeks to months, and a search
finds one by comparing epochs of the same fields. The pointings are chosen once
(at the first epoch, on the galaxies observable at every epoch) and each epoch
is then scheduled on its own date: visibility, setting order, calibrators and
slews are computed again for that block (:func:`reobserve`).

An epoch's block starts within a day after ``merger + delay``, at the first time
that keeps (nearly) the most of the region's probability up through the block
(:func:`epoch_start`); the same start serves to find the galaxies observable at
every epoch and to schedule the epoch. An epoch may be deeper than the first:
``depth`` multiplies every exposure (and the block), so the rms falls by
``sqrt(depth)``.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass, field

import astropy.units as u
import numpy as np
from astropy.time import Time, TimeDelta

from ..errors import PisoError
from ..units import value_in
from ..plan import Plan, Pointing

__all__ = ["Epoch", "parse_epochs", "merger_time", "epoch_start", "campaign_targets", "reobserve",
           "epoch_label", "covered", "scans_of", "TIMELINE_KEYS"]

TIMELINE_KEYS = ("start_utc", "stop_utc", "lst_start_h", "slew_deg", "slew_s", "wait_s", "overhead_s",
                 "az_start_deg", "el_start_deg", "az_end_deg", "el_end_deg", "set_utc", "part", "n_parts",
                 "phase_calibrator", "phase_calibrator_sep_deg", "setup_s", "lst_start")
"""Per-scan keys a schedule adds to a pointing's ``extra`` (dropped before re-scheduling)."""


@dataclass(frozen=True)
class Epoch:
    """One epoch of a search."""

    delay: u.Quantity
    """Time after the merger at which the epoch's block may start."""
    depth: float = 1.0
    """Exposure factor relative to the first epoch (rms falls by ``sqrt(depth)``)."""

    @property
    def label(self):
        return epoch_label(self.delay)


def _seconds(x):
    """Seconds from a time Quantity (or a number of seconds)."""
    return float(value_in(x, u.s, "time"))


def epoch_label(delay):
    """``3d``, ``12h``, ``1.5d``: a short label of a delay for file names."""
    d = float(u.Quantity(delay).to_value(u.day))
    if d >= 1 or d == 0:
        return f"{d:g}d"
    return f"{float(u.Quantity(delay).to_value(u.h)):g}h"


def parse_epochs(delays, depths=None):
    """Epochs from ``--epochs 3d 14d 60d 150d`` and ``--epoch-depth 1 1 2 4``.

    Parameters
    ----------
    delays : list of str or Quantity
        Delays after the merger (a bare number is days), strictly increasing.
    depths : list of float, optional
        One exposure factor per epoch (>= 1 is deeper), or one for all epochs
        after the first.

    Returns
    -------
    list of Epoch
    """
    from ..units import parse_quantity

    out = [parse_quantity(d, u.day, name="--epochs", default_unit=u.day) for d in delays]
    if not out:
        raise PisoError("--epochs: give at least one delay after the merger, e.g. 3d 14d 60d 150d")
    for d in out:
        if not np.isfinite(d.value) or d.value < 0:
            raise PisoError(f"--epochs: delays must be >= 0 after the merger, got {d}")
    if any(b <= a for a, b in zip(out[:-1], out[1:])):
        raise PisoError("--epochs: delays must increase, e.g. 3d 14d 60d 150d")
    if depths is None:
        factors = [1.0] * len(out)
    else:
        try:
            factors = [float(x) for x in depths]
        except ValueError:
            raise PisoError(f"--epoch-depth: cannot read {depths!r} as numbers (exposure factors, e.g. 1 1 2 4)") from None
        if len(factors) == 1:
            factors = [1.0] + factors * (len(out) - 1)
        if len(factors) != len(out):
            raise PisoError(f"--epoch-depth: give one factor per epoch ({len(out)}) or one for the later epochs, "
                            f"got {len(factors)}")
        if any(not (np.isfinite(f) and f > 0) for f in factors):
            raise PisoError(f"--epoch-depth: factors must be positive, got {factors}")
    return [Epoch(d, f) for d, f in zip(out, factors)]


def merger_time(localization=None, given=None):
    """The merger time: ``given`` (ISO/astropy time text or Time), else the sky map's header.

    ligo.skymap puts the merger time in ``DATE-OBS``/``MJD-OBS``, read as
    ``meta["gps_time"]``.
    """
    if given is not None:
        if isinstance(given, Time):
            return given
        try:
            return Time(str(given), scale="utc")
        except ValueError:
            raise PisoError(f"--merger-time: cannot read {given!r} as a time (e.g. 2023-05-18T12:59:08)") from None
    gps = None if localization is None else localization.meta.get("gps_time")
    if gps is None:
        where = "" if localization is None else f"{localization.path}: "
        raise PisoError(f"{where}the sky map has no merger time (DATE-OBS/MJD-OBS); give --merger-time")
    return Time(float(gps), format="gps").utc


def epoch_start(telescope, ra_deg, dec_deg, probability, earliest, block_s, *, within_s=1 * u.day,
                step_s=30 * u.min, max_galaxies=2000):
    """The block start in ``[earliest, earliest + within_s]`` that keeps the most probability up.

    ``block_s``, ``within_s`` and ``step_s`` are time Quantities (or seconds).

    The score of a start is the probability-weighted fraction of the block the
    galaxies spend above the elevation limit (inside the declination limits),
    sampled every ``step_s`` over the block, on the ``max_galaxies`` most probable
    galaxies; the earliest start within 1 % of the best score wins, so an epoch
    starts as soon after its date as its fields are well placed (not just risen).
    ``earliest`` if nothing is ever up.
    """
    from ..visibility import fraction_up

    ra, dec, p = (np.asarray(x, float).ravel() for x in (ra_deg, dec_deg, probability))
    earliest = Time(earliest)
    block_s, within_s, step_s = _seconds(block_s), _seconds(within_s), _seconds(step_s)
    if ra.size == 0 or not p.sum() > 0:
        return earliest
    if ra.size > max_galaxies:
        top = np.argsort(-p)[:max_galaxies]
        ra, dec, p = ra[top], dec[top], p[top]
    offsets = np.arange(0.0, within_s + 1e-9, step_s)
    samples = np.linspace(0.0, block_s, max(2, int(np.ceil(block_s / step_s)) + 1))
    grid = offsets[:, None] + samples[None, :]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            up = fraction_up(telescope, ra, dec, p, earliest + TimeDelta(grid.ravel(), format="sec"))
    except PisoError:
        return earliest
    score = np.asarray(up, float).reshape(grid.shape).mean(axis=1)
    if not score.max() > 0:
        return earliest
    k = int(np.argmax(score >= 0.99 * score.max()))
    return earliest + TimeDelta(offsets[k], format="sec")


def scans_of(plan):
    """Every scan of a scheduled plan in observing order, as dicts.

    Keys ``name`` (the pointing's for a target scan), ``kind``, ``ra_deg``, ``dec_deg``,
    ``exposure_s``, ``start_utc``, ``stop_utc``, ``part``, ``n_parts``.
    """
    return [{"name": s.pointing or s.name if s.kind == "target" else s.name, "kind": s.kind,
             "ra_deg": float(s.ra_deg), "dec_deg": float(s.dec_deg), "exposure_s": float(s.exposure_s),
             "start_utc": s.start_utc, "stop_utc": s.stop_utc, "part": int(s.part), "n_parts": int(s.n_parts)}
            for s in plan.timeline()]


def campaign_targets(plan):
    """The target pointings of a plan, as they were chosen (timeline keys removed), by name.

    A scheduled plan's pointings are whole (:func:`piso.schedule.schedule_plan` keeps or
    drops all the scans of a pointing), so these are the pointings it observes whole.
    """
    return sorted((dataclasses.replace(p, extra={k: v for k, v in p.extra.items() if k not in TIMELINE_KEYS})
                   for p in plan.pointings), key=lambda p: p.name)


def covered(plan):
    """Probability of the galaxies of the pointings a plan observes whole."""
    return float(sum(p.probability for p in campaign_targets(plan)))


def _deeper(p, depth):
    if depth == 1.0:
        return p
    return dataclasses.replace(p, exposure_s=float(np.ceil(p.exposure_s * depth)))


@dataclass
class Reobserved:
    """An epoch's schedule of fixed pointings, and how its block was sized."""

    plan: Plan
    budget_s: float
    extended_s: float = 0.0
    notes: list = field(default_factory=list)


def reobserve(targets, telescope, settings, budget_s, *, summary=None, depth=1.0, max_extension=0.25,
              shifts=(0.0, 1800.0, 3600.0)):
    """Schedule fixed pointings in a block at ``settings.start``.

    Parameters
    ----------
    targets : list of `~piso.plan.Pointing`
        The pointings (see :func:`campaign_targets`).
    telescope : `~piso.telescopes.Telescope` or str
    settings : `~piso.schedule.ScheduleSettings`
        The epoch's settings (its own start).
    budget_s : `~astropy.units.Quantity` or float
        Block length of the first epoch (seconds if a number); the epoch's block is
        ``depth * budget_s``, lengthened by up to ``max_extension`` of it when
        the pointings do not fit (other slews and calibrators on another date).
    summary : dict, optional
        Summary the schedule starts from (the first epoch's plan summary).
    depth : float
        Exposure factor of this epoch.
    shifts : sequence of float
        Later starts (seconds after ``settings.start``) tried in turn while some
        pointing cannot be observed whole (it sets too early in the block, or the
        block is full); the schedule observing the most pointings whole is kept,
        the earliest of equals.

    Returns
    -------
    Reobserved
    """
    pts = [_deeper(p, depth) for p in targets]
    base = dict(summary or {})
    base.update(time_used_s=float(sum(p.exposure_s for p in pts)), n_pointings=len(pts),
                probability=float(sum(p.probability for p in pts)))
    plan = Plan(pointings=pts, summary=base)
    best = None
    for shift in shifts:
        s = settings if not shift else dataclasses.replace(
            settings, start=settings.start + TimeDelta(_seconds(shift), format="sec"))
        got = _fit(plan, telescope, s, _seconds(budget_s) * depth, max_extension)
        n_whole = len(got.plan.pointings)
        if best is None or n_whole > best[0]:
            best = (n_whole, got)
        if n_whole == len(pts):
            break
    return best[1]


def _fit(plan, telescope, settings, budget, max_extension):
    """Schedule, lengthening the block (up to ``max_extension``) while pointings are cut for time."""
    from ..schedule import schedule_plan

    limit = budget * (1 + max_extension)
    first, extended = budget, 0.0
    while True:
        sched = schedule_plan(plan, telescope, settings, budget_s=budget)
        short = {x["name"] for x in sched.summary.get("left_out_pointings", []) if x["reason"] == "budget spent"}
        if not short or budget >= limit:
            break
        need = sum(p.exposure_s for p in plan.pointings if p.name in short)
        budget = min(limit, budget + max(need, 60.0))
    extended = budget - first
    return Reobserved(sched, budget, extended)


def delay_after(merger, start):
    """Days from the merger to ``start``."""
    return float((Time(start) - Time(merger)).to_value(u.day))


def at(merger, delay):
    """``merger + delay``."""
    return Time(merger) + TimeDelta(float(u.Quantity(delay).to_value(u.s)), format="sec")
