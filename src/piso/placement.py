"""Where to put a beam: candidate centres shifted to trade probability against time.

Paper §2.1 (Eq. 5, Fig. 3) and flowchart steps 5-7. A *candidate* is anchored on
a seed galaxy; its centre may move up to ``shift_radius`` (default: the beam's
cut radius, the paper's :math:`r_b`) from the seed. For a centre :math:`c`,
the beam *claims* the remaining galaxies inside the cut radius whose time
:math:`t_i = t_\\mathrm{ref}(d_i/d_\\mathrm{ref})^4/b(\\theta_i)^2` fits under the
cap, and its time is :math:`T = \\max(T_\\mathrm{min}, \\max_i t_i)`, so every
claimed galaxy is reached to the luminosity limit.

Objectives (``objective``), all with "equal weight" on probability and time:

``rate`` (default)
    :math:`P_b/T` with the paper's beam probability :math:`P_b=\\sum_i p_i b(\\theta_i)`
    (Eq. 3): equal weight in :math:`\\log P_b - \\log T`. This is what makes the
    four two-galaxy cases of Fig. 3 come out as the paper draws them.
``rate-unweighted``
    :math:`\\sum_i p_i / T`: probability reached to the limit per second.
``probability``
    :math:`P_b` alone (time only through the cap and the budget), ties to the shorter.

Claim rules (``claim``): ``all`` claims every reachable galaxy in the beam
(the paper); ``best`` (default) claims the prefix (by time) that maximises the
objective, leaving the slow ones for a later beam.

The search per candidate is a hexagonal grid of centres within the shift
radius, plus the positions of nearby galaxies, refined by a shrinking pattern
search. Everything is evaluated in batches of candidates with numpy.
"""

from dataclasses import dataclass, field

import astropy.units as u
import numpy as np

from .errors import PisoError

__all__ = ["BeamSearch", "PlacedBeam", "OBJECTIVES", "CLAIMS", "radec_to_vec", "vec_to_radec"]

OBJECTIVES = ("rate", "rate-unweighted", "probability")
CLAIMS = ("all", "best")
_ARCMIN = np.pi / (180 * 60)
SORT_PRUNING = True
"""Leave out of the search's sort the slow galaxies that cannot end a best claim (exact; see
:meth:`BeamSearch._score_theta2`). False: sort them all (the reference for the tests)."""


def whole_seconds(t):
    """Times rounded up to whole seconds, ignoring rounding noise below a microsecond."""
    return np.ceil(np.asarray(t) - 1e-6)


def radec_to_vec(ra_deg, dec_deg):
    """Unit vectors (..., 3) from RA, Dec in degrees."""
    ra = np.deg2rad(np.asarray(ra_deg, float))
    dec = np.deg2rad(np.asarray(dec_deg, float))
    cd = np.cos(dec)
    return np.stack([cd * np.cos(ra), cd * np.sin(ra), np.sin(dec)], axis=-1)


def vec_to_radec(vec):
    """RA in [0, 360) and Dec in degrees from vectors (..., 3)."""
    vec = np.asarray(vec, float)
    ra = np.rad2deg(np.arctan2(vec[..., 1], vec[..., 0])) % 360.0
    dec = np.rad2deg(np.arcsin(np.clip(vec[..., 2] / np.linalg.norm(vec, axis=-1), -1, 1)))
    return ra, dec


def chord_of_arcmin(theta_arcmin):
    """Chord length on the unit sphere for an angle in arcmin."""
    return 2 * np.sin(0.5 * np.asarray(theta_arcmin) * _ARCMIN)


def separation_arcmin(a, b):
    """Angle between unit vectors, in arcmin, accurate at small separations."""
    chord = np.linalg.norm(np.asarray(a) - np.asarray(b), axis=-1)
    return 2 * np.arcsin(np.clip(chord / 2, 0, 1)) / _ARCMIN


def _tangent_basis(seed):
    """East and north unit vectors (B,3) at each seed (B,3); safe at the poles."""
    ref = np.where(np.abs(seed[:, 2:3]) > 0.999, [[1.0, 0, 0]], [[0, 0, 1.0]])
    east = np.cross(ref, seed)
    east /= np.linalg.norm(east, axis=1, keepdims=True)
    north = np.cross(seed, east)
    return east, north


