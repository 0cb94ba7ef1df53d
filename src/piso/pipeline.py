"""The whole PISO pipeline, from files to plans (paper flowchart steps 1-7).

:func:`prepare` reads the sky map and catalog, weights the galaxies and builds
the beam, time model and search; :func:`run` makes one plan from that, so the
PISO and galaxy-ranked plans of a comparison share every input.
"""

import time
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import astropy.units as u
import numpy as np

from . import __version__
from .errors import PisoError
from .exposure import ExposureModel
from .placement import BeamSearch
from .plan import Plan, Pointing
from .deadlines import block_windows
from .planner import METHODS, Problem, plan_piso, plan_ranked

__all__ = ["PlanRequest", "Inputs", "prepare", "run", "observe", "resolve_start", "observable_probability",
           "start_lead_s", "observe_auto", "opening_wait_s", "block_use",
           "make_plans",
           "example_paths", "footprint_probability"]


def example_paths():
    """Bundled real inputs for ``piso plan --example``: the GW170817 map and the 50MGC catalog."""
    root = resources.files("piso") / "data" / "examples"
    return Path(str(root / "GW170817.multiorder.fits")), Path(str(root / "50MGC_catalog_short.fits.gz"))


@dataclass
class PlanRequest:
    """Everything a plan depends on, with the paper's VLA S-band setup as defaults."""

    skymap: str
    """Path to the HEALPix FITS sky map (flat or multi-order, optionally gzipped)."""
    catalog: object
    """Path to the galaxy catalog, or a :class:`~piso.catalogs.GalaxyCatalog`."""
    columns: dict | None = None
    """Column mapping for the catalog (see :func:`piso.catalogs.parse_column_map`)."""
    telescope: str = "vla"
    """Telescope name or profile file."""
    band: str = "S"
    """Observing band of the telescope."""
    frequency: u.Quantity | None = None
    """Frequency for the beam (default: the band centre)."""
    beam: str | None = None
    """Beam model spec overriding the band's (e.g. ``gaussian:fwhm=14arcmin``)."""
    cutoff: float = 0.1
    """Power level at which the beam is cut (the paper: 10 %)."""
    time_budget: u.Quantity = 7.5 * u.h
    """Time on source available (the paper's T_ToO)."""
    reference_time: u.Quantity | None = None
    """Time that reaches the luminosity limit on axis at ``reference_distance``; overrides the
    luminosity limit. Default: from ``luminosity`` and the band's sensitivity (240 s on the VLA at S band)."""
    reference_distance: u.Quantity = 200 * u.Mpc
    """Distance at which ``reference_time`` reaches the limit."""
    luminosity: u.Quantity | None = None
    """Limiting spectral luminosity at 3 GHz (default: the paper's, 3.83e27 erg/s/Hz); with ``snr``
    and ``spectral_index`` it gives the reference time from the band's sensitivity."""
    snr: float = 4.0
    """Detection threshold (sigma) used with ``luminosity``."""
    spectral_index: float = -0.7
    """Afterglow spectral index alpha (S ∝ nu^alpha) scaling ``luminosity`` from 3 GHz to the band."""
    cap: u.Quantity | None = None
    """Longest time for one pointing (default: none beyond the budget)."""
    min_exposure: u.Quantity = 60 * u.s
    """Shortest scan."""
    weight: str = "mass"
    """Galaxy weight scheme (mass, lum_b, lum_k, sfr, uniform, or e.g. ``2*sfr+1*mass``)."""
    missing: str = "median"
    """What a galaxy without a value for the weight gets."""
    level: float = 0.9
    """Credible level of the region searched."""
    distance_range: tuple | None = None
    """Distance range (Mpc) of the galaxies; required for a 2D sky map."""
    objective: str = "rate"
    """Beam objective (see :mod:`piso.placement`)."""
    claim: str = "best"
    """Claim rule (see :mod:`piso.placement`)."""
    shift_radius: u.Quantity | None = None
    """Largest shift of a beam centre from its seed galaxy (default: the cut radius)."""
    extra: dict = field(default_factory=dict)
    """Anything else to record in the summary."""


@dataclass
class Inputs:
    """A prepared request: data read, galaxies weighted, models built."""

    request: PlanRequest
    localization: object
    catalog: object
    probabilities: object
    problem: Problem
    beam: object
    exposure: ExposureModel
    search: BeamSearch
    telescope: object
    prepare_s: float


def _beam(request, telescope):
    from .beams import parse_beam_spec

    band = telescope.band(request.band)
    freq = band.frequency if request.frequency is None else request.frequency
    if request.beam:
        return parse_beam_spec(request.beam, freq, request.cutoff)
    if request.frequency is None:
        return band.beam(cutoff=request.cutoff)
    return parse_beam_spec(band.beam_model, freq, request.cutoff)


def _exposure(request, telescope):
    """The time model: ``reference_time`` if given, else the luminosity limit through the band's
    sensitivity (radiometer equation; :meth:`ExposureModel.for_band`)."""
    kwargs = dict(cap=request.cap, minimum=request.min_exposure)
    if request.reference_time is not None:
        return ExposureModel(reference_time=request.reference_time,
                             reference_distance=request.reference_distance, **kwargs)
    from .exposure import PAPER_LUMINOSITY

    band = telescope.band(request.band)
    if band.rms_sqrt_time is None:
        raise PisoError(f"no sensitivity is known for {telescope.name} band {band.name} (no rms_sqrt_time "
                        "in its profile); give --ref-time and --ref-distance")
    lum = PAPER_LUMINOSITY if request.luminosity is None else request.luminosity
    return ExposureModel.for_band(band, lum, request.snr, request.spectral_index,
                                  reference_distance=request.reference_distance,
                                  frequency=request.frequency, **kwargs)


