"""Plots: sky view, cumulative curves and timeline from real sky maps and hand-made scheduled plans.

Plans are written as version-1 JSON files (one row per scan, calibrators marked by ``kind``)
and read back with :meth:`Plan.read`, the way ``piso plot`` meets them.
"""

import json

import astropy.units as u
import numpy as np
import pytest
from astropy.coordinates import EarthLocation, SkyCoord
from astropy.time import Time
from astropy.visualization.wcsaxes import SphericalCircle
from matplotlib.collections import LineCollection

from piso import planview, plot
from piso.errors import PisoError
from piso.localization import Localization
from piso.plan import GALAXY_FIELDS, Plan
from piso.slew import great_circle_deg

RADIUS_ARCMIN = 11.0
START = "2017-08-18T00:00:00"
VLA = EarthLocation.from_geodetic(-107.617728 * u.deg, 34.078749 * u.deg, 2124 * u.m)
FLUX_CAL = ("J1331+3030", 202.78453, 30.50916)  # 3C286


def _cells_ra_dec(loc, cells):
    from ligo.skymap.moc import uniq2ang

    theta, phi = uniq2ang(loc.uniq[cells])
    return np.degrees(np.asarray(phi)) % 360.0, 90.0 - np.degrees(np.asarray(theta))


def _targets(loc, n, order, seed, radius, pool=40):
    """``n`` target positions on the densest cells of ``loc``, at least one beam apart."""
    rng = np.random.default_rng(seed)
    cells = np.argsort(-loc.probdensity, kind="stable")[: pool * n]
    ra, dec = _cells_ra_dec(loc, cells)
    ra = ra + rng.normal(0, 0.05, ra.size)
    dec = dec + rng.normal(0, 0.05, dec.size)
    chosen = []
    v = np.stack([np.cos(np.radians(dec)) * np.cos(np.radians(ra)),
                  np.cos(np.radians(dec)) * np.sin(np.radians(ra)), np.sin(np.radians(dec))], -1)
    for j in range(ra.size):
        if not chosen or np.max(v[chosen] @ v[j]) < np.cos(np.radians(2 * radius / 60)):
            chosen.append(j)
        if len(chosen) == n:
            break
    ra, dec = ra[chosen], dec[chosen]
    if order == "nearest" and len(ra) > 1:
        seq, left = [0], list(range(1, len(ra)))
        while left:
            k = min(left, key=lambda j: great_circle_deg(ra[seq[-1]], dec[seq[-1]], ra[j], dec[j]))
            seq.append(k)
            left.remove(k)
        ra, dec = ra[seq], dec[seq]
    return ra, dec, rng


