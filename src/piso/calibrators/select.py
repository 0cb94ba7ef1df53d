"""Which calibrators a block uses: settings, per-telescope defaults, and the choice.

Phase (gain) calibrators
------------------------
* **VLA**: the NRAO VLA Calibrator List. A source is acceptable in a band and array
  configuration if its quality code there is in :attr:`CalibratorSettings.codes`
  (default ``P`` or ``S``: < 3 % and 3-10 % amplitude closure errors, NRAO's "good for
  phase and amplitude") and its flux density is at least ``min_flux_jy``.
  The list predates WIDAR and has **no S-band (2-4 GHz) or Ka-band column**. S band lies
  between the L (20 cm) and C (6 cm) columns: a source is acceptable at S if it is good
  in the configuration in **either** of them (a source confused or resolved at 20 cm, code
  X there, may be the best calibrator at 3 GHz: the S-band beam is half the L-band one and
  the array resolves less than at C), and its S-band flux is the log-log interpolation of
  the L and C values at the band centre. Among calibrators equally close and equally
  useful, one good in both columns is preferred. Ka uses K and Q the same way; Ku is the
  U (2 cm) column. The quality is read in the configuration given (``config``); without
  one, in the compact configurations C and D (those of the default cycle times), and the
  plan's summary says in which configurations the calibrators chosen are good
  (:func:`configurations_holding`).
* **MeerKAT**: the SARAO astrokat catalogues (``gaincal``/``bpcal`` tags) of the band
  (UHF list for UHF; the L list for L and for S band, for which no list exists). There
  are no quality codes (SARAO: "all usable on core, most on all baselines"); the flux is
  the catalogue's katpoint model, else the ICRF3/RFC value; a source of unknown flux is
  kept (the list is curated).
* **ATCA**: the ATCA calibrator list (positions only); the flux is that of the ICRF3/RFC
  counterpart within 3 arcsec (S/X values interpolated), and a source without one is not
  used.
* **uGMRT**: no list of its own is bundled: phase calibrators come from the fallback below
  (flux at the band from the RFC values); flux calibrators 3C286, 3C48, 3C147 (PB2017).
* **Fallback** (``fallback="icrf3"``): where the list has no acceptable source within
  ``max_separation_deg`` of a target, ICRF3 sources with an RFC flux above the limit
  (compact on VLBI scales, hence usually good on connected arrays; *not verified per
  configuration*, code ``V``).

Flux / bandpass calibrators: the VLA's 3C286, 3C147, 3C48, 3C138 (that preference:
3C286 is the PB2017 anchor and does not vary; the others do); MeerKAT and ATCA's
PKS 1934-638 and PKS 0408-65. One that is up for its whole scan at the start of the
block is observed first, else one up at the end is observed last.

Defaults (:data:`DEFAULTS`) carry source tags: ``[V..]`` verified in
``shared/reference/telescopes/FACTS.md``, ``[R]`` recalled observing practice (VLA
Guide to Observing, ATCA Users Guide, SARAO practice; not re-checked), ``[E]`` estimate.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..errors import PisoError
from ..slew import great_circle_deg
from .flux import standard_flux
from .readers import VLA_BAND_GHZ, _cached, vlbi_flux

__all__ = ["CalibratorSettings", "DEFAULTS", "VLA_BAND_COLUMNS", "PhaseCandidates", "resolve_settings",
           "phase_candidates", "flux_candidates", "find_calibrator", "assign_phase_calibrators",
           "acceptable", "configurations_holding", "calibration_overhead", "calibration_summary"]

#: VLA list columns (band letters) used for each VLA receiver band.
VLA_BAND_COLUMNS = {"P": ("P",), "4": ("P",), "L": ("L",), "S": ("L", "C"), "C": ("C",), "X": ("X",),
                    "KU": ("U",), "U": ("U",), "K": ("K",), "KA": ("K", "Q"), "Q": ("Q",)}

_R_VLA = ("[R] NRAO VLA Observing Guide, gain calibration: at L/S in C/D 'a couple of times per hour', "
          "more often at higher frequency and in A/B (every ~15 min from K band up in C/D)")
_R_ATCA = "[R] ATCA Users Guide (calibration strategy)"
_R_MKAT = "[R] SARAO/astrokat observing practice"


def _by_config(a, b, c, d):
    """A value per VLA configuration (A, B, C, D): the shorter cycles of the extended ones."""
    return {"A": float(a), "B": float(b), "C": float(c), "D": float(d)}


# telescope -> band (upper) -> values; "*" is the telescope default. A dict value is one per
# VLA configuration (taken for CalibratorSettings.config; C/D without one, see resolve_settings).
DEFAULTS = {
    "vla": {
        "*": dict(cycle_s=(_by_config(900, 1200, 1800, 1800), _R_VLA),
                  phase_scan_s=(60.0, "[R] VLA guide: ~1 min on a bright (> 0.5 Jy) phase calibrator at L-X"),
                  flux_scan_s=(420.0, "[E] 7 min on 3C286-class source: flux and bandpass"),
                  setup_s=(60.0, "[R] VLA SBs open with a ~1 min setup scan (attenuators/requantizers)"),
                  min_flux_jy=(0.2, "[E] >0.2 Jy: SNR > 100 per baseline in 1 min at L-X"),
                  max_separation_deg=(15.0, "[E] farthest phase calibrator used at all"),
                  preferred_separation_deg=(10.0, "[R] usual practice at L/S: within ~10 deg"),
                  merge_slack_deg=(2.0, "[E]")),
        "P": dict(cycle_s=(_by_config(1200, 1800, 1800, 1800), _R_VLA), min_flux_jy=(1.0, "[E] confusion at 90 cm"),
                  phase_scan_s=(90.0, "[E]")),
        "L": dict(cycle_s=(_by_config(900, 1200, 1800, 1800), _R_VLA)),
        "S": dict(cycle_s=(_by_config(900, 1200, 1800, 1800), _R_VLA)),
        "C": dict(cycle_s=(_by_config(600, 900, 1200, 1200), _R_VLA), max_separation_deg=(10.0, "[E]"),
                  preferred_separation_deg=(8.0, "[E]")),
        "X": dict(cycle_s=(_by_config(600, 900, 1200, 1200), _R_VLA), max_separation_deg=(10.0, "[E]"),
                  preferred_separation_deg=(8.0, "[E]"), flux_scan_s=(300.0, "[E]")),
        "KU": dict(cycle_s=(_by_config(480, 600, 900, 900), _R_VLA), flux_scan_s=(300.0, "[E]"),
                   min_flux_jy=(0.3, "[E]"), max_separation_deg=(8.0, "[E]"), preferred_separation_deg=(6.0, "[E]")),
        "K": dict(cycle_s=(_by_config(300, 480, 900, 900), _R_VLA), flux_scan_s=(300.0, "[E]"),
                  min_flux_jy=(0.3, "[E]"), max_separation_deg=(5.0, "[E]"), preferred_separation_deg=(5.0, "[E]")),
        "KA": dict(cycle_s=(_by_config(240, 360, 600, 600), _R_VLA), flux_scan_s=(300.0, "[E]"),
                   min_flux_jy=(0.3, "[E]"), max_separation_deg=(5.0, "[E]"), preferred_separation_deg=(5.0, "[E]")),
        "Q": dict(cycle_s=(_by_config(180, 300, 480, 480), _R_VLA), flux_scan_s=(300.0, "[E]"),
                  min_flux_jy=(0.3, "[E]"), max_separation_deg=(5.0, "[E]"), preferred_separation_deg=(5.0, "[E]")),
    },
    "meerkat": {
        "*": dict(cycle_s=(1800.0, _R_MKAT + ": gain calibrator every 15-30 min at L/UHF"),
                  phase_scan_s=(120.0, _R_MKAT + ": 1-2 min per gain-calibrator visit"),
                  flux_scan_s=(600.0, _R_MKAT + ": ~10 min on PKS 1934-638 / 0408-65"),
                  setup_s=(3.0, "[V8] astrokat simulate.py: 3 s capture initialisation"),
                  min_flux_jy=(0.2, "[E]"), max_separation_deg=(20.0, "[E]"),
                  preferred_separation_deg=(15.0, "[E] MeerKAT's beam is 1 deg at L: a gain calibrator "
                                            "within ~15 deg"),
                  merge_slack_deg=(3.0, "[E]")),
        "S": dict(cycle_s=(1200.0, "[E] shorter at S band"), preferred_separation_deg=(10.0, "[E]")),
    },
    "atca": {
        "*": dict(cycle_s=(1200.0, _R_ATCA + ": phase calibrator every 15-30 min at 16 cm"),
                  phase_scan_s=(120.0, _R_ATCA + ": ~2 min per visit"),
                  flux_scan_s=(600.0, _R_ATCA + ": ~10 min on PKS 1934-638 for the CABB bandpass"),
                  setup_s=(60.0, "[E] frequency setup at the start of the block"),
                  min_flux_jy=(0.2, "[E]"), max_separation_deg=(15.0, "[E]"),
                  preferred_separation_deg=(10.0, "[E]"), merge_slack_deg=(2.0, "[E]")),
        "4CM": dict(cycle_s=(900.0, _R_ATCA), flux_scan_s=(300.0, "[E]"), preferred_separation_deg=(8.0, "[E]")),
        "C": dict(cycle_s=(900.0, _R_ATCA), flux_scan_s=(300.0, "[E]"), preferred_separation_deg=(8.0, "[E]")),
        "X": dict(cycle_s=(900.0, _R_ATCA), flux_scan_s=(300.0, "[E]"), preferred_separation_deg=(8.0, "[E]")),
        "15MM": dict(cycle_s=(600.0, _R_ATCA), phase_scan_s=(90.0, "[E]"), flux_scan_s=(300.0, "[E]"),
                     max_separation_deg=(8.0, "[E]"), preferred_separation_deg=(6.0, "[E]")),
        "7MM": dict(cycle_s=(300.0, _R_ATCA), phase_scan_s=(60.0, "[E]"), flux_scan_s=(300.0, "[E]"),
                    max_separation_deg=(5.0, "[E]"), preferred_separation_deg=(5.0, "[E]")),
        "3MM": dict(cycle_s=(300.0, _R_ATCA), phase_scan_s=(60.0, "[E]"), flux_scan_s=(300.0, "[E]"),
                    max_separation_deg=(5.0, "[E]"), preferred_separation_deg=(5.0, "[E]")),
    },
    "ugmrt": {
        "*": dict(cycle_s=(1800.0, "[R] GMRT practice: phase calibrator every 30-40 min at bands 3-5"),
                  phase_scan_s=(180.0, "[R] GMRT practice: 3-5 min per phase-calibrator visit"),
                  flux_scan_s=(600.0, "[R] GMRT practice: ~10 min on 3C286/3C48/3C147"),
                  setup_s=(60.0, "[E]"), min_flux_jy=(0.5, "[E] confusion below 1 GHz"),
                  max_separation_deg=(20.0, "[E]"),
                  preferred_separation_deg=(15.0, "[E] the band-4 beam is 40' wide"),
                  merge_slack_deg=(3.0, "[E]")),
    },
}
_GENERIC = dict(cycle_s=(1200.0, "[E]"), phase_scan_s=(120.0, "[E]"), flux_scan_s=(600.0, "[E]"),
                setup_s=(60.0, "[E]"), min_flux_jy=(0.2, "[E]"), max_separation_deg=(15.0, "[E]"),
                preferred_separation_deg=(10.0, "[E]"), merge_slack_deg=(2.0, "[E]"))
COMPACT = ("C", "D")
"""VLA configurations the defaults (quality, cycle) are read in when no ``config`` is given."""

FLUX_CALIBRATORS = {
    "vla": ("3C286", "3C147", "3C48", "3C138"),
    "meerkat": ("1934-638", "0408-658"),
    "atca": ("1934-638", "0407-658"),
    "ugmrt": ("3C286", "3C48", "3C147"),
}


@dataclass
class CalibratorSettings:
    """What calibrator scans a block gets. ``None`` fields take the telescope/band default."""

    band: str | None = None
    """Receiver band (default: the plan's ``summary["band"]``)."""
    config: str | None = None
    """VLA array configuration A, B, C or D (hybrids such as BnA use the larger, A);
    None: the code must be acceptable in all four."""
    cycle_s: float | None = None
    """Longest time from the end of one phase-calibrator scan to the start of the next
    with target scans between (the phase-calibrator cycle)."""
    phase_scan_s: float | None = None
    flux_scan_s: float | None = None
    setup_s: float | None = None
    """Set-up before the first scan (counted in the block)."""
    min_flux_jy: float | None = None
    max_separation_deg: float | None = None
    """Farthest phase calibrator a target may use."""
    preferred_separation_deg: float | None = None
    """A target with a calibrator this close uses one this close (e.g. 10 deg at S band)."""
    merge_slack_deg: float | None = None
    """A target may use a calibrator up to this much farther than its nearest if that
    calibrator serves more targets (fewer distinct calibrators, fewer visits)."""
    codes: str = "PS"
    """Acceptable VLA quality codes."""
    phase_calibrator: str | None = None
    """Force one phase calibrator by name for every target."""
    flux_calibrator: str | None = None
    """Force the flux/bandpass calibrator by name."""
    flux_at: str = "auto"
    """``auto`` (start if one is up then, else end), ``start``, ``end``, ``both`` or ``none``."""
    ordering: str = "clustered"
    """``clustered``: targets grouped by phase calibrator, clusters ordered, NNLS in
    clusters (calibrator-aware). ``global``: the calibrator-blind NNLS order of all
    targets, with the calibrator visits inserted afterwards (for comparison)."""
    fallback: str | None = "icrf3"
    """VLBI list used where the telescope's list has no acceptable source nearby."""
    split_long: bool = True
    """Split a target scan longer than the cycle allows into parts."""
    epoch: float | None = None
    """Decimal year for the time-variable PB2017 models (default 2017.0)."""
    sources: dict = dataclasses.field(default_factory=dict)
    """Filled by :func:`resolve_settings`: the source tag of every default used."""

    def __post_init__(self):
        if self.flux_at not in ("auto", "start", "end", "both", "none"):
            raise PisoError(f"CalibratorSettings: flux_at must be auto, start, end, both or none, not {self.flux_at!r}")
        if self.ordering not in ("clustered", "global"):
            raise PisoError(f"CalibratorSettings: ordering must be 'clustered' or 'global', not {self.ordering!r}")
        if self.config is not None:
            c = str(self.config).strip().upper()
            c = c.split("N")[-1] if "N" in c else c  # BnA -> A, CnB -> B, DnC -> C
            if c not in ("A", "B", "C", "D"):
                raise PisoError(f"CalibratorSettings: config must be A, B, C, D (or a hybrid like BnA), not {self.config!r}")
            self.config = c
        for k in ("cycle_s", "phase_scan_s", "flux_scan_s", "setup_s", "min_flux_jy", "max_separation_deg",
                  "preferred_separation_deg", "merge_slack_deg"):
            v = getattr(self, k)
            if v is not None:
                if hasattr(v, "unit"):
                    unit = "s" if k.endswith("_s") else "deg" if k.endswith("_deg") else "Jy"
                    v = v.to_value(unit)
                v = float(v)
                if not (np.isfinite(v) and v >= 0) or (k in ("cycle_s", "phase_scan_s") and v <= 0):
                    raise PisoError(f"CalibratorSettings: {k} must be positive, not {v}")
                setattr(self, k, v)
        bad = set(str(self.codes).upper()) - set("PSWCX?")
        if bad or not self.codes:
            raise PisoError(f"CalibratorSettings: codes must be letters of P S W C X ?, not {self.codes!r}")
        self.codes = str(self.codes).upper()


def resolve_settings(settings, telescope, band):
    """A copy of ``settings`` with every None default filled for ``telescope``/``band``."""
    name = telescope.name.lower()
    band = str(settings.band or band or "").strip()
    table = DEFAULTS.get(name, {})
    merged = dict(_GENERIC)
    merged.update(table.get("*", {}))
    merged.update(table.get(band.upper(), {}))
    out = dataclasses.replace(settings, band=band, sources=dict(settings.sources))
    for k, (value, src) in merged.items():
        if getattr(out, k) is None:
            if isinstance(value, dict):  # per VLA configuration
                cfg = settings.config
                value = value[cfg] if cfg else min(value[c] for c in COMPACT)
                src = f"{src}; configuration {cfg}" if cfg else (
                    f"{src}; configurations {'/'.join(COMPACT)} (no --config given)")
            setattr(out, k, float(value))
            out.sources[k] = src
        else:
            out.sources.setdefault(k, "given")
    return out


# ---------------------------------------------------------------------------------------

@dataclass
class PhaseCandidates:
    """Acceptable phase calibrators of a telescope/band/configuration, as arrays."""

    cals: list
    ra: np.ndarray
    dec: np.ndarray
    flux_jy: np.ndarray
    code: list
    """Per source: the codes used, e.g. ``"L:PPPP C:SSSP"`` (VLA), ``"gaincal"``, ``"V"``."""
    catalog: list
    quality: np.ndarray = None
    """Per source: how many of the band's list columns it is good in (VLA; 1 elsewhere):
    preferred among calibrators equally close."""

    def __post_init__(self):
        if self.quality is None:
            self.quality = np.ones(len(self.cals))


def _configs(config):
    return COMPACT if config is None else (config,)


def acceptable(cal, band, config=None, codes="PS"):
    """True if a VLA-list record is good in ``band`` (VLA receiver band name) and
    ``config`` (None: C and D) with one of ``codes``; with the codes string.

    A band read from two columns (S from L and C, Ka from K and Q) needs one of them good.
    """
    return _quality(cal, band, config, codes)[:2]


def _quality(cal, band, config=None, codes="PS"):
    """(ok, codes text, number of the band's columns good)."""
    cols = VLA_BAND_COLUMNS.get(str(band).upper())
    if cols is None:
        raise PisoError(f"VLA band {band!r}: no VLA list column for it ({', '.join(VLA_BAND_COLUMNS)})")
    text, good = [], 0
    for col in cols:
        b = cal.bands.get(col)
        if b is None:
            continue
        got = [b.codes.get(c, "?") for c in _configs(config)]
        text.append(f"{col}:{''.join(b.codes.get(c, '-') for c in 'ABCD')}")
        good += all(g in codes for g in got)
    return good > 0, " ".join(text), good


def configurations_holding(cals, band, codes="PS"):
    """The VLA configurations (of A, B, C, D) in which every record of ``cals`` is acceptable."""
    return [c for c in "ABCD" if all(_quality(x, band, c, codes)[0] for x in cals if x.bands)]


def vla_band_flux(cal, band, freq_ghz):
    """VLA-list flux at ``freq_ghz`` from the band's columns (log-log between two)."""
    cols = VLA_BAND_COLUMNS[str(band).upper()]
    pts = [(VLA_BAND_GHZ[c], cal.bands[c].flux_jy) for c in cols if c in cal.bands]
    pts = [(f, s) for f, s in pts if s is not None and s > 0]
    if not pts:
        return float("nan")
    if len(pts) == 1:
        return float(pts[0][1])
    (f1, s1), (f2, s2) = pts[0], pts[-1]
    w = (math.log10(freq_ghz) - math.log10(f1)) / (math.log10(f2) - math.log10(f1))
    return float(10 ** (math.log10(s1) + w * (math.log10(s2) - math.log10(s1))))


def _icrf3_index():
    ic = _cached("icrf3")
    return ic, np.array([c.ra_deg for c in ic]), np.array([c.dec_deg for c in ic])


def _vlbi_counterparts(cals, radius_arcsec=3.0):
    """The ICRF3 record within ``radius_arcsec`` of each record (None if none)."""
    ic, ra, dec = _icrf3_index()
    out = []
    for a in range(0, len(cals), 256):
        chunk = cals[a:a + 256]
        cra = np.array([c.ra_deg for c in chunk])[:, None]
        cdec = np.array([c.dec_deg for c in chunk])[:, None]
        d = great_circle_deg(cra, cdec, ra[None, :], dec[None, :]) * 3600.0
        i = np.argmin(d, axis=1)
        out += [ic[j] if d[r, j] <= radius_arcsec else None for r, j in enumerate(i)]
    return out


def phase_candidates(telescope, settings, freq_ghz):
    """The list calibrators acceptable as phase calibrators (see the module docstring)."""
    name = telescope.name.lower()
    band = settings.band
    cals, flux, code, quality = [], [], [], []
    if name == "vla":
        for c in _cached("vla"):
            ok, text, good = _quality(c, band, settings.config, settings.codes)
            if not ok:
                continue
            s = vla_band_flux(c, band, freq_ghz)
            if not s >= settings.min_flux_jy:
                continue
            cals.append(c), flux.append(s), code.append(text), quality.append(good)
    elif name == "meerkat":
        recs = _cached("meerkat", "UHF" if band.upper() in ("UHF", "U") else "L")
        for c, v in zip(recs, _vlbi_counterparts(recs)):
            if not ({"gaincal", "bpcal"} & set(c.tags)):
                continue
            s = standard_flux(c, freq_ghz)
            if not np.isfinite(s):
                s = vlbi_flux(v, freq_ghz) if v is not None else float("nan")
            if np.isfinite(s) and s < settings.min_flux_jy:
                continue
            cals.append(c), flux.append(s), code.append(" ".join(c.tags)), quality.append(1)
    elif name == "atca":
        recs = _cached("atca")
        for c, v in zip(recs, _vlbi_counterparts(recs)):
            s = vlbi_flux(v, freq_ghz) if v is not None else float("nan")
            if not s >= settings.min_flux_jy:
                continue
            cals.append(c), flux.append(s), code.append("atca_cal+rfc"), quality.append(1)
    _LAST_QUALITY.clear()
    _LAST_QUALITY.update({id(c): float(q) for c, q in zip(cals, quality)})
    return _pack(cals, flux, code, quality)


def vlbi_candidates(settings, freq_ghz, exclude=None):
    """ICRF3 sources with an RFC flux at ``freq_ghz`` above the limit (the fallback)."""
    cals, flux, code = [], [], []
    for c in _cached("icrf3"):
        s = vlbi_flux(c, freq_ghz)
        if s >= settings.min_flux_jy:
            cals.append(c), flux.append(s), code.append("V")
    out = _pack(cals, flux, code)
    if exclude is not None and len(exclude.cals) and len(out.cals):
        d = great_circle_deg(out.ra[:, None], out.dec[:, None], exclude.ra[None, :], exclude.dec[None, :])
        keep = d.min(axis=1) > 1.0 / 60.0
        out = _pack([c for c, k in zip(out.cals, keep) if k], out.flux_jy[keep], [t for t, k in zip(out.code, keep) if k])
    return out


_LAST_QUALITY = {}
"""Quality of each record in the last :func:`phase_candidates` call (by record identity), so a
subset repacked without it (``_pack(cals, flux, code)``) keeps it."""


def _pack(cals, flux, code, quality=None):
    if quality is None:
        quality = [_LAST_QUALITY.get(id(c), 1.0) for c in cals]
    quality = np.asarray(quality, float)
    return PhaseCandidates(list(cals), np.array([c.ra_deg for c in cals], float),
                           np.array([c.dec_deg for c in cals], float), np.asarray(flux, float), list(code),
                           [c.catalog for c in cals], quality)


def _all_records(telescope, band):
    """The telescope's own lists, then ICRF3 (a generator: ICRF3 is read only if reached)."""
    name = telescope.name.lower()
    if name == "vla":
        yield from _cached("vla")
    elif name == "meerkat":
        yield from _cached("meerkat", "UHF" if str(band).upper() in ("UHF", "U") else "L")
        yield from _cached("meerkat", "L")
    elif name == "atca":
        yield from _cached("atca")
        yield from _cached("meerkat", "L")
    yield from _cached("icrf3")


def find_calibrator(telescope, name, band=None):
    """The record called ``name`` (any alias; ``PKS`` prefix and case ignored) in the
    telescope's list, else in the MeerKAT and ICRF3 lists."""
    for c in _all_records(telescope, band):
        if c.matches(name):
            return c
    raise PisoError(f"calibrator {name!r} is not in the {telescope.name} calibrator list (nor in ICRF3)")


def flux_candidates(telescope, settings):
    """The flux/bandpass calibrators of the telescope, in order of preference."""
    if settings.flux_calibrator:
        return [find_calibrator(telescope, settings.flux_calibrator, settings.band)]
    names = FLUX_CALIBRATORS.get(telescope.name.lower(), ())
    return [find_calibrator(telescope, n, settings.band) for n in names]


def assign_phase_calibrators(ra, dec, cand, max_sep, slack, preferred=None):
    """Index into ``cand`` of each target's calibrator (-1: none within ``max_sep``), and the
    separations.

    As close as the list allows, then as few calibrators as that allows:

    * a target whose nearest calibrator is within ``preferred`` deg (10 deg at VLA S band) may
      use any within ``preferred`` deg; one without may use one at most ``slack`` deg farther
      than its nearest (and within ``max_sep``);
    * the calibrators are chosen by a greedy set cover of the targets (the one allowed for the
      most targets not yet covered first; ties: better quality, brighter, closer), so a region
      gets one calibrator where one can serve it;
    * each target then takes the nearest chosen calibrator it is allowed.
    """
    ra, dec = np.asarray(ra, float), np.asarray(dec, float)
    if ra.size == 0 or len(cand.cals) == 0:
        return np.full(ra.size, -1), np.full(ra.size, np.nan)
    sep = great_circle_deg(ra[:, None], dec[:, None], cand.ra[None, :], cand.dec[None, :])
    near = sep.min(axis=1)
    limit = near[:, None] + slack
    if preferred is not None:
        limit = np.where(near[:, None] <= preferred, preferred, limit)
    allowed = (sep <= limit + 1e-9) & (sep <= max_sep)
    reach = near <= max_sep
    quality = np.asarray(cand.quality, float)
    flux = np.nan_to_num(np.asarray(cand.flux_jy, float), nan=0.0)
    chosen = np.zeros(len(cand.cals), bool)
    covered = ~reach
    while not covered.all():
        gain = allowed[~covered].sum(axis=0).astype(float)
        tie = (quality * 1e-2 + np.minimum(flux, 10.0) * 1e-4
               - 1e-6 * np.where(allowed[~covered], sep[~covered], 0.0).sum(axis=0) / np.maximum(gain, 1))
        score = np.where(chosen | (gain == 0), -np.inf, gain + tie)
        j = int(np.argmax(score))
        if not np.isfinite(score[j]):
            break
        chosen[j] = True
        covered |= allowed[:, j]
    ok = allowed & chosen[None, :]
    assign = np.argmin(np.where(ok, sep, np.inf), axis=1)
    has = ok.any(axis=1)
    assign = np.where(has, assign, -1)
    s = np.where(has, sep[np.arange(ra.size), np.maximum(assign, 0)], np.where(reach, near, near))
    return assign, s


def calibration_overhead(kinds, exposure_s, slew_s):
    """Time a block spends on calibration: calibrator scans and the slews into and out of them.

    Parameters
    ----------
    kinds, exposure_s, slew_s : sequences
        Per scan in observing order: kind (``target`` or a calibrator kind), time on source and
        the slew before it (s).

    Returns
    -------
    dict
        ``scans_s``, ``slews_s`` (slews ending at a calibrator, and those from a calibrator to a
        target: an upper bound, since a target-to-target slew would have been made instead) and
        ``total_s``.
    """
    kinds = [str(k) for k in kinds]
    exp = np.asarray(exposure_s, float)
    slew = np.nan_to_num(np.asarray(slew_s, float))
    cal = np.array([k != "target" for k in kinds], bool)
    after_cal = np.zeros(len(kinds), bool)
    after_cal[1:] = cal[:-1] & ~cal[1:]
    scans = float(exp[cal].sum())
    slews = float(slew[cal].sum() + slew[after_cal].sum())
    return {"scans_s": scans, "slews_s": slews, "total_s": scans + slews, "n_scans": int(cal.sum())}


def calibration_summary(table, telescope, config=None, block_s=None):
    """Calibration of a scheduled block (its schedule table, :func:`piso.export.schedule_table`):
    overhead (:func:`calibration_overhead`) and its share of the block (``block_s``, default the
    scans and slews), the separation of each target from the phase calibrator before it, and, for the VLA, the configurations whose quality codes the chosen phase
    calibrators satisfy (all of them when ``config`` was given and they hold there)."""
    from ..export._common import kinds as kinds_of, optional

    kinds = kinds_of(table)
    slew = [v or 0.0 for v in optional(table, "slew_s")]
    out = calibration_overhead(kinds, table["exposure_s"], slew)
    used = float(np.sum(np.asarray(table["exposure_s"], float)) + np.sum(slew))
    block = float(block_s) if block_s else used
    out["block_s"] = block
    out["fraction"] = out["total_s"] / block if block > 0 else float("nan")
    # each target's separation from the phase calibrator of its sub-block (the one before it)
    ra, dec = np.asarray(table["ra_deg"], float), np.asarray(table["dec_deg"], float)
    seps, last = [], None
    for i, k in enumerate(kinds):
        if k == "phase":
            last = i
        elif k == "target" and last is not None:
            seps.append(float(great_circle_deg(ra[i], dec[i], ra[last], dec[last])))
    seps = np.array(seps, float)
    if seps.size:
        out["separation_deg"] = {"median": float(np.median(seps)), "p90": float(np.percentile(seps, 90)),
                                 "max": float(seps.max())}
    phase = sorted({str(n) for n, k in zip(table["name"], kinds) if k == "phase"})
    out["n_phase_calibrators"] = len(phase)
    band = str(table.meta.get("band") or "")
    tel = telescope if isinstance(telescope, str) else telescope.name
    if str(tel).lower() == "vla" and phase and band.upper() in VLA_BAND_COLUMNS:
        recs = [c for c in _cached("vla") if c.name in phase]
        out["configurations"] = "".join(configurations_holding(recs, band)) or "none"
        out["configuration_given"] = config
    return out


def calibration_line(cal):
    """One line for the console: calibration time, share, separations, configurations."""
    text = (f"# calibration: {cal['n_scans']} scans {cal['scans_s'] / 60:.1f} min + slews "
            f"{cal['slews_s'] / 60:.1f} min = {100 * cal['fraction']:.1f}% of the block; "
            f"{cal['n_phase_calibrators']} phase calibrator(s)")
    if "separation_deg" in cal:
        sd = cal["separation_deg"]
        text += f", target separation median {sd['median']:.1f} deg, 90% {sd['p90']:.1f}, max {sd['max']:.1f}"
    if "configurations" in cal:
        given = cal.get("configuration_given")
        text += (f"; quality codes good in configuration(s) {cal['configurations']}"
                 + (f" (chosen for {given})" if given else " (no --config: chosen for C/D)"))
    return text