def _limit(inputs):
    """How the reference time was set, with the source tag of the sensitivity used."""
    from .exposure import PAPER_FREQUENCY, PAPER_LUMINOSITY, luminosity_at

    r = inputs.request
    if r.reference_time is not None:
        return {"reference_time_from": "given (--ref-time)"}
    band = inputs.telescope.band(r.band)
    lum = PAPER_LUMINOSITY if r.luminosity is None else r.luminosity
    freq = band.frequency if r.frequency is None else r.frequency
    rms = band.rms(inputs.exposure.reference_time)
    return {
        "reference_time_from": "luminosity limit and band sensitivity",
        "luminosity_erg_s_hz": float(lum.to_value(u.erg / u.s / u.Hz)),
        "luminosity_frequency_ghz": float(PAPER_FREQUENCY.to_value(u.GHz)),
        "spectral_index": float(r.spectral_index),
        "luminosity_at_band_erg_s_hz": float(luminosity_at(freq, lum, r.spectral_index).to_value(u.erg / u.s / u.Hz)),
        "snr": float(r.snr),
        "rms_sqrt_time_ujy_s05": float(band.rms_sqrt_time.to_value(u.uJy * u.s**0.5)),
        "rms_at_reference_time_ujy": float(rms.to_value(u.uJy)),
        "sensitivity_source": band.sources.get("rms_sqrt_time", "untagged"),
    }


def prepare(request: PlanRequest) -> Inputs:
    """Read and weight everything a plan needs (flowchart steps 1-5)."""
    from .catalogs import GalaxyCatalog
    from .localization import Localization
    from .telescopes import get_telescope
    from .weighting import galaxy_probabilities

    t0 = time.perf_counter()
    if not 0 < request.level < 1:
        raise PisoError(f"--level must be between 0 and 1, got {request.level}")
    budget = u.Quantity(request.time_budget).to_value(u.s)
    if not np.isfinite(budget) or budget <= 0:
        raise PisoError(f"--time must be positive, got {request.time_budget}")
    telescope = get_telescope(request.telescope)
    beam = _beam(request, telescope)
    exposure = _exposure(request, telescope)
    search = BeamSearch(beam, exposure, objective=request.objective, claim=request.claim,
                        shift_radius=request.shift_radius)
    localization = Localization.read(request.skymap)
    catalog = request.catalog
    if not isinstance(catalog, GalaxyCatalog):
        catalog = _read_galaxies(catalog, request, localization)
    probs = galaxy_probabilities(localization, catalog, scheme=request.weight, level=request.level,
                                 distance_range=request.distance_range, missing=request.missing)
    region = np.flatnonzero(probs.in_region & (probs.probability > 0))
    problem = Problem.from_arrays(catalog.ra_deg[region], catalog.dec_deg[region],
                                  probs.probability[region], catalog.distance_mpc[region], index=region)
    return Inputs(request, localization, catalog, probs, problem, beam, exposure, search, telescope,
                  time.perf_counter() - t0)


STORE_AREA_LEVEL = 0.99
"""Credible area read from a catalog store; the galaxies beyond it carry a negligible share
of the normalisation (the sky map's probability outside it is 1 %)."""


def _read_galaxies(catalog, request, localization):
    """A catalog file, or the part of a catalog store (e.g. ``glade+``) the sky map needs."""
    from .catalogs import read_catalog

    import os

    if isinstance(catalog, (str, os.PathLike)) and Path(catalog).is_file():  # no store import (pyarrow.parquet)
        return read_catalog(catalog, columns=request.columns)
    from .catalogs.store import is_store, open_store

    if is_store(catalog) or str(catalog).lower() in ("glade+", "gladeplus"):
        store = open_store(catalog)
        drange = request.distance_range
        if drange is None and localization.is_3d:
            _, r_lo, r_hi = localization.credible_intervals(min(0.999, max(request.level, 0.99)))
            drange = (float(r_lo.min()), float(r_hi.max()))
        return store.query(localization, level=max(STORE_AREA_LEVEL, request.level), distance_range=drange)
    return read_catalog(catalog, columns=request.columns)


def footprint_probability(localization, ra_deg, dec_deg, radius_arcmin):
    """2D probability of the sky map inside the union of the beams' cut-radius discs."""
    from ._healpix import disc_pixel_centres

    if len(ra_deg) == 0:
        return 0.0
    order = int(np.clip(np.ceil(np.log2(58.6 * 60 * 8 / max(radius_arcmin, 1e-3))), 6, 29))
    nside = 2**order
    _, ra, dec = disc_pixel_centres(nside, np.asarray(ra_deg), np.asarray(dec_deg), radius_arcmin / 60)
    return float(np.sum(localization.sky_density(ra, dec)) * (4 * np.pi / (12 * nside * nside)))


def _pointings(inputs, placed):
    cat, probs, problem = inputs.catalog, inputs.probabilities, inputs.problem
    out = []
    for k, b in enumerate(placed):
        rows = problem.index[b.members]
        ra, dec = b.radec
        galaxies = {
            "id": np.asarray(cat.id)[rows].astype(str),
            "ra_deg": cat.ra_deg[rows], "dec_deg": cat.dec_deg[rows],
            "distance_mpc": cat.distance_mpc[rows], "offset_arcmin": b.offset_arcmin,
            "beam_response": b.response, "probability": probs.probability[rows],
            "time_needed_s": b.time_needed_s,
        }
        out.append(Pointing(name=f"P{k + 1:03d}", ra_deg=ra, dec_deg=dec, exposure_s=b.exposure_s,
                            probability=float(galaxies["probability"].sum()),
                            beam_probability=float(np.sum(galaxies["probability"] * b.response)),
                            galaxies=galaxies))
    return out


def _settings(inputs):
    r = inputs.request
    q = lambda x, unit: None if x is None else float(u.Quantity(x).to_value(unit))  # noqa: E731
    return {
        "weight": r.weight, "missing_weight": r.missing, "level": r.level,
        "distance_range_mpc": None if r.distance_range is None else [q(x, u.Mpc) for x in r.distance_range],
        "beam": inputs.beam.name, "beam_cutoff": r.cutoff,
        "beam_cut_radius_arcmin": float(inputs.beam.cut_radius_arcmin),
        "beam_fwhm_arcmin": float(inputs.beam.fwhm.to_value(u.arcmin)),
        "frequency_ghz": float(inputs.beam.frequency.to_value(u.GHz)),
        "reference_time_s": q(inputs.exposure.reference_time, u.s),
        "reference_distance_mpc": q(inputs.exposure.reference_distance, u.Mpc),
        "limit": _limit(inputs),
        "cap_s": q(r.cap, u.s), "min_exposure_s": q(r.min_exposure, u.s),
        "objective": r.objective, "claim": r.claim,
        "shift_radius_arcmin": float(inputs.search.shift_arcmin),
    }