def make_plan(loc, n, *, method="piso", order="nearest", seed=0, radius=RADIUS_ARCMIN, calibrators=False,
              scheduled=None, skymap="map.fits", tmp_path=None, phase_every=5, pool=40):
    """A plan of ``n`` target beams (plus a far flux and a near phase calibrator), read back from JSON.

    Scheduled plans (default when there are calibrators) have UTC start/stop, LST, az/el, slews, a
    wait and a set-up, like ``piso plan`` writes them.
    """
    scheduled = calibrators if scheduled is None else scheduled
    ra, dec, rng = _targets(loc, n, order, seed, radius, pool)
    rows = []
    for i, (a, d) in enumerate(zip(ra, dec)):
        m = int(rng.integers(1, 6))
        off = rng.uniform(0, radius * 0.9, m) / 60
        pa = rng.uniform(0, 2 * np.pi, m)
        gal = {
            "id": [f"G{i:03d}{k}" for k in range(m)],
            "ra_deg": a + off * np.sin(pa) / np.cos(np.radians(d)),
            "dec_deg": d + off * np.cos(pa),
            "distance_mpc": rng.uniform(20, 200, m),
            "offset_arcmin": off * 60,
            "beam_response": rng.uniform(0.2, 1, m),
            "probability": rng.uniform(0.001, 0.01, m) * (1 - i / (2 * n)),
            "time_needed_s": rng.uniform(60, 240, m),
        }
        assert set(gal) == set(GALAXY_FIELDS)
        rows.append({"name": f"P{i + 1:03d}", "ra_deg": float(a), "dec_deg": float(d), "exposure_s": 240.0,
                     "probability": float(gal["probability"].sum()),
                     "beam_probability": float((gal["probability"] * gal["beam_response"]).sum()),
                     "galaxies": [{k: (gal[k][j] if k == "id" else float(gal[k][j])) for k in GALAXY_FIELDS}
                                  for j in range(m)]})
    if calibrators:
        c_ra, c_dec = float(np.mean(ra)) + 3.0, float(np.mean(dec)) + 2.0
        phase = {"name": "JPHASE", "ra_deg": c_ra, "dec_deg": c_dec, "exposure_s": 90.0, "probability": 0.0,
                 "beam_probability": 0.0, "galaxies": [], "kind": "phase"}
        flux = {"name": FLUX_CAL[0], "ra_deg": FLUX_CAL[1], "dec_deg": FLUX_CAL[2], "exposure_s": 420.0,
                "probability": 0.0, "beam_probability": 0.0, "galaxies": [], "kind": "flux"}
        seq = [dict(flux), dict(phase)]
        for i, r in enumerate(rows):
            seq.append(r)
            if (i + 1) % phase_every == 0:
                seq.append(dict(phase))
        rows = seq
    if scheduled:
        t = Time(START, scale="utc")
        prev = None
        for i, r in enumerate(rows):
            slew_deg = 0.0 if prev is None else float(great_circle_deg(prev["ra_deg"], prev["dec_deg"],
                                                                        r["ra_deg"], r["dec_deg"]))
            slew_s = 0.0 if prev is None else 6 + 2 * slew_deg
            wait_s = 300.0 if i == 4 else 0.0
            setup_s = 60.0 if i == 0 else 0.0
            t0 = t + (slew_s + wait_s + setup_s) * u.s
            t1 = t0 + r["exposure_s"] * u.s
            el0 = 40 - 2.0 * i / len(rows) * 10
            r.update(start_utc=t0.isot, stop_utc=t1.isot, slew_deg=slew_deg, slew_s=slew_s, wait_s=wait_s,
                     overhead_s=setup_s, az_start_deg=200.0 + i, el_start_deg=el0, az_end_deg=200.5 + i,
                     el_end_deg=el0 - 0.3,
                     lst_start_h=float(t0.sidereal_time("mean", longitude=VLA.lon).hour))
            r.setdefault("kind", "target")
            prev, t = r, t1
    summary = {"method": method, "telescope": "vla", "band": "S", "skymap": skymap,
               "beam_cut_radius_arcmin": radius}
    if scheduled:
        summary.update(start_utc=START, time_budget_s=27000.0, slew_in_budget=True)
    path = (tmp_path or _tmp()) / f"plan-{method}-{n}-{seed}-{int(calibrators)}-{np.random.randint(1e9)}.json"
    path.write_text(json.dumps({"summary": summary, "pointings": rows}, default=float))
    plan = Plan.read(path)
    plan.test_rows, plan.test_path = rows, path  # what was written, for independent checks
    return plan


def _tmp():
    import tempfile
    from pathlib import Path

    return Path(tempfile.mkdtemp(prefix="piso-plot-"))


@pytest.fixture(scope="module")
def gw170817():
    """The bundled GW170817 map (the shared GW170817_skymap.fits.gz as multi-order: quick to read)."""
    from importlib import resources

    return Localization.read(resources.files("piso") / "data" / "examples" / "GW170817.multiorder.fits")


@pytest.fixture(scope="module")
def s190425z(skymaps):
    return Localization.read(skymaps / "S190425z_bayestar.fits.gz")


