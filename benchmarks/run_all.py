#!/usr/bin/env python
"""PISO measured against the best and against its peers, on the shared real sky maps (issue 6).

    python benchmarks/run_all.py                      # all six maps, with gwemopt if its venv exists
    python benchmarks/run_all.py --maps GW170817 --no-peers --ilp-time 30

For each map (VLA S band, 7.5 h on source, 240 s at 200 Mpc, 10 % beam cut, galaxies:
a synthetic catalog of ``--galaxies`` galaxies uniform in the 90 % volume with 50MGC
masses, seed 2, the same as ``bench_ordering.py``) one worker process

1. prepares the inputs and makes the PISO (greedy) and galaxy-ranked plans;
2. **coverage gap**: solves the exact selection of the greedy's own candidate beams
   (each seed's best centre on the full galaxy set, plus the greedy's chosen beams;
   each candidate a *fixed* (claim set, time) pair) with HiGHS
   (:func:`piso.optimality.solve_coverage`) and reports greedy / optimum (or / bound);
3. **slew gap**: for the pointings of every plan, NNLS (the package's order, start = the
   plan's first pointing) against LKH-3 (elkai, same start, open path) and, for n <= 12,
   the exact Held-Karp optimum;
4. **peers**: runs gwemopt 0.4.2 (galaxy targeting, in ``/work/peers-venv``, see
   ``peers/gwemopt_driver.py``) on the same map and galaxies with an equivalent VLA setup;
5. re-scores every plan with ONE scorer (:func:`score_plan`): the probability of the
   catalog galaxies reached to the luminosity limit under the real tapered VLA beam
   (Perley 2016 polynomial, evaluated down to 2 % power), a galaxy being reached by a
   pointing when ``240 s (d / 200 Mpc)^4 / b(offset)^2 <= exposure``, each galaxy counted
   once; time used; total slew along the plan's order in degrees and in seconds (VLA slew
   model, az/el of all pointings at the transit of the region's centre, wrap ignored);
   wall time; peak memory.

The tables are printed and written to ``benchmarks/results/run_all.{md,ecsv}``
(``*_coverage``, ``*_slew``, ``*_peers``).
"""

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SHARED = Path(os.environ.get("PISO_SHARED_DATA", HERE.parent.parent / "shared" / "data"))
MAPS = {
    "GW170817": "GW170817_skymap.fits.gz",
    "S190425z": "S190425z_bayestar.fits.gz",
    "S200105ae": "S200105ae.fits.gz",
    "S230518h": "S230518hbayestar.multiorder.fits",
    "S240422ed": "S240422ed_bayestar.fits.gz",
    "MS181101ab": "MS181101ab_bayestar.multiorder.fits",
}
PEERS_PY = Path(os.environ.get("PISO_PEERS_PYTHON", "/work/peers-venv/bin/python"))
TILEPY_PY = Path(os.environ.get("PISO_TILEPY_PYTHON", "/work/peers-venv-tilepy/bin/python"))
PEER_TIMEOUT = float(os.environ.get("PISO_PEER_TIMEOUT", 1800))
T_REF, D_REF = 240.0, 200.0
SCORE_CUTOFF = 0.02  # beam power down to which the scorer counts a galaxy


# -- the one scorer --------------------------------------------------------------------------
def score_plan(ra, dec, exposure, gal, beam):
    """Probability reached to the luminosity limit (each galaxy once) and galaxies reached.

    ``gal``: dict of arrays ra, dec, dist, p (all catalog galaxies). ``beam``: a
    :class:`piso.beams.PrimaryBeam` (its ``response_arcmin`` and ``cut_radius_arcmin``).
    """
    from scipy.spatial import cKDTree

    from piso.placement import chord_of_arcmin, radec_to_vec, separation_arcmin

    if len(ra) == 0:
        return 0.0, 0
    if "tree" not in gal:
        gal["vec"] = radec_to_vec(gal["ra"], gal["dec"])
        gal["tree"] = cKDTree(gal["vec"])
        gal["tau"] = T_REF * (gal["dist"] / D_REF) ** 4
    pv = radec_to_vec(np.asarray(ra), np.asarray(dec))
    reached = np.zeros(gal["p"].size, bool)
    r = float(beam.cut_radius_arcmin)
    for v, t in zip(pv, np.asarray(exposure, float)):
        idx = np.asarray(gal["tree"].query_ball_point(v, chord_of_arcmin(r)), dtype=np.intp)
        if idx.size == 0:
            continue
        theta = separation_arcmin(gal["vec"][idx], v)
        b = beam.response_arcmin(np.minimum(theta, r))
        b = np.where(theta <= r, b, 0.0)
        with np.errstate(divide="ignore"):
            need = gal["tau"][idx] / b**2
        reached[idx[(b > 0) & (need <= t * (1 + 1e-9))]] = True
    return float(gal["p"][reached].sum()), int(reached.sum())


