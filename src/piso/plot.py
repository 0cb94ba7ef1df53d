"""Figures of a plan: sky view (paper Fig. 5), cumulative curves (Fig. 4), elevation timeline.

:func:`plot_sky`
    Zoomed ('astro zoom', gnomonic) on the *target* pointings: the GW
    probability per deg² in grey with a colour bar, labelled 50/90 % credible
    contours, every beam at its true angular size, the slew path in observing
    order with arrowheads and non-colliding scan numbers, the first target
    marked, calibrators as their own symbols (labelled arrows at the edge when
    outside the zoom), the claimed galaxies, and a whole-sky panel with the
    zoomed field outlined. Targets spread over more than :data:`ALLSKY_DEG`
    give a Mollweide view. A second plan (e.g. galaxy-ranked) can be overlaid.
:func:`plot_cumulative`
    Cumulative probability against elapsed block time and against target
    pointings, cumulative slew against scans; PISO blue, galaxy-ranked red.
:func:`plot_timeline`
    Elevation of every scan against UTC and LST, with slews, waits, set-ups,
    the elevation limit and the block edges; one panel per plan (epoch).
:func:`save`
    PNG/PDF/SVG by suffix, atomically, refusing to overwrite without ``force``.

Plans are read through :mod:`piso.planview` (scans, kinds, times), the one
place that knows the plan file's layout. Figures are built with
:class:`matplotlib.figure.Figure` directly, so nothing here touches pyplot's
global state. Artists carry ``gid`` values so scripts and tests can find them:
``'beam'``, ``'slew-path'``, ``'path-arrow'``, ``'scan-number'``,
``'first-target'``, ``'calibrator-<kind>'``, ``'calibrator-edge'``,
``'galaxies'``, ``'probability'``, ``'credible-50'``, ``'credible-90'``,
``'zoom-outline'``; axes are labelled ``'sky'``, ``'sky-overview'`` and
``'colorbar'``.
"""

from __future__ import annotations

import io
import os
import warnings
from pathlib import Path

import numpy as np

from .errors import PisoError
from . import planview
from .fileio import write_files
from .slew import great_circle_deg

__all__ = ["ALLSKY_DEG", "place_labels", "plot_cumulative", "plot_sky", "plot_timeline", "save",
           "slew_steps_deg", "view_radius_deg"]

#: A view needing a larger radius than this (deg from its centre) is drawn all-sky.
ALLSKY_DEG = 60.0
#: Credible levels outlined by default.
CONTOUR_LEVELS = (0.5, 0.9)
#: Square degrees per steradian.
DEG2_PER_SR = (180.0 / np.pi) ** 2
#: Radius (deg) of the group of targets an all-sky view zooms on in its inset.
CLUSTER_DEG = 20.0
#: Font size (pt) of scan numbers.
LABEL_FONTSIZE = 6.5
# calibrator symbols by kind: marker, face colour, size
_CAL_STYLE = {"flux": ("*", "gold", 13), "bandpass": ("*", "gold", 13), "phase": ("D", "limegreen", 6.5),
              "polarization": ("P", "violet", 8), "other": ("X", "lightgrey", 8)}

METHOD_LABELS = {"piso": "PISO", "ranked": "galaxy-ranked"}
METHOD_COLORS = {"piso": "tab:blue", "ranked": "tab:red"}
_FALLBACK_COLORS = ("tab:green", "tab:purple", "tab:brown", "tab:orange", "tab:cyan")

