"""What a block can observe before its galaxies set: windows and a deadline book for the selection.

Each galaxy of a block has one visible window in it (:class:`BlockWindows`: from its rise,
or the block start if it is up then, to its set, or the block end; the first such stretch,
as the schedule times it). A beam can start no earlier than the latest rise of its galaxies (its *release*)
and must end before the earliest set (its *deadline*).

The selection keeps the beams it has accepted observable together with a
:class:`DeadlineBook`: one telescope observes one beam at a time, so for every interval
``[t1, t2]`` of the block the beams whose window lies inside it must fit in it (Horn's
condition, exact for a schedule that may interrupt beams; each beam is counted with an
overhead allowance for its slew and set-up). A candidate beam gets at most the *slack* the
book leaves in its window; a beam that cannot be completed before it sets, given what is
already selected, is not taken and its galaxies stay available to later beams.

Times are seconds from the block start (plain numpy); release times are rounded up and
deadlines down to a grid of :data:`STEP_S`, so the book errs on the safe side.
"""

from dataclasses import dataclass

import numpy as np

__all__ = ["STEP_S", "Allowances", "BlockWindows", "DeadlineBook", "block_windows", "estimate_allowances",
           "galaxy_windows"]

STEP_S = 300.0
"""Grid of the deadline book (s): a 12 h block has 145 release/deadline times, so a slack
query or a booking is one pass over a 145 x 145 array."""


def galaxy_windows(rise_s, length_s, block_s):
    """The first window each galaxy is up in a block, as ``(start, stop)`` from the block start.

    As the schedule times a pointing (:func:`piso.schedule.schedule_plan`): from the block
    start if it is up then, else from its next rise, to its next set; clipped to the block.
    (A galaxy that sets early and rises again later in the block has the first window only.)

    Parameters
    ----------
    rise_s : array_like
        Next rise after the block start (s), as :func:`piso.pipeline._galaxy_sky` gives it.
    length_s : array_like
        Time up per sidereal day (s; ``inf`` circumpolar, 0 never up).
    block_s : float
        Block length (s).

    Returns
    -------
    start, stop : numpy.ndarray
        ``stop <= start`` where the galaxy is not up in the block.
    """
    from .visibility import SIDEREAL_DAY

    rise = np.asarray(rise_s, float)
    length = np.asarray(length_s, float)
    with np.errstate(invalid="ignore"):
        now_until = rise - SIDEREAL_DAY + length  # the set of the window in progress at the start
        up = now_until > 0
        start = np.where(up, 0.0, rise)
        stop = np.minimum(float(block_s), np.where(up, now_until, rise + length))
    always = np.isinf(length)
    return np.where(always, 0.0, start), np.where(always, float(block_s), stop)


@dataclass
class BlockWindows:
    """Visible window of each galaxy inside the block (seconds from the block start)."""

    rise_s: np.ndarray
    """Start of the galaxy's window: 0 if it is up at the block start, else when it rises."""
    set_s: np.ndarray
    """End of the window: when it sets, or the block end."""
    block_s: float
    """Length of the block."""
    overhead_s: float = 0.0
    """Allowance per pointing for what the block spends besides exposure (slew, set-up)."""
    overhead_share: float = 0.0
    """Allowance per second of exposure (phase-calibrator visits: their scan and slews per cycle)."""
    fixed_s: float = 0.0
    """Allowance once per block (set-up, flux scan), booked in the whole block."""

    @classmethod
    def from_sky(cls, rise_s, length_s, block_s, overhead_s=0.0, overhead_share=0.0, fixed_s=0.0):
        """Windows from the next rise and the time up per day (:func:`galaxy_windows`)."""
        start, stop = galaxy_windows(rise_s, length_s, block_s)
        return cls(rise_s=start, set_s=stop, block_s=float(block_s), overhead_s=float(overhead_s),
                   overhead_share=float(overhead_share), fixed_s=float(fixed_s))

    def __getitem__(self, rows):
        return BlockWindows(self.rise_s[rows], self.set_s[rows], self.block_s, self.overhead_s, self.overhead_share,
                            self.fixed_s)

    def with_allowances(self, allowances):
        """The same windows with other :class:`Allowances`."""
        a = allowances
        return BlockWindows(self.rise_s, self.set_s, self.block_s, float(a.per_pointing_s), float(a.share),
                            float(a.fixed_s))

    def __len__(self):
        return self.rise_s.size

    def of(self, members):
        """Release (latest rise) and deadline (earliest set) of a beam claiming ``members``."""
        members = np.asarray(members, dtype=np.intp)
        if members.size == 0:
            return 0.0, float(self.block_s)
        return float(np.max(self.rise_s[members])), float(np.min(self.set_s[members]))

    def book(self, step_s=STEP_S):
        """An empty :class:`DeadlineBook` for this block."""
        book = DeadlineBook(self.block_s, step_s=step_s, overhead_s=self.overhead_s,
                            overhead_share=self.overhead_share)
        book.reserve(self.fixed_s)
        return book

    def unreachable(self, book, rows, need_s):
        """Those of ``rows`` (galaxy indices) that no beam can reach any more: the slack the
        ``book`` leaves in the galaxy's own window is below ``need_s`` (its least time). A beam
        claiming a galaxy lies inside its window, so it never has more slack than that."""
        rows = np.asarray(rows, dtype=np.intp)
        if rows.size == 0:
            return rows
        key = (book.step_s, book.horizon_s)
        if self.__dict__.get("_cells_key") != key:  # each galaxy's cell of the book, found once
            self.__dict__["_cells"] = book.cells(self.rise_s, self.set_s)
            self.__dict__["_cells_key"] = key
        slack = book.slack_of_cells(self.__dict__["_cells"][rows])
        return rows[slack < np.asarray(need_s, float) - 1e-9]


