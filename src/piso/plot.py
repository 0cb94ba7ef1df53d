"""Figures of a plan: the sky view (paper Fig. 5) and the cumulative curves (Fig. 4).

:func:`plot_sky`
    The GW probability in grey, the 90 % credible contour in black, every beam
    as a circle of the cut radius at its true angular size, the slew path in
    observing order as red great-circle segments, the first pointing as a blue
    dot and the claimed galaxies as small dots. A second plan (e.g. the
    galaxy-ranked one) can be overlaid in another colour.
:func:`plot_cumulative`
    Cumulative probability against galaxies observed and cumulative slew
    against pointings, PISO in blue and galaxy-ranked in red.
:func:`save`
    PNG/PDF/SVG by suffix, atomically, refusing to overwrite without ``force``.

Figures are built with :class:`matplotlib.figure.Figure` directly, so nothing
here touches pyplot's global state or the user's interactive backend; saving
uses the Agg (or PDF/SVG) canvas whatever the backend.

Sky axes are ligo.skymap's ``'astro zoom'`` (gnomonic: great circles are
straight lines) or, for regions wider than :data:`ALLSKY_DEG`,
``'astro hours mollweide'`` with a zoomed inset on the pointings. Artists carry
``gid`` values so scripts and tests can find them: ``'beam'``
(:class:`~astropy.visualization.wcsaxes.SphericalCircle`, one per pointing),
``'slew-path'`` (a :class:`~matplotlib.collections.LineCollection` with one
great-circle segment per slew), ``'first-pointing'``, ``'galaxies'``,
``'probability'``, ``'credible-90'``; the axes have the labels ``'sky'`` and
``'sky-inset'``.
"""

from __future__ import annotations

import io
import os
import warnings
from pathlib import Path

import numpy as np

from .errors import PisoError
from .fileio import write_files
from .slew import great_circle_deg

__all__ = ["ALLSKY_DEG", "plot_cumulative", "plot_sky", "save", "slew_steps_deg"]

#: A view needing a larger radius than this (deg from its centre) is drawn all-sky.
ALLSKY_DEG = 60.0
#: Credible level of the contour.
CONTOUR_LEVEL = 0.9
#: Largest pointing spread (deg) that still gets a zoomed inset in an all-sky view.
INSET_MAX_DEG = 20.0

METHOD_LABELS = {"piso": "PISO", "ranked": "galaxy-ranked"}
METHOD_COLORS = {"piso": "tab:blue", "ranked": "tab:red"}
_FALLBACK_COLORS = ("tab:green", "tab:purple", "tab:brown", "tab:orange", "tab:cyan")

# sky-view styles: the plan shown first follows the paper (red path, blue first
# pointing); an overlaid plan gets orange
_STYLES = (
    {"beam_edge": "tab:blue", "beam_face": (0.12, 0.47, 0.71, 0.18), "path": "red",
     "path_ls": "-", "first": "blue", "first_marker": "o", "galaxies": "darkviolet"},
    {"beam_edge": "darkorange", "beam_face": (1.0, 0.55, 0.0, 0.12), "path": "darkorange",
     "path_ls": "--", "first": "darkorange", "first_marker": "s", "galaxies": "darkgreen"},
)

_SAVE_FORMATS = {".png": "png", ".pdf": "pdf", ".svg": "svg"}


# --------------------------------------------------------------------- helpers


def _figure(figsize):
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, dpi=100)


def _skymap_axes_registered():
    """Import ligo.skymap.plot (registers the 'astro ...' projections)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import ligo.skymap.plot  # noqa: F401


def _uniq2ang(uniq):
    """(theta, phi) in radians of multi-order cells (ligo.skymap.moc, import warnings hushed)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from ligo.skymap.moc import uniq2ang
    theta, phi = uniq2ang(uniq)
    return (np.asarray(getattr(theta, "rad", theta), dtype=float),
            np.asarray(getattr(phi, "rad", phi), dtype=float))


def _find_greedy_credible_levels(p, ranking):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from ligo.skymap.postprocess import find_greedy_credible_levels
    return find_greedy_credible_levels(p, ranking=ranking)


def method_label(plan):
    """Display name of a plan's method: 'PISO', 'galaxy-ranked', or as written."""
    method = plan.summary.get("method") if plan.summary else None
    return METHOD_LABELS.get(str(method).lower(), str(method)) if method else "plan"


