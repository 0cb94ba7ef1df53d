"""The paper's figures from a campaign table (PNG): Figs. 3, 4, 6 and 7 analogs."""

from pathlib import Path

import numpy as np

__all__ = [
    "fig_comparison",
    "fig_incompleteness",
    "fig_population",
    "fig_single_event",
    "make_figures",
    "pick_event",
]

BLUE, RED = "tab:blue", "tab:red"



def _save(fig, path, dpi):
    """Save a figure atomically (a killed run never leaves half a PNG)."""
    import io

    from ..fileio import write_files

    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, format=str(path).rsplit(".", 1)[-1])
    write_files({path: buf.getvalue()}, force=True)

def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _observable(t):
    return t[t["planned"]] if "planned" in t.colnames else t


def fig_population(t, path):
    """Fig. 3 analog: distributions of 90 % area, mean distance and 90 % volume."""
    plt = _plt()
    fig, ax = plt.subplots(1, 3, figsize=(10, 3), constrained_layout=True)
    area, dist, vol = (np.asarray(t[k], float) for k in ("area_deg2", "distance_mean_mpc", "volume_mpc3"))
    ax[0].hist(area, bins=np.logspace(np.log10(max(area.min(), 0.1)), np.log10(area.max()) + 1e-9, 20))
    ax[0].set_xscale("log")
    ax[0].set_xlabel("90% area (deg²)")
    ax[1].hist(dist, bins=20)
    ax[1].set_xlabel("posterior mean distance (Mpc)")
    ax[2].hist(vol, bins=np.logspace(np.log10(vol.min()), np.log10(vol.max()) + 1e-9, 20))
    ax[2].set_xscale("log")
    ax[2].set_xlabel("90% volume (Mpc³)")
    ax[0].set_ylabel("events")
    fig.suptitle(f"{len(t)} simulated BNS localizations (HLV design, BAYESTAR)", fontsize=10)
    _save(fig, path, dpi=90)
    plt.close(fig)
    return path


def pick_event(t, area=112.0, distance=106.0):
    """The observable event closest (in log area and distance) to the paper's 112 deg², 106 Mpc."""
    t = _observable(t)
    d = (np.log(np.asarray(t["area_deg2"], float) / area) ** 2
         + ((np.asarray(t["distance_mean_mpc"], float) - distance) / distance) ** 2)
    return str(t["event"][int(np.argmin(d))])


def fig_single_event(doc, path):
    """Fig. 4 analog: cumulative probability vs galaxies, and cumulative slew vs pointings."""
    plt = _plt()
    r, c = doc["row"], doc["curves"]
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6), constrained_layout=True)
    for m, col, lab in (("piso", BLUE, "PISO"), ("ranked", RED, "galaxy-ranked (slowest-galaxy time)"),
                        ("rankc", "tab:orange", "galaxy-ranked (central-galaxy time)")):
        if m not in c:
            continue
        cv = c[m]
        ax[0].plot(np.r_[0, cv["n_galaxies"]], np.r_[0, cv["probability"]], color=col, label=lab,
                   drawstyle="steps-post")
        ax[1].plot(np.arange(1, len(cv["slew_deg"]) + 1), cv["slew_deg"], color=col, label=lab,
                   marker="." if len(cv["slew_deg"]) < 30 else None, lw=1.5 if m == "ranked" else 1.2)
    ax[0].set_xlabel("galaxies observed")
    ax[0].set_ylabel("cumulative probability")
    ax[1].set_xlabel("pointings")
    ax[1].set_ylabel("cumulative slew (deg)")
    ax[0].legend(loc="lower right", fontsize=7)
    fig.suptitle(f"event {r['event']}: {r['area_deg2']:.0f} deg², {r['distance_mean_mpc']:.0f} ± "
                 f"{r['distance_std_mpc']:.0f} Mpc, {r['n_galaxies_region']} galaxies in the 90% volume",
                 fontsize=10)
    _save(fig, path, dpi=90)
    plt.close(fig)
    return path


