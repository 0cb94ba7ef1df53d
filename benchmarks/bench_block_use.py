"""How the observing block is used with ``--start auto`` on the shared simulated maps (issue 10).

    PYTHONPATH=src nice python benchmarks/bench_block_use.py [--maps 0 10 ...] [--n 5000]
        [--telescope vla --band S] [--no-calibrators] [--now 2026-12-15T11:30] [--md out.md]

Each simulated BNS map (``../shared/data/simulated/bns_hlv_design_*.multiorder.fits.gz``)
gets a synthetic catalog of ``--n`` galaxies drawn uniformly in its 90 % volume (seed 1),
a 7.5 h block from ``--start auto`` resolved at the fixed ``--now``, calibrators on.
One row per map: the block split into time on targets, calibrators (with set-up),
slews, waits, the unused tail; the share "on source or calibrators"; the fraction of the
region's probability up in the block; the probability covered (and of what is up); the
number of galaxies of the region that can be observed in the block and how many are
claimed; and, in words, where the rest of the block went.
"""

import argparse
import sys
import time
import warnings
from pathlib import Path

import astropy.units as u
from astropy.time import Time

warnings.simplefilter("ignore")
SIMULATED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "simulated"


def sim_maps():
    """Event numbers of the shared simulated maps, in order."""
    return sorted(int(p.name.split("_")[3].split(".")[0]) for p in SIMULATED.glob("bns_hlv_design_*.multiorder.fits.gz"))


def measure(event, *, n=5000, telescope="vla", band="S", calibrators=True, now="2026-12-15T11:30:00",
            hours=7.5, start="auto", overhead=None):
    """One map's block: a dict of the figures printed by :func:`main`."""
    from piso.calibrators.select import CalibratorSettings
    from piso.catalogs.synthetic import uniform_in_volume
    from piso.localization import Localization
    from piso.pipeline import PlanRequest, observe, observe_auto, prepare, resolve_start
    from piso.schedule import ScheduleSettings

    path = SIMULATED / f"bns_hlv_design_{event}.multiorder.fits.gz"
    loc = Localization.read(path)
    cat = uniform_in_volume(loc, n, seed=1)
    inputs = prepare(PlanRequest(skymap=str(path), catalog=cat, telescope=telescope, band=band,
                                 time_budget=hours * u.h))
    t0 = time.perf_counter()
    st, how = resolve_start(start, inputs, now=Time(now))
    settings = ScheduleSettings(start=st, calibrators=CalibratorSettings(band=band) if calibrators else None)
    kw = {} if overhead is None else {"pointing_overhead": overhead}
    if start == "auto":
        plan, settings = observe_auto(inputs, "piso", settings, **kw)
        st = settings.start
    else:
        plan = observe(inputs, "piso", settings, **kw)
    wall = time.perf_counter() - t0
    return row(event, plan, inputs, st, how, wall)


def row(event, plan, inputs, start, how, wall=0.0):
    """The figures of one block (see the module docstring)."""
    s = plan.summary
    block = float(s["budget_s"])
    tgt = float(s.get("total_exposure_s", 0.0))
    cal = float(s.get("total_calibrator_s", 0.0)) + float(s.get("setup_s", 0.0))
    slew = float(s.get("total_slew_s", 0.0))
    wait = float(s.get("idle_s", 0.0))
    tail = max(0.0, block - float(s.get("block_used_s", 0.0)))
    region = float(s["region"]["probability"])
    up = float(s.get("region_probability_up", 0.0))
    n_up = len(inputs.problem) - int(s.get("unobservable_galaxies", {}).get("n_galaxies", 0))
    spare = s.get("spare_time", {})
    # the block after its last pointing has set (of the block as it ended, see block_end)
    returned = float(s.get("block_end", {}).get("returned_s", 0.0))
    after_set = max(0.0, float(spare.get("after_last_set_s", 0.0)) - returned)
    why = []
    if s.get("left_out"):
        why.append("left out: " + ", ".join(f"{k} {v}" for k, v in s["left_out"].items()))
    if n_up and s.get("n_galaxies", 0) >= n_up:
        why.append("every observable galaxy covered")
    if spare:
        why.append(spare.get("note", ""))
    return {
        "map": event, "start": start.utc.isot[:16], "how": how.split(":")[0],
        "pointings": s.get("n_pointings", 0), "scans": s.get("n_scans", 0),
        "targets_h": tgt / 3600, "cal_h": cal / 3600, "slew_h": slew / 3600, "wait_h": wait / 3600,
        "tail_h": tail / 3600, "use": (tgt + cal) / block,
        "region_up": up / region if region > 0 else 0.0, "P": float(s["probability"]),
        "P_of_up": float(s["probability"]) / up if up > 0 else 0.0,
        "galaxies": f"{s.get('n_galaxies', 0)}/{n_up}",
        "settle_s": slew / max(1, s.get("n_scans", 1)),
        "after_set_h": after_set / 3600,
        # what the block could hold at most with these slews and the region set before its end
        "bound": 1.0 - (slew + after_set) / block,
        "why": "; ".join(w for w in why if w), "wall_s": wall,
        # the requested block, what was given back (block ended when the region set), the
        # efficiency rule's cost and the auto start's move past an opening wait
        "block_h": block / 3600, "returned_h": returned / 3600,
        "P_eff_before": float(s.get("scan_efficiency", {}).get(
            "probability_first", s.get("scan_efficiency", {}).get("probability_before", s["probability"]))),
        "eff": _eff(s.get("scan_efficiency")), "moved_min": float(s.get("auto_start_moved_s", 0.0)) / 60,
    }