def run(inputs: Inputs, method="piso", *, problem=None, budget_s=None) -> Plan:
    """Make one plan (``piso``, ``ranked`` or ``ranked-slowest``) from prepared inputs.

    ``ranked`` is the paper's galaxy-ranked baseline: beams on galaxies in decreasing
    probability, each with its central galaxy's time ("integration time not optimized");
    ``ranked-slowest`` gives each beam the time of the slowest galaxy it can reach.

    ``problem`` (default: all galaxies of the region) and ``budget_s`` (default:
    the request's time) let :func:`observe` plan on the observable galaxies with
    the time left after slews.
    """
    if method not in METHODS:
        raise PisoError(f"--method must be one of {', '.join(METHODS)} (or both), got {method!r}")
    t0 = time.perf_counter()
    if budget_s is None:
        budget_s = float(u.Quantity(inputs.request.time_budget).to_value(u.s))
    select = {"piso": plan_piso, "ranked": lambda *a: plan_ranked(*a, exposure="central"),
              "ranked-slowest": lambda *a: plan_ranked(*a, exposure="slowest")}[method]
    sub = inputs.problem if problem is None else problem
    placed = select(sub, inputs.search, budget_s)
    if problem is not None:  # members index the sub-problem: map them to the region's rows
        lookup = np.searchsorted(inputs.problem.index, sub.index)
        for b in placed:
            b.members = lookup[b.members]
    wall = time.perf_counter() - t0
    from .export import event_name

    pointings = _pointings(inputs, placed)
    loc, probs, r = inputs.localization, inputs.probabilities, inputs.request
    mean, std = loc.distance_summary() if loc.is_3d else (np.nan * u.Mpc, np.nan * u.Mpc)
    summary = {
        "method": method,
        "time_budget_s": float(u.Quantity(inputs.request.time_budget).to_value(u.s)),
        "selection_budget_s": float(budget_s),
        "time_used_s": float(sum(p.exposure_s for p in pointings)),
        "probability": float(sum(p.probability for p in pointings)),
        "n_pointings": len(pointings),
        "n_galaxies": int(sum(p.n_galaxies for p in pointings)),
        "telescope": inputs.telescope.name,
        "band": r.band,
        "skymap": str(r.skymap),
        "event": event_name(r.skymap, loc.meta),
        "catalog": str(getattr(inputs.catalog, "source", "") or r.catalog),
        "catalog_name": getattr(inputs.catalog, "name", ""),
        "footprint_probability_2d": footprint_probability(
            loc, [p.ra_deg for p in pointings], [p.dec_deg for p in pointings],
            float(inputs.beam.cut_radius_arcmin)),
        "region": {
            "level": r.level,
            "n_galaxies": int(len(inputs.problem)),
            "probability": float(probs.region_probability),
            "area_deg2": float(loc.area(r.level).to_value(u.deg**2)),
            "volume_mpc3": float(loc.credible_volume(r.level).to_value(u.Mpc**3)) if loc.is_3d else None,
            "distance_mean_mpc": float(mean.to_value(u.Mpc)),
            "distance_std_mpc": float(std.to_value(u.Mpc)),
            "is_3d": bool(loc.is_3d),
        },
        "settings": _settings(inputs),
        "wall_time_s": {"prepare": inputs.prepare_s, "select": wall},
        "piso_version": __version__,
    }
    summary.update(r.extra)
    return Plan(pointings=pointings, summary=summary)


AUTO_SHARE = 0.95
"""``--start auto`` takes the earliest start within this share of the best."""
AUTO_STEP_S = 900.0
"""Step of the ``--start auto`` search over the next 24 h."""


def _galaxy_sky(inputs, now):
    """Per galaxy of the region: next rise after ``now`` and time up per day (s), the time it
    needs (s), whether it is inside the declination limits, its probability."""
    from .visibility import SIDEREAL_RATE, _cos_h0, _horizon, hour_angle

    tel, pr, cat = inputs.telescope, inputs.problem, inputs.catalog
    ra, dec = cat.ra_deg[pr.index], cat.dec_deg[pr.index]
    need = np.maximum(inputs.exposure.on_axis_time_s(pr.distance_mpc), inputs.exposure.minimum_s)
    ha0, dec_app = hour_angle(tel, ra, dec, now)
    c = _cos_h0(tel.location.lat.deg, dec_app, _horizon(tel, None))
    h0 = np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))
    inside = np.ones(ra.size, bool)
    for lim, op in ((getattr(tel, "dec_min", None), np.greater_equal), (getattr(tel, "dec_max", None), np.less_equal)):
        if lim is not None:
            inside &= op(dec, u.Quantity(lim, u.deg).to_value(u.deg))
    length = np.where(c <= -1, np.inf, np.where(c >= 1, 0.0, 2 * h0 / SIDEREAL_RATE))
    rise = ((-h0 - ha0) % 360.0) / SIDEREAL_RATE  # next rise after now
    return rise, length, need, inside, pr.prob


