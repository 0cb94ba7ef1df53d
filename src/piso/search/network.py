"""Several telescopes sharing one galaxy list: each galaxy claimed by at most one telescope.

Every telescope has its own beam, exposure model (its band's sensitivity: the
same luminosity limit takes different times), block and observable galaxies
(declination limits, elevation, Sun). The galaxies of the region and their
probabilities are the same for all (one sky map, one catalog, one weighting).

Assignment (:func:`plan_network`)
    1. Each telescope is planned alone on the galaxies it can observe (the
       *independent* plans, also the comparison: their overlap is the
       probability counted twice).
    2. Sequential: the first telescope keeps its independent plan, each next
       one is planned on the galaxies not claimed before it. Every order is tried
       for up to three telescopes (plans of a shared prefix are made once) and the
       best kept; with more, the order is decreasing independent probability.
       Measured (``benchmarks/bench_network.py``, VLA + MeerKAT + ATCA, 4 h each):
       the order matters by up to 2.7 % and no simple rule found the best one
       (decreasing value was the worst of the six orders on S230518h and within
       0.1 % of the worst on S240422ed); improvement passes after the value order
       recovered about half of the difference.
    3. Improvement: each telescope in turn is planned again on the galaxies
       the others have not claimed; the new plan is kept when the total
       probability covered grows. Repeated until a pass gains nothing (at most
       ``passes`` times).

No galaxy is claimed twice by construction (each plan is made on a problem
without the galaxies the others claimed). ``benchmarks/bench_network.py``
compares this with every fixed order and with the independent plans.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass, field

import astropy.units as u
import numpy as np

from ..errors import PisoError

__all__ = ["TelescopeSpec", "parse_telescope", "DEFAULT_BANDS", "network_requests", "prepare_network",
           "observe_on", "claimed_mask", "plan_network", "overlap", "NetworkResult"]

DEFAULT_BANDS = {"vla": "S", "meerkat": "L", "atca": "16cm", "ugmrt": "B4"}
"""Band used when ``--telescope NAME`` gives none (several telescopes)."""


@dataclass(frozen=True)
class TelescopeSpec:
    """One telescope of a search: ``NAME[:BAND[:TIME]]`` on the command line."""

    name: str
    band: str | None = None
    time: u.Quantity | None = None
    """Block length for this telescope (default: ``--time``)."""

    @property
    def label(self):
        return self.name.lower() if not self.name.lower().endswith((".toml", ".yaml", ".yml")) else \
            self.name.rsplit("/", 1)[-1].rsplit(".", 1)[0]


def parse_telescope(text):
    """``vla``, ``meerkat:L``, ``atca:16cm:6h`` → :class:`TelescopeSpec`."""
    from ..units import parse_quantity

    parts = str(text).split(":")
    if not parts[0] or len(parts) > 3:
        raise PisoError(f"--telescope: cannot read {text!r}; use NAME[:BAND[:TIME]], e.g. meerkat:L:4h")
    band = parts[1] if len(parts) > 1 and parts[1] else None
    time = parse_quantity(parts[2], u.s, name=f"--telescope {text}") if len(parts) > 2 and parts[2] else None
    if time is not None and not time.value > 0:
        raise PisoError(f"--telescope {text}: the block must be positive")
    return TelescopeSpec(parts[0], band, time)


def network_requests(base, specs):
    """One :class:`~piso.pipeline.PlanRequest` per telescope, all at the same luminosity limit.

    Each telescope reaches the limit in its own time (its band's sensitivity). When the
    request model sets the limit per band itself (a ``spectral_index`` field and no
    ``reference_time``), that model is used as it is. Otherwise the limit is the one the
    base request's reference time reaches at the reference distance with the first
    telescope's band (``240 s at 200 Mpc`` on VLA S band by default), given to every
    telescope as ``luminosity`` (at the first band's frequency, carried to the others
    with the spectral index when the request has one, else flat).
    """
    from ..exposure import ExposureModel
    from ..telescopes import get_telescope

    if len({s.label for s in specs}) != len(specs):
        raise PisoError("--telescope: each telescope can be given once")
    resolved = []
    for s in specs:
        tel = get_telescope(s.name)
        band = s.band or (base.band if len(specs) == 1 else DEFAULT_BANDS.get(tel.name.lower(), base.band))
        resolved.append((s, tel, tel.band(band)))
    per_band = hasattr(base, "spectral_index")  # the request scales a 3 GHz limit to each band
    lum, how, changes = base.luminosity, "given", {}
    if len(specs) > 1 and lum is None and getattr(base, "reference_time", None) is not None:
        s0, tel0, band0 = resolved[0]
        if band0.rms_sqrt_time is None:
            raise PisoError(f"--telescope {s0.name}: no sensitivity is known for band {band0.name}; "
                            "give --luminosity")
        lum = ExposureModel(reference_time=base.reference_time, reference_distance=base.reference_distance
                            ).limiting_luminosity(band0.rms_sqrt_time, base.snr)
        how = (f"{base.reference_time:g} at {base.reference_distance:g} with {tel0.name} {band0.name} "
               f"({base.snr:g} sigma)")
        if per_band:  # the request's luminosity is set at 3 GHz: carry it there from the first band
            from ..exposure import luminosity_at

            lum = lum * (lum / luminosity_at(band0.frequency, lum, base.spectral_index)).decompose()
            changes["reference_time"] = None
    out = []
    for s, tel, band in resolved:
        if band.rms_sqrt_time is None and (lum is not None or per_band) and len(specs) > 1:
            raise PisoError(f"--telescope {s.name}: no sensitivity is known for band {band.name}")
        extra = dict(base.extra)
        if lum is not None and len(specs) > 1:
            extra["network_luminosity"] = {"erg_s_hz": float(u.Quantity(lum).to_value(u.erg / u.s / u.Hz)),
                                           "from": how}
        out.append(dataclasses.replace(base, telescope=s.name, band=band.name, luminosity=lum,
                                       time_budget=base.time_budget if s.time is None else s.time,
                                       extra=extra, **changes))
    return out


def prepare_network(requests):
    """:func:`~piso.pipeline.prepare` for each request, the catalog read once."""
    from ..pipeline import prepare

    first = prepare(requests[0])
    out = [first]
    for r in requests[1:]:
        out.append(prepare(dataclasses.replace(r, catalog=first.catalog)))
    for x in out[1:]:
        if not np.array_equal(x.problem.index, first.problem.index):  # pragma: no cover - same inputs
            raise PisoError("the telescopes' galaxy regions differ; they must share one map and catalog")
    return out


def region_ids(inputs):
    """Catalog ids of the region's galaxies (as strings)."""
    return np.asarray(inputs.catalog.id)[inputs.problem.index].astype(str)


def observe_on(inputs, keep, method, settings):
    """:func:`~piso.pipeline.observe` restricted to the region's galaxies where ``keep`` is True."""
    from ..pipeline import observe
    from ..planner import Problem

    keep = np.asarray(keep, bool)
    pr = inputs.problem
    sub = Problem(index=pr.index[keep], vec=pr.vec[keep], prob=pr.prob[keep], distance_mpc=pr.distance_mpc[keep])

    plan = observe(dataclasses.replace(inputs, problem=sub), method, settings)
    s = plan.summary
    s.setdefault("region", {})["n_galaxies"] = int(len(pr))
    s["excluded_galaxies"] = {"n_galaxies": int(np.count_nonzero(~keep)), "probability": float(pr.prob[~keep].sum())}
    return plan


def claimed_mask(plan, ids):
    """Which of the region's galaxies (``ids``) the pointings ``plan`` observes whole claim."""
    from .epochs import campaign_targets

    got = [np.asarray(p.galaxies["id"]).astype(str) for p in campaign_targets(plan) if p.n_galaxies]
    if not got:
        return np.zeros(len(ids), bool)
    return np.isin(ids, np.concatenate(got))


@dataclass
class NetworkResult:
    """Plans of several telescopes (one per telescope, in the order given) and how they were made."""

    plans: list
    claimed: list
    """Boolean masks over the region's galaxies, one per telescope."""
    strategy: str
    order: list = field(default_factory=list)
    history: list = field(default_factory=list)
    """(step, total probability) after each accepted change."""
    independent: list | None = None
    """The independent plans (before assignment), when made."""
    orders: dict = field(default_factory=dict)
    """Total probability of each sequential order tried (before improvement)."""

    @property
    def probability(self):
        return float(sum(p.summary["probability"] for p in self.plans))


def _value(prob, claimed):
    return float(sum(prob[c].sum() for c in claimed))


def plan_network(inputs, settings, allowed, method="piso", *, strategy="sequential", order=None, passes=2,
                 independent=None):
    """Plan several telescopes on one galaxy list.

    Parameters
    ----------
    inputs : list of `~piso.pipeline.Inputs`
        One per telescope (:func:`prepare_network`).
    settings : list of `~piso.schedule.ScheduleSettings`
        The block of each telescope.
    allowed : list of bool arrays
        The region's galaxies each telescope may claim (e.g. observable at every epoch).
    method : str
        ``piso`` or ``ranked``.
    strategy : {'sequential', 'independent'}
        ``independent`` plans each telescope alone (galaxies may be claimed twice).
    order : {'all', 'value'} or list of int, optional
        Order of the sequential step: ``all`` tries every order and keeps the best
        (plans of common prefixes are shared: 12 plans for three telescopes), ``value``
        is decreasing probability of the independent plans; default ``all`` for up
        to three telescopes, else ``value``.
    passes : int
        Most improvement passes (0: none).
    independent : list of Plan, optional
        Independent plans made already (reused).

    Returns
    -------
    NetworkResult
    """
    n = len(inputs)
    ids = region_ids(inputs[0])
    prob = inputs[0].problem.prob
    if independent is None:
        independent = [observe_on(x, a, method, s) for x, a, s in zip(inputs, allowed, settings)]
    ind_claims = [claimed_mask(p, ids) for p in independent]
    if strategy == "independent":
        return NetworkResult(list(independent), ind_claims, "independent", list(range(n)), independent=independent)
    if strategy != "sequential":
        raise PisoError(f"network strategy must be 'sequential' or 'independent', not {strategy!r}")
    memo = {}  # order prefix -> (plan, claims) of its last telescope

    def sequence(seq):
        plans_, claimed_ = [None] * n, [np.zeros(len(ids), bool) for _ in range(n)]
        taken = np.zeros(len(ids), bool)
        for step, i in enumerate(seq):
            key = tuple(seq[:step + 1])
            if step == 0:
                memo[key] = (independent[i], ind_claims[i])
            elif key not in memo:
                plan = observe_on(inputs[i], allowed[i] & ~taken, method, settings[i])
                memo[key] = (plan, claimed_mask(plan, ids))
            plans_[i], claimed_[i] = memo[key]
            taken |= claimed_[i]
        return plans_, claimed_

    if order is None:
        order = "all" if n <= 3 else "value"
    tried = {}
    if isinstance(order, str):
        if order == "value":
            orders = [sorted(range(n), key=lambda i: -float(prob[ind_claims[i]].sum()))]
        elif order == "all":
            orders = [list(p) for p in itertools.permutations(range(n))]
        else:
            raise PisoError(f"network order must be 'value', 'all' or a list of indices, not {order!r}")
    else:
        orders = [list(order)]
    best = None
    for seq in orders:
        plans_, claimed_ = sequence(seq)
        v = _value(prob, claimed_)
        tried[">".join(inputs[i].telescope.name for i in seq)] = v
        if best is None or v > best[0] + 1e-12:
            best = (v, seq, plans_, claimed_)
    _, order, plans, claimed = best
    plans, claimed = list(plans), list(claimed)
    history = [("sequential", _value(prob, claimed))]
    for k in range(passes):
        gained = False
        for i in order:
            others = np.zeros(len(ids), bool)
            for j in range(n):
                if j != i:
                    others |= claimed[j]
            new = observe_on(inputs[i], allowed[i] & ~others, method, settings[i])
            c = claimed_mask(new, ids)
            if prob[c].sum() > prob[claimed[i]].sum() + 1e-12:
                plans[i], claimed[i] = new, c
                gained = True
                history.append((f"pass {k + 1}: {inputs[i].telescope.name}", _value(prob, claimed)))
        if not gained:
            break
    for i, p in enumerate(plans):
        p.summary["network"] = {"strategy": "sequential", "order": [inputs[j].telescope.name for j in order],
                                "position": order.index(i) + 1}
    return NetworkResult(plans, claimed, "sequential", order, history, independent, tried)


def overlap(plans, ids, prob):
    """Galaxies claimed by more than one plan: count, probability counted twice, union probability."""
    masks = [claimed_mask(p, ids) for p in plans]
    count = np.sum(masks, axis=0) if masks else np.zeros(len(ids), int)
    return {"n_galaxies": int(np.count_nonzero(count > 1)),
            "probability_shared": float(prob[count > 1].sum()),
            "probability_counted_twice": float(np.sum(prob * np.maximum(count - 1, 0))),
            "probability_sum": float(np.sum(prob * count)),
            "probability_union": float(prob[count > 0].sum())}