def _eff(e):
    """The efficiency rule in a few words (what it cost, or would have)."""
    if not e:
        return "off"
    kept = [t for t in e.get("reselected", []) if t["kept"]]
    if kept:
        p0 = e["probability_first"]
        return f"selected again, >= {kept[-1]['min_exposure_s']:.0f} s ({(kept[-1]['probability'] - p0) / p0:+.1%})"
    p0 = e["probability_before"]
    if not e.get("applied") and not e.get("tried"):
        return f"not needed (slews {e.get('slew_share', 0):.0%})" if "slew_share" in e else "off"
    if not e.get("applied"):
        return f"not applied (would cost {(p0 - e.get('probability_trial', p0)) / p0:.1%})" if p0 > 0 else "not applied"
    if not e.get("n_lengthened"):
        return "holds already"
    return (f"k={e['k']:.0f}, >= {e['min_exposure_s']:.0f} s: {e['n_lengthened']} longer, {e['n_dropped']} dropped "
            f"({(e['probability_after'] - p0) / p0:+.1%})")


COLUMNS = [("map", "{}"), ("start", "{}"), ("how", "{}"), ("pointings", "{}"), ("scans", "{}"),
           ("targets_h", "{:.2f}"), ("cal_h", "{:.2f}"), ("slew_h", "{:.2f}"), ("wait_h", "{:.2f}"),
           ("tail_h", "{:.2f}"), ("use", "{:.1%}"), ("region_up", "{:.0%}"), ("P", "{:.4f}"),
           ("P_of_up", "{:.0%}"), ("galaxies", "{}"), ("settle_s", "{:.1f}"), ("after_set_h", "{:.2f}"),
           ("bound", "{:.0%}"), ("block_h", "{:.2f}"), ("returned_h", "{:.2f}"), ("P_eff_before", "{:.4f}"),
           ("eff", "{}"), ("moved_min", "{:.0f}"), ("wall_s", "{:.0f}"), ("why", "{}")]


def line(r, sep=" | "):
    return sep.join(fmt.format(r[k]) for k, fmt in COLUMNS)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", nargs="*", type=int, default=None, help="event numbers (default: all)")
    ap.add_argument("--n", type=int, default=5000, help="galaxies per synthetic catalog")
    ap.add_argument("--telescope", default="vla")
    ap.add_argument("--band", default="S")
    ap.add_argument("--no-calibrators", action="store_true")
    ap.add_argument("--now", default="2026-12-15T11:30:00", help="the 'now' from which --start auto looks")
    ap.add_argument("--start", default="auto")
    ap.add_argument("--overhead", type=float, default=None,
                    help="seconds per pointing in the selection's objective (default: piso's; 0: the paper's P/T)")
    ap.add_argument("--md", help="also write the table as Markdown here")
    a = ap.parse_args(argv)
    maps = a.maps or sim_maps()
    head = " | ".join(k for k, _ in COLUMNS)
    print(head, flush=True)
    rows = []
    for m in maps:
        r = measure(m, n=a.n, telescope=a.telescope, band=a.band, calibrators=not a.no_calibrators, now=a.now,
                    start=a.start, overhead=a.overhead)
        rows.append(r)
        print(line(r), flush=True)
    if a.md:
        cal = "off" if a.no_calibrators else "on"
        text = [f"# Block use with --start {a.start} ({a.telescope} {a.band}, calibrators {cal}, {a.n} synthetic "
                f"galaxies, 7.5 h, now = {a.now} UTC)", "",
                "`PYTHONPATH=src python benchmarks/bench_block_use.py " + " ".join(argv or sys.argv[1:]) + "`", "",
                "use = (targets + calibrators and set-up) / block (block_h: the block as it ended; returned_h: given "
                "back to the observatory when the region set; eff: the efficiency rule, its k, minimum exposure "
                "and probability cost; P_eff_before: the probability before it; moved_min: the auto start moved "
                "past an opening wait); region_up = share of the region's probability "
                "up in the block; P_of_up = probability covered / probability up; settle_s = slew seconds per "
                "scan; after_set_h = block after its last pointing has set; bound = 1 - (slews + after_set) / "
                "block, the most the block could be on source or calibrators with these pointings.", "",
                "| " + " | ".join(k for k, _ in COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
        text += ["| " + line(r) + " |" for r in rows]
        Path(a.md).parent.mkdir(parents=True, exist_ok=True)
        Path(a.md).write_text("\n".join(text) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