# sky-view styles: the plan shown first follows the paper (red path, blue first
# pointing); an overlaid plan gets orange
_STYLES = (
    {"beam_edge": "tab:blue", "beam_face": (0.12, 0.47, 0.71, 0.16), "path": "red",
     "path_ls": "-", "first": "blue", "first_marker": "o", "galaxies": "darkviolet"},
    {"beam_edge": "darkorange", "beam_face": (1.0, 0.55, 0.0, 0.10), "path": "darkorange",
     "path_ls": (0, (4, 2)), "first": "darkorange", "first_marker": "s", "galaxies": "darkgreen"},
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
    """Slew into each scan (deg on the sky), in observing order.

    The scan's ``slew_deg`` where the scheduler set it; otherwise the
    great-circle distance from the previous scan (0 for the first).

    Returns
    -------
    numpy.ndarray, shape ``(n_scans,)``
    """
    scans = planview.scans(plan)
    out = np.zeros(len(scans))
    for i, s in enumerate(scans):
        if np.isfinite(s.slew_deg):
            out[i] = s.slew_deg
        elif i > 0:
            q = scans[i - 1]
            out[i] = great_circle_deg(q.ra_deg, q.dec_deg, s.ra_deg, s.dec_deg)
    return out


def _event_name(plan, loc):
    import re

    summary = plan.summary or {}
    sky = summary.get("skymap")
    for key in ("event", "superevent", "objid"):
        if summary.get(key):
            name = str(summary[key])
            if re.fullmatch(r"G\d+", name) and isinstance(sky, str):  # a G-number: add the superevent
                base = re.sub(r"[_.-]?(bayestar|lalinference|skymap|bilby|pe_|multiorder).*$", "",
                              Path(sky).name, flags=re.I)
                m = re.fullmatch(r"((?:M?S|GW)\d{6}[a-z]{0,3})(?:[_.,-].*)?", base)
                if m:
                    return f"{m.group(1)} ({name})"
            return name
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


TELESCOPE_NAMES = {"vla": "VLA", "meerkat": "MeerKAT", "atca": "ATCA", "ugmrt": "uGMRT", "gmrt": "GMRT"}


def telescope_name(name):
    """Display name of a telescope ('vla' -> 'VLA'); other names as given."""
    return TELESCOPE_NAMES.get(str(name).lower(), str(name))


def _instrument(plan):
    s = plan.summary or {}
    parts = [telescope_name(s["telescope"])] if s.get("telescope") else []
    band = str(s.get("band") or "")
    if band:
        parts.append(band if "band" in band.lower() or "hz" in band.lower() else f"{band} band")
    return " ".join(parts)


def _summary_radius(plan):
    """The beam cut radius a plan records (top level, or in its settings as piso plan writes it)."""
    s = plan.summary or {}
    return _finite_float(s.get("beam_cut_radius_arcmin", (s.get("settings") or {}).get("beam_cut_radius_arcmin")))


def _beam_radius_arcmin(plan, radius_arcmin, what="plan"):
    if hasattr(radius_arcmin, "to_value"):
        radius_arcmin = radius_arcmin.to_value("arcmin")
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


def _region_points(loc, level=0.9):
    """Centres (ra, dec) of the credible-region cells and the largest cell radius (deg)."""
    mask = loc.credible_area_cells(level)
    theta, phi = _uniq2ang(loc.uniq[mask])
    ra = np.degrees(phi) % 360.0
    dec = 90.0 - np.degrees(theta)
    cell_deg = float(np.degrees(np.sqrt(np.max(loc.pixel_area_sr[mask]))))
    return ra, dec, cell_deg, loc.probability()[mask]


def _check_zoom(zoom):
    if hasattr(zoom, "to_value"):  # an astropy angle
        try:
            zoom = float(zoom.to_value("deg"))
        except Exception:
            raise PisoError(f"zoom radius must be an angle, not {zoom!r}") from None
    if isinstance(zoom, str):
        z = zoom.strip().lower()
        if z in ("auto", "zoom", "allsky", "all-sky", "mollweide"):
            return z
        raise PisoError(f"zoom must be 'auto', 'zoom', 'allsky' or a radius in deg, not {zoom!r}")
    r = _finite_float(zoom)
    if r is None or not 0 < r < 90:
        raise PisoError(f"zoom radius must be between 0 and 90 deg, not {zoom!r}")
    return r


def _check_center(center):
    if center is None:
        return None
    if hasattr(center, "ra") and hasattr(center, "dec"):  # a SkyCoord
        return float(center.icrs.ra.deg), float(center.icrs.dec.deg)
    if isinstance(center, str):
        from astropy.coordinates import SkyCoord

        try:
            c = SkyCoord(center, unit=("hourangle", "deg") if ":" in center or "h" in center else "deg")
        except ValueError:
            raise PisoError(f"cannot read the centre {center!r}; give e.g. '197.45 -23.38' (deg) "
                            "or '13h09m48s -23d22m53s'") from None
        return float(c.ra.deg), float(c.dec.deg)
    try:
        ra, dec = (float(getattr(v, "value", v)) if not hasattr(v, "to_value") else float(v.to_value("deg"))
                   for v in center)
    except (TypeError, ValueError):
        raise PisoError(f"centre must be (ra, dec) in deg, not {center!r}") from None
    if not (np.isfinite(ra) and -90 <= dec <= 90):
        raise PisoError(f"centre must be (ra, dec) in deg with |dec| <= 90, not {center!r}")
    return ra % 360.0, dec


def _target_radec(plans):
    pts = [p for pl in plans for p in planview.targets(pl)]
    return (np.array([p.ra_deg for p in pts], dtype=float),
            np.array([p.dec_deg for p in pts], dtype=float))


def _view(plans, loc, beam_deg, zoom, center=None):
    """('zoom', ra, dec, radius_deg) or ('allsky', centre_ra).

    The zoom is centred on, and just wide enough for, the *target* pointings
    (calibrators are drawn at the edge instead); with no targets, on the
    90 % credible region.
    """
    zoom = _check_zoom(zoom)
    center = _check_center(center)
    pra, pdec = _target_radec(plans)
    if pra.size:
        ra, dec, margin = pra, pdec, 1.6 * beam_deg
    elif loc is not None:
        ra, dec, cell_deg, _ = _region_points(loc)
        margin = 1.5 * max(beam_deg, cell_deg)
    else:
        ra = dec = np.array([])
        margin = 0.0
    if isinstance(zoom, str) and zoom in ("allsky", "mollweide", "all-sky"):
        return ("allsky", _allsky_centre(loc, pra))
    if ra.size == 0 and center is None:
        return ("allsky", _allsky_centre(loc, pra))
    if center is not None:
        ra0, dec0 = center
    else:
        ra0, dec0 = _centroid(ra, dec)
        near = great_circle_deg(ra0, dec0, ra, dec) < 85
        xi, eta = _gnomonic(ra0, dec0, ra[near], dec[near])
        # the middle of the bounding box in the tangent plane
        ra0, dec0 = _gnomonic_inverse(ra0, dec0, 0.5 * (xi.max() + xi.min()), 0.5 * (eta.max() + eta.min()))
    if not isinstance(zoom, str):
        return ("zoom", ra0, dec0, float(zoom))
    if ra.size:
        d = great_circle_deg(ra0, dec0, ra, dec)
        if zoom == "auto" and d.max() + margin >= ALLSKY_DEG:
            return ("allsky", _allsky_centre(loc, pra))
        near = d < 85
        xi, eta = _gnomonic(ra0, dec0, ra[near], dec[near])
        radius = float(max(np.abs(xi).max(), np.abs(eta).max())) * 1.04 + margin
    else:
        radius = 1.0
    radius = min(max(radius, 4 * beam_deg, 0.2), ALLSKY_DEG)
    return ("zoom", ra0, dec0, radius)


def _cluster_view(plans, beam_deg, radius_deg=CLUSTER_DEG):
    """A zoom on the densest group of targets (most targets within ``radius_deg`` of one), or None."""
    ra, dec = _target_radec(plans)
    if ra.size == 0:
        return None
    v = _unit(ra, dec)
    near = (v @ v.T) > np.cos(np.radians(radius_deg)) if ra.size <= 3000 else None
    if near is None:  # many targets: a KD-tree on unit vectors instead of the n x n matrix
        from scipy.spatial import cKDTree

        tree = cKDTree(v)
        chord = 2 * np.sin(np.radians(radius_deg) / 2)
        counts = np.array([len(x) for x in tree.query_ball_point(v, chord)])
        k = int(np.argmax(counts))
        sel = np.asarray(tree.query_ball_point(v[k], chord))
    else:
        k = int(np.argmax(near.sum(axis=1)))
        sel = np.flatnonzero(near[k])
    ra0, dec0 = _centroid(ra[sel], dec[sel])
    xi, eta = _gnomonic(ra0, dec0, ra[sel], dec[sel])
    ra0, dec0 = _gnomonic_inverse(ra0, dec0, 0.5 * (xi.max() + xi.min()), 0.5 * (eta.max() + eta.min()))
    xi, eta = _gnomonic(ra0, dec0, ra[sel], dec[sel])
    radius = float(max(np.abs(xi).max(), np.abs(eta).max())) * 1.04 + 1.6 * beam_deg
    return ("zoom", ra0, dec0, max(radius, 4 * beam_deg, 0.2)), int(sel.size)


def view_radius_deg(ax):
    """Half the width of an 'astro zoom' axes, deg (the zoom radius)."""
    return abs(float(ax.header["CDELT1"])) * float(ax.header["NAXIS1"]) / 2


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
    _label_axes(ax, view[0] == "zoom", small=label == "sky-overview")
    return ax


def _label_axes(ax, zoom, small=False):
    ra, dec = ax.coords[0], ax.coords[1]
    dec.set_axislabel("" if small else "Declination (J2000)")
    if small:
        ra.set_axislabel("")
        ra.set_ticklabel_visible(False)
        dec.set_ticklabel(size=6)
    elif not zoom:  # ticks run along the equator: put the RA label under the map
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


def _check_levels(levels):
    out = []
    for v in levels if levels is not None else ():
        f = _finite_float(v)
        if f is not None and f > 1:
            f /= 100.0  # 50 means 50 %
        if f is None or not 0 < f < 1:
            raise PisoError(f"contour levels are credible levels in (0, 100) %, not {v!r}")
        out.append(f)
    return sorted(set(out))


def _draw_map(ax, loc, levels=CONTOUR_LEVELS, label_contours=True):
    """Grey probability per deg² and the labelled credible contours; returns the image."""
    h = ax.header
    nx, ny = int(h["NAXIS1"]), int(h["NAXIS2"])
    x, y = np.meshgrid(np.arange(nx, dtype=float), np.arange(ny, dtype=float))
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ra, dec = ax.wcs.pixel_to_world_values(x, y)
    cell = loc.cell_index(ra, dec)
    inside = cell >= 0
    j = np.maximum(cell, 0)
    density = np.where(inside, loc.probdensity[j], np.nan) * DEG2_PER_SR ** -1
    # rank as Localization.credible_area_cells does (density; ties in stored order)
    position = np.empty(loc.uniq.size)
    position[np.argsort(-loc.probdensity, kind="stable")] = np.arange(loc.uniq.size)
    cls = _find_greedy_credible_levels(loc.probability(), ranking=-position)
    credible = np.where(inside, cls[j], np.nan)

    shown = density[np.isfinite(density)]
    vmax = float(np.max(shown)) if shown.size else 1.0
    im = ax.imshow(np.ma.masked_invalid(density), cmap=_grey_cmap(), vmin=0, vmax=vmax, origin="lower",
                   interpolation="nearest", zorder=0, gid="probability")
    lev = np.ma.masked_invalid(credible)
    styles = {0.5: "--", 0.9: "-"}
    for level in levels:
        if lev.count() and lev.min() < level < lev.max():
            cs = ax.contour(lev, levels=[level], colors="black", linewidths=1.1 if level < 0.9 else 1.3,
                            linestyles=styles.get(round(level, 2), "-."), zorder=2)
            cs.set_gid(f"credible-{level * 100:.0f}")
            if label_contours:
                for t in ax.clabel(cs, fmt={level: f"{level:.0%}"}, fontsize=7.5, inline=True, inline_spacing=2):
                    t.set_bbox({"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.75})
                    t.set_zorder(8)
    return im


def _pixels(ax, ra, dec):
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        px, py = ax.wcs.world_to_pixel_values(np.asarray(ra, float), np.asarray(dec, float))
    return np.asarray(px, float), np.asarray(py, float)


def _path_segments(ax, ra, dec):
    """Great-circle slew segments in pixel coordinates, split where they wrap round an all-sky map."""
    nx = float(ax.header["NAXIS1"])
    segs = []
    for i in range(len(ra) - 1):
        sra, sdec = _great_circle_points(ra[i], dec[i], ra[i + 1], dec[i + 1])
        px, py = _pixels(ax, sra, sdec)
        xy = np.column_stack([px, py])
        jump = np.hypot(np.diff(px), np.diff(py)) > 0.25 * nx
        if np.any(jump):
            xy = np.insert(xy, np.flatnonzero(jump) + 1, np.nan, axis=0)
        segs.append(xy)
    return segs


def _in_view(ax, px, py, pad=0.0):
    nx, ny = float(ax.header["NAXIS1"]), float(ax.header["NAXIS2"])
    return np.isfinite(px) & np.isfinite(py) & (px >= -0.5 - pad) & (px <= nx - 0.5 + pad) \
        & (py >= -0.5 - pad) & (py <= ny - 0.5 + pad)


def _draw_arrows(ax, segs, color, max_arrows=40):
    """Arrowheads at the middle of the longer visible slews: the direction of the path."""
    nx = float(ax.header["NAXIS1"])
    cand = []
    for k, seg in enumerate(segs):
        ok = np.isfinite(seg).all(axis=1) & _in_view(ax, seg[:, 0], seg[:, 1])
        # the longest unbroken visible run of the segment
        runs = np.split(np.arange(len(seg)), np.flatnonzero(np.diff(ok.astype(int)) != 0) + 1)
        runs = [r for r in runs if ok[r[0]] and len(r) >= 2]
        if not runs:
            continue
        s = seg[max(runs, key=len)]
        steps = np.hypot(*np.diff(s, axis=0).T)
        if np.any(steps > 0.25 * nx):
            continue
        length = float(steps.sum())
        if length > 0.02 * nx:
            cand.append((k, s, length))
    step = max(1, int(np.ceil(len(cand) / max_arrows)))
    for k, s, length in cand[::step]:
        cum = np.concatenate([[0], np.cumsum(np.hypot(*np.diff(s, axis=0).T))])
        m = int(np.clip(np.searchsorted(cum, 0.55 * length), 1, len(s) - 1))
        ax.annotate("", xy=s[m], xytext=s[m - 1], xycoords="data",
                    arrowprops={"arrowstyle": "-|>,head_length=0.5,head_width=0.25", "color": color,
                                "lw": 0.8, "shrinkA": 0, "shrinkB": 0},
                    zorder=6, annotation_clip=True).set_gid("path-arrow")


def _label_boxes(fig):
    """Size (w, h) in display pixels of one digit and of a line of scan-label text."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if not hasattr(fig.canvas, "get_renderer"):
        FigureCanvasAgg(fig)
    return fig.canvas.get_renderer()


def _overlaps(box, boxes):
    x0, y0, x1, y1 = box
    for a0, b0, a1, b1 in boxes:
        if x0 < a1 and a0 < x1 and y0 < b1 and b0 < y1:
            return True
    return False


def place_labels(ax, x, y, texts, *, priority=None, fontsize=LABEL_FONTSIZE, color="darkred",
                 obstacles=None, gid="scan-number", offsets=((3, 2), (-3, 2), (3, -2), (-3, -2)),
                 thin=True):
    """Label points without collisions: each label goes at the first free offset or is left out.

    Points are tried in ``priority`` order (default as given). With ``thin``,
    only every k-th point (numbers k, 2k, ...) and the first and last are
    offered, k the smallest of 1, 2, 5, 10, ... at which at most 30 % of the
    offered labels have to be dropped (else the k that places most).

    Returns
    -------
    list of matplotlib.text.Text
        The labels drawn; their window extents do not overlap each other or
        ``obstacles`` (display-space boxes).
    """
    from matplotlib.font_manager import FontProperties

    n = len(texts)
    if n == 0:
        return []
    renderer = _label_boxes(ax.figure)
    to_disp = ax.transData.transform
    pts = to_disp(np.column_stack([x, y]))
    bbox = ax.get_window_extent(renderer)
    scale = ax.figure.dpi / 72.0
    prop = FontProperties(size=fontsize)
    sizes = {}

    def size(t):
        if len(t) not in sizes:  # digits share one advance width
            w, h, d = renderer.get_text_width_height_descent("8" * len(t), prop, ismath=False)
            sizes[len(t)] = (w, h)
        return sizes[len(t)]

    order = list(priority) if priority is not None else list(range(n))
    obstacles = list(obstacles or [])

    def attempt(offer):
        placed, boxes = [], list(obstacles)
        for i in order:
            if i not in offer or not np.all(np.isfinite(pts[i])):
                continue
            w, h = size(texts[i])
            for dx, dy in offsets:
                ox, oy = pts[i][0] + dx * scale, pts[i][1] + dy * scale
                x0 = ox if dx >= 0 else ox - w
                y0 = oy if dy >= 0 else oy - h
                box = (x0 - 1, y0 - 1, x0 + w + 1, y0 + h + 1)
                if box[0] < bbox.x0 or box[2] > bbox.x1 or box[1] < bbox.y0 or box[3] > bbox.y1:
                    continue
                if not _overlaps(box, boxes):
                    boxes.append(box)
                    placed.append((i, dx, dy))
                    break
        return placed

    ks = [1] if not thin else [k for k in (1, 2, 5, 10, 20, 50, 100, 200, 500) if k == 1 or k < n]
    best = []
    for k in ks:
        offer = {i for i in range(n) if i in (0, n - 1) or (i + 1) % k == 0}
        placed = attempt(offer)
        if len(placed) >= 0.7 * len(offer):
            best = placed if len(placed) >= len(best) else best
            break
        best = placed if len(placed) > len(best) else best
    placed = best
    out = []
    for i, dx, dy in placed:
        t = ax.annotate(texts[i], xy=(x[i], y[i]), xycoords="data", xytext=(dx, dy),
                        textcoords="offset points", ha="left" if dx >= 0 else "right",
                        va="bottom" if dy >= 0 else "top", fontsize=fontsize, color=color,
                        zorder=8, annotation_clip=True)
        t.set_gid(gid)
        out.append(t)
    return out


def _draw_plan(ax, plan, radius_arcmin, style, show_galaxies, numbers=False, calibrators=True):
    """Beams, slew path with direction, first target, calibrators and galaxies of one plan."""
    import astropy.units as u
    from astropy.visualization.wcsaxes import SphericalCircle
    from matplotlib.collections import LineCollection

    world = ax.get_transform("world")
    scans = planview.scans(plan)
    if not scans:
        return []
    ra = np.array([s.ra_deg for s in scans], dtype=float)
    dec = np.array([s.dec_deg for s in scans], dtype=float)
    is_t = np.array([s.is_target for s in scans])
    tgt = planview.targets(plan)
    if show_galaxies and tgt:
        gra = np.concatenate([np.asarray(p.galaxies.get("ra_deg", []), float) for p in tgt])
        gdec = np.concatenate([np.asarray(p.galaxies.get("dec_deg", []), float) for p in tgt])
        if gra.size:
            ax.scatter(gra, gdec, s=7, c=style["galaxies"], marker="o", linewidths=0.3,
                       edgecolors="white", transform=world, zorder=6, gid="galaxies")
    for p in tgt:
        ax.add_patch(SphericalCircle((p.ra_deg * u.deg, p.dec_deg * u.deg), radius_arcmin * u.arcmin,
                                     resolution=72, transform=world, facecolor=style["beam_face"],
                                     edgecolor=style["beam_edge"], linewidth=0.7, zorder=4, gid="beam"))
    segs = []
    if len(scans) > 1:
        segs = _path_segments(ax, ra, dec)
        ax.add_collection(LineCollection(segs, colors=style["path"], linestyles=style["path_ls"],
                                         linewidths=1.0, alpha=0.9, zorder=5, gid="slew-path"),
                          autolim=False)
        _draw_arrows(ax, segs, style["path"])
    if calibrators and (~is_t).any():
        for kind, (marker, color, size) in _CAL_STYLE.items():
            sel = np.array([s.kind == kind if kind != "other" else s.kind not in _CAL_STYLE for s in scans]) & ~is_t
            if sel.any():
                ax.plot(ra[sel], dec[sel], ls="none", marker=marker, ms=size, mfc=color, mec="black",
                        mew=0.6, transform=world, zorder=7, gid=f"calibrator-{kind}")
    if is_t.any():
        k = int(np.flatnonzero(is_t)[0])
        ax.plot(ra[k:k + 1], dec[k:k + 1], linestyle="none", marker=style["first_marker"], markersize=9,
                markerfacecolor=style["first"], markeredgecolor="white", markeredgewidth=1.0,
                transform=world, zorder=7.5, gid="first-target")
    labels = []
    if numbers:
        px, py = _pixels(ax, ra, dec)
        # targets first, so calibrator revisits do not crowd out the targets' numbers
        order = list(np.flatnonzero(is_t)) + list(np.flatnonzero(~is_t))
        labels = place_labels(ax, px, py, [str(s.number) for s in scans], priority=order,
                              obstacles=getattr(ax, "_piso_obstacles", None))
    return labels


def _bearing_deg(ra0, dec0, ra, dec):
    """Position angle (deg, north through east) of (ra, dec) seen from (ra0, dec0)."""
    a0, d0, a, d = map(np.radians, (ra0, dec0, ra, dec))
    return np.degrees(np.arctan2(np.sin(a - a0) * np.cos(d),
                                 np.cos(d0) * np.sin(d) - np.sin(d0) * np.cos(d) * np.cos(a - a0)))


def _calibrator_markers(ax, plans, view, edge=True):
    """Calibrators: labelled symbols inside the zoom, labelled arrows at its edge for those outside.

    Labels that would overlap one already drawn are left out (the symbol
    stays); the flux calibrators are labelled first. Returns the display boxes
    of the labels (obstacles for the scan numbers).
    """
    cals = {}
    for pl in plans:
        for c in planview.calibrators(pl):
            if np.isfinite(c["ra_deg"]):
                cals.setdefault(c["name"], c)
    boxes = []
    if not cals:
        return boxes
    renderer = _label_boxes(ax.figure)
    _, ra0, dec0, radius = view
    for c in sorted(cals.values(), key=lambda c: (c["kind"] != "flux", c["name"])):
        px, py = _pixels(ax, [c["ra_deg"]], [c["dec_deg"]])
        if not edge and not _in_view(ax, px, py)[0]:
            continue
        dist = float(great_circle_deg(ra0, dec0, c["ra_deg"], c["dec_deg"]))
        marker, color, size = _CAL_STYLE.get(c["kind"], _CAL_STYLE["other"])
        if _in_view(ax, px, py)[0]:
            right = px[0] > 0.6 * float(ax.header["NAXIS1"])
            t = ax.annotate(f"{c['name']} ({c['kind']})", xy=(px[0], py[0]), xycoords="data",
                            xytext=(-6 if right else 6, -6), textcoords="offset points", fontsize=7,
                            color="black", ha="right" if right else "left", va="top", zorder=8,
                            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.7})
            t.set_gid("calibrator-label")
        else:
            pa = np.radians(_bearing_deg(ra0, dec0, c["ra_deg"], c["dec_deg"]))
            dx, dy = -np.sin(pa), np.cos(pa)  # east is left in sky axes
            s = 0.47 / max(abs(dx), abs(dy))
            x, y = 0.5 + dx * s, 0.5 + dy * s
            ax.plot([x], [y], transform=ax.transAxes, ls="none", marker=marker, ms=size, mfc=color,
                    mec="black", mew=0.6, zorder=9, clip_on=False, gid=f"calibrator-edge")
            ha = "left" if x < 0.3 else "right" if x > 0.7 else "center"
            va = "bottom" if y < 0.3 else "top" if y > 0.7 else "center"
            ox = 8 if ha == "left" else -8 if ha == "right" else 0
            oy = 8 if va == "bottom" else -8 if va == "top" else 0
            t = ax.annotate(f"{c['name']} ({c['kind']})\n{dist:.0f}° away", xy=(x, y), xycoords="axes fraction",
                            xytext=(ox, oy), textcoords="offset points", ha=ha, va=va, fontsize=7,
                            zorder=9, bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": color,
                                            "alpha": 0.85},
                            arrowprops={"arrowstyle": "<|-", "color": color, "lw": 0.8,
                                        "shrinkA": 0, "shrinkB": 4})
            t.set_gid("calibrator-edge-label")
        e = t.get_window_extent(renderer)
        box = (e.x0, e.y0, e.x1, e.y1)
        if _overlaps(box, boxes):
            t.remove()
        else:
            boxes.append(box)
    return boxes


def _outline(ax, zoom_ax):
    """Outline of a zoomed field (its border mapped to the sky) on another sky axes."""
    nx, ny = float(zoom_ax.header["NAXIS1"]), float(zoom_ax.header["NAXIS2"])
    t = np.linspace(0, 1, 50)
    bx = np.concatenate([t * nx, np.full(50, nx), (1 - t) * nx, np.zeros(50)]) - 0.5
    by = np.concatenate([np.zeros(50), t * ny, np.full(50, ny), (1 - t) * ny]) - 0.5
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        bra, bdec = zoom_ax.wcs.pixel_to_world_values(bx, by)
    px, py = _pixels(ax, bra, bdec)
    ax.plot(px, py, color="tab:blue", lw=1.2, zorder=6, gid="zoom-outline")


def _draw_overview(ax, plans, loc, zoom_ax):
    """An all-sky panel: the map, the zoomed field outlined, targets and labelled calibrators."""
    world = ax.get_transform("world")
    if loc is not None:
        _draw_map(ax, loc, levels=(0.9,), label_contours=False)
    _outline(ax, zoom_ax)
    tra, tdec = _target_radec(plans)
    if tra.size:
        ax.plot(tra, tdec, ls="none", marker=".", ms=2, color="tab:blue", transform=world, zorder=5)
    cals = {}
    for pl in plans:
        for c in planview.calibrators(pl):
            if np.isfinite(c["ra_deg"]):
                cals.setdefault(c["name"], c)
    names = list(cals)
    for c in cals.values():
        marker, color, size = _CAL_STYLE.get(c["kind"], _CAL_STYLE["other"])
        ax.plot([c["ra_deg"]], [c["dec_deg"]], ls="none", marker=marker, ms=size * 0.8, mfc=color, mec="black",
                mew=0.5, transform=world, zorder=7, gid="calibrator-overview")
    if names:
        x, y = _pixels(ax, [cals[n]["ra_deg"] for n in names], [cals[n]["dec_deg"] for n in names])
        flux_first = sorted(range(len(names)), key=lambda i: cals[names[i]]["kind"] != "flux")
        place_labels(ax, x, y, names, priority=flux_first, fontsize=5.5, color="black",
                     gid="calibrator-overview-label", thin=False)
    ax.set_title("whole sky", fontsize=8, pad=3)


def _legend_handles(plans, radii, loc, styles, levels):
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = []
    if loc is not None:
        for level in levels:
            area = float(loc.area(level).value)
            handles.append(Line2D([], [], color="black", lw=1.3 if level >= 0.9 else 1.1,
                                  ls="-" if round(level, 2) == 0.9 else "--" if round(level, 2) == 0.5 else "-.",
                                  label=f"{level:.0%} credible region ({area:,.0f} deg²)"))
    kinds = set()
    for plan, r, st in zip(plans, radii, styles):
        name = method_label(plan)
        tg = planview.targets(plan)
        n = len(tg)
        kinds |= {sc.kind for sc in planview.scans(plan) if not sc.is_target}
        slew = float(slew_steps_deg(plan).sum())
        handles.append(Line2D([], [], color=st["path"], ls=st["path_ls"], lw=1.1, marker=r"$\rightarrow$",
                              ms=8, label=f"{name}: {n} targets, slew {slew:,.1f}°, P = {plan.probability:.3f}"))
        if n:
            handles.append(Patch(facecolor=st["beam_face"], edgecolor=st["beam_edge"], lw=0.7,
                                 label=f"{name} beams ({r:.1f}′ cut radius)"))
            handles.append(Line2D([], [], ls="none", marker=st["first_marker"], markersize=8,
                                  markerfacecolor=st["first"], markeredgecolor="white",
                                  label=f"{name} first target"))
            ng = sum(p.n_galaxies for p in tg)
            if ng:
                handles.append(Line2D([], [], ls="none", marker="o", ms=4, color=st["galaxies"],
                                      markeredgecolor="white", mew=0.3, label=f"{name} galaxies ({ng})"))
    for kind in sorted(kinds, key=lambda k: list(_CAL_STYLE).index(k) if k in _CAL_STYLE else 99):
        marker, color, size = _CAL_STYLE.get(kind, _CAL_STYLE["other"])
        handles.append(Line2D([], [], ls="none", marker=marker, ms=size, mfc=color, mec="black", mew=0.6,
                              label=f"{kind} calibrator"))
    return handles


# ------------------------------------------------------------------- plot_sky


def plot_sky(plan, localization=None, *, other=None, ax=None, radius_arcmin=None, zoom="auto",
             center=None, contours=CONTOUR_LEVELS, show_galaxies=True, overview=True):
    """Sky view of a plan, like paper Fig. 5, zoomed on the targets.

    Parameters
    ----------
    plan : `~piso.plan.Plan`
        Scans in observing order (targets and calibrators).
    localization : `~piso.localization.Localization` or path, optional
        The sky map; default the file named by ``plan.summary['skymap']`` if it
        exists, else no map is drawn.
    other : `~piso.plan.Plan`, optional
        A second plan (e.g. galaxy-ranked) overlaid in orange, dashed.
    ax : ligo.skymap astro axes, optional
        Draw into these ('astro zoom', 'astro hours mollweide', ...) instead of a
        new figure; ``zoom``, ``center`` and ``overview`` are then ignored.
    radius_arcmin : float or astropy angle, optional
        Beam radius to draw; default ``summary['beam_cut_radius_arcmin']``.
    zoom : 'auto', 'zoom', 'allsky', float (deg) or astropy angle
        'auto' zooms ('astro zoom', gnomonic) on the *target* pointings
        (calibrators do not widen the view; those outside it are drawn as
        labelled arrows at the edge and in the whole-sky panel) unless the
        targets need a radius of :data:`ALLSKY_DEG` or more, then it draws the
        whole sky (Mollweide); 'zoom' always zooms; a number is the zoom
        radius in deg.
    center : SkyCoord, (ra, dec) in deg or angles, or str, optional
        Centre of the zoom (default: the middle of the targets).
    contours : sequence of float
        Credible levels to outline and label (fractions or per cent).
    show_galaxies : bool
        Draw the claimed galaxies.
    overview : bool
        Add the whole-sky panel beside a zoomed view.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    PisoError
        If there are pointings but no beam radius (summary or argument), or a
        bad zoom, centre or level.
    """
    plans = [plan] + ([other] if other is not None else [])
    radii = [_beam_radius_arcmin(plan, radius_arcmin)]
    if other is not None:
        r_other = _summary_radius(other)
        radii.append(r_other if r_other else _beam_radius_arcmin(other, radius_arcmin, "other plan"))
    zoom = _check_zoom(zoom)
    levels = _check_levels(contours)
    if ax is not None and not (hasattr(ax, "get_transform") and hasattr(ax, "header")):
        raise PisoError("plot_sky needs ligo.skymap 'astro ...' axes (e.g. projection='astro zoom')")
    loc = _load_localization(plan, localization)
    beam_deg = max([r for r in radii if r] + [0.0]) / 60.0
    styles = _STYLES[: len(plans)]
    handles = _legend_handles(plans, radii, loc, styles, levels)

    over = cax = inset = cluster = None
    user_axes = ax is not None
    if not user_axes:
        view = _view(plans, loc, beam_deg, zoom, center)
        if view[0] == "zoom":
            W, H = 11.4, 7.6
            fig = _figure((W, H))
            ax = _sky_axes(fig, [1.15 / W, 0.75 / H, 6.1 / W, 6.1 / H], view, "sky")
            x_right = 7.95
            if overview:
                over = _sky_axes(fig, [(x_right + 0.15) / W, 5.1 / H, 2.95 / W, 1.6 / H],
                                 ("allsky", _allsky_centre(loc, _target_radec(plans)[0])), "sky-overview")
            cax = fig.add_axes([x_right / W, 0.95 / H, 3.2 / W, 0.14 / H], label="colorbar")
        else:
            W, map_h = 11.4, 0.46 * 11.4 * 0.9
            cluster = _cluster_view(plans, beam_deg)
            below = 5.0 if cluster is not None else 1.35 + 0.2 * -(-len(handles) // 3)
            H = 0.85 + map_h + below
            fig = _figure((W, H))
            ax = _sky_axes(fig, [0.05, below / H, 0.90, map_h / H], view, "sky")
            if cluster is not None:
                inset = _sky_axes(fig, [1.15 / W, 0.6 / H, 3.9 / W, 3.9 / H], cluster[0], "sky-inset")
                cax = fig.add_axes([6.0 / W, 0.75 / H, 3.6 / W, 0.14 / H], label="colorbar")
            else:
                cax = fig.add_axes([0.3, (below - 0.62) / H, 0.4, 0.14 / H], label="colorbar")
    else:
        fig = ax.figure
        view = None
        if "zoom" in str(getattr(ax, "name", "")):
            c = ax.wcs.wcs.crval
            view = ("zoom", float(c[0]), float(c[1]), view_radius_deg(ax))
        else:
            view = ("allsky", float(ax.wcs.wcs.crval[0]))

    im = _draw_map(ax, loc, levels) if loc is not None else None
    obstacles = _calibrator_markers(ax, plans, view) if view[0] == "zoom" else []
    ax._piso_obstacles = obstacles
    for k in reversed(range(len(plans))):  # the main plan on top
        _draw_plan(ax, plans[k], radii[k], styles[k], show_galaxies, numbers=k == 0)
    ax.set_autoscale_on(False)
    if over is not None:
        _draw_overview(over, plans, loc, ax)
    if inset is not None:
        if loc is not None:
            _draw_map(inset, loc, levels)
        inset._piso_obstacles = _calibrator_markers(inset, plans, cluster[0], edge=False)
        for k in reversed(range(len(plans))):
            _draw_plan(inset, plans[k], radii[k], styles[k], show_galaxies, numbers=k == 0)
        inset.set_autoscale_on(False)
        _outline(ax, inset)
        n_all = len(_target_radec(plans)[0])
        inset.set_title(f"zoom: {cluster[1]} of {n_all} targets (radius {cluster[0][3]:.2g}°)", fontsize=8)
    if im is not None and cax is not None:
        cb = fig.colorbar(im, cax=cax, orientation="horizontal")
        cb.set_label("probability per deg²", fontsize=8)
        cb.ax.tick_params(labelsize=7)
        cb.ax.set_gid("colorbar")

    if not any(pl.pointings for pl in plans):
        ax.text(0.5, 0.5, "no pointings", transform=ax.transAxes, ha="center", va="center",
                fontsize=16, color="0.2", zorder=10,
                bbox={"facecolor": "white", "edgecolor": "0.5", "alpha": 0.85, "boxstyle": "round"})

    event = _event_name(plan, loc)
    methods = " vs ".join(method_label(pl) for pl in plans)
    inst = _instrument(plan)
    title = f"{event}: {methods}" + (f" — {inst}" if inst else "")
    sub = []
    if loc is not None:
        sub.append(f"90 % area {float(loc.area(0.9).value):,.0f} deg²")
    ncal = sum(1 for sc in planview.scans(plan) if not sc.is_target)
    sub.append(f"{len(planview.targets(plan))} targets + {ncal} calibrator scans, "
               f"slew {float(slew_steps_deg(plan).sum()):,.1f}°, P = {plan.probability:.3f}")
    if view[0] == "zoom" and not user_axes:
        sub.append(f"zoom radius {view[3]:.2g}°")
    ax.set_title(title + "\n" + "; ".join(sub), fontsize=10, pad=10)

    if handles:
        if user_axes:
            ax.legend(handles=handles, loc="upper right", fontsize=7, framealpha=0.85)
        elif view[0] == "zoom":
            fig.legend(handles=handles, loc="upper left", bbox_to_anchor=(7.85 / W, 4.85 / H),
                       fontsize=7.5, frameon=False)
        elif inset is not None:
            fig.legend(handles=handles, loc="upper left", bbox_to_anchor=(5.9 / W, 4.6 / H),
                       fontsize=7.5, frameon=False)
        else:
            fig.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 0.005),
                       ncols=3, fontsize=8, frameon=False)
    return fig


# ------------------------------------------------------------ plot_cumulative


def _elapsed_h(plan):
    """(elapsed block time at the end of each target scan in h, cumulative probability), from (0, 0).

    Scheduled plans use each scan's stop time after the block start (slews, waits
    and calibrators included); unscheduled ones the running sum of exposures.
    """
    t, p = [0.0], [0.0]
    total, clock = 0.0, 0.0
    for s in planview.scans(plan):
        clock = s.stop_s if np.isfinite(s.stop_s) else clock + s.exposure_s
        if s.is_target and s.completes:
            total += s.probability
            t.append(clock / 3600.0)
            p.append(total)
    return np.asarray(t), np.asarray(p)


def plot_cumulative(plans, *, axes=None):
    """Cumulative probability against elapsed block time and target number, cumulative slew against scans.

    Parameters
    ----------
    plans : list of `~piso.plan.Plan`
        Each in observing order; PISO is drawn blue and solid, galaxy-ranked
        red and dashed, with markers so overlapping curves stay apart.
    axes : three matplotlib Axes, optional
        Draw into these instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure

    Notes
    -----
    Panel 1: probability against hours since the block start, one step at the
    end of each target scan (calibrators and slews take time but add nothing).
    Panel 2: the same against the number of target pointings observed.
    Panel 3: cumulative slew (deg on the sky) against scan number, ending at
    the plan's total slew. Count axes have integer ticks.
    """
    from matplotlib.ticker import MaxNLocator

    plans = list(plans) if isinstance(plans, (list, tuple)) else [plans]
    if axes is None:
        fig = _figure((13.0, 4.5))
        ax_t, ax_n, ax_s = fig.subplots(1, 3)
        fig.subplots_adjust(left=0.055, right=0.985, bottom=0.13, top=0.85, wspace=0.25)
    else:
        ax_t, ax_n, ax_s = axes
        fig = ax_t.figure
    styles = [("-", "o", 1.8), ("--", "s", 1.5), (":", "^", 1.5), ("-.", "D", 1.5)]
    seen = {}
    for i, plan in enumerate(plans):
        name = method_label(plan)
        color = _method_color(plan, i)
        k = seen.get(name, 0)
        seen[name] = k + 1
        ls, marker, lw = styles[(i if len(seen) > 1 or k else 0) % len(styles)]
        label = name + (f" ({_epoch_label(plan)})" if _epoch_label(plan) else "")
        scans = planview.scans(plan)
        if not scans:
            continue
        t, p = _elapsed_h(plan)
        n_t = len(t) - 1
        mk = marker if n_t <= 40 else None
        ax_t.step(t, p, where="post", color=color, ls=ls, lw=lw, gid="cumulative-probability-time",
                  label=f"{label}: P = {p[-1]:.3f} in {t[-1]:.2f} h")
        if mk:
            ax_t.plot(t[1:], p[1:], ls="none", marker=mk, ms=3.5, color=color, mfc="white")
        ax_n.plot(np.arange(n_t + 1), p, color=color, ls=ls, lw=lw, marker=mk, ms=3.5, mfc="white",
                  gid="cumulative-probability", label=f"{label}: {n_t} targets, {plan.n_galaxies} galaxies")
        slew = np.cumsum(slew_steps_deg(plan))
        ax_s.plot(np.arange(1, len(scans) + 1), slew, color=color, ls=ls, lw=lw,
                  marker=marker if len(scans) <= 60 else None, ms=3.5, mfc="white", gid="cumulative-slew",
                  label=f"{label}: {len(scans)} scans, {slew[-1]:,.1f}°")
    ax_t.set_xlabel("Elapsed block time (h)")
    ax_t.set_ylabel("Cumulative probability")
    ax_n.set_xlabel("Target pointings observed")
    ax_n.set_ylabel("Cumulative probability")
    ax_s.set_xlabel("Scan number (targets and calibrators)")
    ax_s.set_ylabel("Cumulative slew (deg)")
    for a in (ax_n, ax_s):
        a.xaxis.set_major_locator(MaxNLocator(integer=True))
    for a in (ax_t, ax_n, ax_s):
        a.grid(alpha=0.3)
        a.set_xlim(left=0)
        a.set_ylim(bottom=0)
        if a.get_lines():
            a.legend(loc="best", fontsize=7.5)
    if not any(pl.pointings for pl in plans):
        for a in (ax_t, ax_n, ax_s):
            a.text(0.5, 0.5, "no pointings", transform=a.transAxes, ha="center", va="center",
                   fontsize=14, color="0.3")
    if plans and axes is None:
        first = plans[0]
        inst = _instrument(first)
        fig.suptitle(f"{_event_name(first, None)}: " + " vs ".join(method_label(p) for p in plans)
                     + (f" — {inst}" if inst else ""), fontsize=11)
    return fig


# -------------------------------------------------------------- plot_timeline

_KIND_COLORS = {"target": "tab:blue", "flux": "goldenrod", "bandpass": "goldenrod", "phase": "tab:green",
                "polarization": "tab:purple", "other": "tab:gray"}
SIDEREAL_RATE = 1.002737909350795
"""Sidereal hours per UTC hour."""


def _epoch_label(plan):
    """'epoch 2 (+14 d)'-like label from the summary's ``epoch`` ({index, label}, a number or text), or ''."""
    s = plan.summary or {}
    v = s.get("epoch", s.get("epoch_label"))
    if isinstance(v, dict):
        index, label = v.get("index"), v.get("label")
        if index in (None, "") and not label:
            return ""
        return " ".join(x for x in (f"epoch {index}" if index not in (None, "") else "",
                                    f"({label})" if label else "") if x)
    if v in (None, ""):
        return ""
    return f"epoch {v}" if isinstance(v, (int, float)) else str(v)


def _clock(h):
    h = h % 24.0
    m = int(round(h * 60)) % (24 * 60)
    return f"{m // 60:02d}:{m % 60:02d}"


def plot_timeline(plans, *, axes=None):
    """Elevation of every scan against UTC (LST on the top axis), one panel per plan or epoch.

    Scans are thick segments from their start to their stop elevation,
    coloured by kind (targets blue, flux/bandpass gold, phase green); slews are
    thin grey lines from one scan's end to the next one's start, waits for a
    source to rise orange bands, set-up time grey bands; the elevation limit is
    a red dashed line and the block edges black vertical lines.

    Parameters
    ----------
    plans : list of `~piso.plan.Plan`
        Scheduled plans (``start_utc``/``stop_utc`` and elevations per scan),
        e.g. one per epoch; unscheduled plans get an explanatory note.
    axes : list of matplotlib Axes, optional
        One per plan.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    from matplotlib.ticker import FuncFormatter, MultipleLocator

    plans = list(plans) if isinstance(plans, (list, tuple)) else [plans]
    n = max(len(plans), 1)
    if axes is None:
        H = 1.2 + 3.3 * n
        fig = _figure((12.0, H))
        axes = list(np.atleast_1d(fig.subplots(n, 1, squeeze=False)[:, 0]))
        fig.subplots_adjust(left=0.06, right=0.83, top=1 - 1.05 / H, bottom=0.55 / H,
                            hspace=0.75 * n / max(n, 1))
    else:
        fig = axes[0].figure
    kinds_seen = set()
    for ax, plan in zip(axes, plans):
        scans = planview.scans(plan)
        start, end = planview.block_edges(plan)
        head = " — ".join(x for x in (method_label(plan), _epoch_label(plan), _instrument(plan)) if x)
        timed = [s for s in scans if np.isfinite(s.start_s) and np.isfinite(s.el_start_deg)]
        if start is None or not timed:
            ax.text(0.5, 0.5, "not scheduled (no start times)" if scans else "no pointings",
                    transform=ax.transAxes, ha="center", va="center", fontsize=12, color="0.3")
            ax.set_title(head, fontsize=9, loc="left")
            continue
        # x: UTC hours since 00:00 of the block's start day (continuous across midnight)
        t0 = start.datetime
        h0 = t0.hour + t0.minute / 60 + (t0.second + t0.microsecond * 1e-6) / 3600
        x = lambda sec: h0 + np.asarray(sec, dtype=float) / 3600.0  # noqa: E731
        prev = None
        for s in timed:
            if prev is not None and np.isfinite(prev.stop_s):
                slew_end = prev.stop_s + (s.slew_s if np.isfinite(s.slew_s) else 0.0)
                ax.plot(x([prev.stop_s, slew_end]), [prev.el_end_deg, s.el_start_deg], color="0.45",
                        lw=0.7, ls=":", zorder=2, gid="slew")
                gap_end = s.start_s - (s.setup_s if np.isfinite(s.setup_s) else 0.0)
                if np.isfinite(s.wait_s) and s.wait_s > 1:
                    ax.axvspan(x(gap_end - s.wait_s), x(gap_end), color="tab:orange", alpha=0.25, lw=0,
                               zorder=1, gid="wait")
            if np.isfinite(s.setup_s) and s.setup_s > 1:
                ax.axvspan(x(s.start_s - s.setup_s), x(s.start_s), color="0.6", alpha=0.25, lw=0, zorder=1,
                           gid="setup")
            kind = s.kind if s.kind in _KIND_COLORS else "other"
            kinds_seen.add(kind)
            el1 = s.el_end_deg if np.isfinite(s.el_end_deg) else s.el_start_deg
            ax.plot(x([s.start_s, s.stop_s]), [s.el_start_deg, el1], color=_KIND_COLORS[kind],
                    lw=3.2 if s.is_target else 4.0, solid_capstyle="butt", zorder=3, gid=f"scan-{kind}")
            prev = s
        lim = planview.elevation_limit_deg(plan)
        if lim is not None:
            ax.axhline(lim, color="tab:red", ls="--", lw=1.0, zorder=2, gid="elevation-limit")
            ax.text(0.005, lim, f" elevation limit {lim:g}°", transform=ax.get_yaxis_transform(),
                    ha="left", va="bottom", fontsize=7, color="tab:red")
        edges = [0.0] + ([float((end - start).sec)] if end is not None else [])
        for e in edges:
            ax.axvline(x(e), color="black", lw=1.2, zorder=4, gid="block-edge")
        used = max(s.stop_s for s in timed)
        last = max(edges[-1], used)
        if used < 0.25 * last:  # a short plan in a long block: show the scans, point to the end
            last = used * 1.08
            ax.annotate(f"block ends {_clock(x(edges[-1]))} UTC →", xy=(1.0, 0.97), xycoords="axes fraction",
                        ha="right", va="top", fontsize=8, gid="block-end-note")
        ax.set_xlim(x(-0.02 * last), x(1.02 * last))
        els = [v for s in timed for v in (s.el_start_deg, s.el_end_deg) if np.isfinite(v)]
        ax.set_ylim(max(0.0, min(els + [lim or 90]) - 5), min(90.0, max(els) + 5))
        span = last / 3600
        step = (1 / 12 if span <= 0.75 else 0.25 if span <= 1.5 else 0.5 if span <= 3
                else 1.0 if span <= 8 else 2.0)
        ax.xaxis.set_major_locator(MultipleLocator(step))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: _clock(v)))
        ax.set_xlabel(f"UTC on {t0:%Y-%m-%d} (hh:mm)", fontsize=8)
        ax.set_ylabel("Elevation (deg)")
        ax.grid(alpha=0.3)
        lst = [(s.start_s, s.lst_start_h) for s in timed if np.isfinite(s.lst_start_h)]
        if lst:
            l0 = lst[0][1] - SIDEREAL_RATE * lst[0][0] / 3600.0
            fwd = lambda v, l0=l0: l0 + SIDEREAL_RATE * (np.asarray(v) - h0)  # noqa: E731
            inv = lambda v, l0=l0: h0 + (np.asarray(v) - l0) / SIDEREAL_RATE  # noqa: E731
            top = ax.secondary_xaxis("top", functions=(fwd, inv))
            top.xaxis.set_major_locator(MultipleLocator(step))
            top.xaxis.set_major_formatter(FuncFormatter(lambda v, _: _clock(v)))
            top.set_xlabel("LST (hh:mm)", fontsize=8)
            top.tick_params(labelsize=7)
        ax.tick_params(labelsize=7)
        n_t = len(planview.targets(plan))
        n_c = sum(not s.is_target for s in scans)
        ax.set_title(f"{head}: {n_t} targets, {n_c} calibrator scans; block "
                     f"{start.isot[:16]} to {end.isot[11:16] if end is not None else '?'} UTC",
                     fontsize=9, loc="left", pad=22 if lst else 6)
    handles = [Line2D([], [], color=_KIND_COLORS[k], lw=3.5, label="target scan" if k == "target"
                      else f"{k} calibrator scan") for k in _KIND_COLORS if k in kinds_seen]
    handles += [Line2D([], [], color="0.45", lw=0.8, ls=":", label="slew"),
                Patch(color="tab:orange", alpha=0.25, label="wait (source rising)"),
                Patch(color="0.6", alpha=0.25, label="set-up"),
                Line2D([], [], color="tab:red", ls="--", label="elevation limit"),
                Line2D([], [], color="black", lw=1.2, label="block start / end")]
    fig.legend(handles=handles, loc="upper left", bbox_to_anchor=(0.84, 0.95), fontsize=8, frameon=False)
    if plans:
        fig.suptitle(f"{_event_name(plans[0], None)}: elevation of the scans", fontsize=11, x=0.06,
                     y=1 - 0.12 / fig.get_figheight(), ha="left", va="top")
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
