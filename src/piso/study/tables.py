"""The paper's Table 2 analog: PISO vs galaxy-ranked by distance bin."""

import numpy as np
from astropy.table import Table

__all__ = ["DISTANCE_BINS", "summary_numbers", "table2", "table2_markdown"]

#: Bin centres (Mpc) of the paper's Table 2 rows; each bin is +-20 Mpc around its
#: centre of the posterior mean distance (the last one open to 240 Mpc).
DISTANCE_BINS = (40, 80, 120, 160, 200)


def _planned(t):
    return t[t["planned"]] if "planned" in t.colnames else t


def table2(t, centres=DISTANCE_BINS, half_width=20.0, baseline="ranked"):
    """One row per distance bin: event count, medians of area, distance, sigma, and per
    method the median probability covered (%), galaxies and slew (deg).

    Medians over the events of the bin (the paper lists one representative event per row).
    """
    t = _planned(t)
    rows = []
    for c in centres:
        hi = c + half_width if c != centres[-1] else c + 2 * half_width
        sel = (t["distance_mean_mpc"] >= c - half_width) & (t["distance_mean_mpc"] < hi)
        s = t[sel]
        n = len(s)
        med = (lambda k, s=s, n=n: float(np.median(s[k])) if n else np.nan)
        row = {"distance_bin_mpc": c, "n_events": n, "area_deg2": med("area_deg2"),
               "distance_mean_mpc": med("distance_mean_mpc"), "distance_std_mpc": med("distance_std_mpc")}
        for m, name in (("piso", "piso"), (baseline, "ranked")):
            row[f"{name}_probability_pct"] = 100 * med(f"{m}_probability")
            row[f"{name}_n_galaxies"] = med(f"{m}_n_galaxies")
            row[f"{name}_slew_deg"] = med(f"{m}_slew_deg")
        row["gain_pct"] = 100 * (float(np.median(s["piso_probability"] - s[f"{baseline}_probability"]))
                                 if n else np.nan)
        for m, name in (("piso", "piso"), (baseline, "ranked")):
            row[f"{name}_host_found_pct"] = 100 * float(np.mean(s[f"{m}_host_found"])) if n else np.nan
        rows.append(row)
    out = Table(rows=rows, names=list(rows[0]))
    out.meta["comment"] = ("Medians over the observable events whose posterior mean distance is "
                           f"within +-{half_width:g} Mpc of the bin (last bin to +{2 * half_width:g}); "
                           "probability = galaxy-weighted probability covered, 7.5 h on source, "
                           "slew outside the budget.")
    out.meta["baseline"] = baseline
    return out


def _fmt(v, nd=1):
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if not np.isfinite(v):
        return "–"
    return f"{v:.{nd}f}" if nd else f"{v:.0f}"


def table2_markdown(t2):
    head = ("| bin (Mpc) | events | 90% area (deg²) | mean dist (Mpc) | σ dist (Mpc) | "
            "PISO P (%) | PISO galaxies | PISO slew (°) | ranked P (%) | ranked galaxies | "
            "ranked slew (°) | gain (pts) | host found PISO / ranked (%) |")
    lines = [head, "|" + "---|" * 13]
    for r in t2:
        lines.append("| " + " | ".join([
            str(r["distance_bin_mpc"]), str(r["n_events"]), _fmt(r["area_deg2"], 0),
            _fmt(r["distance_mean_mpc"], 0), _fmt(r["distance_std_mpc"], 0),
            _fmt(r["piso_probability_pct"]), _fmt(r["piso_n_galaxies"], 0), _fmt(r["piso_slew_deg"], 0),
            _fmt(r["ranked_probability_pct"]), _fmt(r["ranked_n_galaxies"], 0),
            _fmt(r["ranked_slew_deg"], 0), _fmt(r["gain_pct"]),
            f"{_fmt(r['piso_host_found_pct'], 0)} / {_fmt(r['ranked_host_found_pct'], 0)}"]) + " |")
    return "\n".join(lines) + "\n"


def summary_numbers(t, baselines=("ranked", "rankc")):
    """The paper's headline comparisons over the planned events, for each baseline."""
    t = _planned(t)
    if len(t) == 0:
        return {"n_events": 0}
    out = {"n_events": len(t), "piso_host_found": int(np.sum(t["piso_host_found"])),
           "host_in_region": int(np.sum(t["host_in_region"]))}
    ps = np.asarray(t["piso_slew_deg"], float)
    for b in baselines:
        if f"{b}_probability" not in t.colnames:
            continue
        gain = np.asarray(t["piso_probability"] - t[f"{b}_probability"], float)
        dgal = np.asarray(t["piso_n_galaxies"] - t[f"{b}_n_galaxies"], float)
        rs = np.asarray(t[f"{b}_slew_deg"], float)
        ok = ps > 0
        out.update({
            f"{b}_piso_ge": int(np.sum(gain >= -1e-12)), f"{b}_piso_lt": int(np.sum(gain < -1e-12)),
            f"{b}_gain_pts_min": 100 * float(gain.min()), f"{b}_gain_pts_median": 100 * float(np.median(gain)),
            f"{b}_gain_pts_max": 100 * float(gain.max()), f"{b}_gain_pts_mean": 100 * float(gain.mean()),
            f"{b}_extra_galaxies_min": float(dgal.min()), f"{b}_extra_galaxies_mean": float(dgal.mean()),
            f"{b}_extra_galaxies_max": float(dgal.max()),
            f"{b}_slew_ratio_median": float(np.median(rs[ok] / ps[ok])) if ok.any() else np.nan,
            f"{b}_slew_saving_mean_deg": float(np.mean(rs - ps)),
            f"{b}_host_found": int(np.sum(t[f"{b}_host_found"])),
        })
    if "inc_probability" in t.colnames:
        loss = np.asarray(t["piso_probability"] - t["inc_probability"], float)
        out.update(inc_loss_pts_min=100 * float(loss.min()), inc_loss_pts_median=100 * float(np.median(loss)),
                   inc_loss_pts_max=100 * float(loss.max()),
                   inc_loss_pts_mean=100 * float(loss.mean()),
                   inc_removed_mean=float(np.mean(t["inc_removed"])))
        if "flank_probability" in t.colnames:
            fl = np.asarray(t["flank_probability"] - t["inc_probability"], float)
            out.update(flank_gain_pts_median=100 * float(np.median(fl)),
                       flank_gain_pts_min=100 * float(fl.min()), flank_gain_pts_max=100 * float(fl.max()))
    return out