def observable_probability(inputs, offsets_s, now, *, per_galaxy=False, weighted=False, sky=None):
    """Probability of the region observable in a block starting ``offsets_s`` after ``now``.

    A galaxy counts when it is above the elevation limit (and inside the declination
    limits) for at least its own on-axis time (at least the shortest scan) within the
    block: its first window in the block, from the hour angle at ``now`` advanced at the
    sidereal rate. The Sun is not considered here (:func:`observe` removes what is too
    close to it). Vectorised over galaxies and starts. ``weighted``: each galaxy counts with
    the share of the block it is up (probability x time, what a block can spend on it).
    ``sky``: :func:`_galaxy_sky` at ``now``, when the caller has it.
    """
    from .visibility import SIDEREAL_DAY

    block = float(u.Quantity(inputs.request.time_budget).to_value(u.s))
    rise, length, need, inside, prob = _galaxy_sky(inputs, now) if sky is None else sky
    offsets = np.atleast_1d(np.asarray(offsets_s, float))
    if per_galaxy:  # the longest stretch each galaxy is up in the block starting at offsets[0]
        a = offsets[0]
        best = np.zeros(rise.size)
        for k in (-1, 0, 1):
            r = rise + k * SIDEREAL_DAY
            best = np.maximum(best, np.minimum(a + block, r + length) - np.maximum(a, r))
        return np.where(np.isinf(length), block, np.where(inside, best, 0.0)), need
    out = np.empty(offsets.size)
    prob = np.where(inside, prob, 0.0)
    for i in range(0, offsets.size, 16):
        a = offsets[i:i + 16, None]
        best = np.zeros((a.shape[0], rise.size))
        for k in (-1, 0, 1):
            r = rise + k * SIDEREAL_DAY
            best = np.maximum(best, np.minimum(a + block, r + length) - np.maximum(a, r))
        best = np.where(np.isinf(length), block, best)
        ok = best >= need
        out[i:i + 16] = (ok * np.minimum(best, block) / block if weighted else ok) @ prob
    return out


def region_up_s(inputs, offset_s, now, mask=None, sky=None):
    """``(first, last)``: seconds from the start of the block at ``offset_s`` after ``now``
    at which the first galaxy of the region observable in it (up for its own time, inside
    the declination limits) is up, and the last one sets (or the block ends); ``(nan, nan)``
    when none is observable. ``mask``: only these galaxies of ``inputs.problem``; ``sky``:
    :func:`_galaxy_sky` at ``now``, when the caller has it."""
    from .visibility import SIDEREAL_DAY

    block = float(u.Quantity(inputs.request.time_budget).to_value(u.s))
    rise, length, need, inside, prob = _galaxy_sky(inputs, now) if sky is None else sky
    a = float(offset_s)
    first, last = np.full(rise.size, np.inf), np.full(rise.size, -np.inf)
    ok = np.zeros(rise.size, bool)
    for k in (-1, 0, 1):
        r = rise + k * SIDEREAL_DAY
        lo, hi = np.maximum(a, r), np.minimum(a + block, r + length)
        win = (hi - lo >= need) & (hi > lo)
        first = np.where(win, np.minimum(first, lo - a), first)
        last = np.where(win, np.maximum(last, hi - a), last)
        ok |= win
    always = np.isinf(length) & (block >= need)
    first, last = np.where(always, 0.0, first), np.where(always, block, last)
    ok = (ok | always) & inside & (prob > 0)
    if mask is not None:
        ok &= np.asarray(mask, bool)
    if not ok.any():
        return float("nan"), float("nan")
    return float(first[ok].min()), float(last[ok].max())


LEAD_SHARE = 0.1
"""``--start auto`` does not start a block long before galaxies holding this share of the
probability observable in it are up (it would only wait)."""


def start_lead_s(inputs, offsets_s, now, share=LEAD_SHARE):
    """Seconds from each block start until galaxies with ``share`` of the probability observable
    in that block are up (0: already up at the start; inf: nothing observable).

    What a block starting there would spend waiting before its first target, at least.
    """
    from .visibility import SIDEREAL_DAY

    block = float(u.Quantity(inputs.request.time_budget).to_value(u.s))
    rise, length, need, inside, prob = _galaxy_sky(inputs, now)
    offsets = np.atleast_1d(np.asarray(offsets_s, float))
    out = np.full(offsets.size, np.inf)
    for i, a in enumerate(offsets):
        best = np.zeros(rise.size)
        first = np.full(rise.size, np.inf)  # first time up in the block, from its start
        for k in (-1, 0, 1):
            r = rise + k * SIDEREAL_DAY
            best = np.maximum(best, np.minimum(a + block, r + length) - np.maximum(a, r))
            up_now = (r <= a) & (a < r + length)
            first = np.where(up_now, 0.0, np.where((r > a) & (r < a + block), np.minimum(first, r - a), first))
        first = np.where(np.isinf(length), 0.0, first)
        best = np.where(np.isinf(length), block, best)
        ok = inside & (best >= need) & (prob > 0)
        if not ok.any():
            continue
        t, w = first[ok], prob[ok]
        order = np.argsort(t, kind="stable")
        cum = np.cumsum(w[order])
        out[i] = float(t[order][np.searchsorted(cum, share * cum[-1] * (1 - 1e-12))])
    return out