def _hex_grid(step):
    """Offsets (x, y) of a hexagonal grid of spacing ``step`` inside the unit disc."""
    n = int(np.ceil(1 / step)) + 1
    i, j = np.meshgrid(np.arange(-n, n + 1), np.arange(-n, n + 1))
    x = (i + 0.5 * j).ravel() * step
    y = (j * np.sqrt(3) / 2).ravel() * step
    keep = x**2 + y**2 <= 1 + 1e-9
    return np.stack([x[keep], y[keep]], axis=1)


@dataclass
class PlacedBeam:
    """One chosen pointing."""

    centre: np.ndarray
    """Unit vector of the beam centre."""
    exposure_s: float
    """Time on source (whole seconds)."""
    score: float
    """Objective value that chose it."""
    members: np.ndarray
    """Indices of the claimed galaxies in the galaxy arrays given to the search."""
    offset_arcmin: np.ndarray
    """Offset of each claimed galaxy from the centre."""
    response: np.ndarray
    """Beam power response at each claimed galaxy."""
    time_needed_s: np.ndarray
    """Time each claimed galaxy needs at its offset (all are <= ``exposure_s``)."""
    seed: int = -1
    """Index of the galaxy the candidate was anchored on (-1: none)."""

    @property
    def radec(self):
        ra, dec = vec_to_radec(self.centre)
        return float(ra), float(dec)


