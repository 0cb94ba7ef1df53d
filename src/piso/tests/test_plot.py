"""Plots: sky view and cumulative curves built from real sky maps and hand-made plans."""

import itertools

import numpy as np
import pytest
from astropy.visualization.wcsaxes import SphericalCircle
from matplotlib.collections import LineCollection

from piso import plot
from piso.errors import PisoError
from piso.localization import Localization
from piso.plan import GALAXY_FIELDS, Plan, Pointing
from piso.slew import great_circle_deg

RADIUS_ARCMIN = 11.0


def _cells_ra_dec(loc, cells):
    from ligo.skymap.moc import uniq2ang

    theta, phi = uniq2ang(loc.uniq[cells])
    return np.degrees(np.asarray(phi)) % 360.0, 90.0 - np.degrees(np.asarray(theta))


def make_plan(loc, n, *, method="piso", order="nearest", seed=0, radius=RADIUS_ARCMIN,
              slew_in_extra=False, skymap="map.fits"):
    """A plan of ``n`` beams on the densest cells of ``loc``, at least one beam apart.

    ``order='nearest'`` visits them by nearest neighbour (like PISO's slew
    minimisation), ``'ranked'`` in order of density (like the galaxy-ranked
    baseline, which zig-zags).
    """
    rng = np.random.default_rng(seed)
    cells = np.argsort(-loc.probdensity, kind="stable")[: 40 * n]
    ra, dec = _cells_ra_dec(loc, cells)
    ra = ra + rng.normal(0, 0.05, ra.size)
    dec = dec + rng.normal(0, 0.05, dec.size)
    chosen = []
    for j in range(ra.size):
        if all(great_circle_deg(ra[j], dec[j], ra[k], dec[k]) > 2 * radius / 60 for k in chosen):
            chosen.append(j)
        if len(chosen) == n:
            break
    ra, dec = ra[chosen], dec[chosen]
    if order == "nearest" and n > 1:
        seq, left = [0], list(range(1, len(ra)))
        while left:
            k = min(left, key=lambda j: great_circle_deg(ra[seq[-1]], dec[seq[-1]], ra[j], dec[j]))
            seq.append(k)
            left.remove(k)
        ra, dec = ra[seq], dec[seq]
    pointings = []
    for i, (a, d) in enumerate(zip(ra, dec)):
        m = int(rng.integers(1, 6))
        off = rng.uniform(0, radius * 0.9, m) / 60
        pa = rng.uniform(0, 2 * np.pi, m)
        gal = {
            "id": np.array([f"G{i:03d}{k}" for k in range(m)]),
            "ra_deg": a + off * np.sin(pa) / np.cos(np.radians(d)),
            "dec_deg": d + off * np.cos(pa),
            "distance_mpc": rng.uniform(20, 200, m),
            "offset_arcmin": off * 60,
            "beam_response": rng.uniform(0.2, 1, m),
            "probability": rng.uniform(0.001, 0.01, m) * (1 - i / (2 * n)),
            "time_needed_s": rng.uniform(60, 240, m),
        }
        assert set(gal) == set(GALAXY_FIELDS)
        extra = {}
        if slew_in_extra:
            extra["slew_deg"] = 0.0 if i == 0 else float(
                great_circle_deg(ra[i - 1], dec[i - 1], a, d)) * 1.1
        pointings.append(Pointing(name=f"P{i + 1:03d}", ra_deg=float(a), dec_deg=float(d),
                                  exposure_s=240.0, probability=float(gal["probability"].sum()),
                                  beam_probability=float((gal["probability"] * gal["beam_response"]).sum()),
                                  galaxies=gal, extra=extra))
    summary = {"method": method, "telescope": "VLA", "band": "S", "skymap": skymap,
               "beam_cut_radius_arcmin": radius}
    return Plan(pointings=pointings, summary=summary)


@pytest.fixture(scope="module")
def gw170817(skymaps):
    return Localization.read(skymaps / "GW170817_skymap.fits.gz")


@pytest.fixture(scope="module")
def s190425z(skymaps):
    return Localization.read(skymaps / "S190425z_bayestar.fits.gz")


def _sky_axes(fig, label="sky"):
    return next(a for a in fig.axes if a.get_label() == label)


def _beams(ax):
    return [p for p in ax.patches if isinstance(p, SphericalCircle) and p.get_gid() == "beam"]


def _path(ax):
    paths = [c for c in ax.collections if isinstance(c, LineCollection) and c.get_gid() == "slew-path"]
    return paths


def _check_sky(fig, plan):
    ax = _sky_axes(fig)
    n = len(plan.pointings)
    assert len(_beams(ax)) == n
    (path,) = _path(ax)
    segs = path.get_segments()
    assert len(segs) == n - 1
    # each segment runs from one pointing to the next (pixel coordinates)
    px, py = ax.wcs.world_to_pixel_values([p.ra_deg for p in plan.pointings],
                                          [p.dec_deg for p in plan.pointings])
    for i, s in enumerate(segs):
        np.testing.assert_allclose(s[0], (px[i], py[i]), atol=1e-6)
        np.testing.assert_allclose(s[-1], (px[i + 1], py[i + 1]), atol=1e-6)
    first = [ln for ln in ax.get_lines() if ln.get_gid() == "first-pointing"]
    assert len(first) == 1
    np.testing.assert_allclose(first[0].get_xdata(), [plan.pointings[0].ra_deg])
    assert [c for c in ax.collections if c.get_gid() == "credible-90"]
    assert ax.coords[0].get_axislabel() and ax.coords[1].get_axislabel()
    return ax