class DeadlineBook:
    """Exposure booked by release and deadline; the slack a new beam has in its window.

    Keeps ``slack[a, b] = (g[b] - g[a]) - (time booked by beams released at or after
    g[a] and due by g[b])`` on the grid ``g`` of :data:`STEP_S` (each beam's time is its
    exposure times ``1 + overhead_share``, plus ``overhead_s``). The booked beams can be observed one after the other
    (allowing interruptions) exactly when every entry is >= 0.

    Parameters
    ----------
    horizon_s : float
        Block length (s): the last deadline.
    step_s : float
        Grid step (s).
    overhead_s : float
        Allowance added to each beam's exposure.
    overhead_share : float
        Allowance per second of exposure.
    """

    def __init__(self, horizon_s, step_s=STEP_S, overhead_s=0.0, overhead_share=0.0):
        self.horizon_s = float(horizon_s)
        self.step_s = float(step_s)
        self.overhead_s = float(overhead_s)
        self.overhead_share = float(overhead_share)
        m = max(1, int(np.ceil(self.horizon_s / self.step_s - 1e-9)))
        self.grid = np.minimum(np.arange(m + 1) * self.step_s, self.horizon_s)
        # a >= b: <= 0, never a beam's window
        self.slack = self.grid[None, :] - self.grid[:, None]

    def _slots(self, release_s, deadline_s):
        a = int(np.clip(np.ceil(release_s / self.step_s - 1e-9), 0, self.grid.size - 1))
        b = self.grid.size - 1 if deadline_s >= self.horizon_s else \
            int(np.clip(np.floor(deadline_s / self.step_s + 1e-9), 0, self.grid.size - 1))
        return a, b

    def slack_s(self, release_s, deadline_s):
        """Longest exposure a beam released at ``release_s`` and due by ``deadline_s`` can add
        (its overhead allowance already taken off; negative: none)."""
        a, b = self._slots(release_s, deadline_s)
        if a >= b:
            return -np.inf
        return self._exposure(float(self.slack[:a + 1, b:].min()))

    def _exposure(self, slack):
        """The exposure whose booked time is ``slack``."""
        return (slack - self.overhead_s) / (1.0 + self.overhead_share)

    def booked_s(self, exposure_s):
        """Time a beam of ``exposure_s`` takes in the book (exposure and allowances)."""
        return float(exposure_s) * (1.0 + self.overhead_share) + self.overhead_s

    def fits(self, release_s, deadline_s, exposure_s):
        """Whether a beam of ``exposure_s`` in this window can be booked."""
        return exposure_s <= self.slack_s(release_s, deadline_s) + 1e-9

    def add(self, release_s, deadline_s, exposure_s):
        """Book a beam (the caller checked :meth:`fits`)."""
        a, b = self._slots(release_s, deadline_s)
        self.slack[:a + 1, b:] -= self.booked_s(exposure_s)

    def reserve(self, seconds):
        """Book ``seconds`` once in the whole block (set-up, flux scan: anywhere in it)."""
        self.slack[0, -1] -= float(seconds)

    def cells(self, release_s, deadline_s):
        """Flat index of each window's ``(release, deadline)`` cell on the grid; -1 where the
        window holds no grid interval."""
        r = np.asarray(release_s, float)
        d = np.asarray(deadline_s, float)
        m = self.grid.size - 1
        a = np.clip(np.ceil(r / self.step_s - 1e-9), 0, m).astype(np.intp)
        b = np.where(d >= self.horizon_s, m, np.clip(np.floor(d / self.step_s + 1e-9), 0, m)).astype(np.intp)
        return np.where(a < b, a * (m + 1) + b, -1)

    def slack_of_cells(self, cells):
        """:meth:`slack_s` of windows given by their :meth:`cells`."""
        # least slack over rows <= a and columns >= b, for every (a, b)
        low = np.minimum.accumulate(np.minimum.accumulate(self.slack, axis=0)[:, ::-1], axis=1)[:, ::-1]
        cells = np.asarray(cells, np.intp)
        return np.where(cells >= 0, self._exposure(low.ravel()[np.maximum(cells, 0)]), -np.inf)

    def slack_many_s(self, release_s, deadline_s):
        """:meth:`slack_s` of many windows at once (arrays)."""
        return self.slack_of_cells(self.cells(release_s, deadline_s))


