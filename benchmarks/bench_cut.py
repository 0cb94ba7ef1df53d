"""The cut by value against the cut of the tail, on the shared maps (issue 10).

    PYTHONPATH=src python benchmarks/bench_cut.py [--maps A B ...] [--md out.md] [--json out.json]

Each map gets a synthetic catalog of 20 000 galaxies (uniform in its 90 % volume, seed 1; a 2D
map: uniform in its 90 % area at 10-200 Mpc), a 7.5 h block from ``--start auto`` resolved from
a fixed "now" (2026-12-15T00:00 UTC), VLA S and MeerKAT L, calibrators on and off. To force a
block that overruns, the pointings are selected with the whole block as budget (no allowance
for slews, waits or calibrators: one round of :func:`piso.pipeline.observe`). Then:

* **value cut**: :func:`piso.schedule.schedule_plan` (what piso does: drop the pointings of
  least probability per second of block they use, re-time, give the freed time back to the
  pointings cut, best value first, where they fit whole; never below the tail of its own
  order timed without end);
* **tail cut** (built here for the comparison only): the same pointings ordered and timed
  without end (:func:`schedule_plan` with a budget nothing overruns), then the longest prefix
  of that order whose scans all end in the block -- with calibrators, cut after a
  phase-calibrator scan, so that every kept target lies between two visits -- the pointings
  whole in that prefix kept.

A row: pointings selected, probability selected, probability kept by each cut (and pointings),
value - tail. Cases whose selection fits the block (nothing to cut) are reported as such.
"""

import argparse
import functools
import json
import sys
import time
import warnings
from pathlib import Path
from unittest import mock

import astropy.units as u
import numpy as np
from astropy.time import Time

warnings.simplefilter("ignore")
SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "skymaps"
NOW = Time("2026-12-15T00:00:00")
SETUPS = (("vla", "S"), ("meerkat", "L"))
DISTANCE_2D = (10.0, 200.0)


def catalog(loc, n=20000, seed=1):
    from piso.catalogs.synthetic import uniform_in_area, uniform_in_volume

    if loc.is_3d:
        return uniform_in_volume(loc, n, seed=seed)
    return uniform_in_area(loc, n, distance_range=DISTANCE_2D, seed=seed)


def tail_cut(plan, tel, settings, budget):
    """Probability and pointings of the longest prefix of the unbounded order that fits."""
    from piso.schedule import schedule_plan

    big = budget + 2 * sum(p.exposure_s for p in plan.pointings) + 4 * 3600.0
    full = schedule_plan(plan, tel, settings, budget_s=big)
    start = Time(full.summary["start_utc"])
    stop = (Time([s.stop_utc for s in full.scans]) - start).sec if full.scans else np.array([])
    cal = settings.calibrators is not None
    last = -1
    for j, s in enumerate(full.scans):
        if stop[j] > budget + 1e-6:
            break
        if not cal or s.kind == "phase" or all(x.kind != "target" for x in full.scans[j + 1:]):
            last = j
    seen, parts = {}, {}
    for j, s in enumerate(full.scans):
        if s.kind == "target":
            parts[s.pointing] = s.n_parts
            if j <= last:
                seen[s.pointing] = seen.get(s.pointing, 0) + 1
    kept = [p for p in full.pointings if seen.get(p.name, 0) == parts.get(p.name, -1)]
    return sum(p.probability for p in kept), len(kept)


@functools.lru_cache(maxsize=2)
def selection(path, telescope, band, hours=7.5):
    """``(inputs, start, plan, wall s)``: the pointings selected with the whole block (shared by
    the blocks with and without calibrators)."""
    from astropy.time import TimeDelta

    from piso.localization import Localization
    from piso.pipeline import PlanRequest, observable_probability, prepare, resolve_start, run
    from piso.planner import Problem
    from piso.visibility import observable_mask

    loc = Localization.read(path)
    inputs = prepare(PlanRequest(skymap=str(path), catalog=catalog(loc), telescope=telescope, band=band,
                                 distance_range=None if loc.is_3d else tuple(x * u.Mpc for x in DISTANCE_2D), time_budget=hours * u.h))
    with mock.patch.object(Time, "now", return_value=NOW):
        start, _ = resolve_start("auto", inputs)
    block = hours * 3600.0
    # the observable galaxies, as observe() takes them; selected with the whole block
    pr, cat = inputs.problem, inputs.catalog
    ra, dec = cat.ra_deg[pr.index], cat.dec_deg[pr.index]
    ok = observable_mask(inputs.telescope, ra, dec, start, start + TimeDelta(block, format="sec"),
                         min_duration=inputs.exposure.minimum_s)
    window, need = observable_probability(inputs, [0.0], start, per_galaxy=True)
    ok &= window >= need
    sub = Problem(index=pr.index[ok], vec=pr.vec[ok], prob=pr.prob[ok], distance_mpc=pr.distance_mpc[ok],
                  window_s=window[ok])
    t0 = time.perf_counter()
    plan = run(inputs, "piso", problem=sub, budget_s=block)
    return inputs, start, plan, time.perf_counter() - t0


