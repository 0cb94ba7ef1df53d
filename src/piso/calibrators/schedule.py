"""Calibrator-aware timeline (used by :func:`piso.schedule.schedule_plan`).

With :attr:`piso.schedule.ScheduleSettings.calibrators` set, a block is::

    setup  [flux/bandpass]  P1 t t t P1 t t P1  P2 t t t P2 ...  [flux/bandpass]

* **Phase calibrators** (:mod:`piso.calibrators.select`): each target gets the good
  calibrator nearest it (moved to a busier one at most ``merge_slack_deg`` farther);
  targets without one within ``max_separation_deg`` (list, then the ICRF3 fallback)
  are left out ("no phase calibrator").
* **Order** (``ordering="clustered"``, calibrator-aware): the targets are grouped by
  calibrator; the groups are ordered by NNLS on the calibrators' positions with the
  groups' earliest set time as deadline (the group that sets first goes first); inside
  a group the targets follow an NNLS open path that starts at the calibrator, timed from
  after the set-up and opening flux scan with each target second costing the group's
  calibrator share of a cycle too (its scan and the slews there and back), so that the
  deadlines the order keeps are those of the walk.
  ``ordering="global"``: the calibrator-blind NNLS order of all targets, with the
  visits inserted as the walk below needs them (what "bolting calibrators on" gives).
* **Walk**: scans are timed one by one with the same slew model, cable wrap and
  visibility as target scans. A target joins the open sub-block if, after it, the
  slew back to the calibrator still starts the closing calibrator scan at most
  ``cycle_s`` after the previous calibrator scan ended, and the closing scan (and the
  end flux scan, if any) still fit the budget and the calibrators' visibility;
  otherwise the sub-block is closed with a calibrator scan and a new one opened (with
  the target's own calibrator, or, if that one is not up, the nearest good one that
  is). So every target scan lies between two phase-calibrator scans at most one cycle
  apart, and the block ends with one. A target that fits in no sub-block is left out
  ("budget spent", "sets before it can be observed", "no phase calibrator up",
  "longer than the phase-calibrator cycle"); a target that has set is left out at once.
  A closing calibrator scan is never waited for; an opening one is held for a target or
  calibrator that rises later.
* **Budget**: calibrator scans and the setup always count; their slews count when
  ``slew_in_budget``.
* **Long targets** (``split_long``): a target longer than 75 % of the cycle is split
  into parts of whole seconds (:func:`split_limit_s`, :func:`piso.schedule.split_exposure`),
  each in its own sub-block; the parts are kept or dropped together, the probability and
  galaxies are carried by the last part.
* **Rising targets**: a target that rises (or whose calibrators rise) more than
  ``DEFER_S`` later is taken after the targets up before it (the last one queued too, when
  a deferred one rises sooner); the deferred go in the order they rise. When it is next, the
  antenna waits and the opening calibrator scan is held until just before the target rises;
  of its calibrators, the one that starts the target soonest opens the sub-block.
* **First group**: the group holding the earliest-setting target of those that can start
  first goes first, and each group starts with its earliest-setting target.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from astropy.time import TimeDelta

from ..errors import PisoError
from ..observing.timeline import BUDGET, SETS, Sky, time_scan
from ..ordering import nnls_order
from ..slew import great_circle_deg
from .flux import standard_flux
from .readers import vlbi_flux
from .select import (
    _pack,
    assign_phase_calibrators,
    find_calibrator,
    flux_candidates,
    phase_candidates,
    resolve_settings,
    vla_band_flux,
    vlbi_candidates,
)

__all__ = ["calibrator_timeline", "calibrator_summary", "split_limit_s", "NO_CAL", "CAL_DOWN", "TOO_LONG"]

NO_CAL = "no phase calibrator"
CAL_DOWN = "no phase calibrator up"
TOO_LONG = "longer than the phase-calibrator cycle"
SPLIT_SHARE = 0.75
HOLD_SLEW_S = 120.0
DEFER_S = 600.0
"""A target that rises later than this is taken after the targets up before it."""
"""Time kept between a held opening calibrator scan and the rise of its target (slews)."""


def _band_of(tel, calset, band):
    b = calset.band or band
    if not b:
        raise PisoError("calibrators: no band (give CalibratorSettings.band or plan a band)")
    return tel.band(b)


def split_limit_s(tel, calset, band):
    """Longest target scan between two phase-calibrator visits: 75 % of the cycle (inf: no split).

    A longer pointing is split into equal parts of whole seconds by
    :func:`piso.schedule.split_exposure`, each in its own sub-block; the parts are kept
    or dropped together.
    """
    cs = resolve_settings(calset, tel, _band_of(tel, calset, band).name)
    return SPLIT_SHARE * cs.cycle_s if cs.split_long else np.inf


class _Fail(Exception):
    def __init__(self, reason):
        self.reason = reason


def calibrator_timeline(units, idx, tel, model, antenna, start, budget, settings, calset, band, ra, dec,
                        exp, release, set_s, cur, left, ranked, *, nnls, max_seconds=None, fill=(), seq=None):
    """Scans (targets and calibrators) of a block; see the module docstring.

    Parameters are the target units of :func:`piso.schedule.schedule_plan` (``units``,
    their positions, exposures, release and set times) and the rows ``idx`` to place.
    Returns ``(scans, info)``: raw timed scans (``k`` < len(units) for targets, above
    for calibrators), and ``info`` with the calibrator units, their set times and what
    was chosen. Targets that cannot be placed are appended to ``left`` with a reason.
    """
    sky_class = Sky
    max_seconds = settings.max_seconds if max_seconds is None else max_seconds
    fill = [int(k) for k in fill]  # placed after the ordered targets, where they fit
    idx = np.concatenate([np.asarray(idx, dtype=np.intp), np.asarray(fill, dtype=np.intp)])

    band_obj = _band_of(tel, calset, band)
    cs = resolve_settings(calset, tel, band_obj.name)
    freq = float(band_obj.frequency.to_value("GHz"))
    n = len(units)
    notes = []
    end = start + TimeDelta(budget + (0.0 if settings.slew_in_budget else 4 * 3600.0), format="sec")
    horizon = settings.horizon

    # --- phase-calibrator candidates, observable in the block (prepared once per block)
    B = _block_calibrators(tel, cs, freq, start, end, horizon)
    cand, max_sep = B.cand, B.max_sep
    tra, tdec = ra[idx], dec[idx]
    assign, sep = assign_phase_calibrators(tra, tdec, cand, max_sep, cs.merge_slack_deg,
                                           preferred=cs.preferred_separation_deg)
    if (assign < 0).any() and cs.fallback and not cs.phase_calibrator:
        fb = B.fallback()
        if len(fb.cals):
            miss = assign < 0
            a2, s2 = assign_phase_calibrators(tra[miss], tdec[miss], fb, max_sep, cs.merge_slack_deg,
                                             preferred=cs.preferred_separation_deg)
            used = a2 >= 0
            if used.any():
                notes.append(f"{int(used.sum())} target(s) use an ICRF3/RFC fallback phase calibrator "
                             "(code V: compact on VLBI scales, not checked for this configuration)")
            a2 = np.where(used, a2 + len(cand.cals), -1)
            assign[miss], sep[miss] = a2, s2
            cand = _pack(cand.cals + fb.cals, np.concatenate([cand.flux_jy, fb.flux_jy]), cand.code + fb.code,
                         np.concatenate([cand.quality, fb.quality]))
    # keep only the calibrators used (+ up to 4 alternatives per target, for when one is down)
    n_c = len(cand.cals)
    alt_rows = []
    if n_c:
        sep_all = great_circle_deg(tra[:, None], tdec[:, None], cand.ra[None, :], cand.dec[None, :])
        near = np.argsort(sep_all, axis=1)[:, :6]
        for i in range(idx.size):
            o = [int(j) for j in near[i] if sep_all[i, j] <= max_sep and j != assign[i]][:4]
            alt_rows.append(o)
    used_c = sorted(set(assign[assign >= 0].tolist()) | {j for r in alt_rows for j in r})
    remap = {j: m for m, j in enumerate(used_c)}
    phase = _pack([cand.cals[j] for j in used_c], cand.flux_jy[used_c] if used_c else [],
                  [cand.code[j] for j in used_c], cand.quality[used_c] if used_c else [])
    t_cal = np.array([remap.get(a, -1) for a in assign], int)
    t_alt = [[remap[j] for j in r] for r in alt_rows] if n_c else [[] for _ in range(idx.size)]
    t_sep = sep

    # --- flux calibrators
    fluxc = B.fluxc if cs.flux_at != "none" else []
    # --- combined sky: targets, phase cals, flux cals
    m_p, m_f = len(phase.cals), len(fluxc)
    all_ra = np.concatenate([ra, phase.ra, [c.ra_deg for c in fluxc]])
    all_dec = np.concatenate([dec, phase.dec, [c.dec_deg for c in fluxc]])
    sky = sky_class(tel, all_ra, all_dec, start)
    c_rel, c_set = B.times(list(phase.cals) + list(fluxc))
    all_rel = np.concatenate([release, c_rel])
    all_set = np.concatenate([set_s, c_set])
    phase_len, flux_len = float(np.ceil(cs.phase_scan_s)), float(np.ceil(cs.flux_scan_s))  # whole seconds
    durations = np.concatenate([exp, np.full(m_p, phase_len), np.full(m_f, flux_len)])
    P0, F0 = n, n + m_p

    # --- pointings of the calibrators
    cal_pts = []
    for j, c in enumerate(phase.cals):
        cal_pts.append(_cal_unit(c, "phase", phase_len, phase.code[j], phase.flux_jy[j], intents="phase"))
    for c in fluxc:
        cal_pts.append(_cal_unit(c, "flux", flux_len, "flux standard", standard_flux(c, freq, cs.epoch),
                                 intents="flux,bandpass"))

    # --- order of the targets
    pos = {int(k): i for i, k in enumerate(idx)}  # target index -> row in idx
    for i, k in enumerate(idx):
        if t_cal[i] < 0:
            left.append((int(k), NO_CAL))
    fill_set = set(fill)
    ok_fill = [k for k in fill if t_cal[pos[k]] >= 0]
    ok_t = np.array([int(k) for i, k in enumerate(idx) if t_cal[i] >= 0 and int(k) not in fill_set], int)
    given = seq
    if given is not None:  # an earlier order of these targets (re-timing after a cut)
        ok_set = set(ok_t.tolist())
        seq = [int(k) for k in given if int(k) in ok_set]
        ordering = "rank+calibrators" if ranked else ("nnls+calibrators" if cs.ordering == "global"
                                                       else "clustered")
    elif ranked:
        seq = list(ok_t)
        ordering = "rank+calibrators"
    elif cs.ordering == "global":
        seq = list(ok_t[nnls(ok_t, sky)]) if ok_t.size else []
        ordering = "nnls+calibrators"
    else:
        # the first target scan comes after the set-up and the opening flux scan
        lead = float(np.ceil(cs.setup_s)) + (float(np.ceil(cs.flux_scan_s))
                                             if fluxc and cs.flux_at in ("auto", "start", "both") else 0.0)
        seq = _clustered_order(ok_t, t_cal, pos, sky, model, all_set, all_rel, durations, P0, cs,
                               max_seconds, budget, lead_s=lead)
        ordering = "clustered"
    order_used = list(seq)
    seq = list(seq) + ok_fill

    # --- the walk
    W = _Walk(sky, antenna, durations, all_rel, all_set, budget, settings, cs, time_scan, cur, n)
    scans = []
    setup = float(np.ceil(cs.setup_s))
    W.t = setup
    W.used = setup
    flux_start = flux_end = None
    if fluxc and cs.flux_at in ("auto", "start", "both"):
        for j in range(m_f):
            try:
                got = W.sim([F0 + j])
            except _Fail:
                continue
            flux_start = F0 + j
            W.commit(got, scans)
            break
        if flux_start is None:
            notes.append("no flux calibrator is up for its scan at the start of the block")
    if fluxc and (cs.flux_at in ("end", "both") or (cs.flux_at == "auto" and flux_start is None)):
        for j in range(m_f):
            if _up_at_end(W, F0 + j, budget):
                flux_end = F0 + j
                break
        if flux_end is None:
            notes.append("no flux calibrator is up at the end of the block")
    tail_end = [flux_end] if flux_end is not None else []

    open_cal, last_stop, pending = None, None, 0
    queue, deferred = list(seq), []

    def up_at(k):  # when the target and one of its calibrators are both up
        i = pos[k]
        cals = [c for c in [t_cal[i]] + list(t_alt[i]) if c >= 0]
        return max(all_rel[k], min([all_rel[P0 + c] for c in cals], default=0.0))

    while queue or deferred:
        # a target that rises more than DEFER_S from now waits while there is other work
        if deferred and (not queue or up_at(deferred[0]) <= W.t + DEFER_S):
            k = deferred.pop(0)
        else:
            k = queue.pop(0)
            # deferred while other work can go first (the queue, or a deferred one that rises sooner)
            sooner = bool(queue) or (bool(deferred) and up_at(deferred[0]) < up_at(k))
            if sooner and up_at(k) > W.t + DEFER_S:
                deferred.append(k)
                deferred.sort(key=up_at)
                continue
        i = pos[k]
        if all_set[k] < max(W.t, all_rel[k]) + durations[k] - 1e-6:  # set (or sets) before it can be done
            left.append((int(k), SETS))
            continue
        options = [t_cal[i]] + [a for a in t_alt[i] if a != t_cal[i]]
        reasons = []
        done = False
        # A: join the open sub-block (its calibrator is one this target may use)
        if open_cal is not None and open_cal in options:
            try:
                got = W.sim([k, P0 + open_cal] + tail_end, ref=last_stop)
                W.commit(got[:1], scans, phase_cal=P0 + open_cal)
                pending += 1
                done = True
            except _Fail as f:
                reasons.append(TOO_LONG if f.reason == "cycle" else f.reason)
        # B: close the open sub-block, open one with calibrator c, then the target
        if not done:
            best = None
            for c in options:
                if c < 0 or (open_cal == c and pending == 0):
                    continue  # the same as A
                close = [P0 + open_cal] if (open_cal is not None and pending > 0) else []
                # target or calibrator not up yet: wait, then open just before the target rises
                rising = all_rel[k] > W.t + HOLD_SLEW_S or all_rel[P0 + c] > W.t
                opener = [] if (close and open_cal == c and not rising) else [P0 + c]
                pre = close + opener
                hold = (len(pre) - 1, all_rel[k] - durations[P0 + c] - HOLD_SLEW_S) if rising else None
                try:
                    got = W.sim(pre + [k, P0 + c] + tail_end, ref_index=len(pre) - 1, hold=hold)
                except _Fail as f:
                    reasons.append(TOO_LONG if f.reason == "cycle" else f.reason)
                    continue
                begin = got[len(pre)]["begin"]
                if best is None or begin < best[0] - 1e-6:
                    best = (begin, c, got, pre)
                if sum(g["wait"] for g in got[:len(pre) + 1]) <= 1e-6:
                    break  # no wait: the first calibrator that works is taken
                # a wait (the target or this calibrator rises later): the option that starts
                # the target soonest is taken (e.g. another calibrator of it already up)
            if best is not None:
                _, c, got, pre = best
                W.commit(got[:len(pre)], scans)
                W.commit(got[len(pre):len(pre) + 1], scans, phase_cal=P0 + c)
                open_cal, pending, last_stop = c, 1, got[len(pre) - 1]["stop"]
                done = True
        if not done:
            real = [r for r in reasons if r != CAL_DOWN]
            reason = real[-1] if real else (CAL_DOWN if reasons else NO_CAL)
            left.append((int(k), {"budget": BUDGET, "sets": SETS}.get(reason, reason)))
    try:
        if open_cal is not None and pending > 0:
            W.commit(W.sim([P0 + open_cal] + tail_end), scans)
        elif tail_end:
            W.commit(W.sim(tail_end), scans)
    except _Fail as f:  # cannot happen: every commit checked this tail
        notes.append(f"the closing calibrator scans did not fit ({f.reason})")
    if flux_end is not None and not any(s["k"] == flux_end for s in scans):
        notes.append("the end flux calibrator was not up when the block ended; no end flux scan")
    for s in scans:
        s.setdefault("overhead", 0.0)
    if scans:
        scans[0]["overhead"] = setup
    info = {"units": cal_pts, "set_s": c_set, "seq": order_used, "ordering": ordering, "settings": cs, "phase": phase,
            "flux": fluxc, "notes": notes, "setup_s": setup, "n_targets": n,
            "target_cal": {int(k): (int(t_cal[i]), float(t_sep[i])) for i, k in enumerate(idx)},
            "P0": P0, "F0": F0, "freq_ghz": freq}
    return scans, info


_BLOCK_CACHE = {}
"""Calibrator candidates and their rise/set times, per block (a plan re-times one block many times)."""


class _BlockCals:
    """The calibrators a block may use, found and timed once (see :func:`_block_calibrators`)."""

    def __init__(self, tel, cs, freq, start, end, horizon):
        self.tel, self.cs, self.freq, self.start, self.end, self.horizon = tel, cs, freq, start, end, horizon
        self._times, self._fb = {}, None
        cand, self.max_sep, self.fluxc = _candidates(tel, cs, freq)
        self.cand = self._observable(cand)
        if cs.phase_calibrator and not len(self.cand.cals):
            raise PisoError(f"calibrators: phase calibrator {cs.phase_calibrator!r} is not observable in the block")

    def _observable(self, pc):
        from ..visibility import observable_window

        if not len(pc.cals):
            return pc
        w = observable_window(self.tel, pc.ra, pc.dec, self.start, self.end, horizon=self.horizon)
        keep = np.asarray(w.observable, bool)
        return _pack([c for c, k in zip(pc.cals, keep) if k], pc.flux_jy[keep],
                     [t for t, k in zip(pc.code, keep) if k], pc.quality[keep])

    def fallback(self):
        if self._fb is None:
            self._fb = self._observable(vlbi_candidates(self.cs, self.freq, exclude=self.cand))
        return self._fb

    def times(self, cals):
        """``(release, set)`` seconds from the start of each calibrator (-inf set: unusable)."""
        from ..visibility import observable_window, rise_set

        new = [c for c in cals if id(c) not in self._times]
        if new:
            cra = np.array([c.ra_deg for c in new], float)
            cdec = np.array([c.dec_deg for c in new], float)
            start, horizon = self.start, self.horizon
            vis = rise_set(self.tel, cra, cdec, start, horizon=horizon)
            rise_s = np.ma.filled((vis.rise - start).to_value("s"), np.inf)
            set_c = np.ma.filled((vis.set - start).to_value("s"), np.inf)
            set_c = np.where(vis.up_at_start | (set_c > rise_s), set_c, set_c + 86164.0905)
            set_c = np.where(vis.always_up, np.inf, set_c)
            rel = np.where(vis.up_at_start | vis.always_up, 0.0, rise_s)
            set_c = np.where(vis.never_up, -np.inf, set_c)
            w = observable_window(self.tel, cra, cdec, start, self.end, horizon=horizon)
            set_c = np.where(np.asarray(w.observable, bool), set_c, -np.inf)  # declination limits, Sun
            for c, r, st in zip(new, rel, set_c):
                self._times[id(c)] = (float(r), float(st))
        t = np.array([self._times[id(c)] for c in cals], float).reshape(-1, 2)
        return t[:, 0].copy(), t[:, 1].copy()


_CAND_CACHE = {}
"""Phase and flux calibrator candidates per telescope, settings and frequency (any block)."""


def _tel_key(tel):
    return (tel.name, repr(tel.location), repr(getattr(tel, "elevation_limit", None)),
            repr(getattr(tel, "dec_min", None)), repr(getattr(tel, "dec_max", None)))


def _candidates(tel, cs, freq):
    """``(phase candidates, their largest separation, flux candidates)`` before the block's windows.

    The same for every block of a telescope, settings and frequency: kept (a plan times
    blocks of several lengths, e.g. without its end for the cut by value).
    """
    key = _tel_key(tel) + (repr(cs), freq)
    got = _CAND_CACHE.get(key)
    if got is None:
        if cs.phase_calibrator:
            c = find_calibrator(tel, cs.phase_calibrator, cs.band)
            got = (_pack([c], [_record_flux(c, cs.band, freq)], ["forced"]), 180.0)
        else:
            got = (phase_candidates(tel, cs, freq), cs.max_separation_deg)
        got += (flux_candidates(tel, cs) if cs.flux_at != "none" else [],)
        if len(_CAND_CACHE) >= 8:
            _CAND_CACHE.pop(next(iter(_CAND_CACHE)))
        _CAND_CACHE[key] = got
    cand, max_sep, fluxc = got
    return cand, max_sep, list(fluxc)


def _block_calibrators(tel, cs, freq, start, end, horizon):
    """:class:`_BlockCals` of this block, from a small cache (same telescope, settings, times)."""
    key = (tel.name, repr(tel.location), repr(getattr(tel, "elevation_limit", None)),
           repr(getattr(tel, "dec_min", None)), repr(getattr(tel, "dec_max", None)), repr(cs), freq, float(start.jd1), float(start.jd2), float(end.jd1),
           float(end.jd2), repr(horizon))
    b = _BLOCK_CACHE.get(key)
    if b is None:
        if len(_BLOCK_CACHE) >= 8:
            _BLOCK_CACHE.pop(next(iter(_BLOCK_CACHE)))
        b = _BLOCK_CACHE[key] = _BlockCals(tel, cs, freq, start, end, horizon)
    return b


def _record_flux(c, band, freq):
    if c.bands:
        try:
            return vla_band_flux(c, band, freq)
        except KeyError:
            pass
    s = standard_flux(c, freq)
    if not np.isfinite(s) and c.fluxes:
        s = vlbi_flux(c, freq)
    return s


def _cal_unit(c, kind, length, code, flux, intents):
    extra = {"intents": intents, "calibrator_catalog": c.catalog, "calibrator_aliases": ",".join(c.aliases),
             "calibrator_code": code, "calibrator_flux_jy": float(flux) if np.isfinite(flux) else None}
    return {"name": c.name, "kind": kind, "pointing": "", "ra_deg": float(c.ra_deg), "dec_deg": float(c.dec_deg),
            "exposure_s": float(length), "part": 1, "n_parts": 1, "probability": 0.0, "n_galaxies": 0,
            "extra": extra}


def _up_at_end(W, k, budget):
    t1 = budget
    t0 = budget - W.dur[k] - 900.0
    return W.rel[k] <= max(t0, 0.0) and W.set[k] >= t1


class _Walk:
    """Times scans from the current state without committing them (``sim``); ``commit``."""

    def __init__(self, sky, antenna, dur, rel, set_, budget, settings, cs, time_scan, cur, n_targets):
        self.sky, self.antenna, self.dur, self.rel, self.set = sky, antenna, dur, rel, set_
        self.budget, self.sib, self.cs, self.time_scan = budget, settings.slew_in_budget, cs, time_scan
        self.rise_wait = settings.rise_wait
        self.n_targets = n_targets
        self.t, self.used, self.cur = 0.0, 0.0, cur

    def sim(self, ks, ref=None, ref_index=None, hold=None):
        """Time scans ``ks`` in turn from the current state; `_Fail` if one cannot be done.

        The first calibrator scan after a target must begin at most a cycle after
        ``ref`` (a stop time), or after the stop of ``ks[ref_index]``. A last scan that is
        a calibrator not up then (the end flux scan) is dropped instead of failing.
        ``hold = (j, t)``: scan ``ks[j]`` (a calibrator opening the sub-block of a target
        that has not risen yet) begins no earlier than ``t``, the antenna waiting before it.
        """
        t, used, cur = self.t, self.used, self.cur
        out = []
        seen_target = False
        for j, k in enumerate(ks):
            is_cal = k >= self.n_targets
            held = hold is not None and j == hold[0]
            rel = max(self.rel[k], hold[1]) if held else self.rel[k]
            scan = self.time_scan(k, t, cur, self.sky, self.antenna, self.dur[k], rel)
            stop = scan["begin"] + self.dur[k]
            if is_cal and ((scan["wait"] > 1e-6 and not (held and self.rel[k] <= rel))
                           or stop > self.set[k] + 1e-6):
                if j == len(ks) - 1 and j > 0 and ks[j - 1] >= self.n_targets and k != ks[j - 1]:
                    return out  # optional end flux scan: left out, noted by the caller
                raise _Fail(CAL_DOWN)
            if not is_cal:
                if (not self.rise_wait and scan["wait"] > 1e-6) or stop > self.set[k] + 1e-6:
                    raise _Fail("sets")
                seen_target = True
            new_used = used if self.sib else used + self.dur[k] + scan["wait"]
            if (stop if self.sib else new_used) > self.budget + 1e-6:
                raise _Fail("budget")
            if is_cal and seen_target and ref is not None:
                if scan["begin"] - ref > self.cs.cycle_s + 1e-6:
                    raise _Fail("cycle")
                ref = None  # only the scan that closes the sub-block is checked
            out.append(dict(scan, k=k, stop=stop))
            if ref_index is not None and j == ref_index:
                ref = stop
            t, used, cur = stop, new_used, (scan["az_end"], scan["el_end"])
        return out

    def commit(self, got, scans, phase_cal=None):
        for s in got:
            if phase_cal is not None:
                s = dict(s, phase_cal=phase_cal)
            scans.append(s)
            self.t = s["stop"]
            if not self.sib:
                self.used += self.dur[s["k"]] + s["wait"]
            self.cur = (s["az_end"], s["el_end"])


def _clustered_order(ok_t, t_cal, pos, sky, model, all_set, all_rel, dur, P0, cs, max_seconds, budget,
                     lead_s=0.0):
    """Targets grouped by phase calibrator; groups by NNLS (deadline: earliest set);
    an NNLS open path inside each group.

    The paper's start rule holds with calibrators: the first group is the one holding the
    earliest-setting target among those that can start earliest (all those up at the
    block start, if any is), and each group's path begins with its earliest-setting target
    among those that can start earliest.
    """
    if ok_t.size == 0:
        return []
    groups = {}
    for k in ok_t:
        groups.setdefault(int(t_cal[pos[int(k)]]), []).append(int(k))
    cals = sorted(groups)
    g = len(cals)
    budget_share = max_seconds / (g + 1)

    def first_of(mem):
        mem = np.asarray(mem)
        up = np.maximum(all_rel[mem], 0.0)
        cand = mem[up <= up.min() + 1e-9]
        return int(cand[np.argmin(all_set[cand])])

    lead = first_of(ok_t)
    lead_group = cals.index(int(t_cal[pos[lead]]))
    # cluster order
    if g > 1:
        cidx = np.array([P0 + c for c in cals])
        span = min(budget, 1.2 * dur[ok_t].sum())
        tc = np.zeros((g, g))
        for f in (0.0, 0.5, 1.0):
            az, el = sky(cidx, f * span)
            tc = np.maximum(tc, model.pairwise(az, el))
        work = np.array([dur[groups[c]].sum() + dur[P0 + c] * (1 + np.ceil(dur[groups[c]].sum() / cs.cycle_s))
                         for c in cals])
        dl = np.array([min(all_set[groups[c]].max(), all_set[P0 + c]) for c in cals])  # still useful until
        rel = np.array([max(all_rel[groups[c]].min(), all_rel[P0 + c], 0.0) for c in cals])
        corder, dropped = nnls_order(tc, lead_group, deadline=np.maximum(dl, work + rel), duration=work,
                                     time_cost=tc, release=rel, max_seconds=budget_share)
        corder = np.concatenate([corder, dropped]).astype(int)
        works = dict(zip(cals, work))
    else:
        corder = np.array([0])
        works = {cals[0]: 0.0}
    seq = []
    t_est = float(lead_s)
    for ci in corder:
        c = cals[int(ci)]
        mem = groups[c]
        if len(mem) > 1:
            nodes = np.array(mem)
            az, el = sky(np.concatenate([[P0 + c], nodes]), t_est)
            tcc = model.pairwise(az, el)
            tc = tcc[1:, 1:]
            # the walk visits the calibrator every cycle: each second on a target costs
            # (1 + share) seconds of block, share = (calibrator scan + slews there and back) / cycle
            to_cal = float(np.median(tcc[0, 1:]))
            share = (dur[P0 + c] + 2.0 * to_cal) / max(cs.cycle_s - to_cal, 1.0)
            dur_g = dur[nodes] * (1.0 + share)
            s0 = int(np.flatnonzero(nodes == (lead if c == cals[lead_group] else first_of(mem)))[0])
            # set times as deadlines: a target that sets early is not left to the end of its group
            order, dropped = nnls_order(tc, s0, deadline=np.maximum(all_set[nodes], t_est + dur_g),
                                        duration=dur_g, time_cost=tc, release=all_rel[nodes],
                                        t0=t_est, max_seconds=budget_share)
            order = np.concatenate([order, dropped])
            mem = [int(nodes[o]) for o in order]
        seq += mem
        t_est += works[c]
    return seq


def calibrator_summary(info, scans):
    """Summary keys of a calibrator-aware block, from its scans."""
    cs = info["settings"]
    counts, serves, chosen = {}, {}, []
    for s in scans:
        if s.kind != "target":
            counts[s.name] = counts.get(s.name, 0) + 1
        elif s.extra.get("phase_calibrator"):
            serves[s.extra["phase_calibrator"]] = serves.get(s.extra["phase_calibrator"], 0) + 1
    for s in scans:
        if s.kind != "target" and s.name not in {c["name"] for c in chosen}:
            e = s.extra
            chosen.append({"name": s.name, "kind": s.kind, "catalog": e.get("calibrator_catalog"),
                           "aliases": e.get("calibrator_aliases"), "code": e.get("calibrator_code"),
                           "flux_jy": e.get("calibrator_flux_jy"), "n_scans": counts[s.name],
                           "n_target_scans": serves.get(s.name, 0)})
    setts = {k: getattr(cs, k) for k in ("band", "config", "cycle_s", "phase_scan_s", "flux_scan_s", "setup_s",
                                         "min_flux_jy", "max_separation_deg", "merge_slack_deg", "codes",
                                         "phase_calibrator", "flux_calibrator", "flux_at", "ordering",
                                         "fallback", "split_long")}
    return {
        "calibrators": {"settings": setts, "defaults_sources": dict(cs.sources), "chosen": chosen,
                        "notes": list(info["notes"]), "frequency_ghz": info["freq_ghz"]},
        "total_calibrator_s": float(sum(s.exposure_s for s in scans if s.kind != "target")),
        "setup_s": float(info["setup_s"]) if scans else 0.0,
    }