def _move_s(model, deg):
    """Slew time (s) of moves of ``deg`` on the sky, half on each axis (settle included)."""
    d = np.asarray(deg, float) / np.sqrt(2.0)
    return np.asarray(model.move_time(d, d), float)


def _nn_path(start, pts):
    """Nearest-neighbour open path from ``start`` (unit vector) through ``pts`` (n, 3): the
    hops (deg) in order, and the last point."""
    left = np.ones(len(pts), bool)
    cur, hops = start, np.empty(len(pts))
    for i in range(len(pts)):
        d = np.where(left, pts @ cur, -2.0)
        j = int(np.argmax(d))
        hops[i] = np.degrees(np.arccos(np.clip(d[j], -1.0, 1.0)))
        left[j] = False
        cur = pts[j]
    return hops, cur


@dataclass
class Allowances:
    """What a block spends besides exposure, estimated before the selection
    (:func:`estimate_allowances`) or measured on a schedule."""

    per_pointing_s: float
    """Per pointing: its slew, and its share of its calibrator group's opening and closing visits."""
    share: float
    """Per second of exposure: the phase-calibrator visits inside a group (one per cycle)."""
    fixed_s: float = 0.0
    """Once per block: set-up and flux/bandpass scan, with the slew from it."""
    exposure_s: float = float("nan")
    """Exposure the block holds with these allowances (the selection's budget)."""
    n_pointings: int = 0
    """Pointings of the provisional plan the estimate was made on."""
    detail: dict = None

    def total_s(self, exposure_s, n_pointings):
        """Block time of ``n_pointings`` pointings with ``exposure_s`` in all."""
        return self.fixed_s + float(exposure_s) * (1.0 + self.share) + n_pointings * self.per_pointing_s


PROVISIONAL_CELL = 1.77
"""Side of a provisional pointing's cell over the beam's cut radius (its area is the cut disc's)."""


def _provisional(vec, prob, need, cut_arcmin):
    """A provisional plan: the galaxies in decreasing probability per second of their own time,
    one pointing per HEALPix cell of about the cut disc's area (its time the longest its
    galaxies taken so far need). Per galaxy in that order: the exposure and pointings of the
    plan up to it (cumulative), and each pointing's first galaxy and cell."""
    import astropy.units as u
    import astropy_healpix as ah

    side = PROVISIONAL_CELL * max(float(cut_arcmin), 1e-3) / 60.0
    nside = 2 ** int(np.clip(np.round(np.log2(58.6 / side)), 0, 29))
    lon = np.arctan2(vec[:, 1], vec[:, 0])
    lat = np.arcsin(np.clip(vec[:, 2], -1.0, 1.0))
    cell = np.asarray(ah.lonlat_to_healpix(lon * u.rad, lat * u.rad, nside, order="nested"), np.int64)
    rank = np.argsort(-prob / need, kind="stable")
    c, t = cell[rank], need[rank]
    _, g = np.unique(c, return_inverse=True)
    by = np.lexsort((np.arange(c.size), g))  # by cell, then rank
    gs, ts = g[by], t[by]
    big = float(ts.max()) + 1.0
    run = np.maximum.accumulate(ts + gs * big) - gs * big  # running longest time within each cell
    first = np.ones(c.size, bool)
    first[1:] = gs[1:] != gs[:-1]
    inc = np.empty(c.size)
    inc[by] = run - np.where(first, 0.0, np.concatenate(([0.0], run[:-1])))
    new = np.zeros(c.size, bool)
    new[by] = first
    return rank, np.cumsum(inc), np.cumsum(new), new


