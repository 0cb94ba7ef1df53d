"""Tests of piso.localization against independent computations on real sky maps."""

import time
import warnings

import astropy.units as u
import astropy_healpix as ah
import healpy as hp
import numpy as np
import pytest
from astropy.coordinates import SkyCoord
from astropy.io import fits
from astropy.table import Table
from ligo.skymap import moc
from ligo.skymap.distance import (
    conditional_pdf,
    conditional_ppf,
    parameters_to_marginal_moments,
    parameters_to_moments,
)
from ligo.skymap.io import read_sky_map
from scipy.integrate import quad
from scipy.stats import norm as normal

from piso.errors import PisoError
from piso.localization import Localization, PisoWarning, _r2_gauss_antiderivative

FLAT_3D = "S190425z_bayestar.fits.gz"  # flat NESTED NSIDE 256, 3D
RING_2D = "S200129m-3-Initial.fits.gz"  # flat RING NSIDE 128, 2D
MOC_3D = "S230518hbayestar.multiorder.fits"  # multi-order, orders 4-9


def sample_points(table, n, rng):
    """Draw (ra, dec, distance) from a multi-order sky map's own distribution.

    ``table`` has UNIQ, PROBDENSITY and (optionally) DISTMU/DISTSIGMA/DISTNORM
    columns. Cells are drawn by probability (3D: only cells with distance
    information), positions uniformly in the HEALPix (dx, dy) parametrisation of
    the cell, distances from the ansatz by ligo.skymap's conditional_ppf.
    """
    uniq = np.asarray(table["UNIQ"], dtype=np.int64)
    order, ipix = moc.uniq2nest(uniq)
    order = order.astype(np.int64)  # uniq2nest gives int8
    prob = np.asarray(table["PROBDENSITY"]) * moc.uniq2pixarea(uniq)
    has_dist = "DISTMU" in table.dtype.names
    if has_dist:
        mu = np.asarray(table["DISTMU"])
        sigma = np.asarray(table["DISTSIGMA"])
        dnorm = np.asarray(table["DISTNORM"])
        prob = np.where(np.isfinite(mu) & (dnorm > 0), prob, 0)
    cells = rng.choice(uniq.size, size=n, p=prob / prob.sum())
    lon, lat = ah.healpix_to_lonlat(
        ipix[cells], ah.level_to_nside(order[cells]), dx=rng.random(n), dy=rng.random(n), order="nested"
    )
    ra, dec = lon.to_value(u.deg), lat.to_value(u.deg)
    if not has_dist:
        return ra, dec, None
    r = conditional_ppf(rng.random(n), mu[cells], sigma[cells], dnorm[cells])
    return ra, dec, r


@pytest.fixture(scope="module")
def moc_map(skymaps):
    return Localization.read(skymaps / MOC_3D)


@pytest.fixture(scope="module")
def moc_table(skymaps):
    return read_sky_map(skymaps / MOC_3D, moc=True)


# ---------------------------------------------------------------- the ansatz


@pytest.mark.parametrize("mu,sigma", [(100.0, 20.0), (40.0, 7.5), (-30.0, 80.0), (3.0, 500.0)])
def test_antiderivative_by_quadrature(mu, sigma):
    """F(zb) - F(za) equals the integral of r^2 phi((r - mu)/sigma)/sigma over [ra, rb]."""
    for ra, rb in [(0.0, mu + 2 * sigma), (max(0.0, mu - sigma), mu + 0.5 * sigma), (0.0, np.inf)]:
        if rb <= ra:
            continue
        expected = quad(lambda r: r**2 * normal.pdf((r - mu) / sigma) / sigma, ra, rb)[0]
        za, zb = (ra - mu) / sigma, (rb - mu) / sigma
        got = _r2_gauss_antiderivative(np.float64(zb), mu, sigma) - _r2_gauss_antiderivative(
            np.float64(za), mu, sigma
        )
        assert got == pytest.approx(expected, rel=1e-9)
    # DISTNORM normalises the r >= 0 integral to one
    norm = parameters_to_moments(mu, sigma)[2]
    total = _r2_gauss_antiderivative(np.inf, mu, sigma) - _r2_gauss_antiderivative(-mu / sigma, mu, sigma)
    assert norm * total == pytest.approx(1, rel=1e-9)


# ------------------------------------------------------------ pixel lookups