def _axes(fig, label="sky"):
    return next(a for a in fig.axes if a.get_label() == label)


def _beams(ax):
    return [p for p in ax.patches if isinstance(p, SphericalCircle) and p.get_gid() == "beam"]


def _path(ax):
    return [c for c in ax.collections if isinstance(c, LineCollection) and c.get_gid() == "slew-path"]


def _gid(artists, gid):
    return [a for a in artists if a.get_gid() == gid]


def _renderer(fig):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return canvas.get_renderer()


def _check_sky(fig, plan, contour=True):
    """Beams on the targets, the path through every scan in order, the first target marked."""
    ax = _axes(fig)
    scans = planview.scans(plan)
    targets = planview.targets(plan)
    assert len(_beams(ax)) == len(targets)
    (path,) = _path(ax)
    segs = path.get_segments()
    assert len(segs) == len(scans) - 1
    px, py = ax.wcs.world_to_pixel_values([s.ra_deg for s in scans], [s.dec_deg for s in scans])
    for i, s in enumerate(segs):
        ok = np.isfinite(s).all(axis=1)
        if np.isfinite([px[i], py[i]]).all() and ok[0]:
            np.testing.assert_allclose(s[0], (px[i], py[i]), atol=1e-6)
        if np.isfinite([px[i + 1], py[i + 1]]).all() and ok[-1]:
            np.testing.assert_allclose(s[-1], (px[i + 1], py[i + 1]), atol=1e-6)
    (first,) = _gid(ax.get_lines(), "first-target")
    np.testing.assert_allclose(first.get_xdata(), [targets[0].ra_deg])
    np.testing.assert_allclose(first.get_ydata(), [targets[0].dec_deg])
    assert _gid(ax.collections, "credible-90") or not contour
    assert ax.coords[0].get_axislabel() and ax.coords[1].get_axislabel()
    return ax


def _inside_view(ax, ra, dec):
    px, py = ax.wcs.world_to_pixel_values(ra, dec)
    nx, ny = ax.header["NAXIS1"], ax.header["NAXIS2"]
    return np.isfinite(px) & (px >= -0.5) & (px <= nx - 0.5) & (py >= -0.5) & (py <= ny - 0.5)