def _group_costs(model, vec_p, exp_p, set_p, cal_vec, assign, cs, slews):
    """Overheads of calibrator groups (see :func:`estimate_allowances`): per block, of the
    visits inside groups (per cycle), visits, groups, the parts, and the groups' calibrators in
    the order they set."""
    per, inside, groups, visits = 0.0, 0.0, 0, 0
    parts = {"target_slew_s": 0.0, "calibrator_slew_s": 0.0, "calibrator_scans_s": 0.0}
    cals = np.unique(assign[assign >= 0])
    sets = np.array([set_p[assign == j].min() for j in cals])
    cals = cals[np.argsort(sets, kind="stable")]  # the schedule takes the group that sets first first
    for j in cals:
        rows = np.flatnonzero(assign == j)
        hops, last = _nn_path(cal_vec[j], vec_p[rows])
        back = np.degrees(np.arccos(np.clip(last @ cal_vec[j], -1.0, 1.0)))
        t_hops = _move_s(model, hops) if slews else np.zeros(hops.size)
        t_back = float(_move_s(model, back)) if slews else 0.0
        e = float(exp_p[rows].sum() + t_hops[1:].sum())
        k = int(np.ceil(e / float(cs.cycle_s) - 1e-9)) - 1  # visits inside the group, one per cycle
        sep = float(np.mean(hops[:1].tolist() + [back]))
        # opening and closing visits, the slews to the first target and back; the group's target slews
        per += 2 * float(cs.phase_scan_s) + float(t_hops.sum()) + t_back
        inside += max(k, 0) * (float(cs.phase_scan_s) + (2 * float(_move_s(model, sep)) if slews else 0.0))
        parts["target_slew_s"] += float(t_hops[1:].sum())
        parts["calibrator_slew_s"] += float(t_hops[0]) + t_back + max(k, 0) * (2 * float(_move_s(model, sep)) if slews else 0.0)
        parts["calibrator_scans_s"] += (2 + max(k, 0)) * float(cs.phase_scan_s)
        groups += 1
        visits += 2 + max(k, 0)
    if cals.size > 1 and slews:  # from one group's calibrator to the next one's, in the order they set
        hops = np.degrees(np.arccos(np.clip(np.sum(cal_vec[cals[1:]] * cal_vec[cals[:-1]], axis=1), -1.0, 1.0)))
        per += float(_move_s(model, hops).sum())
        parts["calibrator_slew_s"] += float(_move_s(model, hops).sum())
    return per, inside, groups, visits, parts, cals