def resolve_start(text, inputs, *, now=None):
    """The block's start time from ``now``, ``auto`` or an ISO/astropy time string.

    ``auto``: of the starts in the next 24 h (steps of 15 min) from which the probability
    observable in the block, each galaxy weighted by the share of the block it is up
    (:func:`observable_probability` with ``weighted``), is at least ``AUTO_SHARE`` (95 %)
    of the most any start gives, the earliest that does not wait: galaxies with
    ``LEAD_SHARE`` (10 %) of the probability observable in its block are up at its start
    or within one step (:func:`start_lead_s`; else the start of least wait), then moved to
    the minute they rise. An afterglow fades (a start a day later for 2 % more is not worth
    it), but a block that starts before its region rises only waits. A warning if nothing
    can be observed in the next day. ``now``: the time to look from (default the clock).
    """
    from astropy.time import Time, TimeDelta

    if text is None or str(text).lower() in ("now", "auto"):
        now = Time.now() if now is None else Time(now)
        if text is None or str(text).lower() == "now":
            return now, "now"
        offsets = np.arange(0.0, 86400.0, AUTO_STEP_S)
        p = observable_probability(inputs, offsets, now, weighted=True)
        if p.max() <= 0:
            import warnings

            from .errors import PisoWarning

            warnings.warn("the region is never observable in the next 24 h (no galaxy is up for its time); "
                          "the block starts now",
                          PisoWarning, stacklevel=2)
            return now, "now (the region is never observable in the next 24 h)"
        near = np.flatnonzero(p >= AUTO_SHARE * p.max())  # starts near the best, earliest first
        lead = start_lead_s(inputs, offsets[near], now)
        ok = np.flatnonzero(lead <= AUTO_STEP_S)
        pick = int(ok[0]) if ok.size else int(np.argmin(lead))
        best, wait = int(near[pick]), float(lead[pick])
        offset = float(offsets[best])
        if 60.0 <= wait < np.inf:  # start when the region rises, if that keeps the block near the best
            later = offset + 60.0 * np.floor(wait / 60.0)
            if observable_probability(inputs, [later], now, weighted=True)[0] >= AUTO_SHARE * p.max():
                offset = later
        p_at = float(observable_probability(inputs, [offset], now, weighted=True)[0])
        if offset == 0:
            return now, (f"now: probability x share of the block up {p[0]:.4f} "
                         f"(at most {p.max():.4f} from any start in the next 24 h)")
        start = now + TimeDelta(offset, format="sec")
        why = "" if best == near[0] else f"; the earliest start near the best, +{offsets[near[0]] / 3600:.2f} h, " \
            f"would wait {float(start_lead_s(inputs, [offsets[near[0]]], now)[0]) / 60:.0f} min for the region to rise"
        return start, (f"auto: probability x share of the block up {p_at:.4f} from then, "
                       f"{p[0]:.4f} from now, at most {p.max():.4f}{why}")
    try:
        return Time(str(text), scale="utc"), "given"
    except ValueError:
        raise PisoError(f"--start: cannot read {text!r} as a time (e.g. 2026-12-14T03:00 UTC, now, auto)") from None


REPLAN_MIN_GAIN = 0.005
"""A re-plan round that gains less than this share of probability over the best before it ..."""
REPLAN_MIN_STEP = 0.02
"""... and whose next budget moves by less than this share of the block ends the rounds; a block
that fitted re-plans only when it left more than this share of the block free."""


def _measured(allow, s, n_pointings):
    """The allowances a schedule's summary ``s`` shows: what its block spent besides exposure and
    waits, beyond the once-per-block allowance, spread over its pointings in the proportion of
    ``allow`` (per pointing, per second of exposure)."""
    from .deadlines import Allowances

    exposure = float(s.get("total_exposure_s", 0.0))
    spent = float(s.get("block_used_s", 0.0)) - exposure - float(s.get("idle_s", 0.0)) - allow.fixed_s
    if not s.get("slew_in_budget", True):
        spent -= float(s.get("total_slew_s", 0.0))
    est = n_pointings * allow.per_pointing_s + exposure * allow.share
    if n_pointings == 0 or spent <= 0:
        return allow
    if est <= 0:
        return Allowances(spent / n_pointings, 0.0, allow.fixed_s, allow.exposure_s, n_pointings, allow.detail)
    f = spent / est
    return Allowances(allow.per_pointing_s * f, allow.share * f, allow.fixed_s, allow.exposure_s, n_pointings,
                      allow.detail)