def test_zoom_fits_the_targets_not_the_calibrators(gw170817, tmp_path):
    plan = make_plan(gw170817, 15, calibrators=True, tmp_path=tmp_path)
    bare = make_plan(gw170817, 15, tmp_path=tmp_path)  # the same targets, no calibrators
    fig = plot.plot_sky(plan, gw170817)
    ax = _check_sky(fig, plan)
    assert ax.name == "astro zoom"
    radius = plot.view_radius_deg(ax)
    assert radius == pytest.approx(plot.view_radius_deg(_axes(plot.plot_sky(bare, gw170817))), rel=1e-9)
    # 3C286 is ~50 deg away: far outside; the view is a few degrees across
    centre = ax.wcs.wcs.crval
    d_cal = great_circle_deg(centre[0], centre[1], FLUX_CAL[1], FLUX_CAL[2])
    assert d_cal > 40 and radius < 8
    # every target beam lies wholly inside the view
    for beam in _beams(ax):
        verts = ax.get_transform("world").inverted().transform(
            beam.get_transform().transform(beam.get_path().vertices))
        assert _inside_view(ax, verts[:, 0], verts[:, 1]).all()
    # beams at true size
    beam, p0 = _beams(ax)[0], planview.targets(plan)[0]
    verts = ax.get_transform("world").inverted().transform(beam.get_transform().transform(beam.get_path().vertices))
    np.testing.assert_allclose(great_circle_deg(p0.ra_deg, p0.dec_deg, verts[:, 0], verts[:, 1]) * 60,
                               RADIUS_ARCMIN, rtol=1e-6)
    # the flux calibrator: a labelled arrow at the edge pointing towards it, its distance in the label
    (label,) = [t for t in ax.texts if t.get_gid() == "calibrator-edge-label" and FLUX_CAL[0] in t.get_text()]
    assert FLUX_CAL[0] in label.get_text() and f"{d_cal:.0f}° away" in label.get_text()
    edges = _gid(ax.get_lines(), "calibrator-edge")
    assert edges
    toward = SkyCoord(centre[0] * u.deg, centre[1] * u.deg).directional_offset_by(
        SkyCoord(centre[0] * u.deg, centre[1] * u.deg).position_angle(SkyCoord(FLUX_CAL[1] * u.deg,
                                                                               FLUX_CAL[2] * u.deg)), 1 * u.deg)
    step = np.subtract(ax.wcs.world_to_pixel_values(toward.ra.deg, toward.dec.deg),
                       ax.wcs.world_to_pixel_values(centre[0], centre[1]))
    where = np.array([[e.get_xdata()[0] - 0.5, e.get_ydata()[0] - 0.5] for e in edges])
    cosines = where @ step / np.linalg.norm(step) / np.linalg.norm(where, axis=1)
    assert cosines.max() > 0.99  # one edge marker points at 3C286
    # calibrators have their own symbols
    assert _gid(ax.get_lines(), "calibrator-phase") and _gid(ax.get_lines(), "calibrator-flux")
    # whole-sky panel with the zoomed field outlined and the calibrators
    over = _axes(fig, "sky-overview")
    assert "mollweide" in over.name and _gid(over.get_lines(), "zoom-outline")
    assert FLUX_CAL[0] in [t.get_text() for t in over.texts]
    title = ax.get_title()
    assert "PISO" in title and "VLA S band" in title and f"{len(planview.targets(plan))} targets" in title
    out = plot.save(fig, tmp_path / "sky.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_contours_labelled_and_colour_bar_in_probability_per_deg2(gw170817):
    plan = make_plan(gw170817, 6)
    fig = plot.plot_sky(plan, gw170817, zoom=10.0)
    ax = _axes(fig)
    for level in (50, 90):
        assert _gid(ax.collections, f"credible-{level}")
    texts = {t.get_text() for t in ax.texts}
    assert {"50%", "90%"} <= texts
    cax = _axes(fig, "colorbar")
    assert cax.get_xlabel() == "probability per deg²"
    # the image is a density per deg²: integrated over the view's solid angle it gives the
    # probability of the cells whose centres fall in the view
    (im,) = [i for i in ax.get_images() if i.get_gid() == "probability"]
    dens = np.ma.filled(im.get_array(), 0.0)
    ny, nx = dens.shape
    x, y = np.meshgrid(np.arange(nx), np.arange(ny))
    ra, dec = ax.wcs.pixel_to_world_values(x, y)
    c = ax.wcs.wcs.crval
    cos_c = np.cos(np.radians(great_circle_deg(c[0], c[1], ra, dec)))
    pix_deg2 = abs(ax.header["CDELT1"] * ax.header["CDELT2"]) * cos_c**3  # gnomonic pixel solid angle
    cra, cdec = _cells_ra_dec(gw170817, np.arange(gw170817.uniq.size))
    inside = _inside_view(ax, cra, cdec)
    assert float(np.sum(dens * pix_deg2)) == pytest.approx(gw170817.probability()[inside].sum(), rel=0.02)
    # the 90 % contour encloses the 90 % credible area (small field: ~flat)
    (cs,) = _gid(ax.collections, "credible-90")
    polys = [q for path in cs.get_paths() for q in path.to_polygons()]
    px_area = sum(abs(0.5 * np.sum(q[:-1, 0] * q[1:, 1] - q[1:, 0] * q[:-1, 1])) for q in polys)
    assert px_area * abs(ax.header["CDELT1"] * ax.header["CDELT2"]) == pytest.approx(
        gw170817.area(0.9).value, rel=0.05)
    with pytest.raises(PisoError, match="contour"):
        plot.plot_sky(plan, gw170817, contours=[150])


def test_scan_numbers_do_not_collide(s190425z, tmp_path):
    plan = make_plan(s190425z, 90, calibrators=True, tmp_path=tmp_path, pool=4)
    fig = plot.plot_sky(plan, s190425z, zoom="zoom")
    renderer = _renderer(fig)
    for label in ("sky",):
        ax = _axes(fig, label)
        texts = [t for t in ax.texts if t.get_gid() == "scan-number"]
        assert len(texts) >= 10
        boxes = np.array([[b.x0, b.y0, b.x1, b.y1] for b in (t.get_window_extent(renderer) for t in texts)])
        x0, y0, x1, y1 = boxes.T
        overlap = ((x0[:, None] < x1[None, :]) & (x0[None, :] < x1[:, None])
                   & (y0[:, None] < y1[None, :]) & (y0[None, :] < y1[:, None]))
        np.fill_diagonal(overlap, False)
        assert not overlap.any()
        frame = ax.get_window_extent(renderer)
        assert (x0 >= frame.x0 - 1).all() and (x1 <= frame.x1 + 1).all()
        # each number sits beside its scan
        scans = planview.scans(plan)
        for t in texts:
            s = scans[int(t.get_text()) - 1]
            px, py = ax.wcs.world_to_pixel_values(s.ra_deg, s.dec_deg)
            np.testing.assert_allclose(t.xy, (px, py), atol=1e-6)


def test_path_arrows_follow_the_observing_order(gw170817, tmp_path):
    plan = make_plan(gw170817, 12, calibrators=True, tmp_path=tmp_path)
    ax = _axes(plot.plot_sky(plan, gw170817))
    (path,) = _path(ax)
    segs = path.get_segments()
    arrows = [t for t in ax.texts if t.get_gid() == "path-arrow"]
    assert len(arrows) >= 3
    for a in arrows:
        head, tail = np.asarray(a.xy), np.asarray(a.xyann)
        hits = [(k, j) for k, s in enumerate(segs) for j in range(1, len(s))
                if np.allclose(s[j], head) and np.allclose(s[j - 1], tail)]
        assert hits  # the arrow points from a vertex to the next one along the slew


def test_wide_targets_give_allsky_with_zoomed_inset(s190425z, tmp_path):
    plan = make_plan(s190425z, 20, tmp_path=tmp_path)
    ranked = make_plan(s190425z, 20, method="ranked", order="ranked", seed=1, tmp_path=tmp_path)
    # move the last 8 targets of each plan to the southern lobe of the map (dec < -20)
    cells = np.argsort(-s190425z.probdensity, kind="stable")
    cra, cdec = _cells_ra_dec(s190425z, cells[:200_000])
    south = np.flatnonzero(cdec < -20)[:400:25]
    for pl in (plan, ranked):
        for p, j in zip(pl.pointings[-8:], south[:8] if pl is plan else south[8:16]):
            p.ra_deg, p.dec_deg = float(cra[j]), float(cdec[j])
            p.galaxies["ra_deg"], p.galaxies["dec_deg"] = np.full(p.n_galaxies, p.ra_deg), np.full(
                p.n_galaxies, p.dec_deg)
    ra = [p.ra_deg for p in plan.pointings]
    dec = [p.dec_deg for p in plan.pointings]
    assert max(great_circle_deg(ra[0], dec[0], ra, dec)) > 60  # the two lobes
    fig = plot.plot_sky(plan, s190425z, other=ranked)
    ax = _axes(fig)
    assert "mollweide" in ax.name
    assert len(_beams(ax)) == 40
    assert sorted(len(p.get_segments()) for p in _path(ax)) == [19, 19]
    inset = _axes(fig, "sky-inset")
    assert inset.name == "astro zoom" and _gid(ax.get_lines(), "zoom-outline")
    n_in = int(inset.get_title().split()[1])
    allra = ra + [p.ra_deg for p in ranked.pointings]
    alldec = dec + [p.dec_deg for p in ranked.pointings]
    assert 0 < n_in <= int(_inside_view(inset, np.array(allra), np.array(alldec)).sum())
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any(t.startswith("PISO: 20 targets") for t in labels)
    assert any(t.startswith("galaxy-ranked: 20 targets") for t in labels)
    plot.save(fig, tmp_path / "wide.png")


def test_allsky_path_breaks_at_the_map_edge(s190425z, tmp_path):
    """A slew across the edge of the Mollweide map is split, not drawn across the sky."""
    plan = make_plan(s190425z, 3, tmp_path=tmp_path)
    edge = (plot._allsky_centre(s190425z, np.array([])) + 180.0) % 360.0
    for p, dra in zip(plan.pointings, (-2.0, 2.0, 4.0)):
        p.ra_deg, p.dec_deg = (edge + dra) % 360.0, 10.0
    ax = _axes(plot.plot_sky(plan, s190425z, zoom="allsky"))
    assert "mollweide" in ax.name
    (path,) = _path(ax)
    assert len(path.get_segments()) == 2
    first, second = (q.vertices for q in path.get_paths())
    assert np.isnan(first).any()
    assert not np.isnan(second).any()
    finite = first[np.isfinite(first).all(axis=1)]
    assert np.max(np.hypot(*np.diff(finite, axis=0).T)) > 0.5 * ax.header["NAXIS1"]
    # no arrow spans the gap
    for a in (t for t in ax.texts if t.get_gid() == "path-arrow"):
        assert np.hypot(*np.subtract(a.xy, a.xyann)) < 0.25 * ax.header["NAXIS1"]


def test_zoom_radius_centre_and_bad_arguments(gw170817):
    plan = make_plan(gw170817, 2)
    for bad in ("huge", -1, 120):
        with pytest.raises(PisoError, match="zoom"):
            plot.plot_sky(plan, gw170817, zoom=bad)
    with pytest.raises(PisoError, match="centre"):
        plot.plot_sky(plan, gw170817, center="nowhere")
    ax = _axes(plot.plot_sky(plan, gw170817, zoom=2.0, center="13h09m48s -23d22m53s"))
    assert plot.view_radius_deg(ax) == pytest.approx(2.0, rel=0.02)
    np.testing.assert_allclose(ax.wcs.wcs.crval, [197.45, -23.3814], atol=1e-3)
    # astropy angles at the boundary
    ax = _axes(plot.plot_sky(plan, gw170817, zoom=90 * u.arcmin, center=SkyCoord(197.45 * u.deg, -23.38 * u.deg),
                             radius_arcmin=0.2 * u.deg))
    assert plot.view_radius_deg(ax) == pytest.approx(1.5, rel=0.02)
    beam = _beams(ax)[0]
    verts = ax.get_transform("world").inverted().transform(beam.get_transform().transform(beam.get_path().vertices))
    p0 = planview.targets(plan)[0]
    np.testing.assert_allclose(great_circle_deg(p0.ra_deg, p0.dec_deg, verts[:, 0], verts[:, 1]), 0.2, rtol=1e-6)
    with pytest.raises(PisoError, match="angle"):
        plot.plot_sky(plan, gw170817, zoom=3 * u.s)


def test_sky_reads_map_named_in_summary_and_radius_argument(skymaps, tmp_path):
    small = skymaps / "S230518hbayestar.multiorder.fits"  # quick to read
    plan = make_plan(Localization.read(small), 4, skymap=str(small), tmp_path=tmp_path)
    del plan.summary["beam_cut_radius_arcmin"]
    with pytest.raises(PisoError, match="radius_arcmin"):
        plot.plot_sky(plan)
    fig = plot.plot_sky(plan, radius_arcmin=5.0, show_galaxies=False)
    ax = _check_sky(fig, plan, contour=False)  # the small view lies inside the 90 % region
    assert _gid(ax.get_images(), "probability")  # the map named in the summary was read
    assert not _gid(ax.collections, "galaxies")


def test_cumulative_against_block_time_and_pointings(gw170817, tmp_path):
    piso_plan = make_plan(gw170817, 12, calibrators=True, tmp_path=tmp_path)
    ranked = make_plan(gw170817, 12, method="ranked", order="ranked", calibrators=True, tmp_path=tmp_path)
    fig = plot.plot_cumulative([piso_plan, ranked])
    ax_t, ax_n, ax_s = fig.axes
    for plan, color in zip([piso_plan, ranked], ["tab:blue", "tab:red"]):
        (lt,) = [ln for ln in ax_t.get_lines() if ln.get_gid() == "cumulative-probability-time"
                 and ln.get_color() == color]
        (ln_,) = [ln for ln in ax_n.get_lines() if ln.get_gid() == "cumulative-probability"
                  and ln.get_color() == color]
        (ls,) = [ln for ln in ax_s.get_lines() if ln.get_gid() == "cumulative-slew" and ln.get_color() == color]
        targets = [r for r in plan.test_rows if r["kind"] == "target"]
        last_stop = Time(targets[-1]["stop_utc"])
        assert lt.get_xdata()[-1] == pytest.approx((last_stop - Time(START)).sec / 3600, abs=1e-6)
        assert lt.get_ydata()[-1] == pytest.approx(plan.probability, rel=1e-12)
        assert np.all(np.diff(lt.get_xdata()) >= 0) and np.all(np.diff(lt.get_ydata()) >= 0)
        assert list(ln_.get_xdata()) == list(range(len(targets) + 1))
        all_scans = planview.scans(plan)
        expected = sum(great_circle_deg(a.ra_deg, a.dec_deg, b.ra_deg, b.dec_deg)
                       for a, b in zip(all_scans, all_scans[1:]))
        assert ls.get_ydata()[-1] == pytest.approx(expected, rel=1e-9)
        assert list(ls.get_xdata()) == list(range(1, len(all_scans) + 1))
    # the two methods are told apart by line style too
    styles = {ln.get_linestyle() for ln in ax_n.get_lines() if ln.get_gid() == "cumulative-probability"}
    assert len(styles) == 2
    _renderer(fig)
    for a in (ax_n, ax_s):  # counts have integer ticks
        ticks = [t for t in a.get_xticks() if a.get_xlim()[0] <= t <= a.get_xlim()[1]]
        assert ticks and all(float(t).is_integer() for t in ticks)
    plot.save(fig, tmp_path / "cumulative.pdf")
    assert (tmp_path / "cumulative.pdf").read_bytes()[:4] == b"%PDF"


def test_timeline_scans_at_their_utc_and_lst(gw170817, tmp_path):
    from piso.telescopes import get_telescope

    plan = make_plan(gw170817, 8, calibrators=True, tmp_path=tmp_path)
    epoch2 = make_plan(gw170817, 5, calibrators=True, seed=3, tmp_path=tmp_path)
    fig = plot.plot_timeline([plan, epoch2])
    axes = [a for a in fig.axes if a.get_ylabel() == "Elevation (deg)"]
    assert len(axes) == 2
    ax = axes[0]
    scans = planview.scans(plan)
    lines = [ln for ln in ax.get_lines() if (ln.get_gid() or "").startswith("scan-")]
    assert len(lines) == len(scans)
    day0 = Time(START[:10] + "T00:00:00")
    kinds = {"target": "tab:blue", "flux": "goldenrod", "phase": "tab:green"}
    for ln, p in zip(lines, plan.test_rows):
        t0, t1 = Time(p["start_utc"]), Time(p["stop_utc"])
        np.testing.assert_allclose(ln.get_xdata(), [(t0 - day0).sec / 3600, (t1 - day0).sec / 3600], atol=1e-6)
        np.testing.assert_allclose(ln.get_ydata(), [p["el_start_deg"], p["el_end_deg"]])
        assert ln.get_color() == kinds[p["kind"]]
    (lim,) = _gid(ax.get_lines(), "elevation-limit")
    assert lim.get_ydata()[0] == pytest.approx(get_telescope("vla").elevation_limit.to_value(u.deg))
    edges = sorted(ln.get_xdata()[0] for ln in _gid(ax.get_lines(), "block-edge"))
    start_h = (Time(START) - day0).sec / 3600
    np.testing.assert_allclose(edges, [start_h, start_h + 7.5])
    assert _gid(ax.patches, "wait")  # the 300 s wait is drawn
    # the LST axis agrees with astropy's mean sidereal time at the VLA at every scan start
    (top,) = [c for c in ax.child_axes if hasattr(c, "_functions")]
    fwd = top._functions[0]
    for p in plan.test_rows:
        t0 = Time(p["start_utc"])
        lst = t0.sidereal_time("mean", longitude=VLA.lon).hour
        assert (float(fwd((t0 - day0).sec / 3600)) - lst + 12) % 24 - 12 == pytest.approx(0, abs=2e-3)
    plot.save(fig, tmp_path / "timeline.png")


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
    for fig in (plot.plot_sky(empty, gw170817), plot.plot_sky(empty), plot.plot_cumulative([empty]),
                plot.plot_timeline([empty])):
        texts = [t.get_text() for a in fig.axes for t in a.texts]
        assert "no pointings" in texts
        plot.save(fig, tmp_path / f"empty{len(list(tmp_path.iterdir()))}.png")


def test_figures_do_not_touch_pyplot(gw170817, tmp_path):
    import matplotlib.pyplot as plt

    before = plt.get_fignums()
    plan = make_plan(gw170817, 3, calibrators=True, tmp_path=tmp_path)
    plot.plot_sky(plan, gw170817)
    plot.plot_cumulative([plan])
    plot.plot_timeline([plan])
    assert plt.get_fignums() == before


def test_user_axes(gw170817, tmp_path):
    import ligo.skymap.plot  # noqa: F401
    from matplotlib.figure import Figure

    plan = make_plan(gw170817, 5, tmp_path=tmp_path)
    fig = Figure(figsize=(5, 5))
    ax = fig.add_subplot(projection="astro zoom", center="197.45d -23.4d", radius="3 deg", label="sky")
    assert plot.plot_sky(plan, gw170817, ax=ax) is fig
    _check_sky(fig, plan)
    assert ax.get_legend() is not None
    with pytest.raises(PisoError, match="astro"):
        plot.plot_sky(plan, gw170817, ax=Figure().add_subplot())


def test_plot_cli_options(tmp_path, skymaps):
    from piso.cli import main

    small = skymaps / "S230518hbayestar.multiorder.fits"  # quick to read
    loc = Localization.read(small)
    plan = make_plan(loc, 6, calibrators=True, tmp_path=tmp_path, skymap=str(small))
    c_ra, c_dec = plan.test_rows[3]["ra_deg"], plan.test_rows[3]["dec_deg"]
    src = plan.test_path
    out = {k: tmp_path / f"{k}.png" for k in ("sky", "cum", "time")}
    assert main(["plot", str(src), "--sky", str(out["sky"]), "--cumulative", str(out["cum"]), "--timeline",
                 str(out["time"]), "--zoom-radius", "2deg", "--center", f"{c_ra} {c_dec}", "--contour", "50", "90",
                 "--dpi", "50"]) == 0
    from matplotlib.image import imread

    h, w = imread(out["sky"]).shape[:2]
    fig = plot.plot_sky(Plan.read(src), loc, zoom=2.0, center=(c_ra, c_dec))
    assert (w, h) == (round(fig.get_figwidth() * 50), round(fig.get_figheight() * 50))
    assert main(["plot", str(src), "--sky", str(out["sky"])]) == 2  # exists, no --force