def estimate_allowances(telescope, settings, vec, prob, need, windows, cut_arcmin, *, band=None, cap_s=np.inf,
                        iterations=4):
    """The overheads a block will spend besides exposure, from a provisional plan.

    The provisional plan (:func:`_provisional`) takes the region's observable galaxies in
    decreasing probability per second, one pointing per cell of the beam's size. On its
    pointings: without calibrators, the slews of a nearest-neighbour path through them;
    with calibrators, each pointing's phase calibrator (as the schedule assigns them,
    :func:`piso.calibrators.select.assign_phase_calibrators`), and per calibrator group a
    nearest-neighbour path from the calibrator through its pointings and back, an opening
    and a closing calibrator visit, one visit more per cycle of exposure, and the slews
    from one group's calibrator to the next; once per block the set-up and the flux scan
    with a slew to it. The plan grows until its exposure plus these overheads fill the
    time the region is up in the block; the overheads are re-measured on the plan of that
    size (``iterations`` times), so the allowances are those of a plan the block can hold.

    Parameters
    ----------
    telescope : `~piso.telescopes.Telescope`
    settings : `~piso.schedule.ScheduleSettings`
    vec, prob, need : numpy.ndarray
        Unit vectors, probabilities and least times (s) of the observable galaxies.
    windows : BlockWindows
        Their windows (the time the region is up: first rise to last set).
    cut_arcmin : float
        Cut radius of the beam.
    band : str
        The plan's band (for the calibrators, when their settings name none).
    cap_s : float
        Longest pointing.

    Returns
    -------
    Allowances
    """
    model = telescope.slew_model()
    slews = bool(getattr(settings, "slew_in_budget", True))
    block = float(windows.block_s)
    avail = block if len(windows) == 0 else min(block, float(windows.set_s.max() - max(windows.rise_s.min(), 0.0)))
    need = np.minimum(np.asarray(need, float), min(float(cap_s), block))
    if prob.size == 0:
        return Allowances(0.0, 0.0, 0.0, avail, 0, {})
    rank, E, N, new = _provisional(vec, prob, need, cut_arcmin)
    cal = getattr(settings, "calibrators", None)
    fixed, cand, flux_vec = 0.0, None, None
    if cal is not None:
        from .calibrators.select import assign_phase_calibrators, flux_candidates, phase_candidates, resolve_settings

        cs = resolve_settings(cal, telescope, cal.band or band)
        band = telescope.band(cs.band)
        cand = phase_candidates(telescope, cs, float(band.frequency.to_value("GHz")))
        cal_vec = _unit(cand.ra, cand.dec) if len(cand.cals) else np.zeros((0, 3))
        fixed = float(cs.setup_s)
        if cs.flux_at != "none":
            fixed += float(cs.flux_scan_s)
            if slews:  # the telescope's first flux calibrator (in order of preference)
                from .errors import PisoError

                try:
                    fl = flux_candidates(telescope, cs)
                except PisoError:  # not in the list: no slew to it is allowed for
                    fl = []
                flux_vec = _unit(fl[0].ra_deg, fl[0].dec_deg) if fl else None

    def overheads(k):
        """(per pointing, per exposure, detail) of the provisional plan up to rank ``k``."""
        sel = rank[:k + 1]
        first = sel[new[:k + 1]]
        vec_p = vec[first]
        exp_p = np.full(first.size, float(E[k]) / max(first.size, 1))
        n = first.size
        if cal is None:
            hops, _ = _nn_path(vec_p[0], vec_p[1:]) if n > 1 else (np.zeros(0), None)
            per = float(_move_s(model, hops).sum()) / n if slews and n > 1 else 0.0
            return per, 0.0, {"n_pointings": n, "target_slew_s": per * n}
        if len(cand.cals) == 0:
            return 0.0, 0.0, {"n_pointings": n}
        ra = np.degrees(np.arctan2(vec_p[:, 1], vec_p[:, 0])) % 360.0
        dec = np.degrees(np.arcsin(np.clip(vec_p[:, 2], -1.0, 1.0)))
        assign, _ = assign_phase_calibrators(ra, dec, cand, cs.max_separation_deg, cs.merge_slack_deg,
                                             preferred=cs.preferred_separation_deg)
        per, inside, groups, visits, parts, order = _group_costs(model, vec_p, exp_p, windows.set_s[first], cal_vec,
                                                                 assign, cs, slews)
        if flux_vec is not None and order.size:  # the flux scan opens the block: slew to the first group
            t = float(_move_s(model, np.degrees(np.arccos(np.clip(flux_vec @ cal_vec[order[0]], -1.0, 1.0)))))
            per += t
            parts["calibrator_slew_s"] += t
        e = max(float(E[k]), 1.0)
        return per / n, inside / e, {"n_pointings": n, "n_groups": groups, "n_calibrator_visits": visits, **parts}

    per, share, detail = 0.0, 0.0, {}
    for _ in range(max(1, iterations)):
        total = fixed + E * (1.0 + share) + N * per
        k = max(0, int(np.searchsorted(total, avail, side="right")) - 1)
        per, share, detail = overheads(k)
    total = fixed + E * (1.0 + share) + N * per
    k = max(0, int(np.searchsorted(total, avail, side="right")) - 1)
    detail.update({"available_s": avail, "provisional_exposure_s": float(E[k])})
    budget = max(0.0, (avail - fixed - N[k] * per) / (1.0 + share))
    return Allowances(float(per), float(share), float(fixed), float(budget), int(N[k]), detail)


def _unit(ra_deg, dec_deg):
    ra, dec = np.radians(np.asarray(ra_deg, float)), np.radians(np.asarray(dec_deg, float))
    return np.stack([np.cos(dec) * np.cos(ra), np.cos(dec) * np.sin(ra), np.sin(dec)], axis=-1)


def block_windows(telescope, settings, sky, block_s, allowances=None):
    """:class:`BlockWindows` of the region's galaxies for a block, with the ``allowances``
    (:class:`Allowances`) of its deadline book (none: no allowance).

    Parameters
    ----------
    telescope : `~piso.telescopes.Telescope`
    settings : `~piso.schedule.ScheduleSettings`
    sky : tuple
        :func:`piso.pipeline._galaxy_sky` at the block start (next rise, time up per day, ...).
    block_s : float
        Block length (s).
    allowances : Allowances, optional
    """
    rise, length = sky[0], sky[1]
    a = allowances or Allowances(0.0, 0.0)
    return BlockWindows.from_sky(rise, length, block_s, overhead_s=a.per_pointing_s, overhead_share=a.share,
                                 fixed_s=a.fixed_s)