def _method_color(plan, i):
    method = str(plan.summary.get("method", "")).lower()
    return METHOD_COLORS.get(method, _FALLBACK_COLORS[i % len(_FALLBACK_COLORS)])


def _finite_float(value):
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return value if np.isfinite(value) else None


def slew_steps_deg(plan):
    """Slew into each pointing (deg), in observing order.

    ``extra['slew_deg']`` where the scheduler set it; otherwise the great-circle
    distance from the previous pointing (0 for the first).

    Returns
    -------
    numpy.ndarray, shape ``(n,)``
    """
    pts = plan.pointings
    out = np.zeros(len(pts))
    for i, p in enumerate(pts):
        given = _finite_float(p.extra.get("slew_deg")) if p.extra else None
        if given is not None:
            out[i] = given
        elif i > 0:
            q = pts[i - 1]
            out[i] = great_circle_deg(q.ra_deg, q.dec_deg, p.ra_deg, p.dec_deg)
    return out


def _cumulative_probability(plan):
    """(galaxies observed, cumulative probability), starting at (0, 0).

    Galaxies in observing order (pointing by pointing, as stored within one);
    each pointing's galaxies are scaled to add up to its ``probability`` so the
    curve ends at the plan's total. A pointing with probability but no galaxy
    list adds a vertical step.
    """
    x, y = [0.0], [0.0]
    n, total = 0, 0.0
    for p in plan.pointings:
        gp = np.asarray(p.galaxies.get("probability", []), dtype=float) if p.galaxies else np.array([])
        gp = np.nan_to_num(gp)
        s = float(gp.sum())
        if gp.size and s > 0:
            steps = total + np.cumsum(gp) * (float(p.probability) / s)
            x.extend(n + np.arange(1, gp.size + 1, dtype=float))
            y.extend(steps)
            n += gp.size
        else:
            n += gp.size
            x.append(float(n))
            y.append(total + float(p.probability))
        total += float(p.probability)
        y[-1] = total  # no round-off drift from the galaxy sums
    return np.asarray(x), np.asarray(y)


def _event_name(plan, loc):
    summary = plan.summary or {}
    for key in ("event", "superevent", "objid"):
        if summary.get(key):
            return str(summary[key])
    sky = summary.get("skymap")
    if not (isinstance(sky, str) and sky) and loc is not None and loc.path != "<in memory>":
        sky = loc.path
    stem = None
    if isinstance(sky, str) and sky:
        stem = Path(sky).name
        for suffix in (".gz", ".fits", ".fit", ".multiorder", ",0", ",1", ",2", ",3"):
            stem = stem.removesuffix(suffix)
        low = stem.lower()
        for tag in ("_skymap", "skymap", "_bayestar", "bayestar", "_lalinference", "lalinference"):
            i = low.find(tag)
            if i > 0:
                stem, low = stem[:i].rstrip("_-."), low[:i].rstrip("_-.")
    objid = str(loc.meta["objid"]) if loc is not None and loc.meta.get("objid") else None
    if objid and stem and not stem.startswith(objid):
        return f"{stem} ({objid})"
    return objid or stem or "GW event"


def _instrument(plan):
    s = plan.summary or {}
    parts = [str(s["telescope"])] if s.get("telescope") else []
    band = str(s.get("band") or "")
    if band:
        parts.append(band if "band" in band.lower() or "hz" in band.lower() else f"{band} band")
    return " ".join(parts)


def _summary_radius(plan):
    """The beam cut radius a plan records (top level, or in its settings as piso plan writes it)."""
    s = plan.summary or {}
    return _finite_float(s.get("beam_cut_radius_arcmin", (s.get("settings") or {}).get("beam_cut_radius_arcmin")))


def _beam_radius_arcmin(plan, radius_arcmin, what="plan"):
    if radius_arcmin is not None:
        r = _finite_float(radius_arcmin)
    else:
        r = _summary_radius(plan)
    if r is None or r <= 0:
        if not plan.pointings:
            return None
        raise PisoError(
            f"the {what} has no beam_cut_radius_arcmin in its summary; pass radius_arcmin"
        )
    return r