def test_flat_volume_density_matches_conditional_pdf(skymaps):
    """Flat NESTED map: dP/dV = PROB/ΔΩ · conditional_pdf/r² by astropy-healpix lookup."""
    path = skymaps / FLAT_3D
    loc = Localization.read(path)
    assert loc.is_3d and loc.meta["ordering"] == "NESTED" and loc.meta["nside"] == 256
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prob, mu, sigma, dnorm = hp.read_map(path, field=(0, 1, 2, 3), nest=True)
    nside = hp.npix2nside(prob.size)
    rng = np.random.default_rng(42)
    ra, dec, r = sample_points(Table({"UNIQ": loc.uniq, "PROBDENSITY": loc.probdensity,
                                      "DISTMU": loc.distmu, "DISTSIGMA": loc.distsigma,
                                      "DISTNORM": loc.distnorm}), 3000, rng)
    # plus points anywhere on the sky and at any distance
    ra = np.concatenate([ra, rng.uniform(0, 360, 3000)])
    dec = np.concatenate([dec, np.rad2deg(np.arcsin(rng.uniform(-1, 1, 3000)))])
    r = np.concatenate([r, rng.uniform(1, 600, 3000)])
    ipix = ah.HEALPix(nside, order="nested").lonlat_to_healpix(ra * u.deg, dec * u.deg)
    rho_omega = prob[ipix] / hp.nside2pixarea(nside)
    with np.errstate(invalid="ignore"):
        expected = np.nan_to_num(rho_omega * conditional_pdf(r, mu[ipix], sigma[ipix], dnorm[ipix]) / r**2)
    got = loc.volume_density(ra, dec, r)
    np.testing.assert_allclose(loc.sky_density(ra, dec), rho_omega, rtol=1e-12)
    np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-15 * expected.max())
    assert np.count_nonzero(expected > 0) > 3000


@pytest.mark.parametrize(
    "name", [MOC_3D, "GW190814_PublicationSamples.multiorder.fits", "S200105ae.fits.gz"]
)
def test_multiorder_lookup_matches_rasterized(skymaps, name):
    """Multi-order map: same densities as the map rasterized by ligo.skymap at its finest order."""
    table = read_sky_map(skymaps / name, moc=True)
    loc = Localization.read(skymaps / name)
    assert loc.meta["ordering"] == "NUNIQ"
    flat = moc.rasterize(table)
    nside = hp.npix2nside(len(flat))
    rng = np.random.default_rng(7)
    ra, dec, r = sample_points(table, 4000, rng)
    ipix = ah.HEALPix(nside, order="nested").lonlat_to_healpix(ra * u.deg, dec * u.deg)
    row = flat[ipix]
    np.testing.assert_array_equal(loc.sky_density(ra, dec), row["PROBDENSITY"])
    expected = row["PROBDENSITY"] * conditional_pdf(r, row["DISTMU"], row["DISTSIGMA"], row["DISTNORM"]) / r**2
    np.testing.assert_allclose(loc.volume_density(ra, dec, r), expected, rtol=1e-6, atol=1e-15 * expected.max())


def test_cell_index_contains_point(moc_map):
    """The found cell's UNIQ equals the point's own pixel at that cell's order."""
    rng = np.random.default_rng(3)
    ra = rng.uniform(0, 360, 20000)
    dec = np.rad2deg(np.arcsin(rng.uniform(-1, 1, 20000)))
    i = moc_map.cell_index(ra, dec)
    order = moc.uniq2nest(moc_map.uniq[i])[0].astype(np.int64)
    ipix = hp.ang2pix(2**order, ra, dec, lonlat=True, nest=True)
    np.testing.assert_array_equal(moc_map.uniq[i], 4 * 4**order + ipix)
    # invalid coordinates -> -1 / NaN, never an exception
    np.testing.assert_array_equal(moc_map.cell_index([np.nan, 10, 10], [0, 95, np.inf]), [-1, -1, -1])
    assert np.all(np.isnan(moc_map.volume_density([np.nan, 10], [0, 0], [100, np.nan])))
    assert moc_map.volume_density(10, 0, -5.0) == 0


def test_lookup_speed(moc_map):
    rng = np.random.default_rng(0)
    ra, dec = rng.uniform(0, 360, 100_000), rng.uniform(-90, 90, 100_000)
    moc_map.cell_index(ra[:10], dec[:10])
    t0 = time.perf_counter()
    moc_map.volume_density(ra, dec, np.full(ra.size, 200.0))
    assert time.perf_counter() - t0 < 0.5  # ~0.02 s measured