def observe(inputs: Inputs, method, settings, *, iterations=4, spare_time="deepen", efficiency=0.0,
            pointing_overhead=0.0) -> Plan:
    """Plan and schedule one block: only observable galaxies, overheads inside the budget.

    Galaxies that cannot be observed at all in the block (declination limit, never
    above the elevation limit, Sun) are removed first. The overheads the block will spend
    besides exposure (slews, calibrator visits, set-up) are estimated on a provisional plan
    (:func:`piso.deadlines.estimate_allowances`); the selection books them in its deadline book
    and gets the exposure the block holds with them as its budget. The plan is then
    scheduled (:func:`piso.schedule.schedule_plan`: order, calibrators, timing, and a
    cut of whole pointings by value when the block overruns). A block that had to be cut is
    kept (the cut by value chose among a few pointings more than fit; a smaller selection did
    worse on the end-to-end cases). Only a block that fitted but left more than
    ``REPLAN_MIN_STEP`` of the block free while the selection had spent its whole budget is
    selected again, with a larger budget (x1.5, at most half-way to the block) and the
    allowances that schedule measured (:func:`_measured`); at most ``iterations`` rounds
    while that covers more probability, and not after a round that gained less than
    ``REPLAN_MIN_GAIN`` when the next budget would move by less than ``REPLAN_MIN_STEP`` of
    the block. Every round is reported in ``summary["replan_iterations"]`` (with its
    allowances and the overhead per pointing it measured), the last with why the rounds
    stopped (``stop``), and the first estimate in ``summary["selection_allowances"]``. Time
    the block still has spare then goes
    to the pointings worth most as longer exposures (``spare_time="deepen"``, see
    :mod:`piso.observing.fill`; ``"none"``: kept free), reported in ``summary["spare_time"]``,
    after the efficiency rule when ``efficiency`` > 0 (:func:`piso.observing.fill.scan_efficiency`).

    ``pointing_overhead`` (s): what a pointing costs the block besides its exposure, in the
    PISO objective (:attr:`piso.placement.BeamSearch.overhead_s`; the ranked methods do not
    score beams); default 0: the paper's P/T; None: the selection's slew allowance
    (:func:`selection_overhead_s`), what :func:`observe_auto` uses.
    """
    import dataclasses

    from astropy.time import TimeDelta

    from .deadlines import estimate_allowances
    from .observing.timeline import BUDGET, SETS
    from .schedule import schedule_plan
    from .visibility import observable_mask

    block = float(u.Quantity(inputs.request.time_budget).to_value(u.s))
    pr, cat = inputs.problem, inputs.catalog
    ra, dec = cat.ra_deg[pr.index], cat.dec_deg[pr.index]
    ok = observable_mask(inputs.telescope, ra, dec, settings.start, settings.start + TimeDelta(block, format="sec"),
                         min_duration=inputs.exposure.minimum_s)
    # a galaxy up for less than its own on-axis time in the block cannot be reached there
    sky = _galaxy_sky(inputs, settings.start)
    window, need = observable_probability(inputs, [0.0], settings.start, per_galaxy=True, sky=sky)
    ok &= window >= need
    windows = block_windows(inputs.telescope, settings, sky, block)[ok]
    allow = estimate_allowances(inputs.telescope, settings, pr.vec[ok], pr.prob[ok], need[ok], windows,
                                float(inputs.beam.cut_radius_arcmin), band=inputs.request.band,
                                cap_s=inputs.search.cap)
    sub = Problem(index=pr.index[ok], vec=pr.vec[ok], prob=pr.prob[ok], distance_mpc=pr.distance_mpc[ok],
                  window_s=window[ok], windows=windows.with_allowances(allow))
    unobservable = {"n_galaxies": int(np.count_nonzero(~ok)), "probability": float(pr.prob[~ok].sum())}
    o = selection_overhead_s(inputs.telescope, settings) if pointing_overhead is None else float(pointing_overhead)
    if method == "piso" and o != inputs.search.overhead_s:  # a search of its own (the bounds cached on a problem are per search)
        inputs = dataclasses.replace(inputs, search=dataclasses.replace(inputs.search, overhead_s=o))
    tmin = inputs.exposure.minimum_s
    best, budget, rounds = None, float(np.floor(min(block, max(allow.exposure_s, tmin)))), []
    tried_strict = False  # a round with the measured allowances after pointings set before their turn
    for _ in range(max(1, iterations)):
        plan = run(inputs, method, problem=sub, budget_s=budget)
        sched = schedule_plan(plan, inputs.telescope, settings, budget_s=block,
                              keep_order=method.startswith("ranked"))
        s = sched.summary
        n_cut = int(s.get("left_out", {}).get(BUDGET, 0))
        used_budget = float(plan.summary.get("time_used_s", 0.0)) >= budget - tmin
        free = s.get("idle_s", 0.0) + (block - s.get("block_used_s", block))
        a = sub.windows
        measured = _measured(allow, s, s["n_pointings"])
        rounds.append({"selection_budget_s": float(budget), "n_selected": len(plan.pointings),
                       "n_pointings": s["n_pointings"], "probability": s["probability"],
                       "n_cut": len(s.get("left_out_pointings", [])), "n_cut_budget": n_cut,
                       "exposure_s": float(s.get("total_exposure_s", 0.0)), "idle_s": float(s.get("idle_s", 0.0)),
                       "free_s": float(free), "allowance_per_pointing_s": float(a.overhead_s),
                       "allowance_share": float(a.overhead_share), "allowance_fixed_s": float(a.fixed_s),
                       "measured_per_pointing_s": float(measured.per_pointing_s),
                       "measured_share": float(measured.share)})
        if best is not None and s["probability"] <= best.summary["probability"]:
            rounds[-1]["stop"] = "no better than the best round"
            break  # this round did no better: the best stands
        gain = s["probability"] / best.summary["probability"] - 1.0 if best is not None and \
            best.summary["probability"] > 0 else np.inf
        best = sched
        p_of = {p.name: p.probability for p in plan.pointings}
        lost = sum(p_of.get(x["name"], 0.0) for x in s.get("left_out_pointings", []) if x.get("reason") == SETS)
        rounds[-1]["probability_set_before_observed"] = float(lost)
        stricter = measured.per_pointing_s > a.overhead_s * (1 + 1e-9) or measured.share > a.overhead_share * (1 + 1e-9) \
            or s.get("idle_s", 0.0) > 0
        # (not when the block is full and was cut by value: a smaller selection did worse there)
        waited = s.get("idle_s", 0.0) > REPLAN_MIN_STEP * block
        strict = lost > REPLAN_MIN_GAIN * s["probability"] and stricter and not tried_strict and (waited or not n_cut)
        if strict:
            # pointings worth something set before their turn: the book's allowances were below
            # what the schedule spent; the measured ones, and the block minus what this schedule
            # spent besides exposure (slews, waits, calibrators, set-up) as the budget, but never
            # less than it spent on targets
            overhead = (s["total_slew_s"] * settings.slew_in_budget + s.get("idle_s", 0.0)
                        + s.get("total_calibrator_s", 0.0) + s.get("setup_s", 0.0))
            new_budget = min(budget, float(np.floor(max(block - overhead, s.get("total_exposure_s", 0.0)))))
            tried_strict = True
        elif n_cut:  # the cut by value chose what the block holds (a smaller selection did worse)
            rounds[-1]["stop"] = "cut by value to the block"
            break
        elif free > REPLAN_MIN_STEP * block and used_budget and block - budget >= 2 * tmin:
            # everything fitted, the selection spent its budget and the block has time free: the
            # time goes back to the selection (a larger one, at most half-way to the block)
            new_budget = float(np.floor(min(1.5 * budget, 0.5 * (budget + block))))
        else:
            rounds[-1]["stop"] = "everything fitted" + ("" if free > REPLAN_MIN_STEP * block else
                                                        ", little time free")
            break
        if (abs(new_budget - budget) < tmin and not strict) or new_budget < tmin:
            rounds[-1]["stop"] = "the next budget is the same"
            break
        if gain < REPLAN_MIN_GAIN and abs(new_budget - budget) < REPLAN_MIN_STEP * block and not strict:
            # converged: this round gained little and the next would move the budget little
            rounds[-1]["stop"] = "converged"
            break
        budget = new_budget
        sub.windows = sub.windows.with_allowances(measured)  # the allowances the schedule measured
    else:
        rounds[-1]["stop"] = "most rounds"
    s = best.summary
    s["unobservable_galaxies"] = unobservable
    s["replan_iterations"] = rounds
    s["selection_allowances"] = {"per_pointing_s": allow.per_pointing_s, "share": allow.share,
                                 "fixed_s": allow.fixed_s, "exposure_s": allow.exposure_s,
                                 "n_pointings": allow.n_pointings, **(allow.detail or {})}
    s["region_probability_up"] = float(pr.prob[ok].sum())
    s["footprint_probability_2d"] = footprint_probability(
        inputs.localization, [p.ra_deg for p in best.pointings], [p.dec_deg for p in best.pointings],
        float(inputs.beam.cut_radius_arcmin))
    from .observing.fill import use_spare_time  # the spare-time step (helper M's hook)
    best = use_spare_time(best, inputs.telescope, settings, budget_s=block, keep_order=method.startswith("ranked"),
                          mode=spare_time, efficiency=efficiency)
    return best.recount()


