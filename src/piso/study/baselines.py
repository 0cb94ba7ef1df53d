"""A second galaxy-ranked baseline: each beam gets its own galaxy's time (the paper's reading).

:func:`piso.planner.plan_ranked` (method ``ranked``) gives a beam the time of
the slowest galaxy it can reach within the time left, so a beam centred on a
probable galaxy may spend most of the budget on a faint galaxy at the beam's
edge. The paper's Table 1 describes galaxy-ranked as "integration time not
optimized": :func:`plan_ranked_central` centres beams on galaxies in decreasing
probability, each exposed for the time its *central* galaxy needs on axis
(t_ref (d/d_ref)^4, at least the minimum scan), and claims the other galaxies
inside the cut radius that this time reaches. Results are method ``rankc``.
"""

from ..planner import plan_ranked

__all__ = ["plan_ranked_central"]


def plan_ranked_central(problem, search, budget_s):
    """Beams on galaxies in decreasing probability, each with its central galaxy's time."""
    return plan_ranked(problem, search, budget_s, exposure="central")


def placed_to_plan(inputs, placed, method):
    """A :class:`~piso.plan.Plan` from placed beams (summary: the counts the campaign uses)."""
    from ..pipeline import _pointings
    from ..plan import Plan

    pts = _pointings(inputs, placed)
    return Plan(pointings=pts, summary={
        "method": method, "n_pointings": len(pts),
        "n_galaxies": int(sum(p.n_galaxies for p in pts)),
        "probability": float(sum(p.probability for p in pts)),
        "time_used_s": float(sum(p.exposure_s for p in pts))})