def _load_localization(plan, localization):
    if localization is not None:
        if isinstance(localization, (str, os.PathLike)):
            from .localization import Localization

            return Localization.read(localization)
        return localization
    sky = (plan.summary or {}).get("skymap")
    if isinstance(sky, str) and sky and Path(sky).is_file():
        from .localization import Localization

        return Localization.read(sky)
    return None


# ---------------------------------------------------------------- sky geometry


def _unit(ra_deg, dec_deg):
    ra, dec = np.radians(ra_deg), np.radians(dec_deg)
    return np.stack([np.cos(dec) * np.cos(ra), np.cos(dec) * np.sin(ra), np.sin(dec)], axis=-1)


def _radec(v):
    v = np.asarray(v, dtype=float)
    v = v / np.linalg.norm(v, axis=-1, keepdims=True)
    return np.degrees(np.arctan2(v[..., 1], v[..., 0])) % 360.0, np.degrees(np.arcsin(np.clip(v[..., 2], -1, 1)))


def _centroid(ra, dec, weights=None):
    v = _unit(ra, dec)
    m = np.average(v, axis=0, weights=weights)
    if np.linalg.norm(m) < 1e-9:  # antipodal spread: any point will do
        m = v[0]
    return _radec(m)


def _gnomonic(ra0, dec0, ra, dec):
    """Tangent-plane coordinates (deg, the 'astro zoom' CDELT scale) about (ra0, dec0).

    xi grows to the east, eta to the north. Points 90 deg or more away get inf.
    """
    a0, d0 = np.radians(ra0), np.radians(dec0)
    a, d = np.radians(ra), np.radians(dec)
    cosc = np.sin(d0) * np.sin(d) + np.cos(d0) * np.cos(d) * np.cos(a - a0)
    with np.errstate(divide="ignore", invalid="ignore"):
        xi = np.cos(d) * np.sin(a - a0) / cosc
        eta = (np.cos(d0) * np.sin(d) - np.sin(d0) * np.cos(d) * np.cos(a - a0)) / cosc
    bad = cosc <= 1e-6
    xi = np.where(bad, np.inf, np.degrees(xi))
    eta = np.where(bad, np.inf, np.degrees(eta))
    return xi, eta


def _gnomonic_inverse(ra0, dec0, xi_deg, eta_deg):
    a0, d0 = np.radians(ra0), np.radians(dec0)
    x, y = np.radians(xi_deg), np.radians(eta_deg)
    rho = np.hypot(x, y)
    if rho == 0:
        return float(ra0), float(dec0)
    c = np.arctan(rho)
    dec = np.arcsin(np.cos(c) * np.sin(d0) + y * np.sin(c) * np.cos(d0) / rho)
    ra = a0 + np.arctan2(x * np.sin(c), rho * np.cos(d0) * np.cos(c) - y * np.sin(d0) * np.sin(c))
    return float(np.degrees(ra) % 360.0), float(np.degrees(dec))


def _great_circle_points(ra1, dec1, ra2, dec2, step_deg=0.5):
    """Points along the great circle from 1 to 2 (both included)."""
    d = great_circle_deg(ra1, dec1, ra2, dec2)
    n = int(np.clip(np.ceil(d / step_deg), 1, 360))
    v1, v2 = _unit(ra1, dec1), _unit(ra2, dec2)
    if d < 1e-9 or abs(d - 180) < 1e-9:
        t = np.linspace(0, 1, n + 1)[:, None]
        return _radec(v1 * (1 - t) + v2 * t + (1e-12 if d < 1e-9 else 0))
    om = np.radians(d)
    t = np.linspace(0, 1, n + 1)[:, None]
    v = (np.sin((1 - t) * om) * v1 + np.sin(t * om) * v2) / np.sin(om)
    return _radec(v)


def _region_points(loc, level=CONTOUR_LEVEL):
    """Centres (ra, dec) of the credible-region cells and the largest cell radius (deg)."""
    mask = loc.credible_area_cells(level)
    theta, phi = _uniq2ang(loc.uniq[mask])
    ra = np.degrees(phi) % 360.0
    dec = 90.0 - np.degrees(theta)
    cell_deg = float(np.degrees(np.sqrt(np.max(loc.pixel_area_sr[mask]))))
    return ra, dec, cell_deg, loc.probability()[mask]