OVERHEAD_MOVE_DEG = 0.5
"""Move (deg, on each axis) whose slew time is what a pointing costs besides its exposure in
PISO's objective: the nearest-neighbour order moves between close pointings (VLA S, 7.5 h:
8.3 s of slew per pointing measured on MS190227n; this move takes 7.65 s with settle)."""


def selection_overhead_s(telescope, settings):
    """Seconds a pointing costs a block besides its exposure, as the selection counts it: the
    slew (with settle) of :data:`OVERHEAD_MOVE_DEG` on each axis when slews count in the block
    (``settings.slew_in_budget``), else 0."""
    if not getattr(settings, "slew_in_budget", True):
        return 0.0
    return float(telescope.slew_model().move_time(OVERHEAD_MOVE_DEG, OVERHEAD_MOVE_DEG))


START_WAIT_S = 300.0
"""A block piso started (``--start auto``) that opens with a longer wait starts that much later."""


def opening_wait_s(plan):
    """Seconds a scheduled block waits before its first target scan (for its region or its
    phase calibrator to rise)."""
    wait = 0.0
    for s in plan.scans:
        if s.kind == "target":
            return wait
        wait += float(s.wait_s)
    return 0.0


def observe_auto(inputs, method, settings, *, efficiency=None, end_early=True, **kwargs):
    """:func:`observe` for a start piso chose (``--start auto``), moved past an opening wait.

    The observable-probability grid of :func:`resolve_start` sees the galaxies, not the phase
    calibrators nor the set-up and flux scans; when the block it gives still waits at least
    ``START_WAIT_S`` before its first target, the block starts that much later (whole minutes)
    and the later block is kept if it covers at least 99 % of the probability with more time
    on source or calibrators. The selection counts each pointing's slew allowance in its
    objective (``pointing_overhead`` of :func:`observe`, default here None: the allowance).
    The efficiency rule is on (``efficiency``, default
    :data:`piso.observing.fill.SCAN_EFFICIENCY`; 0: off), then by selection when the block
    is still short of it (:func:`_reselect_longer`). With ``end_early``, a block whose
    region has set before its end ends then (:func:`end_block_early`): the rest is given back
    to the observatory, in ``summary["block_end"]``. Returns ``(plan, settings)`` (the settings
    of the block kept); ``summary["auto_start_moved_s"]`` says by how much it moved.
    """
    import dataclasses

    from astropy.time import TimeDelta

    from .observing.fill import SCAN_EFFICIENCY

    kwargs["efficiency"] = SCAN_EFFICIENCY if efficiency is None else float(efficiency)
    kwargs.setdefault("pointing_overhead", None)  # the selection counts each pointing's slew allowance
    plan = observe(inputs, method, settings, **kwargs)
    plan.summary["auto_start_moved_s"] = 0.0
    wait = 60.0 * np.floor(opening_wait_s(plan) / 60.0)
    kept = (plan, settings)
    if wait >= START_WAIT_S:
        later = dataclasses.replace(settings, start=settings.start + TimeDelta(wait, format="sec"))
        plan2 = observe(inputs, method, later, **kwargs)

        def use(p):
            s = p.summary
            return s.get("total_exposure_s", 0.0) + s.get("total_calibrator_s", 0.0) + s.get("setup_s", 0.0)

        if plan2.probability >= 0.99 * plan.probability and use(plan2) > use(plan):
            plan2.summary["auto_start_moved_s"] = float(wait)
            kept = (plan2, later)
    if end_early:
        end_block_early(kept[0], inputs, kept[1].start)
    if kwargs["efficiency"] > 0 and method == "piso":
        kept = _reselect_longer(inputs, method, kept, kwargs, end_early)
    return kept


def block_use(summary):
    """Share of a scheduled block (``budget_s``, as it ended) on source or calibrators (with set-up)."""
    s = summary
    block = float(s.get("budget_s", 0.0))
    on = float(s.get("total_exposure_s", 0.0)) + float(s.get("total_calibrator_s", 0.0)) + float(s.get("setup_s", 0.0))
    return on / block if block > 0 else 0.0


RESELECT_FACTORS = (1.5, 2.0)
"""Shortest exposures (x the request's) with which :func:`_reselect_longer` selects again, in turn."""