def test_ring_and_nested_give_identical_lookups(skymaps, tmp_path):
    path = skymaps / RING_2D
    with fits.open(path) as hdul:
        assert hdul[1].header["ORDERING"] == "RING"
    loc_ring = Localization.read(path)
    assert not loc_ring.is_3d and loc_ring.meta["ordering"] == "RING"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prob_ring = hp.read_map(path, nest=False)
    nside = hp.npix2nside(prob_ring.size)
    nested_path = tmp_path / "nested.fits"
    prob_nest = hp.reorder(prob_ring, r2n=True)
    hp.write_map(nested_path, prob_nest, nest=True, column_names=["PROB"], dtype=np.float64)
    loc_nest = Localization.read(nested_path)
    assert loc_nest.meta["ordering"] == "NESTED"
    np.testing.assert_array_equal(loc_ring.uniq, loc_nest.uniq)
    np.testing.assert_allclose(loc_ring.probdensity, loc_nest.probdensity, rtol=1e-7)

    rng = np.random.default_rng(5)
    ra, dec = rng.uniform(0, 360, 20000), np.rad2deg(np.arcsin(rng.uniform(-1, 1, 20000)))
    np.testing.assert_array_equal(loc_ring.cell_index(ra, dec), loc_nest.cell_index(ra, dec))
    expected = prob_ring[hp.ang2pix(nside, ra, dec, lonlat=True, nest=False)] / hp.nside2pixarea(nside)
    np.testing.assert_allclose(loc_ring.sky_density(ra, dec), expected, rtol=1e-6)
    np.testing.assert_array_equal(loc_ring.in_credible_area(ra, dec), loc_nest.in_credible_area(ra, dec))


# ----------------------------------------------------- credible regions vs crossmatch


def _crossmatch_check(loc, table, rng, n=3000):
    from ligo.skymap.postprocess.crossmatch import crossmatch

    ra, dec, r = sample_points(table, n, rng)
    coords = SkyCoord(ra * u.deg, dec * u.deg, r * u.Mpc)
    res = crossmatch(table, coords, contours=(0.5, 0.9))
    # sky density: same cell, same number
    np.testing.assert_allclose(loc.sky_density(ra, dec), res.probdensity, rtol=1e-12)
    # volume density: crossmatch evaluates it on a 1000-step distance grid
    rel = np.abs(loc.volume_density(ra, dec, r) / res.probdensity_vol - 1)
    assert np.median(rel) < 0.02 and np.percentile(rel, 90) < 0.05
    # 90 % volume membership: disagreement only near the boundary
    ours = loc.in_credible_volume(ra, dec, r, 0.9)
    theirs = res.searched_prob_vol <= 0.9
    assert np.mean(ours != theirs) < 0.01
    # MC check of the threshold itself: ~90 % of draws fall inside
    assert np.mean(ours) == pytest.approx(0.9, abs=4 * np.sqrt(0.09 / n))
    for level, vol, area in zip((0.5, 0.9), res.contour_vols, res.contour_areas):
        assert loc.credible_volume(level).to_value(u.Mpc**3) == pytest.approx(vol, rel=0.03)
        assert loc.area(level).to_value(u.deg**2) == pytest.approx(area, rel=0.005)
    return rel, np.mean(ours != theirs)


def test_crossmatch_agreement_multiorder(moc_map, moc_table):
    _crossmatch_check(moc_map, moc_table, np.random.default_rng(11))


def test_crossmatch_agreement_flat(skymaps):
    loc = Localization.read(skymaps / FLAT_3D)
    table = Table(
        {"UNIQ": loc.uniq, "PROBDENSITY": loc.probdensity, "DISTMU": loc.distmu,
         "DISTSIGMA": loc.distsigma, "DISTNORM": loc.distnorm}
    )
    _crossmatch_check(loc, table, np.random.default_rng(12))


def test_credible_volume_search_restriction_is_exact(moc_map, monkeypatch):
    import piso.localization as mod

    rho, vol = moc_map.volume_density_threshold(0.9), moc_map.credible_volume(0.9)
    full = Localization(moc_map.uniq, moc_map.probdensity, moc_map.distmu, moc_map.distsigma,
                        moc_map.distnorm, path="full")
    monkeypatch.setattr(mod, "_SEARCH_LEVEL", 1 - 1e-15)
    assert full.volume_density_threshold(0.9) == pytest.approx(rho, rel=1e-9)
    assert full.credible_volume(0.9).value == pytest.approx(vol.value, rel=1e-9)


