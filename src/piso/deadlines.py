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

__all__ = ["STEP_S", "BlockWindows", "DeadlineBook", "block_windows", "galaxy_windows"]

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

    @classmethod
    def from_sky(cls, rise_s, length_s, block_s, overhead_s=0.0, overhead_share=0.0):
        """Windows from the next rise and the time up per day (:func:`galaxy_windows`)."""
        start, stop = galaxy_windows(rise_s, length_s, block_s)
        return cls(rise_s=start, set_s=stop, block_s=float(block_s), overhead_s=float(overhead_s),
                   overhead_share=float(overhead_share))

    def __getitem__(self, rows):
        return BlockWindows(self.rise_s[rows], self.set_s[rows], self.block_s, self.overhead_s, self.overhead_share)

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
        return DeadlineBook(self.block_s, step_s=step_s, overhead_s=self.overhead_s,
                            overhead_share=self.overhead_share)

    def unreachable(self, book, rows, need_s):
        """Those of ``rows`` (galaxy indices) that no beam can reach any more: the slack the
        ``book`` leaves in the galaxy's own window is below ``need_s`` (its least time). A beam
        claiming a galaxy lies inside its window, so it never has more slack than that."""
        rows = np.asarray(rows, dtype=np.intp)
        if rows.size == 0:
            return rows
        slack = book.slack_many_s(self.rise_s[rows], self.set_s[rows])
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

    def slack_many_s(self, release_s, deadline_s):
        """:meth:`slack_s` of many windows at once (arrays)."""
        r = np.asarray(release_s, float)
        d = np.asarray(deadline_s, float)
        m = self.grid.size - 1
        a = np.clip(np.ceil(r / self.step_s - 1e-9), 0, m).astype(np.intp)
        b = np.where(d >= self.horizon_s, m, np.clip(np.floor(d / self.step_s + 1e-9), 0, m)).astype(np.intp)
        # least slack over rows <= a and columns >= b, for every (a, b)
        low = np.minimum.accumulate(np.minimum.accumulate(self.slack, axis=0)[:, ::-1], axis=1)[:, ::-1]
        return np.where(a < b, self._exposure(low[a, b]), -np.inf)


OVERHEAD_MOVE_DEG = 0.5
"""Move (deg, on each axis) whose slew time is the overhead allowance of a pointing: the
nearest-neighbour order moves between close pointings (VLA S, 7.5 h: 8.3 s of slew per
pointing measured on MS190227n; the allowance is 7.7 s)."""


def block_windows(telescope, settings, sky, block_s):
    """:class:`BlockWindows` of the region's galaxies for a block.

    The allowances: per pointing, the slew of :data:`OVERHEAD_MOVE_DEG` on each axis (when
    slews count in the block); with calibrators, per second of exposure, one phase-calibrator
    scan and the slews to it and back (half its largest separation on each axis) per cycle.

    Parameters
    ----------
    telescope : `~piso.telescopes.Telescope`
    settings : `~piso.schedule.ScheduleSettings`
        Whether slews count in the block (``slew_in_budget``) and the calibrators.
    sky : tuple
        :func:`piso.pipeline._galaxy_sky` at the block start (next rise, time up per day, ...).
    block_s : float
        Block length (s).
    """
    rise, length = sky[0], sky[1]
    model = telescope.slew_model()
    slews = bool(getattr(settings, "slew_in_budget", True))
    overhead = float(model.move_time(OVERHEAD_MOVE_DEG, OVERHEAD_MOVE_DEG)) if slews else 0.0
    share = 0.0
    cal = getattr(settings, "calibrators", None)
    if cal is not None:
        from .calibrators.select import resolve_settings

        cal = resolve_settings(cal, telescope, cal.band)
        half = 0.5 * float(cal.max_separation_deg)
        visit = float(cal.phase_scan_s) + (2 * float(model.move_time(half, half)) if slews else 0.0)
        share = visit / float(cal.cycle_s)
    return BlockWindows.from_sky(rise, length, block_s, overhead_s=overhead, overhead_share=share)