def _check_zoom(zoom):
    if isinstance(zoom, str):
        z = zoom.strip().lower()
        if z in ("auto", "zoom", "allsky", "all-sky", "mollweide"):
            return z
        raise PisoError(f"zoom must be 'auto', 'zoom', 'allsky' or a radius in deg, not {zoom!r}")
    r = _finite_float(zoom)
    if r is None or not 0 < r < 90:
        raise PisoError(f"zoom radius must be between 0 and 90 deg, not {zoom!r}")
    return r


def _view(plans, loc, beam_deg, zoom):
    """('zoom', ra, dec, radius_deg) or ('allsky', centre_ra)."""
    zoom = _check_zoom(zoom)
    pra = np.concatenate([[p.ra_deg for p in pl.pointings] for pl in plans] + [[]]).astype(float)
    pdec = np.concatenate([[p.dec_deg for p in pl.pointings] for pl in plans] + [[]]).astype(float)
    if loc is not None:
        rra, rdec, cell_deg, rprob = _region_points(loc)
    else:
        rra = rdec = rprob = np.array([])
        cell_deg = 0.0
    ra = np.concatenate([pra, rra])
    dec = np.concatenate([pdec, rdec])
    if isinstance(zoom, str) and zoom.lower() in ("allsky", "mollweide", "all-sky") or ra.size == 0:
        return ("allsky", _allsky_centre(loc, pra))
    if pra.size:
        ra0, dec0 = _centroid(pra, pdec)
    else:
        ra0, dec0 = _centroid(rra, rdec, rprob)
    margin = max(beam_deg, cell_deg) * 1.5
    auto = isinstance(zoom, str) and zoom.lower() == "auto"
    d = great_circle_deg(ra0, dec0, ra, dec)
    if auto and d.max() + margin >= ALLSKY_DEG:
        return ("allsky", _allsky_centre(loc, pra))
    # recentre on the middle of the bounding box in the tangent plane
    near = d < 85
    xi, eta = _gnomonic(ra0, dec0, ra[near], dec[near])
    ra0, dec0 = _gnomonic_inverse(ra0, dec0, 0.5 * (xi.max() + xi.min()), 0.5 * (eta.max() + eta.min()))
    d = great_circle_deg(ra0, dec0, ra, dec)
    if auto and d.max() + margin >= ALLSKY_DEG:
        return ("allsky", _allsky_centre(loc, pra))
    near = d < 85
    xi, eta = _gnomonic(ra0, dec0, ra[near], dec[near])
    radius = float(max(np.abs(xi).max(), np.abs(eta).max())) * 1.06 + margin
    if not isinstance(zoom, str):
        radius = float(zoom)
    else:
        radius = min(radius, ALLSKY_DEG)
    radius = max(radius, 4 * beam_deg, 0.2)
    return ("zoom", ra0, dec0, radius)


def _allsky_centre(loc, pra):
    """Centre RA of a Mollweide view: opposite the RA band with least probability."""
    if loc is None:
        return float(_centroid(pra, np.zeros_like(pra))[0]) if pra.size else 180.0
    _, phi = _uniq2ang(loc.uniq)
    ra = np.degrees(phi) % 360.0
    hist, edges = np.histogram(ra, bins=72, range=(0, 360), weights=loc.probability())
    smooth = hist + np.roll(hist, 1) + np.roll(hist, -1)
    cut = 0.5 * (edges[np.argmin(smooth)] + edges[np.argmin(smooth) + 1])
    return float(np.round(((cut + 180.0) % 360.0) / 15.0) * 15.0) % 360.0


def _sky_axes(fig, rect, view, label):
    _skymap_axes_registered()
    if view[0] == "zoom":
        _, ra0, dec0, radius = view
        ax = fig.add_axes(rect, projection="astro zoom", center=f"{ra0}d {dec0}d",
                          radius=f"{radius} deg", label=label)
    else:
        ax = fig.add_axes(rect, projection="astro hours mollweide", center=f"{view[1]}d 0d",
                          label=label)
    _label_axes(ax, view[0] == "zoom")
    return ax