def one(path, telescope, band, calibrators, hours=7.5):
    from piso.calibrators.select import CalibratorSettings
    from piso.schedule import ScheduleSettings, schedule_plan

    inputs, start, plan, t_sel = selection(path, telescope, band, hours)
    settings = ScheduleSettings(start=start, calibrators=CalibratorSettings(band=band) if calibrators else None,
                                max_seconds=0.2)
    block = hours * 3600.0
    t0 = time.perf_counter()
    value = schedule_plan(plan, inputs.telescope, settings, budget_s=block)
    t_value = time.perf_counter() - t0 + t_sel
    cut = [d for d in value.summary.get("left_out_pointings", []) if d["reason"] == "budget spent"]
    tail_p, tail_n = tail_cut(plan, inputs.telescope, settings, block) if cut else (value.probability,
                                                                                  len(value.pointings))
    return {"map": Path(path).name.split(".")[0], "tel": f"{telescope} {band}", "cal": calibrators,
            "selected": len(plan.pointings), "P_selected": round(plan.probability, 5),
            "overruns": bool(cut), "value_n": len(value.pointings), "value_P": round(value.probability, 5),
            "tail_n": tail_n, "tail_P": round(tail_p, 5), "diff": round(value.probability - tail_p, 5),
            "wall_s": round(t_value, 1)}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--maps", nargs="*", default=sorted(p.name for p in SHARED.glob("*.fits*")))
    ap.add_argument("--md")
    ap.add_argument("--json")
    ap.add_argument("--render", nargs="*", help="only write --md from these --json files (runs split by map)")
    a = ap.parse_args(argv)
    if a.render:
        rows = list({(r["map"], r["tel"], r["cal"]): r for f in a.render for r in json.loads(Path(f).read_text())}
                    .values())  # a case run twice (a split run restarted): the later row
        order = {m.split(".")[0]: i for i, m in enumerate(a.maps)}
        rows.sort(key=lambda r: order.get(r["map"], len(order)))
        Path(a.md).write_text(to_markdown(rows))
        return
    rows = []
    cols = ["map", "tel", "cal", "selected", "P_selected", "overruns", "value_n", "value_P", "tail_n", "tail_P",
            "diff", "wall_s"]
    print(" | ".join(cols), flush=True)
    for m in a.maps:
        for tel, band in SETUPS:
            for cal in (False, True):
                try:
                    r = one(SHARED / m, tel, band, cal)
                except Exception as exc:  # a map one telescope cannot use at all, etc.
                    r = {"map": m.split(".")[0], "tel": f"{tel} {band}", "cal": cal, "error": str(exc)[:120]}
                rows.append(r)
                print(" | ".join(str(r.get(c, "")) for c in cols) if "error" not in r else str(r), flush=True)
                if a.json:  # after every row: a long run can be read while it goes
                    Path(a.json).write_text(json.dumps(rows, indent=1))
                if a.md:
                    Path(a.md).write_text(to_markdown(rows))


def to_markdown(rows):
    ok = [r for r in rows if "error" not in r and r["overruns"]]
    worse = [r for r in ok if r["diff"] < -1e-9]
    lines = ["# Cut by value vs cut of the tail (issue 10)", "",
             "`PYTHONPATH=src python benchmarks/bench_cut.py --md benchmarks/results/cut.md`: 20 000 synthetic",
             "galaxies per map (seed 1), 7.5 h, `--start auto` from 2026-12-15T00:00 UTC, pointings selected with",
             "the whole block (no overhead allowance) so that the block overruns; *value*: piso's cut",
             "(`schedule_plan`: least probability per second of block dropped, re-timed, the freed time given",
             "back best value first), *tail*: the longest prefix of the order timed without end that fits (with",
             "calibrators cut after a phase-calibrator scan), built here by a separate `schedule_plan` run.",
             "P = probability kept, n = pointings kept; wall s: selection (shared by the two calibrator",
             "settings) + value cut, on a machine shared by 8 agents.", "",
             f"Blocks that overrun: {len(ok)}; value cut keeps less than the tail cut in {len(worse)}; "
             f"mean gain {np.mean([r['diff'] for r in ok]) if ok else 0:.5f}, "
             f"median relative gain {np.median([r['diff'] / r['tail_P'] for r in ok if r['tail_P'] > 0]) if ok else 0:.1%}.",
             "", "| map | telescope | calibrators | selected (P) | value n / P | tail n / P | value - tail | wall s |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['map']} | {r['tel']} | {'on' if r['cal'] else 'off'} | error: {r['error']} | | | | |")
        elif not r["overruns"]:
            lines.append(f"| {r['map']} | {r['tel']} | {'on' if r['cal'] else 'off'} | {r['selected']} "
                         f"({r['P_selected']:.4f}) | fits, nothing cut: {r['value_n']} / {r['value_P']:.4f} | | | {r['wall_s']} |")
        else:
            lines.append(f"| {r['map']} | {r['tel']} | {'on' if r['cal'] else 'off'} | {r['selected']} "
                         f"({r['P_selected']:.4f}) | {r['value_n']} / {r['value_P']:.4f} | {r['tail_n']} / "
                         f"{r['tail_P']:.4f} | {r['diff']:+.4f} | {r['wall_s']} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