def _reselect_longer(inputs, method, kept, kwargs, end_early):
    """The efficiency rule by selection: a slew-bound block short of ``efficiency`` on source or
    calibrators is planned again with a longer shortest exposure (the
    beams then claim what that time reaches, rather than keeping the galaxies of a shorter
    pointing made longer), with the shortest exposures of :data:`RESELECT_FACTORS` in turn
    until the share is reached. A new block is kept if it
    reaches the share, or is no worse in share and probability, and keeps at least
    ``1 - EFFICIENCY_MAX_LOSS`` of the probability of the first block before any efficiency rule;
    ``summary["scan_efficiency"]["reselected"]`` reports each try."""
    import dataclasses

    from .observing.fill import EFFICIENCY_MAX_LOSS

    e = float(kwargs["efficiency"])
    plan, settings = kept
    s = plan.summary
    p_ref = float(s.get("scan_efficiency", {}).get("probability_before", plan.probability))
    tries, first = [], plan
    tmin = float(inputs.exposure.minimum_s)
    for factor in RESELECT_FACTORS:
        use = block_use(plan.summary)
        block = float(plan.summary.get("budget_s", 0.0))
        if use >= e or not plan.scans or float(plan.summary.get("total_slew_s", 0.0)) <= (1.0 - e) * block:
            break  # the share is reached, or the slews are not what keeps the block from it
        floor = float(np.ceil(factor * tmin))
        req = dataclasses.replace(inputs.request, min_exposure=floor * u.s)
        exposure = dataclasses.replace(inputs.exposure, minimum=floor * u.s)
        longer = dataclasses.replace(inputs, request=req, exposure=exposure,
                                     search=dataclasses.replace(inputs.search, exposure=exposure))
        got = observe(longer, method, settings, **kwargs)
        got.summary["auto_start_moved_s"] = plan.summary.get("auto_start_moved_s", 0.0)
        if end_early:
            end_block_early(got, inputs, settings.start)
        u2, p2 = block_use(got.summary), float(got.probability)
        ok = p2 >= (1.0 - EFFICIENCY_MAX_LOSS) * p_ref - 1e-12 and (
            (u2 >= e and u2 > use) or (u2 >= use and p2 >= plan.probability))
        tries.append({"min_exposure_s": floor, "probability": p2, "block_use": u2, "kept": bool(ok)})
        if ok:
            plan = got
        if p2 < (1.0 - EFFICIENCY_MAX_LOSS) * p_ref:
            break  # a longer shortest exposure only costs more
    if not tries:
        return kept
    best = plan
    info = best.summary.setdefault("scan_efficiency", {})
    info["reselected"] = tries
    info["probability_first"] = p_ref  # the first block's, before any efficiency rule
    info["block_use_first"] = block_use(first.summary)
    kept_try = [t for t in tries if t["kept"]]
    if kept_try:
        t = kept_try[-1]
        info["note"] = (f"selected again with pointings of >= {t['min_exposure_s']:.0f} s: block use "
                        f"{block_use(first.summary):.1%} -> {t['block_use']:.1%}, probability {p_ref:.4f} -> "
                        f"{t['probability']:.4f} ({(t['probability'] - p_ref) / p_ref:+.1%}) against the block "
                        "without the efficiency rule" if p_ref > 0 else "selected again with longer pointings")
    else:
        t = tries[0]
        info["reselect_note"] = (f"a selection with pointings of >= {t['min_exposure_s']:.0f} s would use "
                                 f"{t['block_use']:.1%} of the block at probability {t['probability']:.4f} "
                                 f"(before the efficiency rule {p_ref:.4f}): not kept")
    return best, settings


END_EARLY_S = 300.0
"""A block ends early (:func:`end_block_early`) only when that gives back at least this much."""


def end_block_early(plan, inputs, start):
    """End a block when nothing more can be observed in it.

    After the block's last scan, what could still be observed is a galaxy of the region not
    yet covered that is up for its own time (:func:`region_up_s`) or more time on a pointing
    of the block whose centre is still up; the latter only when the spare-time step did not
    deepen (``summary["spare_time"]["mode"]`` not ``deepen``: it gave the block's pointings
    what the block could take). When the later of those ends (and of the last scan)
    is at least ``END_EARLY_S`` before the block's end, the block ends then: the summary's
    ``budget_s`` becomes that length (so the block-use figure is over the block the scans
    show), ``block_end_utc`` its end, and ``summary["block_end"]`` gives ``requested_s``,
    ``block_s``, ``returned_s`` (given back to the observatory), ``region_up_s`` (first rise
    to last set of the region in the block), ``region_up_longest_s`` (the most from any start
    of the next 24 h, 15 min steps) and a ``note``. In place; returns the plan.
    """
    from astropy.time import Time, TimeDelta

    s = plan.summary
    block = float(s.get("budget_s", 0.0))
    used = float(s.get("block_used_s", 0.0))
    if not plan.scans or block - used < END_EARLY_S:
        return plan
    sky = _galaxy_sky(inputs, start)  # one sky for every block start looked at below
    first, last = region_up_s(inputs, 0.0, start, sky=sky)
    if not np.isfinite(last):
        return plan
    claimed = np.concatenate([np.asarray(p.galaxies["id"]).astype(str) for p in plan.pointings] or [[]])
    ids = np.asarray(inputs.catalog.id)[inputs.problem.index].astype(str)
    _, last_free = region_up_s(inputs, 0.0, start, mask=~np.isin(ids, claimed), sky=sky)
    # after the spare-time step deepened what it could, more time on the block's pointings is not
    # in the plan: the block then ends at its last scan unless an uncovered galaxy is still up
    deepened = s.get("spare_time", {}).get("mode") == "deepen"
    sets = [] if deepened else [
        min(block, (Time(p.extra["set_utc"], format="isot", scale="utc") - start).to_value(u.s))
        if p.extra.get("set_utc") else block for p in plan.pointings]
    end = float(np.ceil(max([used] + sets + ([last_free] if np.isfinite(last_free) else []))))
    if block - end < END_EARLY_S:
        return plan
    # the longest the region stays up in a block starting any 15 min of the next 24 h
    spans = [b - a for a, b in (region_up_s(inputs, o, start, sky=sky) for o in np.arange(0.0, 86400.0, AUTO_STEP_S))]
    longest = float(np.nanmax(spans)) if np.any(np.isfinite(spans)) else last - first
    why = ("the region has set" if end >= last - 1.0 else
           "every galaxy of the region still up is covered, and the spare-time step could not deepen the "
           "pointings still up" if deepened else
           "every galaxy of the region still up is covered and the block's pointings have set")
    s["block_end"] = {
        "requested_s": block, "block_s": end, "returned_s": block - end, "region_up_s": last - first,
        "region_sets_s": last, "region_up_longest_s": longest,
        "note": (f"the region is up only {(last - first) / 3600:.2f} h of the {block / 3600:.2f} h block (at most "
                 f"{longest / 3600:.2f} h from any start in the next 24 h); nothing more can be observed after "
                 f"{end / 3600:.2f} h ({why}): the block ends then, {(block - end) / 3600:.2f} h given back to "
                 "the observatory"),
    }
    s["budget_s"] = end
    s["block_end_utc"] = (start + TimeDelta(end, format="sec")).utc.isot
    return plan


def make_plans(request: PlanRequest, methods=("piso",)):
    """Plans for each method from one request, sharing the prepared inputs."""
    inputs = prepare(request)
    return {m: run(inputs, m) for m in methods}