def fig_comparison(t, path, baseline="ranked"):
    """Fig. 6 analog: galaxies, probability gain and slew vs distance and 90 % area."""
    plt = _plt()
    t = _observable(t)
    fig, ax = plt.subplots(3, 2, figsize=(10, 10), constrained_layout=True)
    x = {0: np.asarray(t["distance_mean_mpc"], float), 1: np.asarray(t["area_deg2"], float)}
    gain = 100 * np.asarray(t["piso_probability"] - t[f"{baseline}_probability"], float)
    pr = np.asarray(t[f"{baseline}_probability"], float)
    lab = {"ranked": "galaxy-ranked", "rankc": "galaxy-ranked (central time)"}[baseline]
    sc = None
    for j in (0, 1):
        ax[0, j].scatter(x[j], t["piso_n_galaxies"], s=12, color=BLUE, label="PISO")
        ax[0, j].scatter(x[j], t[f"{baseline}_n_galaxies"], s=12, color=RED, label=lab, marker="^")
        ax[0, j].set_ylabel("galaxies covered")
        ax[0, j].set_yscale("log")
        sc = ax[1, j].scatter(x[j], gain, c=pr, s=14, cmap="viridis", vmin=0, vmax=max(0.9, pr.max()))
        ax[1, j].axhline(0, color="k", lw=0.6)
        ax[1, j].set_ylabel("PISO − ranked probability (% points)")
        ax[2, j].scatter(x[j], t["piso_slew_deg"], s=12, color=BLUE, label="PISO (NNLS)")
        ax[2, j].scatter(x[j], t[f"{baseline}_slew_deg"], s=12, color=RED, marker="^", label=lab)
        ax[2, j].set_ylabel("total slew (deg)")
        ax[2, j].set_yscale("symlog", linthresh=1)
        for i in range(3):
            ax[i, j].set_xlabel("posterior mean distance (Mpc)" if j == 0 else "90% area (deg²)")
            if j == 1:
                ax[i, j].set_xscale("log")
    ax[0, 0].legend(fontsize=8)
    ax[2, 0].legend(fontsize=8)
    fig.colorbar(sc, ax=ax[1, :], label=f"probability covered by {lab}", shrink=0.9)
    fig.suptitle(f"PISO vs {lab}, {len(t)} observable events (Dec > −40°), 7.5 h", fontsize=11)
    _save(fig, path, dpi=80)
    plt.close(fig)
    return path


def fig_incompleteness(t, path, n_max=None):
    """Fig. 7 analog: galaxies vs probability, all galaxies (o) vs half removed for scheduling (^)."""
    plt = _plt()
    t = _observable(t)
    if "inc_probability" not in t.colnames:
        return None
    if n_max is not None:
        t = t[:n_max]
    fig, ax = plt.subplots(figsize=(6.5, 5), constrained_layout=True)
    area = np.asarray(t["area_deg2"], float)
    size = 15 + 120 * (area / area.max())
    d = np.asarray(t["distance_mean_mpc"], float)
    for i in range(len(t)):
        ax.plot([t["piso_n_galaxies"][i], t["inc_n_galaxies"][i]],
                [t["piso_probability"][i], t["inc_probability"][i]], ":", color="0.5", lw=0.8)
    sc = ax.scatter(t["piso_n_galaxies"], t["piso_probability"], s=size, c=d, cmap="plasma",
                    marker="o", label="scheduled with all galaxies")
    ax.scatter(t["inc_n_galaxies"], t["inc_probability"], s=size, c=d, cmap="plasma", marker="^",
               edgecolor="k", lw=0.4, label="scheduled without the lower-mass half (scored with all)")
    ax.set_xscale("log")
    ax.set_xlabel("galaxies covered")
    ax.set_ylabel("probability covered")
    ax.legend(fontsize=8, loc="lower right")
    fig.colorbar(sc, ax=ax, label="posterior mean distance (Mpc)")
    ax.set_title(f"Catalog incompleteness, {len(t)} events (size ∝ 90% area)", fontsize=10)
    _save(fig, path, dpi=90)
    plt.close(fig)
    return path


def make_figures(outdir, t, figdir=None):
    """All figures of a campaign into ``figdir`` (default ``OUT/figures``); returns the paths."""
    import json

    from .campaign import event_path

    figdir = Path(figdir or Path(outdir) / "figures")
    figdir.mkdir(parents=True, exist_ok=True)
    paths = [fig_population(t, figdir / "fig3_population.png")]
    obs = _observable(t)
    if len(obs):
        paths.append(fig_comparison(t, figdir / "fig6_comparison.png"))
        if "rankc_probability" in obs.colnames:
            paths.append(fig_comparison(t, figdir / "fig6_comparison_rankc.png", baseline="rankc"))
        name = pick_event(t)
        doc = json.loads(event_path(outdir, name).read_text())
        paths.append(fig_single_event(doc, figdir / "fig4_single_event.png"))
        p = fig_incompleteness(t, figdir / "fig7_incompleteness.png")
        if p:
            paths.append(p)
    return [str(p) for p in paths]
