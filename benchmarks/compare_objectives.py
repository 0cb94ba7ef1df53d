#!/usr/bin/env python
"""How the readings of "equal weight on probability and time" compare on the shared maps.

For each map (VLA S band, 7.5 h, 240 s at 200 Mpc, selection only: no slews) and a
catalog (the bundled 50MGC, or 1e4 synthetic galaxies uniform in the 90 % volume),
prints the probability covered, pointings and galaxies for every objective and
claim rule of piso.placement, and for the galaxy-ranked baseline.

    python benchmarks/compare_objectives.py
"""

import os
from pathlib import Path

HERE = Path(__file__).resolve().parent
SHARED = Path(os.environ.get("PISO_SHARED_DATA", HERE.parent.parent / "shared" / "data"))
MAPS = ["GW170817_skymap.fits.gz", "S190425z_bayestar.fits.gz", "S200105ae.fits.gz",
        "S230518hbayestar.multiorder.fits", "S240422ed_bayestar.fits.gz", "MS181101ab_bayestar.multiorder.fits"]
VARIANTS = [("rate", "all"), ("rate", "best"), ("rate-unweighted", "all"), ("rate-unweighted", "best"),
            ("probability", "all")]


def main():
    import dataclasses

    from piso.catalogs import read_catalog, uniform_in_volume
    from piso.localization import Localization
    from piso.pipeline import PlanRequest, example_paths, prepare, run
    from piso.placement import BeamSearch

    mass = read_catalog(example_paths()[1])
    head = f"{'map':34s} {'catalog':>8s} " + " ".join(f"{o[:9] + '/' + c:>15s}" for o, c in VARIANTS) + f" {'ranked':>15s}"
    print("probability covered (pointings)")
    print(head)
    for name in MAPS:
        path = SHARED / "skymaps" / name
        loc = Localization.read(path)
        for label, cat in (("50MGC", str(example_paths()[1])),
                           ("1e4", uniform_in_volume(loc, 10_000, seed=3, mass_from=mass))):
            try:
                inputs = prepare(PlanRequest(str(path), cat))
            except Exception as exc:
                print(f"{name:34s} {label:>8s} {' '.join(str(exc).split())[:90]}")
                continue
            cells = []
            for objective, claim in VARIANTS:
                inputs.search = BeamSearch(inputs.beam, inputs.exposure, objective=objective, claim=claim)
                plan = run(inputs, "piso")
                cells.append(f"{plan.summary['probability']:8.4f} ({plan.summary['n_pointings']:3d})")
            inputs.search = dataclasses.replace(inputs.search, objective="rate", claim="all")
            plan = run(inputs, "ranked")
            cells.append(f"{plan.summary['probability']:8.4f} ({plan.summary['n_pointings']:3d})")
            print(f"{name:34s} {label:>8s} " + " ".join(f"{c:>15s}" for c in cells), flush=True)


if __name__ == "__main__":
    main()
