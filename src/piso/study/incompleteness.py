"""Catalog incompleteness (paper §6): plan with half the galaxies, score with all.

:func:`half_catalog_study` removes the lower-luminosity half of the galaxies in
the event's credible region (luminosity: L_B when the catalog has B magnitudes
for most region galaxies, else the stellar mass; the synthetic study catalog
has masses only), plans PISO with what is left, and scores that plan with the
whole catalog: a removed galaxy counts when it lies inside one of the plan's
beams (cut radius) and that beam's exposure reaches it to the luminosity limit
(t_ref (d/d_ref)^4 / b^2 <= exposure), the same rule that makes a cataloged
galaxy count. Each galaxy counts once.

:func:`flanking_fields` is the paper's mitigation: part of the budget goes to
fields flanking the highest-mass galaxies, six beams on a hexagon around each
at one beam diameter times cos 30 deg (so the seven beams tile without gaps at
the cut radius), each exposed as long as the central galaxy needs on axis.
"""

import dataclasses

import numpy as np

from ..placement import chord_of_arcmin, radec_to_vec, separation_arcmin, vec_to_radec

__all__ = ["flanking_fields", "half_catalog_study", "score_with_catalog"]


def score_with_catalog(inputs_full, pointings):
    """Galaxies of the full region reached by ``pointings`` ((ra, dec, exposure_s) triples).

    Returns (probability, n_galaxies, cumulative arrays per pointing).
    """
    from scipy.spatial import cKDTree

    prob = inputs_full.problem
    search = inputs_full.search
    if len(prob) == 0 or not pointings:
        return 0.0, 0, np.zeros(0), np.zeros(0, int)
    tree = cKDTree(prob.vec)
    cut = search.cut_arcmin
    tau = search.exposure.on_axis_time_s(prob.distance_mpc)
    taken = np.zeros(len(prob), bool)
    cum_p, cum_n = [], []
    for ra, dec, exposure in pointings:
        c = radec_to_vec(np.atleast_1d(ra), np.atleast_1d(dec))[0]
        nb = np.asarray(tree.query_ball_point(c, chord_of_arcmin(cut)), dtype=np.intp)
        nb = nb[~taken[nb]]
        if nb.size:
            theta = separation_arcmin(prob.vec[nb], c)
            resp = np.where(theta <= cut, search.beam.response_arcmin(np.minimum(theta, cut)), 0.0)
            with np.errstate(divide="ignore"):
                t = np.ceil(tau[nb] / resp**2)
            ok = (theta <= cut) & (resp > 0) & (t <= exposure)
            taken[nb[ok]] = True
        cum_p.append(float(prob.prob[taken].sum()))
        cum_n.append(int(taken.sum()))
    return float(prob.prob[taken].sum()), int(taken.sum()), np.array(cum_p), np.array(cum_n)


def _luminosity(catalog, rows):
    lb = catalog.lum_b()[rows]
    if np.mean(np.isfinite(lb)) >= 0.5:
        return np.where(np.isfinite(lb), lb, 0.0), "lum_b"
    m = catalog.mass_msun[rows]
    return np.where(np.isfinite(m), m, 0.0), "mass"


def half_catalog_study(inputs_full, plan_full=None):
    """Plan PISO without the lower-luminosity half of the region's galaxies; score with all.

    Returns a dict of plain values (and the reduced plan's inputs under ``_inputs``).
    """
    from ..pipeline import prepare, run

    rows = inputs_full.problem.index
    lum, quantity = _luminosity(inputs_full.catalog, rows)
    cut = np.median(lum)
    removed = rows[lum < cut] if np.any(lum < cut) else rows[np.argsort(lum)[: rows.size // 2]]
    keep = np.ones(len(inputs_full.catalog), bool)
    keep[removed] = False
    req = dataclasses.replace(inputs_full.request, catalog=inputs_full.catalog.select(keep))
    inputs_half = prepare(req)
    plan_half = run(inputs_half, "piso")
    trip = [(p.ra_deg, p.dec_deg, p.exposure_s) for p in plan_half.pointings]
    p_all, n_all, _, _ = score_with_catalog(inputs_full, trip)
    out = {
        "inc_quantity": quantity,
        "inc_removed": int(removed.size),
        "inc_n_pointings": plan_half.summary["n_pointings"],
        "inc_time_used_s": plan_half.summary["time_used_s"],
        "inc_probability_own": plan_half.summary["probability"],
        "inc_n_galaxies_own": plan_half.summary["n_galaxies"],
        "inc_probability": p_all,
        "inc_n_galaxies": n_all,
    }
    if plan_full is not None:
        out["inc_probability_loss"] = plan_full.summary["probability"] - p_all
    out["_inputs"] = inputs_half
    out["_plan"] = plan_half
    return out


def _hexagon(centre_vec, step_arcmin):
    """Six unit vectors at ``step_arcmin`` around ``centre_vec``."""
    ra0, dec0 = vec_to_radec(centre_vec[None, :])
    ra0, dec0 = float(np.atleast_1d(ra0)[0]), float(np.atleast_1d(dec0)[0])
    r = np.deg2rad(step_arcmin / 60)
    east = np.array([-np.sin(np.deg2rad(ra0)), np.cos(np.deg2rad(ra0)), 0.0])
    north = np.cross(centre_vec, east)
    ang = np.deg2rad(np.arange(6) * 60.0)
    v = (np.cos(r) * centre_vec[None, :]
         + np.sin(r) * (np.cos(ang)[:, None] * east + np.sin(ang)[:, None] * north))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def flanking_fields(inputs_full, inputs_half, fraction=0.25, n_hosts=None):
    """PISO on the reduced catalog with ``1 - fraction`` of the budget, then flanking
    fields around its highest-mass galaxies with the rest; scored with all galaxies."""
    from ..pipeline import run

    budget = inputs_half.request.time_budget
    req = dataclasses.replace(inputs_half.request, time_budget=budget * (1 - fraction))
    core = run(dataclasses.replace(inputs_half, request=req), "piso")
    trip = [(p.ra_deg, p.dec_deg, p.exposure_s) for p in core.pointings]
    left = float(budget.to_value("s")) * fraction
    prob = inputs_half.problem
    mass = inputs_half.catalog.mass_msun[prob.index]
    order = np.argsort(-np.nan_to_num(mass, nan=0.0))
    if n_hosts is not None:
        order = order[: int(n_hosts)]
    step = 2 * inputs_half.search.cut_arcmin * np.cos(np.deg2rad(30))
    tmin = inputs_half.search.tmin
    n_fields = 0
    for g in order:
        t = max(tmin, float(np.ceil(inputs_half.exposure.on_axis_time_s(prob.distance_mpc[g]))))
        if 6 * t > left:
            continue
        ra, dec = vec_to_radec(_hexagon(prob.vec[g], step))
        trip += [(float(a), float(b), t) for a, b in zip(np.atleast_1d(ra), np.atleast_1d(dec))]
        left -= 6 * t
        n_fields += 6
        if left < tmin * 6:
            break
    p_all, n_all, _, _ = score_with_catalog(inputs_full, trip)
    return {"flank_fraction": fraction, "flank_n_fields": n_fields,
            "flank_probability": p_all, "flank_n_galaxies": n_all,
            "flank_time_used_s": float(sum(t for _, _, t in trip))}