def transit_time(epoch_ra, telescope):
    """The first time after 2026-12-14T00:00 UTC when RA ``epoch_ra`` transits at the telescope."""
    import astropy.units as u
    from astropy.time import Time

    t0 = Time("2026-12-14T00:00:00", scale="utc")
    lst = t0.sidereal_time("mean", longitude=telescope.location.lon).to_value(u.deg)
    return t0 + ((epoch_ra - lst) % 360.0) / 360.9856 * u.day


def slew_totals(ra, dec, telescope, epoch_ra):
    """Total slew along the given order: great-circle degrees and VLA seconds (see module doc)."""
    import astropy.units as u
    from astropy.coordinates import AltAz, SkyCoord

    from piso.slew import SlewModel, great_circle_deg

    ra, dec = np.asarray(ra, float), np.asarray(dec, float)
    if ra.size < 2:
        return 0.0, 0.0
    deg = float(great_circle_deg(ra[:-1], dec[:-1], ra[1:], dec[1:]).sum())
    t = transit_time(epoch_ra, telescope)
    aa = SkyCoord(ra * u.deg, dec * u.deg).transform_to(AltAz(obstime=t, location=telescope.location))
    az, el = aa.az.to_value(u.deg), aa.alt.to_value(u.deg)
    model = SlewModel.from_telescope(telescope)
    d_az = (az[1:] - az[:-1] + 180.0) % 360.0 - 180.0
    sec = float(np.sum(model.move_time(d_az, el[1:] - el[:-1])))
    return deg, sec


def lkh_open_path(cost, start, runs=10):
    """Best open path from ``start`` with LKH-3 (elkai), via a dummy node next to the start."""
    import elkai

    n = len(cost)
    if n <= 2:
        return np.arange(n) if start == 0 else np.array([start] + [k for k in range(n) if k != start])
    # integer costs: LKH multiplies them by its PRECISION (100) and keeps them in C ints
    scale = 1e4 / max(cost.max(), 1e-9)
    big = int(3 * cost.max() * scale + 1)  # > any edge: a tour pays it once, via the start
    m = np.zeros((n + 1, n + 1), dtype=np.int64)
    m[:n, :n] = np.rint(cost * scale)
    m[n, :n] = m[:n, n] = big
    m[n, start] = m[start, n] = 0
    tour = list(elkai.DistanceMatrix(m.tolist()).solve_tsp(runs=runs))
    if len(tour) == n + 2 and tour[0] == tour[-1]:
        tour = tour[:-1]
    k = tour.index(n)
    path = tour[k + 1:] + tour[:k]
    if path[0] != start:
        path = path[::-1]
    if path[0] != start or sorted(path) != list(range(n)):
        raise RuntimeError(f"elkai returned no open path from {start} (n={n}): {tour[:8]}...")
    return np.array(path)


def slew_gap(ra, dec):
    """NNLS vs LKH-3 (and Held-Karp for n <= 12) on these pointings, start = the first."""
    from piso.ordering import best_path_exact, nnls_order, path_cost
    from piso.slew import great_circle_deg

    ra, dec = np.asarray(ra, float), np.asarray(dec, float)
    n = ra.size
    out = {"n": n}
    if n < 2:
        return dict(out, nnls=0.0, lkh=0.0, exact=0.0, nnls_s=0.0, order=np.arange(n))
    cost = great_circle_deg(ra[:, None], dec[:, None], ra[None], dec[None])
    t = time.perf_counter()
    order, _ = nnls_order(cost, 0)
    out["nnls_s"] = time.perf_counter() - t
    out["order"] = order
    out["nnls"] = path_cost(cost, order)
    out["exact"] = best_path_exact(cost, 0)[1] if n <= 12 else np.nan
    out["lkh"] = out["exact"] if n <= 12 else path_cost(cost, lkh_open_path(cost, 0))
    return out