def test_credible_volume_probability_by_grid(moc_map):
    """P(dP/dV >= rho*) = level and the volume, by brute force on per-cell distance grids."""
    level = 0.5
    rho = moc_map.volume_density_threshold(level)
    mu, sigma, dnorm = moc_map.distmu, moc_map.distsigma, moc_map.distnorm
    cells = np.flatnonzero(np.isfinite(mu) & (dnorm > 0) & moc_map.credible_area_cells(0.999))
    t = np.linspace(-9, 9, 3001)
    prob = vol = 0.0
    for c in np.array_split(cells, 10):  # keep memory small
        edges = np.maximum(mu[c, None] + sigma[c, None] * t, 0)
        mid = 0.5 * (edges[:, 1:] + edges[:, :-1])
        dens = moc_map.probdensity[c, None] * dnorm[c, None] * normal.pdf(mid, mu[c, None], sigma[c, None])
        dv = moc_map.pixel_area_sr[c, None] * np.diff(edges**3, axis=1) / 3
        inside = dens >= rho
        prob += np.sum((dens * dv)[inside])
        vol += np.sum(dv[inside])
    assert prob == pytest.approx(level, abs=1e-3)
    assert moc_map.credible_volume(level).value == pytest.approx(vol, rel=2e-3)


def test_area_and_distance_summary(moc_map, moc_table):
    cells = moc_map.credible_area_cells(0.9)
    p = moc_map.probability()
    last = np.flatnonzero(cells)[np.argmin(moc_map.probdensity[cells])]  # lowest density inside
    assert p[cells].sum() >= 0.9 and p[cells].sum() - p[last] < 0.9
    assert np.all(moc_map.probdensity[~cells] <= moc_map.probdensity[last])
    assert p.sum() == pytest.approx(1, abs=1e-6)
    mean, std = moc_map.distance_summary()
    assert mean.unit == u.Mpc and mean.value == pytest.approx(moc_table.meta["distmean"])
    no_header = Localization(moc_map.uniq, moc_map.probdensity, moc_map.distmu, moc_map.distsigma,
                             moc_map.distnorm)
    ok = np.isfinite(moc_map.distmu)
    expected = parameters_to_marginal_moments(p[ok], moc_map.distmu[ok], moc_map.distsigma[ok])
    assert [x.value for x in no_header.distance_summary()] == pytest.approx(expected, rel=1e-9)


# -------------------------------------------------------------- 2D maps, bad input


def test_2d_map(skymaps):
    loc = Localization.read(skymaps / "bayestar_gstlal_C01.fits.gz")
    assert not loc.is_3d
    with pytest.raises(PisoError, match="bayestar_gstlal_C01.fits.gz has no distance layers"):
        loc.volume_density(10, 10, 100)
    with pytest.raises(PisoError, match="no distance layers"):
        loc.credible_volume()
    assert 100 < loc.area(0.9).to_value(u.deg**2) < 1000


def _bintable(path, columns, header=None):
    hdu = fits.BinTableHDU.from_columns(
        [fits.Column(name=k, format="D", array=v) for k, v in columns.items()]
    )
    for k, v in (header or {}).items():
        hdu.header[k] = v
    hdu.writeto(path)
    return path


def test_bad_files(tmp_path):
    cases = {}
    text = tmp_path / "notes.fits"
    text.write_text("this is not a FITS file\n")
    cases[text] = "not a FITS file"
    cases[tmp_path / "missing.fits"] = "no such file"
    cases[_bintable(tmp_path / "plain_table.fits", {"RA": np.arange(12.0)})] = "not a HEALPix sky map"
    image = tmp_path / "image.fits"
    fits.PrimaryHDU(np.zeros((4, 4))).writeto(image)
    cases[image] = "not a HEALPix sky map"
    cases[_bintable(tmp_path / "npix.fits", {"PROB": np.full(10, 0.1)})] = "not 12 NSIDE"
    nan = np.full(12, 1 / 12)
    nan[3] = np.nan
    cases[_bintable(tmp_path / "nan.fits", {"PROB": nan}, {"ORDERING": "NESTED"})] = "NaN"
    cases[_bintable(tmp_path / "sum.fits", {"PROB": np.full(12, 0.5)}, {"ORDERING": "NESTED"})] = "sum to 6"
    cases[tmp_path] = "not a file"
    for path, message in cases.items():
        with pytest.raises(PisoError, match=message) as info:
            Localization.read(path)
        assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_slightly_unnormalised_map_warns_and_renormalises(tmp_path):
    path = _bintable(tmp_path / "off.fits", {"PROB": np.full(12, 1.005 / 12)}, {"ORDERING": "RING"})
    with pytest.warns(PisoWarning, match="renormalised"):
        loc = Localization.read(path)
    assert loc.probability().sum() == pytest.approx(1, abs=1e-12)
    assert loc.uniq.tolist() == list(range(4, 16))