def _label_axes(ax, zoom):
    ra, dec = ax.coords[0], ax.coords[1]
    dec.set_axislabel("Declination (J2000)")
    if not zoom:  # ticks run along the equator: put the RA label under the map
        ra.set_axislabel("")
        ax.text(0.5, -0.03, "Right ascension (J2000)", transform=ax.transAxes, ha="center",
                va="top", fontsize=10, gid="ra-label")
    else:
        ra.set_axislabel("Right ascension (J2000)")
        ra.set_major_formatter("hh:mm")
        dec.set_major_formatter("dd:mm")
        ra.set_ticks_position("b")
        ra.set_ticklabel_position("b")
        dec.set_ticks_position("l")
        dec.set_ticklabel_position("l")
        ra.set_ticklabel(exclude_overlapping=True)
        dec.set_ticklabel(exclude_overlapping=True)
    ax.grid(color="0.6", alpha=0.5, linewidth=0.5)


# ------------------------------------------------------------------ sky layers


def _grey_cmap():
    """White to mid-dark grey, so beams and the path stay visible on the peak."""
    from matplotlib.colors import LinearSegmentedColormap

    return LinearSegmentedColormap.from_list("piso_greys", ["white", "0.35"])


def _draw_map(ax, loc):
    """Grey probability density and the black 90 % contour; returns the contour set."""
    h = ax.header
    nx, ny = int(h["NAXIS1"]), int(h["NAXIS2"])
    x, y = np.meshgrid(np.arange(nx, dtype=float), np.arange(ny, dtype=float))
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ra, dec = ax.wcs.pixel_to_world_values(x, y)
    cell = loc.cell_index(ra, dec)
    inside = cell >= 0
    j = np.maximum(cell, 0)
    density = np.where(inside, loc.probdensity[j], np.nan)
    # rank as Localization.credible_area_cells does (density; ties in stored order)
    position = np.empty(loc.uniq.size)
    position[np.argsort(-loc.probdensity, kind="stable")] = np.arange(loc.uniq.size)
    cls = _find_greedy_credible_levels(loc.probability(), ranking=-position)
    credible = np.where(inside, cls[j], np.nan)

    shown = density[np.isfinite(density)]
    vmax = float(np.max(shown)) if shown.size else 1.0
    ax.imshow(np.ma.masked_invalid(density), cmap=_grey_cmap(), vmin=0, vmax=vmax, origin="lower",
              interpolation="nearest", zorder=0, gid="probability")
    cs = None
    lev = np.ma.masked_invalid(credible)
    if lev.count() and lev.min() < CONTOUR_LEVEL < lev.max():
        cs = ax.contour(lev, levels=[CONTOUR_LEVEL], colors="black", linewidths=1.3, zorder=2)
        cs.set_gid("credible-90")
    return cs


def _draw_plan(ax, plan, radius_arcmin, style, show_galaxies, numbers=False):
    """Beams, slew path, first pointing and galaxies of one plan."""
    import astropy.units as u
    from astropy.visualization.wcsaxes import SphericalCircle
    from matplotlib.collections import LineCollection

    world = ax.get_transform("world")
    pts = plan.pointings
    if not pts:
        return
    ra = np.array([p.ra_deg for p in pts], dtype=float)
    dec = np.array([p.dec_deg for p in pts], dtype=float)
    if show_galaxies:
        gra = np.concatenate([np.asarray(p.galaxies.get("ra_deg", []), float) for p in pts])
        gdec = np.concatenate([np.asarray(p.galaxies.get("dec_deg", []), float) for p in pts])
        if gra.size:
            ax.scatter(gra, gdec, s=2.5, c=style["galaxies"], marker=".", linewidths=0,
                       transform=world, zorder=3, gid="galaxies")
    for p in pts:
        ax.add_patch(SphericalCircle((p.ra_deg * u.deg, p.dec_deg * u.deg), radius_arcmin * u.arcmin,
                                     resolution=72, transform=world, facecolor=style["beam_face"],
                                     edgecolor=style["beam_edge"], linewidth=0.7, zorder=4, gid="beam"))
    if len(pts) > 1:
        nx = float(ax.header["NAXIS1"])
        segs = []
        for i in range(len(pts) - 1):
            sra, sdec = _great_circle_points(ra[i], dec[i], ra[i + 1], dec[i + 1])
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore")
                px, py = ax.wcs.world_to_pixel_values(sra, sdec)
            xy = np.column_stack([px, py])
            # break where the segment wraps round the edge of an all-sky map
            jump = np.hypot(np.diff(px), np.diff(py)) > 0.25 * nx
            if np.any(jump):
                xy = np.insert(xy, np.flatnonzero(jump) + 1, np.nan, axis=0)
            segs.append(xy)
        ax.add_collection(LineCollection(segs, colors=style["path"], linestyles=style["path_ls"],
                                         linewidths=1.1, zorder=5, gid="slew-path"),
                          autolim=False)
    ax.plot(ra[:1], dec[:1], linestyle="none", marker=style["first_marker"], markersize=7,
            markerfacecolor=style["first"], markeredgecolor="white", markeredgewidth=0.8,
            transform=world, zorder=6, gid="first-pointing")
    if numbers:  # observing order: every pointing if few, else every 5th and the last
        n = len(pts)
        step = 1 if n <= 15 else 5 if n <= 100 else 10 * int(np.ceil(n / 200))
        for k in sorted(set(range(0, n, step)) | {n - 1}):
            ax.text(ra[k], dec[k], f" {k + 1}", transform=world, fontsize=6.5, color="darkred",
                    ha="left", va="bottom", zorder=7, clip_on=True, gid="pointing-number")


