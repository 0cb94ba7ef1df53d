"""A whole search: several telescopes, several epochs, one galaxy list.

:func:`plan_search` chooses the pointings once (at the first epoch, on the
galaxies each telescope can observe at every epoch, no galaxy claimed by two
telescopes) and schedules every telescope's pointings again at each later
epoch on its own date. :func:`search_summary` is the campaign summary: time and
probability per telescope and epoch, totals, pointings missing at an epoch and
why, and the comparison with independently made plans.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import astropy.units as u
import numpy as np
from astropy.time import TimeDelta

from ..errors import PisoError
from ..visibility import observable_mask
from .epochs import Epoch, at, campaign_targets, delay_after, epoch_start, reobserve
from .network import NetworkResult, claimed_mask, observe_on, overlap, plan_network, region_ids

__all__ = ["SearchResult", "plan_search", "search_summary"]




@dataclass
class SearchResult:
    """Plans of a search: ``plans[i][e]`` is telescope ``i`` at epoch ``e``."""

    inputs: list
    epochs: list
    plans: list
    network: NetworkResult
    merger: object = None
    starts: list = field(default_factory=list)
    allowed: list = field(default_factory=list)
    summary: dict = field(default_factory=dict)


def _block_s(inputs):
    return float(u.Quantity(inputs.request.time_budget).to_value(u.s))


def plan_search(inputs, settings, *, epochs=None, merger=None, method="piso", strategy="sequential", passes=2,
                order=None, compare=True):
    """Plan a search with one or more telescopes over one or more epochs.

    Parameters
    ----------
    inputs : list of `~piso.pipeline.Inputs`
        One per telescope, sharing the galaxy region (:func:`~piso.search.network.prepare_network`).
    settings : list of `~piso.schedule.ScheduleSettings`
        Per telescope; ``start`` is used only without ``epochs``.
    epochs : list of `~piso.search.epochs.Epoch`, optional
        Delays after ``merger`` (and depths). Without them: one epoch at each
        telescope's ``settings.start``.
    merger : `~astropy.time.Time`, optional
        Needed with ``epochs``.
    method : str
        ``piso`` or ``ranked``.
    strategy : {'sequential', 'independent'}
        How the telescopes share the galaxies (see :mod:`piso.search.network`).
    passes : int
        Improvement passes of the sequential assignment.
    order : {'all', 'value'} or list of int, optional
        Order of the sequential assignment (see :func:`~piso.search.network.plan_network`).
    compare : bool
        Keep the independent plans' overlap in the summary (they are made anyway).

    Returns
    -------
    SearchResult
    """
    n = len(inputs)
    if n == 0:
        raise PisoError("a search needs at least one telescope")
    if len(settings) != n:
        raise PisoError("plan_search: one ScheduleSettings per telescope")
    pr, cat = inputs[0].problem, inputs[0].catalog
    ra, dec = cat.ra_deg[pr.index], cat.dec_deg[pr.index]
    if epochs:
        if merger is None:
            raise PisoError("epochs need the merger time")
        if epochs[0].depth != 1.0:
            raise PisoError("--epoch-depth: the first epoch is the reference (factor 1)")
        starts = [[epoch_start(x.telescope, ra, dec, pr.prob, at(merger, ep.delay), _block_s(x) * ep.depth)
                   for ep in epochs]
                  for x in inputs]
    else:
        epochs = [Epoch(0 * u.day)]
        starts = [[s.start] for s in settings]
    allowed = []
    for i, x in enumerate(inputs):
        ok = np.ones(len(pr), bool)
        for e, ep in enumerate(epochs):
            t0 = starts[i][e]
            ok &= observable_mask(x.telescope, ra, dec, t0, t0 + TimeDelta(_block_s(x) * ep.depth, format="sec"),
                                   min_duration=x.exposure.minimum_s)
        allowed.append(ok)
    first = [dataclasses.replace(s, start=starts[i][0]) for i, s in enumerate(settings)]
    if n > 1:
        net = plan_network(inputs, first, allowed, method, strategy=strategy, passes=passes, order=order)
    else:
        plan = observe_on(inputs[0], allowed[0], method, first[0])
        ids = region_ids(inputs[0])
        net = NetworkResult([plan], [claimed_mask(plan, ids)], "single", [0], independent=[plan])
    plans = []
    for i, x in enumerate(inputs):
        p0 = net.plans[i]
        row = [p0]
        targets = campaign_targets(p0)
        for e in range(1, len(epochs)):
            s = dataclasses.replace(settings[i], start=starts[i][e])
            re = reobserve(targets, x.telescope, s, _block_s(x), summary=p0.summary, depth=epochs[e].depth)
            re.plan.summary["epoch_block"] = {"budget_s": re.budget_s, "extended_s": re.extended_s}
            row.append(re.plan)
        for e, plan in enumerate(row):
            _label(plan, epochs[e], e, merger, starts[i][e], allowed[i], pr.prob)
        plans.append(row)
    result = SearchResult(inputs, epochs, plans, net, merger, starts, allowed)
    result.summary = search_summary(result, compare=compare)
    return result


def _label(plan, epoch, e, merger, start, allowed, prob):
    s = plan.summary
    start = s.get("start_utc") or start  # the block as scheduled (a later start may have been taken)
    s["epoch"] = {"index": e + 1, "label": epoch.label if merger is not None else "",
                  "delay_days": float(u.Quantity(epoch.delay).to_value(u.day)), "depth": float(epoch.depth),
                  "rms_factor": float(1 / np.sqrt(epoch.depth)),
                  "earliest_utc": None if merger is None else at(merger, epoch.delay).utc.isot[:19],
                  "start_days_after_merger": None if merger is None else delay_after(merger, start)}
    s["campaign_unobservable_galaxies"] = {"n_galaxies": int(np.count_nonzero(~allowed)),
                                           "probability": float(prob[~allowed].sum())}
    if e > 0:
        s.pop("unobservable_galaxies", None)


def _targets(plan):
    return {p.name for p in campaign_targets(plan)}


def search_summary(result, *, compare=True):
    """The campaign summary (plain JSON values)."""
    inputs, plans, net = result.inputs, result.plans, result.network
    pr = inputs[0].problem
    ids = region_ids(inputs[0])
    telescopes = []
    for i, x in enumerate(inputs):
        p0 = plans[i][0]
        telescopes.append({
            "telescope": x.telescope.name, "band": x.request.band, "block_s": _block_s(x),
            "reference_time_s": float(x.exposure.reference_time.to_value(u.s)),
            "n_pointings": int(p0.summary.get("n_pointings", 0)), "n_galaxies": int(p0.summary.get("n_galaxies", 0)),
            "probability": float(p0.summary.get("probability", 0.0)),
            "observable_every_epoch": {"n_galaxies": int(result.allowed[i].sum()),
                                       "probability": float(pr.prob[result.allowed[i]].sum())},
        })
    epochs = []
    every = [set(_targets(row[0])) for row in plans]
    for e, ep in enumerate(result.epochs):
        per = []
        for i, x in enumerate(inputs):
            plan = plans[i][e]
            s = plan.summary
            got = _targets(plan)
            every[i] &= got
            wanted = _targets(plans[i][0])
            why = {d["name"]: d["reason"] for d in s.get("left_out_pointings", [])}
            missing = [{"name": k, "reason": why.get(k, "not scheduled")} for k in sorted(wanted - got)]
            per.append({
                "telescope": x.telescope.name, "start_utc": s.get("start_utc"), "end_utc": s.get("end_utc"),
                "start_days_after_merger": s["epoch"]["start_days_after_merger"],
                "time_on_source_s": float(s.get("time_used_s", 0.0)),
                "block_s": float(s.get("epoch_block", {}).get("budget_s", s.get("budget_s", _block_s(x)))),
                "extended_s": float(s.get("epoch_block", {}).get("extended_s", 0.0)),
                "n_pointings": len(got), "of": len(wanted), "probability": float(s.get("probability", 0.0)),
                "missing": missing,
            })
        epochs.append({"label": ep.label if result.merger is not None else "",
                       "delay_days": float(u.Quantity(ep.delay).to_value(u.day)), "depth": float(ep.depth),
                       "rms_factor": float(1 / np.sqrt(ep.depth)), "telescopes": per,
                       "time_on_source_s": float(sum(d["time_on_source_s"] for d in per)),
                       "probability": float(sum(d["probability"] for d in per))})
    # probability of the pointings observed at every epoch
    prob_every = 0.0
    for i in range(len(inputs)):
        prob_every += sum(p.probability for p in campaign_targets(plans[i][0]) if p.name in every[i])
    first = [row[0] for row in plans]
    ov = overlap(first, ids, pr.prob)
    out = {
        "event": first[0].summary.get("event", ""),
        "merger_utc": None if result.merger is None else result.merger.utc.isot,
        "method": first[0].summary.get("method", ""),
        "strategy": net.strategy,
        "order": [inputs[j].telescope.name for j in net.order],
        "history": [list(h) for h in net.history],
        "orders_tried": dict(net.orders),
        "telescopes": telescopes,
        "epochs": epochs,
        "probability": float(sum(t["probability"] for t in telescopes)),
        "probability_every_epoch": float(prob_every),
        "time_on_source_s": float(sum(e["time_on_source_s"] for e in epochs)),
        "overlap": ov,
    }
    if compare and net.independent is not None and len(inputs) > 1:
        ind = overlap(net.independent, ids, pr.prob)
        ind["per_telescope"] = {x.telescope.name: float(p.summary["probability"])
                                for x, p in zip(inputs, net.independent)}
        ind["gain_of_sharing"] = out["probability"] - ind["probability_union"]
        out["independent"] = ind
    return out