@dataclass
class BeamSearch:
    """Scores and places beams on a set of galaxies (plain numpy inside)."""

    beam: object
    """Primary beam (:class:`piso.beams.PrimaryBeam`)."""
    exposure: object
    """Time model (:class:`piso.exposure.ExposureModel`)."""
    objective: str = "rate"
    """One of :data:`OBJECTIVES`."""
    claim: str = "best"
    """One of :data:`CLAIMS`."""
    shift_radius: u.Quantity | None = None
    """Largest move of the centre from its seed galaxy (default: the beam's cut radius)."""
    grid_step: float = 1 / 2
    """Spacing of the centre grid, as a fraction of the shift radius."""
    refine_levels: int = 4
    """Halvings of the pattern-search step after the grid."""
    galaxy_centres: int = 12
    """How many nearby galaxies' positions are also tried as centres."""
    quick_centres: int = 8
    """Centres tried by the quick search (the seed and the closest galaxies)."""
    max_batch_elements: int = 200_000
    """Size of a batch (candidates x centres x neighbours) evaluated at once."""
    overhead_s: float = 0.0
    """Seconds a pointing costs in the block besides its exposure (slew and settle before it),
    counted in the time of the ``rate`` objectives: :math:`P_b/(T + o)`. Where exposures are
    comparable to ``o`` (slew-bound mosaics) this prefers fewer, longer beams. 0 (default):
    the paper's :math:`P_b/T`."""
    _grid: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        if self.objective not in OBJECTIVES:
            raise PisoError(f"--objective must be one of {', '.join(OBJECTIVES)}, got {self.objective!r}")
        if self.claim not in CLAIMS:
            raise PisoError(f"--claim must be one of {', '.join(CLAIMS)}, got {self.claim!r}")
        self.cut_arcmin = float(self.beam.cut_radius_arcmin)
        self._cut2 = self.cut_arcmin**2
        shift = self.cut_arcmin if self.shift_radius is None else float(
            u.Quantity(self.shift_radius).to_value(u.arcmin))
        if shift < 0:
            raise PisoError(f"--shift-radius must not be negative, got {self.shift_radius}")
        self.shift_arcmin = shift
        self._grid = _hex_grid(self.grid_step) if shift > 0 else np.zeros((1, 2))
        self.tmin = self.exposure.minimum_s
        self.cap = self.exposure.cap_s
        if not np.isfinite(self.overhead_s) or self.overhead_s < 0:
            raise PisoError(f"the per-pointing overhead must be a non-negative number of seconds, got {self.overhead_s}")
        self.overhead_s = float(self.overhead_s)

    @property
    def neighbourhood_arcmin(self):
        """Galaxies a candidate can claim lie within this angle of its seed."""
        return self.shift_arcmin + self.cut_arcmin

    # -- scoring -----------------------------------------------------------------------------
    def _score(self, centres, nb, nb_ok, caps, vec, prob, tau):
        """Score centres (B,M,3) against neighbours ``nb`` (B,N), exactly -> score, T, t_threshold (B,M)."""
        chord2 = np.maximum(2 - 2 * np.einsum("bmk,bnk->bmn", centres, vec[nb]), 0)
        # theta = 2 asin(c/2), so theta^2 = c^2 (1 + c^2/12 + ...): exact to 1e-9 at these angles
        theta2 = chord2 * (1 + chord2 / 12) / _ARCMIN**2
        return self._score_theta2(theta2, nb_ok, tau[nb], prob[nb], caps)

    def _score_theta2(self, theta2, nb_ok, tau_nb, p_nb, caps, floor=None, valid=None):
        r"""Score from squared offsets (B,M,N) in arcmin^2 of each neighbour from each centre.

        Only the pairs inside the cut are kept, in flat arrays (row = centre). A claim
        of the galaxies needing at most :math:`T_\mathrm{min}` costs :math:`T_\mathrm{min}`
        whatever their order, so only the slower ones are sorted by time (with ``best``).

        With ``best``, a slow galaxy can end the best claim of its centre only if the objective
        of all the centre's probability at its time reaches a score known to be reachable (the
        objective rises with the probability), so the later galaxies are not sorted (with
        :data:`SORT_PRUNING`). That score is the centre's own quick claim; with ``floor`` (B,)
        given, also ``floor`` and the best quick claim of the candidate's ``valid`` (B,M) centres:
        the caller then uses only each candidate's best centre among its valid ones, and only if
        it reaches ``floor``; the scores and times of the other centres may come out lower.
        """
        B, M, N = theta2.shape
        R = B * M
        inside = theta2 <= self._cut2
        inside &= nb_ok[:, None, :]
        fi = np.flatnonzero(inside)
        row = fi // N  # row = b * M + m, non-decreasing
        gi = fi - (row - row // M) * N  # = b * N + n: the neighbour's place in (B, N)
        resp = self.beam.response_theta2(theta2.ravel()[fi])
        with np.errstate(divide="ignore", invalid="ignore"):
            tt = whole_seconds(tau_nb.ravel()[gi] / (resp * resp))
        good = (resp > 0) & (tt <= (caps[0] if np.all(caps == caps[0]) else caps[gi // N]))
        if not good.all():
            row, gi, resp, tt = row[good], gi[good], resp[good], tt[good]
        pw = p_nb.ravel()[gi] * resp if self.objective != "rate-unweighted" else p_nb.ravel()[gi]
        has = np.bincount(row, minlength=R) > 0
        if self.claim == "all":
            tmax = np.full(R, -np.inf)
            if row.size:
                starts = np.flatnonzero(np.r_[True, row[1:] != row[:-1]])
                tmax[row[starts]] = np.maximum.reduceat(tt, starts)
            T = np.maximum(self.tmin, tmax)
            score = np.where(has, self._objective(np.bincount(row, weights=pw, minlength=R), T), -np.inf)
            shape = (B, M)
            return score.reshape(shape), T.reshape(shape), tmax.reshape(shape)
        quick = tt <= self.tmin
        P0 = np.bincount(row[quick], weights=pw[quick], minlength=R)
        score = np.where(P0 > 0, self._objective(P0, np.full(R, self.tmin)), -np.inf)
        thr = np.where(P0 > 0, self.tmin, np.inf)
        slow = ~quick
        rs, ts, ps = row[slow], tt[slow], pw[slow]
        if SORT_PRUNING and rs.size:
            # the score reachable by each centre (its quick claim), or by its candidate
            known = score
            if floor is not None:
                ok = np.ones((B, M), bool) if valid is None else valid
                cand = np.maximum(np.where(ok, score.reshape(B, M), -np.inf).max(axis=1), floor)
                known = np.maximum(score, np.repeat(cand, M))
            Pall = P0 + np.bincount(rs, weights=ps, minlength=R)
            # a galaxy is kept if it, or a later one of its centre (rs is non-decreasing), can end
            # a claim that reaches that score
            can = np.where(self._objective(Pall[rs], ts) >= known[rs], ts, -np.inf)
            starts = np.flatnonzero(np.r_[True, rs[1:] != rs[:-1]])
            last = np.maximum.reduceat(can, starts)
            keep = ts <= np.repeat(last, np.diff(np.r_[starts, rs.size]))
            rs, ts, ps = rs[keep], ts[keep], ps[keep]
        if rs.size:
            order = np.argsort(rs.astype(np.int64) * (int(ts.max()) + 1) + ts.astype(np.int64), kind="stable")
            rs, ts, ps = rs[order], ts[order], ps[order]
            csum = np.cumsum(ps)
            starts = np.flatnonzero(np.r_[True, rs[1:] != rs[:-1]])  # runs of one row
            first = np.repeat(starts, np.diff(np.r_[starts, rs.size]))
            P = csum - np.where(first > 0, csum[first - 1], 0.0) + P0[rs]
            s = self._objective(P, ts)
            best = np.full(R, -np.inf)
            best[rs[starts]] = np.maximum.reduceat(s, starts)
            win = np.flatnonzero((s == best[rs]) & (s > score[rs]))
            who, k = np.unique(rs[win], return_index=True)  # the first (fastest) of equal scores
            score[who], thr[who] = best[who], ts[win[k]]
        thr = np.where(has, thr, np.inf)
        shape = (B, M)
        return score.reshape(shape), np.maximum(self.tmin, thr).reshape(shape), thr.reshape(shape)

    def _objective(self, P, T):
        """Score of a beam of probability ``P`` and exposure ``T``: increasing in ``P``, decreasing in ``T``."""
        with np.errstate(divide="ignore", invalid="ignore"):
            if self.objective == "probability":
                return np.where(P > 0, P - 1e-12 * T, -np.inf)
            return np.where(P > 0, P / (T + self.overhead_s), -np.inf)

    def upper_bounds(self, csr, prob, tau, alive, cap, rows=None):
        r"""A bound on candidates' scores that removals and a smaller cap can only lower.

        A neighbour at angle :math:`\delta` from the seed is at least
        :math:`\max(0, \delta - r_\mathrm{shift})` from any centre the candidate
        may take, so it needs at least :math:`\tau' = \tau / b^2` there and adds at
        most :math:`p\,b`. For a claimed set whose slowest such bound is
        :math:`\tau'^*`, the probability is at most that of the neighbours with
        :math:`\tau' \le \tau'^*` and the time at least :math:`\max(T_\mathrm{min}, \tau'^*)`.

        Parameters
        ----------
        csr : tuple (indptr, indices, sep_arcmin)
            Neighbourhoods of all seeds and each neighbour's angle from its seed.
        prob, tau, alive : arrays (N,)
        cap : float
            Effective time cap (s).
        rows : array of int, optional
            Seeds to bound (default: all).
        """
        indptr, indices, sep = csr
        if rows is None:
            rows = np.arange(len(indptr) - 1)
        rows = np.asarray(rows, dtype=np.intp)
        # in pieces of about max_batch_elements pairs: small temporaries are reused, not paged in anew
        total = np.cumsum(indptr[rows + 1] - indptr[rows])
        cuts = np.unique(np.r_[0, np.searchsorted(total, np.arange(self.max_batch_elements, total[-1] if total.size else 0,
                                                                    self.max_batch_elements)), rows.size])
        return np.concatenate([np.zeros(0)] + [self._upper_bounds_part(csr, prob, tau, alive, cap, rows[a:b])
                                               for a, b in zip(cuts[:-1], cuts[1:])])

    def _upper_bounds_part(self, csr, prob, tau, alive, cap, rows):
        indptr, indices, sep = csr
        counts = indptr[rows + 1] - indptr[rows]
        pos = np.repeat(indptr[rows] - np.cumsum(counts) + counts, counts) + np.arange(counts.sum())
        owner = np.repeat(np.arange(rows.size), counts)
        gal = indices[pos]
        return self._bound_pairs(rows.size, owner, gal, sep[pos] - self.shift_arcmin, prob, tau, alive, cap)

    def _bound_pairs(self, n_owners, owner, gal, gap, prob, tau, alive, cap):
        """Bounds of :meth:`upper_bounds` from flat (owner, galaxy, least offset) pairs."""
        gap = np.clip(gap, 0, None)
        b = np.where(gap <= self.cut_arcmin, self.beam.response_theta2(np.square(np.minimum(gap, self.cut_arcmin))),
                     0.0)
        with np.errstate(divide="ignore"):
            t0 = whole_seconds(tau[gal] / b**2)
        keep = alive[gal] & (b > 0) & (t0 <= cap)
        weight = 1.0 if self.objective == "rate-unweighted" else b[keep]
        owner, t0, p = owner[keep], t0[keep], prob[gal][keep] * weight
        ub = np.full(n_owners, -np.inf)
        if owner.size == 0:
            return ub
        # = lexsort((t0, owner)), on one exact integer key (t0 are whole seconds)
        order = np.argsort(owner.astype(np.int64) * (int(t0.max()) + 1) + t0.astype(np.int64))  # ties: any order
        owner, t0, p = owner[order], t0[order], p[order]
        # per owner (a run of the sorted pairs): cumulative sums from the run's start
        starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
        csum = np.cumsum(p)
        base = np.r_[0.0, csum[starts[1:] - 1]]
        P = csum - np.repeat(base, np.diff(np.r_[starts, owner.size]))
        s = P if self.objective == "probability" else P / (np.maximum(self.tmin, t0) + self.overhead_s)
        ub[owner[starts]] = np.maximum.reduceat(s, starts)
        return ub

    def claimable(self, csr, tau, alive, cap, rows):
        """Whether a beam at any centre a candidate may take can still claim a galaxy.

        False for a row means every search and re-score of that candidate gives nothing,
        now and after any removal or smaller cap: each alive neighbour needs more than
        ``cap`` even at its least offset from any centre within the shift radius (the
        angle from the seed less the shift radius, less a margin that covers the search's
        float32 gnomonic plane).

        Parameters
        ----------
        csr : tuple (indptr, indices, sep_arcmin)
        tau, alive : arrays (N,)
        cap : float
        rows : array of int
        """
        indptr, indices, sep = csr
        rows = np.asarray(rows, dtype=np.intp)
        counts = indptr[rows + 1] - indptr[rows]
        pos = np.repeat(indptr[rows] - np.cumsum(counts) + counts, counts) + np.arange(counts.sum())
        owner = np.repeat(np.arange(rows.size), counts)
        gal = indices[pos]
        live = alive[gal]
        owner, gal, gap = owner[live], gal[live], sep[pos[live]]
        gap = np.clip(gap - self.shift_arcmin * (1 + 1e-5) - 1e-3, 0, None)
        b = np.where(gap <= self.cut_arcmin, self.beam.response_theta2(np.square(np.minimum(gap, self.cut_arcmin))),
                     0.0)
        with np.errstate(divide="ignore"):
            ok = (b > 0) & (whole_seconds(tau[gal] / b**2) <= cap)
        return np.bincount(owner[ok], minlength=rows.size) > 0

    # -- search ------------------------------------------------------------------------------
    def evaluate(self, seeds, neighbours, vec, prob, tau, alive, cap, full=True, also=None, longest=None):
        """Best centre for each seed.

        Parameters
        ----------
        seeds : array of int (B,)
            Seed galaxy indices.
        neighbours : list of int arrays
            For each seed, the galaxies within :attr:`neighbourhood_arcmin`.
        vec, prob, tau, alive : arrays (N, 3), (N,), (N,), (N,)
            Galaxy unit vectors, probabilities, on-axis times (s) and the mask of
            galaxies not yet claimed.
        cap : float
            Effective time cap in seconds (the smaller of the user cap and the budget left).
        full : bool
            Full search (grid, nearby galaxies, refinement); otherwise a quick one
            that tries only the seed and the closest few galaxies (a lower bound
            on the full search's score).
        also : array (B, 3), optional
            One more centre to try for each seed (e.g. its last best centre, so the
            search never returns less than that centre scores now); NaN rows: none.
        longest : list, optional
            Appends the longest time of a best claim at any centre tried (0 if none): with any
            cap from that time up to ``cap`` the search gives the same result.

        Returns
        -------
        score, T : arrays (B,)
        centres : array (B, 3)
        """
        B = len(seeds)
        score = np.full(B, -np.inf)
        T = np.full(B, np.nan)
        centres = vec[seeds].copy()
        live = [nb[alive[nb]] for nb in neighbours]
        sizes = np.array([len(x) for x in live])
        order = np.argsort(sizes)
        M = len(self._grid) + self.galaxy_centres if full else self.quick_centres
        start, most = 0, 0.0
        while start < B:
            n = max(sizes[order[start]], 1)
            stop = start + 1
            # grow the batch while the padded size stays within the element budget
            while stop < B and (stop - start + 1) * M * max(sizes[order[stop]], 1) <= self.max_batch_elements:
                stop += 1
            idx = order[start:stop]
            n = max(sizes[idx].max(), 1)
            s, t, c, tl = self._evaluate_batch(seeds[idx], [live[i] for i in idx], n, vec, prob, tau, cap, full,
                                               None if also is None else also[idx])
            score[idx], T[idx], centres[idx] = s, t, c
            most = max(most, tl)
            start = stop
        if longest is not None:
            longest.append(most)
        return score, T, centres

    def _evaluate_batch(self, seeds, live, n, vec, prob, tau, cap, full, also=None):
        """Search a batch in the gnomonic plane of each seed (arcmin, float32).

        Offsets in that plane differ from angles on the sky by a relative
        :math:`O(\rho^2)`, below 1e-4 within a neighbourhood; the chosen beam is
        evaluated exactly on the sphere by :meth:`members`.
        """
        B = len(seeds)
        nb = np.zeros((B, n), dtype=np.intp)
        nb_ok = np.zeros((B, n), dtype=bool)
        for b, x in enumerate(live):
            nb[b, : len(x)] = x
            nb_ok[b, : len(x)] = True
        caps = np.full(B, cap)
        seed_vec = vec[seeds]
        east, north = _tangent_basis(seed_vec)
        g = vec[nb]
        w = np.einsum("bnk,bk->bn", g, seed_vec)
        gx = (np.einsum("bnk,bk->bn", g, east) / w / _ARCMIN).astype(np.float32)
        gy = (np.einsum("bnk,bk->bn", g, north) / w / _ARCMIN).astype(np.float32)
        tau_nb, p_nb = tau[nb], prob[nb]
        r = self.shift_arcmin

        most = [0.0]  # the longest best claim of any centre tried

        def score(cx, cy, floor, valid=None):
            theta2 = np.square(cx[:, :, None] - gx[:, None, :]) + np.square(cy[:, :, None] - gy[:, None, :])
            out = self._score_theta2(theta2, nb_ok, tau_nb, p_nb, caps, floor=floor, valid=valid)
            t = out[1][np.isfinite(out[1])]
            if t.size:
                most[0] = max(most[0], float(t.max()))
            return out

        grid = (r * self._grid if full else np.zeros((1, 2))).astype(np.float32)
        cx = np.repeat(grid[None, :, 0], B, axis=0)
        cy = np.repeat(grid[None, :, 1], B, axis=0)
        # nearby galaxies within the shift radius as centres (closest first), padded with the seed
        n_gal = min(self.galaxy_centres if full else self.quick_centres - 1, n)
        if n_gal:
            rho = np.where(nb_ok, np.hypot(gx, gy), np.inf)
            pick = np.argsort(rho, axis=1)[:, :n_gal]
            valid = np.take_along_axis(rho, pick, 1) <= r
            cx = np.concatenate([cx, np.where(valid, np.take_along_axis(gx, pick, 1), 0)], axis=1)
            cy = np.concatenate([cy, np.where(valid, np.take_along_axis(gy, pick, 1), 0)], axis=1)
        if also is not None:  # one more centre per seed, in the same plane (the seed where none)
            ok = np.isfinite(also).all(axis=1)
            a = np.where(ok[:, None], also, seed_vec)
            wa = np.einsum("bk,bk->b", a, seed_vec)
            ax = (np.einsum("bk,bk->b", a, east) / wa / _ARCMIN).astype(np.float32)
            ay = (np.einsum("bk,bk->b", a, north) / wa / _ARCMIN).astype(np.float32)
            inside = np.hypot(ax, ay) <= r * (1 + 1e-6)
            cx = np.concatenate([cx, np.where(inside, ax, 0)[:, None]], axis=1)
            cy = np.concatenate([cy, np.where(inside, ay, 0)[:, None]], axis=1)
        s, T, _ = score(cx, cy, np.full(B, -np.inf))  # only each seed's best centre is used
        rows = np.arange(B)
        best = np.argmax(s, axis=1)
        bx, by = cx[rows, best], cy[rows, best]
        s_best, T_best = s[rows, best], T[rows, best]
        # pattern search: 8 directions, step halving
        h = 0.5 * self.grid_step * r
        ang = np.arange(8) * np.pi / 4
        dx, dy = np.cos(ang).astype(np.float32), np.sin(ang).astype(np.float32)
        levels = self.refine_levels if (r > 0 and full) else 0
        if levels and n > 1:
            # the search moves at most h (1 + 1/2 + ...) from the best so far: the galaxies farther than
            # that plus the cut can be in none of its centres' beams, so they are dropped (order kept)
            reach = self.cut_arcmin + h * (2 - 0.5 ** (levels - 1)) * (1 + 1e-3) + 1e-3
            near = nb_ok & (np.square(gx - bx[:, None]) + np.square(gy - by[:, None]) <= np.float32(reach**2))
            n2 = max(int(near.sum(axis=1).max()), 1)
            if n2 < 0.8 * n:
                keep = np.argsort(~near, axis=1, kind="stable")[:, :n2]
                gx, gy = np.take_along_axis(gx, keep, 1), np.take_along_axis(gy, keep, 1)
                tau_nb, p_nb = np.take_along_axis(tau_nb, keep, 1), np.take_along_axis(p_nb, keep, 1)
                nb_ok = np.take_along_axis(near, keep, 1)
        for _ in range(levels):
            tx = bx[:, None] + h * dx[None, :]
            ty = by[:, None] + h * dy[None, :]
            inside = np.hypot(tx, ty) <= r
            st, Tt, _ = score(tx, ty, s_best, inside)  # only a better centre inside the shift radius is used
            st = np.where(inside, st, -np.inf)
            j = np.argmax(st, axis=1)
            better = st[rows, j] > s_best
            bx = np.where(better, tx[rows, j], bx)
            by = np.where(better, ty[rows, j], by)
            T_best = np.where(better, Tt[rows, j], T_best)
            s_best = np.where(better, st[rows, j], s_best)
            h *= 0.5
        c = seed_vec + _ARCMIN * (bx[:, None] * east + by[:, None] * north)
        c /= np.linalg.norm(c, axis=1, keepdims=True)
        return s_best, T_best, c, most[0]

    def rescore(self, centres, neighbours, vec, prob, tau, alive, cap):
        """Scores and times of beams kept at ``centres`` (B,3), with the current galaxies and cap."""
        B = len(centres)
        score, T = np.full(B, -np.inf), np.full(B, np.nan)
        live = [nb[alive[nb]] for nb in neighbours]
        sizes = np.array([max(len(x), 1) for x in live])
        order = np.argsort(sizes)
        step = max(1, self.max_batch_elements // max(int(sizes.max()), 1))
        for start in range(0, B, step):
            idx = order[start:start + step]
            n = int(sizes[idx].max())
            nb = np.zeros((idx.size, n), dtype=np.intp)
            ok = np.zeros((idx.size, n), dtype=bool)
            for b, i in enumerate(idx):
                nb[b, :len(live[i])] = live[i]
                ok[b, :len(live[i])] = True
            s, t, _ = self._score(centres[idx][:, None, :], nb, ok, np.full(idx.size, cap), vec, prob, tau)
            score[idx], T[idx] = s[:, 0], t[:, 0]
        return score, T

    def rescore_csr(self, centres, rows, csr, vec, prob, tau, alive, cap):
        """:meth:`rescore` on neighbourhoods given as CSR rows, in flat arrays (no per-candidate loop).

        Parameters
        ----------
        centres : array (B, 3)
        rows : array of int (B,)
            Rows of ``csr`` (the candidates' neighbourhoods).
        csr : tuple (indptr, indices, sep_arcmin)
        vec, prob, tau, alive, cap
            As for :meth:`evaluate`.

        Returns
        -------
        score, T : arrays (B,)
            As :meth:`rescore` (``T`` is inf where nothing can be claimed).
        """
        indptr, indices, _ = csr
        rows = np.asarray(rows, dtype=np.intp)
        B = rows.size
        score, T = np.full(B, -np.inf), np.full(B, np.inf)
        counts = indptr[rows + 1] - indptr[rows]
        if B == 0 or counts.sum() == 0:
            return score, T
        owner = np.repeat(np.arange(B), counts)
        pos = np.repeat(indptr[rows] - np.cumsum(counts) + counts, counts) + np.arange(counts.sum())
        g = indices[pos]
        keep = alive[g]
        owner, g = owner[keep], g[keep]
        chord2 = np.maximum(2 - 2 * np.einsum("ik,ik->i", centres[owner], vec[g]), 0)
        theta2 = chord2 * (1 + chord2 / 12) / _ARCMIN**2
        inside = theta2 <= self._cut2
        owner, g, theta2 = owner[inside], g[inside], theta2[inside]
        resp = self.beam.response_theta2(theta2)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = whole_seconds(tau[g] / (resp * resp))
        ok = (resp > 0) & (t <= cap)
        owner, g, resp, t = owner[ok], g[ok], resp[ok], t[ok]
        if owner.size == 0:
            return score, T
        pw = prob[g] * resp if self.objective != "rate-unweighted" else prob[g]
        if self.claim == "all":
            tmax = np.full(B, -np.inf)
            np.maximum.at(tmax, owner, t)
            P = np.bincount(owner, weights=pw, minlength=B)
            has = np.isfinite(tmax)
            T = np.where(has, np.maximum(self.tmin, tmax), np.inf)
            return np.where(has, self._objective(P, T), -np.inf), T
        order = np.argsort(owner.astype(np.int64) * (int(t.max()) + 1) + t.astype(np.int64))  # ties: any order
        owner, t, pw = owner[order], t[order], pw[order]
        csum = np.cumsum(pw)
        starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])  # runs of one candidate
        first = np.repeat(starts, np.diff(np.r_[starts, owner.size]))
        P = csum - np.where(first > 0, csum[first - 1], 0.0)
        s = self._objective(P, np.maximum(self.tmin, t))
        score[owner[starts]] = np.maximum.reduceat(s, starts)
        at_max = np.flatnonzero(s == score[owner])
        who, k = np.unique(owner[at_max], return_index=True)
        T[who] = np.maximum(self.tmin, t[at_max[k]])
        return score, T

    def members(self, centre, neighbours, vec, prob, tau, alive, cap):
        """Galaxies a beam at ``centre`` claims, as a :class:`PlacedBeam` (score filled in)."""
        nb = neighbours[alive[neighbours]]
        s, T, thr = self._score(centre[None, None, :], nb[None, :], np.ones((1, nb.size), bool),
                                np.array([cap]), vec, prob, tau)
        theta = separation_arcmin(vec[nb], centre)
        resp = np.where(theta <= self.cut_arcmin, self.beam.response_theta2(np.square(np.minimum(theta, self.cut_arcmin))),
                        0.0)
        with np.errstate(divide="ignore"):
            t = whole_seconds(tau[nb] / resp**2)
        take = (theta <= self.cut_arcmin) & (resp > 0) & (t <= min(cap, thr[0, 0]))
        return PlacedBeam(centre=centre, exposure_s=float(T[0, 0]), score=float(s[0, 0]),
                          members=nb[take], offset_arcmin=theta[take], response=resp[take],
                          time_needed_s=t[take])