def _legend_handles(plans, radii, loc, styles):
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = []
    if loc is not None:
        area = float(loc.area(CONTOUR_LEVEL).value)
        handles.append(Line2D([], [], color="black", lw=1.3,
                              label=f"{CONTOUR_LEVEL:.0%} credible region ({area:,.0f} deg²)"))
    for plan, r, st in zip(plans, radii, styles):
        name = method_label(plan)
        n = len(plan.pointings)
        slew = float(slew_steps_deg(plan).sum())
        handles.append(Line2D([], [], color=st["path"], ls=st["path_ls"], lw=1.1,
                              label=f"{name}: {n} pointings, slew {slew:,.1f}°, P = {plan.probability:.3f}"))
        if n:
            handles.append(Patch(facecolor=st["beam_face"], edgecolor=st["beam_edge"], lw=0.7,
                                 label=f"{name} beams ({r:g}′ cut radius)"))
            handles.append(Line2D([], [], ls="none", marker=st["first_marker"], markersize=7,
                                  markerfacecolor=st["first"], markeredgecolor="white",
                                  label=f"{name} first pointing"))
            if plan.n_galaxies:
                handles.append(Line2D([], [], ls="none", marker=".", color=st["galaxies"],
                                      label=f"{name} galaxies ({plan.n_galaxies})"))
    return handles


# ------------------------------------------------------------------- plot_sky