# -- one map, in its own process ---------------------------------------------------------------
def one_case(name, args):
    import astropy.units as u

    from piso.catalogs import read_catalog, uniform_in_volume
    from piso.localization import Localization
    from piso.optimality import candidate_beams, solve_coverage
    from piso.pipeline import PlanRequest, example_paths, prepare
    from piso.planner import plan_piso, plan_ranked

    path = SHARED / "skymaps" / MAPS[name]
    out = {"map": name}
    t = time.perf_counter()
    loc = Localization.read(path)
    cat = uniform_in_volume(loc, args.galaxies, seed=2, mass_from=read_catalog(example_paths()[1]))
    out["catalog_s"] = time.perf_counter() - t
    inputs = prepare(PlanRequest(str(path), cat))
    budget = float(u.Quantity(inputs.request.time_budget).to_value(u.s))
    out["prepare_s"] = inputs.prepare_s
    out["n_region"] = len(inputs.problem)
    problem, search = inputs.problem, inputs.search

    t = time.perf_counter()
    piso = plan_piso(problem, search, budget)
    out["piso_select_s"] = time.perf_counter() - t
    out["piso_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t = time.perf_counter()
    ranked = plan_ranked(problem, search, budget)
    out["ranked_select_s"] = time.perf_counter() - t
    out["ranked_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

    # -- coverage optimality gap
    greedy_value = float(sum(problem.prob[b.members].sum() for b in piso))
    t = time.perf_counter()
    cands = candidate_beams(problem, search, budget, chosen=piso)
    out["candidates_s"] = time.perf_counter() - t
    warm = np.arange(len(cands) - len(piso), len(cands))
    opt = solve_coverage(problem.prob, cands, budget, time_limit=args.ilp_time, warm=warm)
    out["coverage"] = {"greedy": greedy_value, "ilp": opt.value, "bound": opt.bound, "optimal": opt.optimal,
                       "status": opt.status, "n_candidates": opt.n_candidates, "n_galaxies": opt.n_galaxies,
                       "ilp_wall_s": opt.wall_s, "ilp_time_used_s": opt.time_used_s,
                       "greedy_time_used_s": float(sum(b.exposure_s for b in piso)),
                       "n_greedy": len(piso), "n_ilp": int(opt.chosen.size),
                       "ilp_from_greedy": int(np.sum(opt.chosen >= len(cands) - len(piso)))}

    # -- the scorer's galaxies: every catalog galaxy with its PISO probability
    probs = inputs.probabilities
    gal = {"ra": cat.ra_deg, "dec": cat.dec_deg, "dist": cat.distance_mpc,
           "p": np.nan_to_num(np.asarray(probs.probability, float))}
    band = inputs.telescope.band(inputs.request.band)
    score_beam = band.beam(cutoff=SCORE_CUTOFF)
    epoch_ra = float(np.degrees(np.arctan2(*(problem.vec * problem.prob[:, None]).sum(0)[[1, 0]])) % 360)

    plans = {}
    for label, placed in (("PISO", piso), ("ranked", ranked)):
        ra = np.array([b.radec[0] for b in placed])
        dec = np.array([b.radec[1] for b in placed])
        plans[label] = {"ra": ra, "dec": dec, "exposure": np.array([b.exposure_s for b in placed]),
                        "wall_s": inputs.prepare_s + out[f"{label.lower()}_select_s"],
                        "rss_mb": out[f"{label.lower()}_rss_mb"], "status": "ok"}

    # -- gwemopt on the same galaxies
    if not args.no_peers and PEERS_PY.exists():
        plans["gwemopt"] = run_gwemopt(path, cat, inputs, budget, problem)
    if args.tilepy and TILEPY_PY.exists():
        plans["tilepy"] = run_tilepy(path, cat, inputs, budget, problem, epoch_ra)

    # -- slew gaps and the one scorer
    out["slew"], out["plans"] = {}, {}
    for label, p in plans.items():
        if p.get("status") != "ok" and not len(p.get("ra", [])):
            out["plans"][label] = {"status": p.get("status", "?")}
            continue
        gap = slew_gap(p["ra"], p["dec"])
        out["slew"][label] = {k: (float(v) if k != "order" else None) for k, v in gap.items() if k != "order"}
        if label == "PISO":  # observed in the NNLS order; the others in their own order
            order = gap["order"]
            p["wall_s"] += gap["nnls_s"]  # read + weight + select + order
            p["ra"], p["dec"], p["exposure"] = p["ra"][order], p["dec"][order], p["exposure"][order]
        prob, n_gal = score_plan(p["ra"], p["dec"], p["exposure"], gal, score_beam)
        deg, sec = slew_totals(p["ra"], p["dec"], inputs.telescope, epoch_ra)
        out["plans"][label] = {"status": p["status"], "probability": prob, "n_galaxies": n_gal,
                               "n_pointings": int(len(p["ra"])), "time_used_s": float(np.sum(p["exposure"])),
                               "slew_deg": deg, "slew_s": sec, "wall_s": p["wall_s"], "rss_mb": p["rss_mb"],
                               **({"exposure_each_s": p["exposure_each_s"]} if "exposure_each_s" in p else {})}
    print("RESULT " + json.dumps(out))


def peer_galaxy_table(cat):
    """The galaxies in the GLADE-like columns the peers read (luminosity proportional to mass)."""
    from astropy.table import Table

    from piso.catalogs import M_B_SUN, M_K_SUN

    d = np.asarray(cat.distance_mpc, float)
    mass = np.asarray(cat.mass_msun, float)
    mass = np.where(np.isfinite(mass) & (mass > 0), mass, np.nanmedian(mass))
    mu = 5 * np.log10(d * 1e6) - 5
    return Table({"ra": cat.ra_deg, "dec": cat.dec_deg, "distmpc": d,
                  "magb": M_B_SUN - 2.5 * np.log10(mass) + mu, "magk": M_K_SUN - 2.5 * np.log10(mass) + mu,
                  "z": d * 70.0 / 299792.458, "PGC": np.arange(d.size).astype(str)})


def peer_setup(inputs, budget, problem):
    """One exposure for every pointing and the field of view given to the peers.

    The peers have no per-galaxy time: each pointing gets the on-axis time that reaches
    the probability-weighted 90th percentile distance of the region (at least the
    minimum scan). gwemopt's square FOV has the area of the beam's 10 % cut disc; tilepy's
    circle has the cut radius.
    """
    dd, pp = problem.distance_mpc, problem.prob
    o = np.argsort(dd)
    d90 = float(dd[o][np.searchsorted(np.cumsum(pp[o]) / pp.sum(), 0.9)])
    exposure = float(max(inputs.exposure.minimum_s, np.ceil(T_REF * (d90 / D_REF) ** 4)))
    exposure = float(min(exposure, budget))
    cut = float(inputs.beam.cut_radius_arcmin) / 60.0
    return exposure, float(np.sqrt(np.pi) * cut), cut


def run_gwemopt(path, cat, inputs, budget, problem):
    """gwemopt in its own venv on the same galaxies; its scheduled pointings."""
    exposure, fov, _ = peer_setup(inputs, budget, problem)
    return run_peer("gwemopt", PEERS_PY, ["--fov-deg", f"{fov:.5f}", "--exposure-s", f"{exposure:.0f}",
                                         "--budget-s", f"{budget:.0f}"], path, cat, exposure)


def run_tilepy(path, cat, inputs, budget, problem, epoch_ra):
    """tilepy (3D, integrated) in its own venv; the window is centred on the region's transit."""
    import astropy.units as u

    exposure, _, radius = peer_setup(inputs, budget, problem)
    start = transit_time(epoch_ra, inputs.telescope) - 0.5 * budget * u.s
    return run_peer("tilepy", TILEPY_PY, ["--fov-deg", f"{radius:.5f}", "--exposure-s", f"{exposure:.0f}",
                                         "--budget-s", f"{budget:.0f}", "--start", start.isot[:19]],
                    path, cat, exposure)


def run_peer(kind, python, extra, path, cat, exposure):
    """Run ``peers/<kind>_driver.py`` (cached by inputs in ``$PISO_PEERS_CACHE``); its pointings."""
    import hashlib

    tab = peer_galaxy_table(cat)
    key = hashlib.sha1(np.ascontiguousarray(tab["ra"]).tobytes() + f"{path}{extra}".encode()).hexdigest()[:16]
    cache = Path(os.environ.get("PISO_PEERS_CACHE", "/tmp/piso-peers-cache")) / f"{kind}-{key}.json"
    if not cache.exists():
        with tempfile.TemporaryDirectory() as tmp:
            gpath, opath = Path(tmp) / "galaxies.ecsv", Path(tmp) / "out.json"
            tab.write(gpath, format="ascii.ecsv")
            cmd = ["nice", "-n", "10", str(python), str(HERE / "peers" / f"{kind}_driver.py"), str(path),
                   str(gpath), str(opath)] + extra
            t = time.perf_counter()
            try:
                proc = subprocess.run(cmd, capture_output=True, text=True, timeout=PEER_TIMEOUT)
                err = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
            except subprocess.TimeoutExpired:
                err = [f"no result within {PEER_TIMEOUT:.0f} s (killed)"]
            wall_proc = time.perf_counter() - t
            if not opath.exists():
                return {"status": "failed: " + " | ".join(err), "ra": [], "wall_s": wall_proc, "rss_mb": np.nan}
            cache.parent.mkdir(parents=True, exist_ok=True)
            cache.write_text(opath.read_text())
    r = json.loads(cache.read_text())
    pts = r["pointings"]
    return {"status": r["status"], "ra": np.array([p["ra"] for p in pts]), "dec": np.array([p["dec"] for p in pts]),
            "exposure": np.array([p["exposure_s"] for p in pts]), "wall_s": r["wall_s"],
            "rss_mb": r["peak_rss_mb"], "exposure_each_s": exposure}


NOTES = """Notes. Coverage: each candidate is a fixed (claim set, time) pair, the claim set and time a beam
has at its centre on the full galaxy set (greedy beams: as chosen); the ILP optimum is a realisable
plan, the best among these candidates, not over all possible beams. Slew: best = LKH-3 (elkai, 10
runs, open path via a dummy node), or Held-Karp for n <= 12; start = the plan's first pointing.
Scorer: catalog galaxies with PISO's galaxy-weighted probability, reached when
240 s (d/200 Mpc)^4 / b^2 <= exposure under the VLA S-band Perley beam down to 2 % power, each
galaxy once; slew seconds with the VLA slew model at the transit of the region's centre (wrap
ignored); PISO in NNLS order, ranked in rank order, peers in their own order. Wall: PISO = read +
weight + select + order, ranked = read + weight + select; peers = their run() (read map and
catalog, tile, schedule), cached between runs (measured when first run; the machine is shared, so
walls are indicative). Peak RSS: the worker process (PISO and ranked share it) or the peer's
process. Peers get one fixed exposure (on-axis time to the probability-weighted 90th-percentile
distance, >= 60 s) and weight galaxies their own way (gwemopt grade S: 2D probability x distance
pdf x luminosity x optical detectability, 3-sigma distance window; tilepy: dP/dV x B luminosity);
gwemopt --ignore_observability, square FOV of the 10 % disc's area; tilepy: circle of the cut
radius, 7.5 h window centred on the region's transit at the VLA, zenith <= 82 deg.
"""


# -- tables ------------------------------------------------------------------------------------
def tables(results):
    from astropy.table import Table

    cov = Table(rows=[(r["map"], r["n_region"], r["coverage"]["n_candidates"], r["coverage"]["n_greedy"],
                       r["coverage"]["greedy"], r["coverage"]["ilp"], r["coverage"]["bound"],
                       r["coverage"]["greedy"] / max(r["coverage"]["ilp"], 1e-300),
                       r["coverage"]["greedy"] / max(r["coverage"]["bound"], 1e-300),
                       r["coverage"]["status"], r["coverage"]["ilp_wall_s"]) for r in results],
                names=["map", "region_galaxies", "candidates", "greedy_beams", "greedy_prob", "ilp_prob",
                       "ilp_bound", "greedy/ilp", "greedy/bound", "ilp_status", "ilp_wall_s"])
    slew = Table(rows=[(r["map"], label, int(s["n"]), s["nnls"], s["lkh"], s["exact"],
                        s["nnls"] / s["lkh"] if s["lkh"] > 0 else 1.0, s["nnls_s"])
                       for r in results for label, s in r["slew"].items()],
                 names=["map", "plan", "pointings", "nnls_deg", "best_deg", "exact_deg", "nnls/best", "nnls_s"])
    rows = []
    for r in results:
        for label, p in r["plans"].items():
            if "probability" not in p:
                rows.append((r["map"], label, p["status"][:80], np.nan, -1, -1, np.nan, np.nan, np.nan, np.nan,
                             np.nan, np.nan))
                continue
            rows.append((r["map"], label, p["status"][:80], p["probability"], p["n_pointings"], p["n_galaxies"],
                         p["time_used_s"] / 3600, p["slew_deg"], p["slew_s"], p["wall_s"], p["rss_mb"],
                         p.get("exposure_each_s", np.nan)))
    peers = Table(rows=rows, names=["map", "plan", "status", "probability", "pointings", "galaxies_reached",
                                    "time_used_h", "slew_deg", "slew_s", "wall_s", "peak_rss_mb",
                                    "fixed_exposure_s"])
    for t in (cov, slew, peers):
        for c in t.colnames:
            if t[c].dtype.kind == "f":
                t[c].format = ".4g"
    for t, cols in ((cov, ("greedy_prob", "ilp_prob", "ilp_bound")), (peers, ("probability",))):
        for c in cols:
            t[c].format = ".5f"
    for c in ("greedy/ilp", "greedy/bound", "nnls/best"):
        for t in (cov, slew):
            if c in t.colnames:
                t[c].format = ".4f"
    return cov, slew, peers


def markdown(t):
    cols = t.colnames
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in t:
        vals = []
        for c in cols:
            v = row[c]
            fmt = t[c].format
            vals.append(format(v, fmt) if fmt and isinstance(v, (float, np.floating)) else str(v))
        lines.append("| " + " | ".join(vals) + " |")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--maps", nargs="*", default=list(MAPS))
    ap.add_argument("--galaxies", type=int, default=10_000)
    ap.add_argument("--ilp-time", type=float, default=60.0)
    ap.add_argument("--no-peers", action="store_true", help="skip gwemopt")
    ap.add_argument("--tilepy", action="store_true", help="also run tilepy (slow; see peers/tilepy_driver.py)")
    ap.add_argument("--out", default=str(HERE / "results" / "run_all"))
    ap.add_argument("--tables-only", action="store_true", help="rewrite the tables from OUT.json, no run")
    ap.add_argument("--case", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.case:
        one_case(args.case, args)
        return
    results = []
    if args.tables_only:  # rebuild the tables from the last run's JSON
        results = json.loads(Path(str(args.out) + ".json").read_text())
    for name in ([] if args.tables_only else args.maps):
        cmd = [sys.executable, __file__, "--case", name, "--galaxies", str(args.galaxies),
               "--ilp-time", str(args.ilp_time)] + (["--no-peers"] if args.no_peers else []) + (
                   ["--tilepy"] if args.tilepy else [])
        t = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        logs = Path(os.environ.get("PISO_BENCH_LOGS", tempfile.gettempdir())) / "piso-run_all-logs"
        logs.mkdir(parents=True, exist_ok=True)
        (logs / f"{name}.log").write_text(proc.stderr[-20000:])  # the worker's stderr, for failures
        line = [x for x in proc.stdout.splitlines() if x.startswith("RESULT ")]
        if not line:
            print(f"{name}: failed: {' | '.join(proc.stderr.strip().splitlines()[-3:])}", flush=True)
            continue
        results.append(json.loads(line[-1][7:]))
        print(f"{name}: done in {time.perf_counter() - t:.0f} s", flush=True)
    if not results:
        return
    cov, slew, peers = tables(results)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    md = [f"# PISO vs optimum and peers ({time.strftime('%Y-%m-%d')}, {args.galaxies} synthetic galaxies, "
          "VLA S, 7.5 h)", "", "## Coverage: greedy vs exact selection of the same candidates (HiGHS)", "",
          markdown(cov), "", "## Slew: NNLS vs LKH-3 (elkai) and Held-Karp (n <= 12), same start", "",
          markdown(slew), "", "## Plans re-scored by one scorer", "", markdown(peers), "", NOTES]
    Path(str(out) + ".md").write_text("\n".join(md))
    for suffix, t in (("_coverage", cov), ("_slew", slew), ("_peers", peers)):
        t.write(str(out) + suffix + ".ecsv", format="ascii.ecsv", overwrite=True)
    with open(str(out) + ".json", "w") as f:
        json.dump(results, f, indent=1)
    print("\n".join(md))


if __name__ == "__main__":
    main()