def test_sky_narrow_map_zooms_and_saves(gw170817, tmp_path):
    plan = make_plan(gw170817, 15)
    fig = plot.plot_sky(plan, gw170817)
    ax = _check_sky(fig, plan)
    assert ax.name == "astro zoom"
    # beams at true size: the circle's vertices are one cut radius from its centre
    beam = _beams(ax)[0]
    verts = ax.get_transform("world").inverted().transform(
        beam.get_transform().transform(beam.get_path().vertices))
    p0 = plan.pointings[0]
    d = great_circle_deg(p0.ra_deg, p0.dec_deg, verts[:, 0], verts[:, 1]) * 60
    np.testing.assert_allclose(d, RADIUS_ARCMIN, rtol=1e-6)
    # the zoom shows every pointing and the 90 % region fits in a few degrees
    radius = abs(ax.header["CDELT1"]) * ax.header["NAXIS1"] / 2
    assert 1 < radius < 10
    # the black contour encloses the 90 % credible area (gnomonic, small field: ~flat)
    (cs,) = [c for c in ax.collections if c.get_gid() == "credible-90"]
    polys = [q for path in cs.get_paths() for q in path.to_polygons()]
    px_area = sum(abs(0.5 * np.sum(q[:-1, 0] * q[1:, 1] - q[1:, 0] * q[:-1, 1])) for q in polys)
    deg2 = px_area * abs(ax.header["CDELT1"] * ax.header["CDELT2"])
    assert deg2 == pytest.approx(gw170817.area(0.9).value, rel=0.05)
    title = ax.get_title()
    assert "GW170817" in title and "PISO" in title and "VLA" in title
    out = plot.save(fig, tmp_path / "sky.png")
    assert out.stat().st_size > 10_000
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_sky_wide_map_is_allsky_with_inset(s190425z, tmp_path):
    plan = make_plan(s190425z, 20)
    ranked = make_plan(s190425z, 20, method="ranked", order="ranked", seed=1)
    fig = plot.plot_sky(plan, s190425z, other=ranked)
    ax = _sky_axes(fig)
    assert "mollweide" in ax.name
    assert len(_beams(ax)) == 40
    assert [len(p.get_segments()) for p in _path(ax)] == [19, 19]
    inset = _sky_axes(fig, "sky-inset")
    assert inset.name == "astro zoom" and len(_beams(inset)) == 40
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any(t.startswith("PISO: 20 pointings") for t in labels)
    assert any(t.startswith("galaxy-ranked: 20 pointings") for t in labels)
    plot.save(fig, tmp_path / "wide.png")
    plot.save(plot.plot_sky(plan, s190425z, zoom="zoom"), tmp_path / "wide_zoom.png")


def test_allsky_path_breaks_at_the_map_edge(s190425z):
    """A slew across the edge of the Mollweide map is split, not drawn across the sky."""
    plan = make_plan(s190425z, 3)
    edge = (plot._allsky_centre(s190425z, np.array([])) + 180.0) % 360.0
    for p, dra in zip(plan.pointings, (-2.0, 2.0, 4.0)):
        p.ra_deg, p.dec_deg = (edge + dra) % 360.0, 10.0
    fig = plot.plot_sky(plan, s190425z, zoom="allsky")
    ax = _sky_axes(fig)
    assert "mollweide" in ax.name
    (path,) = _path(ax)
    assert len(path.get_segments()) == 2
    first, second = (q.vertices for q in path.get_paths())
    assert np.isnan(first).any()  # broken where it leaves one edge and re-enters the other
    assert not np.isnan(second).any()
    finite = first[np.isfinite(first).all(axis=1)]
    assert np.max(np.hypot(*np.diff(finite, axis=0).T)) > 0.5 * ax.header["NAXIS1"]  # the gap
    assert [t for t in ax.texts if t.get_gid() == "ra-label"]


def test_bad_zoom_argument(gw170817):
    plan = make_plan(gw170817, 2)
    for bad in ("huge", -1, 120):
        with pytest.raises(PisoError, match="zoom"):
            plot.plot_sky(plan, gw170817, zoom=bad)
    ax = _sky_axes(plot.plot_sky(plan, gw170817, zoom=2.0))
    assert abs(ax.header["CDELT1"]) * ax.header["NAXIS1"] / 2 == pytest.approx(2.0, rel=0.02)