def plot_sky(plan, localization=None, *, other=None, ax=None, radius_arcmin=None, zoom="auto",
             show_galaxies=True):
    """Sky view of a plan, like paper Fig. 5.

    Parameters
    ----------
    plan : `~piso.plan.Plan`
        Pointings in observing order.
    localization : `~piso.localization.Localization` or path, optional
        The sky map; default the file named by ``plan.summary['skymap']`` if it
        exists, else no map is drawn.
    other : `~piso.plan.Plan`, optional
        A second plan (e.g. galaxy-ranked) overlaid in orange.
    ax : ligo.skymap astro axes, optional
        Draw into these ('astro zoom', 'astro hours mollweide', ...) instead of a
        new figure; ``zoom`` is then ignored.
    radius_arcmin : float, optional
        Beam radius to draw; default ``summary['beam_cut_radius_arcmin']``.
    zoom : 'auto', 'zoom', 'allsky' or float
        'auto' zooms ('astro zoom') on the pointings and the 90 % region unless
        that needs a radius of :data:`ALLSKY_DEG` or more, then draws the whole
        sky (Mollweide) with an inset on the pointings; 'zoom' always zooms
        (radius capped at :data:`ALLSKY_DEG`); a number is the zoom radius in deg.
    show_galaxies : bool
        Draw the claimed galaxies as small dots.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    PisoError
        If there are pointings but no beam radius (summary or argument).
    """
    plans = [plan] + ([other] if other is not None else [])
    radii = [_beam_radius_arcmin(plan, radius_arcmin)]
    if other is not None:
        r_other = _summary_radius(other)
        radii.append(r_other if r_other else _beam_radius_arcmin(other, radius_arcmin, "other plan"))
    zoom = _check_zoom(zoom)
    if ax is not None and not (hasattr(ax, "get_transform") and hasattr(ax, "header")):
        raise PisoError("plot_sky needs ligo.skymap 'astro ...' axes (e.g. projection='astro zoom')")
    loc = _load_localization(plan, localization)
    beam_deg = max([r for r in radii if r] + [0.0]) / 60.0
    styles = _STYLES[: len(plans)]

    handles = _legend_handles(plans, radii, loc, styles)
    ncols = 2 if len(handles) > 4 else 1
    rows = -(-len(handles) // ncols)
    inset = None
    inset_right = False
    if ax is None:
        view = _view(plans, loc, beam_deg, zoom)
        if view[0] == "zoom":
            side, top, below, left, width = 5.9, 0.8, 0.7, 1.15, 7.6
            legend_h = 0.2 + 0.19 * rows
            height = top + side + below + legend_h
            fig = _figure((width, height))
            ax = _sky_axes(fig, [left / width, (below + legend_h) / height, side / width, side / height],
                           view, "sky")
        else:
            iview = None
            if any(pl.pointings for pl in plans):
                iview = _view(plans, None, beam_deg, "zoom")
                if not (iview[0] == "zoom" and iview[3] <= INSET_MAX_DEG):
                    iview = None
            width, map_h, top = 11.0, 0.46 * 11.0 * 0.9, 0.8
            if iview is not None:  # inset and legend side by side under the map
                below = 0.6 + 3.4 + 0.75
            else:
                below = 0.6 + 0.2 + 0.19 * rows
            height = top + map_h + below
            fig = _figure((width, height))
            ax = _sky_axes(fig, [0.05, below / height, 0.90, map_h / height], view, "sky")
            if iview is not None:
                with np.errstate(all="ignore"):
                    px, _ = ax.wcs.world_to_pixel_values(iview[1], iview[2])
                inset_right = bool(px > 0.5 * ax.header["NAXIS1"])
                rect = [0.60 if inset_right else 0.09, 0.75 / height, 3.4 / width, 3.4 / height]
                inset = _sky_axes(fig, rect, iview, "sky-inset")
        legend_in_axes = False
    else:
        fig = ax.figure
        view = ("zoom",) if "zoom" in str(getattr(ax, "name", "")) else ("allsky",)
        legend_in_axes = True

    for a in [ax] + ([inset] if inset is not None else []):
        if loc is not None:
            _draw_map(a, loc)
        numbers = a is inset or view[0] == "zoom"
        for k in reversed(range(len(plans))):  # the main plan on top
            _draw_plan(a, plans[k], radii[k], styles[k], show_galaxies, numbers=numbers and k == 0)
        a.set_autoscale_on(False)
    if inset is not None:
        ax.mark_inset_axes(inset)
        for corner in ("upper left", "upper right"):
            ax.connect_inset_axes(inset, corner, alpha=0.5)
        inset.set_title("pointings (zoom)", fontsize=9)

    if not any(pl.pointings for pl in plans):
        ax.text(0.5, 0.5, "no pointings", transform=ax.transAxes, ha="center", va="center",
                fontsize=16, color="0.2", zorder=10,
                bbox={"facecolor": "white", "edgecolor": "0.5", "alpha": 0.85, "boxstyle": "round"})

    # title: event, method(s), telescope
    event = _event_name(plan, loc)
    methods = " vs ".join(method_label(pl) for pl in plans)
    inst = _instrument(plan)
    title = f"{event}: {methods}" + (f" — {inst}" if inst else "")
    sub = []
    if loc is not None:
        sub.append(f"{CONTOUR_LEVEL:.0%} area {float(loc.area(CONTOUR_LEVEL).value):,.0f} deg²")
    sub.append(f"{len(plan.pointings)} pointings, total slew {float(slew_steps_deg(plan).sum()):,.1f}°, "
               f"P = {plan.probability:.3f}")
    ax.set_title(title + "\n" + "; ".join(sub), fontsize=10, pad=10)

    if handles:
        if legend_in_axes:
            ax.legend(handles=handles, loc="upper right", fontsize=7, framealpha=0.85)
        elif inset is not None:
            box = inset.get_position()
            fig.legend(handles=handles, loc="center left",
                       bbox_to_anchor=(0.06 if inset_right else 0.52, 0.5 * (box.y0 + box.y1)),
                       fontsize=8, frameon=False)
        else:
            fig.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 0.005),
                       ncols=ncols, fontsize=8, frameon=False)
    return fig