def test_flat_map_merge_is_lossless(skymaps):
    """A flat map read by piso and re-rasterized by ligo.skymap gives back the file's pixels."""
    path = skymaps / FLAT_3D
    loc = Localization.read(path)
    assert loc.uniq.size < 12 * 256**2  # cells were merged
    (prob, mu, sigma, dnorm), _ = read_sky_map(path, moc=False, nest=True, distances=True)
    table = Table({"UNIQ": loc.uniq, "PROBDENSITY": loc.probdensity, "DISTMU": loc.distmu,
                   "DISTSIGMA": loc.distsigma, "DISTNORM": loc.distnorm})
    flat = moc.rasterize(table, order=8)
    np.testing.assert_allclose(flat["PROBDENSITY"] * hp.nside2pixarea(256), prob, rtol=1e-14)
    np.testing.assert_array_equal(flat["DISTMU"], mu)
    np.testing.assert_array_equal(flat["DISTNORM"], dnorm)


def test_gw170817_contains_ngc4993(skymaps):
    """NSIDE-1024 flat map: the host NGC 4993 is inside the 90 % area and volume."""
    loc = Localization.read(skymaps / "GW170817_skymap.fits.gz")
    assert loc.meta["nside"] == 1024 and loc.meta["objid"] == "GW170817"
    ra, dec, dist = 197.4488, -23.3839, 40.7  # 50MGC position and best distance
    assert loc.in_credible_area(ra, dec, 0.9)[()] and loc.in_credible_volume(ra, dec, dist, 0.9)[()]
    assert 10 < loc.area(0.9).to_value(u.deg**2) < 40
    assert 100 < loc.credible_volume(0.9).to_value(u.Mpc**3) < 1000
    mean, std = loc.distance_summary()
    assert mean.to_value(u.Mpc) == pytest.approx(38.0, abs=0.1)


def _blocky_rows(rng, order, specials):
    """Big-endian FITS-like rows of a flat NESTED map made of uniform blocks of random sizes,
    with groups of four siblings that differ only by ``specials`` (NaN, -0.0, ...)."""
    npix = 12 * 4**order
    rows = np.zeros(npix, dtype=[("PROB", ">f8"), ("DISTMU", ">f8"), ("DISTSIGMA", ">f8")])
    start = 0
    while start < npix:
        size = 4 ** int(rng.integers(0, order + 1))
        while start % size:
            size //= 4
        size = min(size, npix - start)
        for name in rows.dtype.names:
            rows[name][start:start + size] = rng.choice([0.5, 1.0, 2.0, 3.0])
        start += size
    for value in specials:  # a group of 4 siblings otherwise equal: NaN in all four, or one -0.0
        for _ in range(int(rng.integers(1, 4))):
            g = 4 * int(rng.integers(0, npix // 4))
            rows[g:g + 4] = rows[g]
            name = rows.dtype.names[int(rng.integers(0, 3))]
            rows[name][g:g + 4] = 0.0 if value == 0 else value
            rows[name][g + int(rng.integers(0, 4))] = value
    return rows


@pytest.mark.parametrize("specials", [(), (np.nan,), (-0.0,), (0.0, -0.0), (np.nan, -0.0, np.inf)])
def test_flat_to_moc_bit_patterns_give_the_float_cells(specials):
    """The raw reader's first merge level compares bit patterns: the same cells as comparing
    native floats, also with NaN (equal bits, not equal) and -0.0 (unequal bits, equal)."""
    from piso.localization import _flat_to_moc

    rng = np.random.default_rng(len(specials) + 7)
    for order in (1, 2, 3):
        rows = _blocky_rows(rng, order, specials)
        npix = rows.size
        floats = [rows[n].astype(np.float64) for n in rows.dtype.names]
        words = rows.view(np.uint8).view(np.uint64).reshape(npix, 3)
        ref_uniq, ref_cols = _flat_to_moc(floats, npix)
        uniq, cols = _flat_to_moc([rows[n] for n in rows.dtype.names], npix, words)
        assert np.array_equal(uniq, ref_uniq)
        assert ref_uniq.size < npix or specials  # blocks do merge
        for a, b in zip(cols, ref_cols):
            assert a.dtype == np.float64 and np.array_equal(a, b, equal_nan=True)
            assert np.array_equal(np.signbit(a), np.signbit(b))