def test_sky_reads_map_named_in_summary_and_radius_argument(skymaps, gw170817):
    plan = make_plan(gw170817, 4, skymap=str(skymaps / "GW170817_skymap.fits.gz"))
    del plan.summary["beam_cut_radius_arcmin"]
    with pytest.raises(PisoError, match="radius_arcmin"):
        plot.plot_sky(plan)
    fig = plot.plot_sky(plan, radius_arcmin=5.0, show_galaxies=False)
    ax = _check_sky(fig, plan)
    assert not [c for c in ax.collections if c.get_gid() == "galaxies"]


def test_cumulative_curves_end_at_totals(gw170817, tmp_path):
    piso_plan = make_plan(gw170817, 12)
    ranked = make_plan(gw170817, 12, method="ranked", order="ranked", slew_in_extra=True)
    fig = plot.plot_cumulative([piso_plan, ranked])
    ax_p, ax_s = fig.axes
    prob = [ln for ln in ax_p.get_lines() if ln.get_gid() == "cumulative-probability"]
    slew = [ln for ln in ax_s.get_lines() if ln.get_gid() == "cumulative-slew"]
    assert [ln.get_color() for ln in prob] == ["tab:blue", "tab:red"]
    assert "PISO" in prob[0].get_label() and "galaxy-ranked" in prob[1].get_label()
    for plan, lp, ls in zip([piso_plan, ranked], prob, slew):
        x, y = lp.get_xdata(), lp.get_ydata()
        assert np.all(np.diff(x) >= 0) and np.all(np.diff(y) >= 0)
        assert x[-1] == plan.n_galaxies
        assert y[-1] == pytest.approx(plan.probability, rel=1e-12)
        xs, ys = ls.get_xdata(), ls.get_ydata()
        assert list(xs) == list(range(1, len(plan.pointings) + 1))
        assert np.all(np.diff(ys) >= 0)
    # slew from great circles when the plan has no slew_deg, from extra when it does
    pts = piso_plan.pointings
    expected = sum(great_circle_deg(a.ra_deg, a.dec_deg, b.ra_deg, b.dec_deg) for a, b in itertools.pairwise(pts))
    assert slew[0].get_ydata()[-1] == pytest.approx(expected)
    assert slew[1].get_ydata()[-1] == pytest.approx(sum(p.extra["slew_deg"] for p in ranked.pointings))
    plot.save(fig, tmp_path / "cumulative.pdf")
    assert (tmp_path / "cumulative.pdf").read_bytes()[:4] == b"%PDF"


def test_save_refuses_overwrite_and_bad_suffix(tmp_path):
    plan = Plan(pointings=[], summary={"method": "piso"})
    fig = plot.plot_cumulative([plan])
    path = tmp_path / "c.png"
    plot.save(fig, path)
    before = path.read_bytes()
    with pytest.raises(PisoError, match="exists") as err:
        plot.save(fig, path)
    assert "\n" not in str(err.value)
    assert path.read_bytes() == before
    plot.save(fig, path, force=True)
    assert [p.name for p in tmp_path.iterdir()] == ["c.png"]  # no temp files left
    with pytest.raises(PisoError, match="png"):
        plot.save(fig, tmp_path / "c.jpg")
    with pytest.raises(PisoError, match="does not exist"):
        plot.save(fig, tmp_path / "missing" / "c.png")


def test_zero_pointings_note(gw170817, tmp_path):
    empty = Plan(pointings=[], summary={"method": "piso", "telescope": "VLA"})
    for fig in (plot.plot_sky(empty, gw170817), plot.plot_sky(empty), plot.plot_cumulative([empty])):
        texts = [t.get_text() for a in fig.axes for t in a.texts]
        assert "no pointings" in texts
        plot.save(fig, tmp_path / f"empty{len(list(tmp_path.iterdir()))}.png")


def test_figures_do_not_touch_pyplot(gw170817):
    import matplotlib.pyplot as plt

    before = plt.get_fignums()
    plot.plot_sky(make_plan(gw170817, 3), gw170817)
    plot.plot_cumulative([make_plan(gw170817, 3)])
    assert plt.get_fignums() == before


def test_user_axes(gw170817):
    import ligo.skymap.plot  # noqa: F401
    from matplotlib.figure import Figure

    plan = make_plan(gw170817, 5)
    fig = Figure(figsize=(5, 5))
    ax = fig.add_subplot(projection="astro zoom", center="197.45d -23.4d", radius="3 deg", label="sky")
    assert plot.plot_sky(plan, gw170817, ax=ax) is fig
    _check_sky(fig, plan)
    assert ax.get_legend() is not None
    with pytest.raises(PisoError, match="astro"):
        plot.plot_sky(plan, gw170817, ax=Figure().add_subplot())


def test_plan_read_back_from_json(gw170817, tmp_path):
    plan = make_plan(gw170817, 6, slew_in_extra=True)
    plan.write(tmp_path / "plan.json")
    back = Plan.read(tmp_path / "plan.json")
    _check_sky(plot.plot_sky(back, gw170817), back)
    (ls,) = [ln for ln in plot.plot_cumulative([back]).axes[1].get_lines()
             if ln.get_gid() == "cumulative-slew"]
    assert ls.get_ydata()[-1] == pytest.approx(sum(p.extra["slew_deg"] for p in plan.pointings))
