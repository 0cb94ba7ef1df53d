#!/usr/bin/env python
"""VLA, MeerKAT and ATCA on one galaxy list: alone, planned independently, planned together.

For each of four shared sky maps (synthetic catalog at constant density in the 90 % volume,
masses from 50MGC), every telescope gets a block one day after the merger (its own start,
:func:`piso.search.epochs.epoch_start`), calibrators on, at one luminosity limit (240 s at
200 Mpc with VLA S band; MeerKAT L and ATCA 16 cm reach it in their own times). Printed:

* probability covered by each telescope alone (its independent plan);
* the three planned independently: the sum of their probabilities, what they cover together
  (union) and their overlap (galaxies claimed twice, probability counted twice);
* the three planned together (:func:`piso.search.network.plan_network`): sequential in the
  order of their independent value, the same with improvement passes, the best and worst of
  the six orders, and the best order with improvement passes (the default).

    python benchmarks/bench_network.py --json benchmarks/results/network.json   # four maps, 5000 galaxies, 4 h
    python benchmarks/bench_network.py --n 2000 --block 2h --maps S240422ed
"""

import argparse
import dataclasses
import json
import os
import time
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent
SHARED = Path(os.environ.get("PISO_SHARED_DATA", HERE.parent.parent / "shared" / "data"))
MAPS = {
    "S230518h": "S230518hbayestar.multiorder.fits",
    "S240422ed": "S240422ed_bayestar.fits.gz",
    "GW170817": "GW170817_skymap.fits.gz",
    "MS220722v": "MS220722v_bayestar.multiorder.fits",
}


def one_map(path, n, block, seed=1, passes=2):
    from piso.calibrators.select import CalibratorSettings
    from piso.catalogs import read_catalog, uniform_in_volume
    from piso.localization import Localization
    from piso.pipeline import PlanRequest, example_paths
    from piso.schedule import ScheduleSettings
    from piso.search import merger_time, network_requests, parse_epochs, parse_telescope, plan_network, prepare_network
    from piso.search.core import plan_search
    from piso.search.network import overlap, region_ids

    t0 = time.perf_counter()
    loc = Localization.read(path)
    cat = uniform_in_volume(loc, n, seed=seed, mass_from=read_catalog(example_paths()[1]))
    base = PlanRequest(str(path), cat, time_budget=block)
    specs = [parse_telescope(t) for t in ("vla", "meerkat", "atca")]
    inputs = prepare_network(network_requests(base, specs))
    merger = merger_time(inputs[0].localization)
    settings = [ScheduleSettings(start=merger, max_seconds=0.3, calibrators=CalibratorSettings()) for _ in inputs]
    res = plan_search(inputs, settings, epochs=parse_epochs(["1d"]), merger=merger, passes=0, order="value")
    ind = res.network.independent
    first = [dataclasses.replace(s, start=res.starts[i][0]) for i, s in enumerate(settings)]
    ids, prob = region_ids(inputs[0]), inputs[0].problem.prob
    names = [x.telescope.name for x in inputs]
    ov = overlap(ind, ids, prob)
    row = {"map": Path(path).name, "n_region": int(len(prob)), "region_probability": float(prob.sum())}
    for name, p, a in zip(names, ind, res.allowed):
        row[f"{name}_alone"] = float(p.summary["probability"])
        row[f"{name}_observable"] = float(prob[a].sum())
    row.update(independent_sum=ov["probability_sum"], independent_union=ov["probability_union"],
               overlap_galaxies=ov["n_galaxies"], overlap_counted_twice=ov["probability_counted_twice"])
    row["value_order"] = [names[i] for i in res.network.order]
    row["value"] = res.network.probability
    t1 = time.perf_counter()
    imp = plan_network(inputs, first, res.allowed, independent=ind, order="value", passes=passes)
    row["value_improved"] = imp.probability
    row["value_improved_s"] = time.perf_counter() - t1
    t1 = time.perf_counter()
    full = plan_network(inputs, first, res.allowed, independent=ind, order="all", passes=passes)
    row["all_improved"] = full.probability  # the default
    row["all_improved_s"] = time.perf_counter() - t1
    row["all_steps"] = [h[0] for h in full.history]
    for net in (res.network, imp, full):
        assert overlap(net.plans, ids, prob)["n_galaxies"] == 0
    orders = full.orders
    best = max(orders, key=orders.get)
    worst = min(orders, key=orders.get)
    row["orders"] = orders
    row.update(best_order=best, best_order_probability=orders[best], worst_order=worst,
               worst_order_probability=orders[worst])
    row["wall_s"] = time.perf_counter() - t0
    return row


def main():
    import astropy.units as u

    from piso.units import parse_quantity

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=5000, help="galaxies in the 90 %% volume")
    ap.add_argument("--block", default="4h", help="block of each telescope")
    ap.add_argument("--maps", nargs="+", default=list(MAPS), choices=list(MAPS))
    ap.add_argument("--json", help="also write the rows to this JSON file")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    block = parse_quantity(args.block, u.s, name="--block")
    rows = []
    for name in args.maps:
        path = SHARED / "skymaps" / MAPS[name]
        if not path.is_file():
            print(f"# {name}: {path} not found, skipped")
            continue
        r = one_map(path, args.n, block)
        r["event"] = name
        rows.append(r)
        print(json.dumps(r))
    print(f"\n{args.n} synthetic galaxies in the 90 % volume, {block.to(u.h):g} block per telescope, one day "
          "after the merger, calibrators on; probability = galaxy-weighted probability covered")
    head = ("| map | VLA alone | MeerKAT alone | ATCA alone | independent: sum | covered | overlap (gal., p twice) "
            "| together: value order | + improvement | all orders (best / worst) | all orders + improvement |")
    print(head)
    print("|---" * (head.count("|") - 1) + "|")
    for r in rows:
        print(f"| {r['event']} | {r['vla_alone']:.4f} | {r['meerkat_alone']:.4f} | {r['atca_alone']:.4f} "
              f"| {r['independent_sum']:.4f} | {r['independent_union']:.4f} "
              f"| {r['overlap_galaxies']}, {r['overlap_counted_twice']:.4f} "
              f"| {r['value']:.4f} ({'>'.join(r['value_order'])}) | {r['value_improved']:.4f} "
              f"| {r['best_order_probability']:.4f} ({r['best_order']}) / {r['worst_order_probability']:.4f} "
              f"| {r['all_improved']:.4f} |")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