# ------------------------------------------------------------ plot_cumulative


def plot_cumulative(plans, *, axes=None):
    """Cumulative probability vs galaxies observed, and cumulative slew vs pointings (paper Fig. 4).

    Parameters
    ----------
    plans : list of `~piso.plan.Plan`
        Each in observing order; PISO is drawn blue, galaxy-ranked red.
    axes : pair of matplotlib Axes, optional
        Draw into these instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure

    Notes
    -----
    The probability curve has one vertex per galaxy, pointing by pointing, and
    ends at ``plan.probability``. The slew curve has one vertex per pointing,
    ``cumsum`` of :func:`slew_steps_deg`, ending at the plan's total slew.
    """
    if isinstance(plans, (list, tuple)):
        plans = list(plans)
    else:
        plans = [plans]
    if axes is None:
        fig = _figure((11.0, 4.6))
        ax_p, ax_s = fig.subplots(1, 2)
        fig.subplots_adjust(left=0.07, right=0.98, bottom=0.13, top=0.86, wspace=0.22)
    else:
        ax_p, ax_s = axes
        fig = ax_p.figure
    styles = ["-", "--", ":", "-."]
    seen = {}
    for i, plan in enumerate(plans):
        name = method_label(plan)
        color = _method_color(plan, i)
        k = seen.get(name, 0)
        seen[name] = k + 1
        ls = styles[k % len(styles)]
        n = len(plan.pointings)
        if n == 0:
            continue
        x, y = _cumulative_probability(plan)
        ax_p.plot(x, y, color=color, ls=ls, lw=1.5, gid="cumulative-probability",
                  label=f"{name}: {plan.n_galaxies} galaxies, P = {plan.probability:.3f}")
        slew = np.cumsum(slew_steps_deg(plan))
        ax_s.plot(np.arange(1, n + 1), slew, color=color, ls=ls, lw=1.5,
                  marker="." if n <= 60 else None, ms=4, gid="cumulative-slew",
                  label=f"{name}: {n} pointings, {slew[-1]:,.1f}°")
    ax_p.set_xlabel("Number of galaxies observed")
    ax_p.set_ylabel("Cumulative probability")
    ax_s.set_xlabel("Number of pointings")
    ax_s.set_ylabel("Cumulative slew (deg)")
    for a in (ax_p, ax_s):
        a.grid(alpha=0.3)
        a.set_xlim(left=0)
        a.set_ylim(bottom=0)
        if a.get_lines():
            a.legend(loc="upper left", fontsize=8)
    if not any(pl.pointings for pl in plans):
        for a in (ax_p, ax_s):
            a.text(0.5, 0.5, "no pointings", transform=a.transAxes, ha="center", va="center",
                   fontsize=14, color="0.3")
    if plans and axes is None:
        first = plans[0]
        inst = _instrument(first)
        event = _event_name(first, None)
        fig.suptitle(f"{event}: " + " vs ".join(method_label(p) for p in plans)
                     + (f" — {inst}" if inst else ""), fontsize=11)
    return fig


# ----------------------------------------------------------------------- save


def save(fig, path, *, force=False, dpi=150):
    """Save a figure as PNG, PDF or SVG (by suffix), atomically.

    The figure is written to a temporary file in the same folder, then moved
    into place with :func:`os.replace`, so a crash never leaves half a file.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    PisoError
        If the file exists and ``force`` is false, the folder does not exist,
        or the suffix is not .png, .pdf or .svg.
    """
    path = Path(path)
    fmt = _SAVE_FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise PisoError(f"{path}: figures are saved as .png, .pdf or .svg")
    if path.exists() and not force:  # refuse before drawing
        raise PisoError(f"{path} exists; use --force to overwrite")
    buffer = io.BytesIO()
    fig.savefig(buffer, format=fmt, dpi=dpi, metadata=None)
    write_files({path: buffer.getvalue()}, force=force)
    return path
