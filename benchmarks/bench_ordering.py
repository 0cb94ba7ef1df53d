#!/usr/bin/env python
"""Slew of the NNLS order against a strong reference tour and the galaxy-ranked order.

For the PISO pointings of each shared real map (VLA S band, 7.5 h, galaxies of a
synthetic catalog uniform in the 90 % volume so that there are enough pointings),
it compares, on the same pointings and the same first pointing, the total slew in
degrees on the sky (the paper's figure) of

* the order in which the planner chose them (what a galaxy-ranked observer would do),
* NNLS (piso.ordering.nnls_order: nearest neighbour + 2-opt/Or-opt with neighbour lists, 4 restarts,
  iterated local search with double-bridge kicks within the default 1 s),
* LKH-3 (elkai, benchmark-only dependency: ``pip install elkai``), an open path with the
  same start (dummy-node reduction),

and the galaxy-ranked plan's own slew in rank order. It also times NNLS on 300
random pointings (three draws; the first is the one the issue quotes). Goals: NNLS within 3 % of LKH and >= 5x less slew than ranked on
events with >= 30 pointings; ordering <= 1 s for 300 pointings.

    python benchmarks/bench_ordering.py [--galaxies 10000]
"""

import argparse
import os
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SHARED = Path(os.environ.get("PISO_SHARED_DATA", HERE.parent.parent / "shared" / "data"))
MAPS = ["GW170817_skymap.fits.gz", "S190425z_bayestar.fits.gz", "S200105ae.fits.gz",
        "S230518hbayestar.multiorder.fits", "S240422ed_bayestar.fits.gz", "MS181101ab_bayestar.multiorder.fits"]


def gc_matrix(ra, dec):
    from piso.slew import great_circle_deg

    return great_circle_deg(ra[:, None], dec[:, None], ra[None, :], dec[None, :])


def lkh_open_path(cost, start, runs=10):
    """Best open path from ``start`` with LKH-3 (elkai), via a dummy node next to the start."""
    import elkai

    n = len(cost)
    scale = 1e4 / max(cost.max(), 1e-9)
    big = int(cost.max() * scale * n + 1)
    m = np.zeros((n + 1, n + 1), dtype=np.int64)
    m[:n, :n] = np.rint(cost * scale)
    m[n, :n] = m[:n, n] = big
    m[n, start] = m[start, n] = 0
    tour = elkai.DistanceMatrix(m.tolist()).solve_tsp(runs=runs)[:-1]
    k = tour.index(n)
    path = tour[k + 1:] + tour[:k]
    if path[0] != start:
        path = path[::-1]
    assert path[0] == start and len(path) == n
    return np.array(path)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--galaxies", type=int, default=10_000)
    args = ap.parse_args()
    from piso.catalogs import read_catalog, uniform_in_volume
    from piso.localization import Localization
    from piso.ordering import nnls_order, path_cost
    from piso.pipeline import PlanRequest, example_paths, prepare, run

    mass = read_catalog(example_paths()[1])
    print(f"{'map':34s} {'ptgs':>5s} {'chosen order':>12s} {'NNLS':>8s} {'LKH-3':>8s} {'NNLS/LKH':>8s} "
          f"{'NNLS s':>7s} {'ranked ptgs':>11s} {'ranked slew':>11s} {'ranked/NNLS':>11s}")
    for name in MAPS:
        path = SHARED / "skymaps" / name
        loc = Localization.read(path)
        cat = uniform_in_volume(loc, args.galaxies, seed=2, mass_from=mass)
        inputs = prepare(PlanRequest(str(path), cat))
        piso = run(inputs, "piso")
        ranked = run(inputs, "ranked")
        ra = np.array([p.ra_deg for p in piso.pointings])
        dec = np.array([p.dec_deg for p in piso.pointings])
        n = ra.size
        cost = gc_matrix(ra, dec)
        # same start for all: the first pointing chosen (the most valuable), as a fixed anchor
        start = 0
        chosen = path_cost(cost, np.arange(n))
        t = time.perf_counter()
        order, _ = nnls_order(cost, start)
        t_nnls = time.perf_counter() - t
        nn = path_cost(cost, order)
        lkh = path_cost(cost, lkh_open_path(cost, start)) if n > 2 else nn
        rra = np.array([p.ra_deg for p in ranked.pointings])
        rdec = np.array([p.dec_deg for p in ranked.pointings])
        rk = path_cost(gc_matrix(rra, rdec), np.arange(rra.size))
        print(f"{name:34s} {n:5d} {chosen:11.1f}d {nn:7.1f}d {lkh:7.1f}d {nn / max(lkh, 1e-9):8.3f} "
              f"{t_nnls:6.2f}s {rra.size:11d} {rk:10.1f}d {rk / max(nn, 1e-9):11.1f}")
    for seed in (0, 1, 2):
        rng = np.random.default_rng(seed)
        ra = 150 + rng.uniform(-10, 10, 300)
        dec = rng.uniform(-10, 10, 300)
        cost = gc_matrix(ra, dec)
        t = time.perf_counter()
        order, _ = nnls_order(cost, 0)
        dt = time.perf_counter() - t
        lkh = path_cost(cost, lkh_open_path(cost, 0))
        print(f"300 random pointings in a 20 deg patch (seed {seed}): NNLS {path_cost(cost, order):.1f} deg "
              f"in {dt:.2f} s; LKH-3 {lkh:.1f} deg; ratio {path_cost(cost, order) / lkh:.3f}")


if __name__ == "__main__":
    main()
