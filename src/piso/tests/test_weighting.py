"""Tests of piso.weighting (galaxy weights and galaxy-weighted probabilities)."""

from functools import lru_cache
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from ligo.skymap.io import read_sky_map

from piso.errors import PisoError
from piso.localization import Localization
from piso.tests.conftest import shared_data_dir
from piso.tests.test_localization import sample_points
from piso.weighting import (
    WEIGHT_SCHEMES,
    GalaxyProbabilities,
    PisoWarning,
    galaxy_probabilities,
    galaxy_weights,
    parse_scheme,
)

MAP_3D = "S230518hbayestar.multiorder.fits"
MAP_2D = "bayestar_gstlal_C01.fits.gz"


class Catalog(SimpleNamespace):
    """Minimal stand-in for piso.catalogs.GalaxyCatalog (duck typing)."""

    def __len__(self):
        return len(self.ra_deg)

    def lum_b(self):
        return self.lum_b_lsun

    def lum_k(self):
        return self.lum_k_lsun


def catalog(ra, dec, dist, mass=None, sfr=None, lum_b=None, lum_k=None, name="test catalog"):
    def column(x):
        return np.full(len(ra), np.nan) if x is None else np.asarray(x, float)

    return Catalog(
        name=name,
        ra_deg=column(ra),
        dec_deg=column(dec),
        distance_mpc=column(dist),
        mass_msun=column(mass),
        sfr_msun_yr=column(sfr),
        lum_b_lsun=column(lum_b),
        lum_k_lsun=column(lum_k),
        id=np.arange(len(ra)),
    )


@lru_cache(maxsize=None)
def load_3d():
    """(Localization, catalog of 500 galaxies drawn from the map plus 100 far away)."""
    path = shared_data_dir() / "skymaps" / MAP_3D
    if not path.exists():
        pytest.skip(f"shared data not found at {path}")
    loc = Localization.read(path)
    rng = np.random.default_rng(2019)
    ra, dec, r = sample_points(read_sky_map(path, moc=True), 500, rng)
    ra = np.concatenate([ra, rng.uniform(0, 360, 100)])
    dec = np.concatenate([dec, rng.uniform(-90, 90, 100)])
    r = np.concatenate([r, rng.uniform(1, 2000, 100)])
    mass = 10 ** rng.uniform(8, 11.5, r.size)
    sfr = 10 ** rng.uniform(-2, 1, r.size)
    mass[::7] = np.nan
    return loc, catalog(ra, dec, r, mass=mass, sfr=sfr, name="synthetic")


# ---------------------------------------------------------------- schemes


def test_parse_scheme():
    assert parse_scheme("mass") == [(1.0, "mass")]
    assert parse_scheme(" 2*sfr + 1e-10 * mass ") == [(2.0, "sfr"), (1e-10, "mass")]
    assert parse_scheme("lum_k*3") == [(3.0, "lum_k")]
    assert set(WEIGHT_SCHEMES) == {"mass", "lum_b", "lum_k", "sfr", "uniform"}


@pytest.mark.parametrize(
    "bad", ["", "mass-sfr", "2*foo", "mass**2", "__import__('os')", "-1*mass", "2*3*mass", "0*mass", "mass+"]
)
def test_bad_scheme(bad):
    with pytest.raises(PisoError):
        parse_scheme(bad)


def test_linear_combination_equals_manual():
    cat = catalog([1, 2, 3], [0, 0, 0], [10, 20, 30], mass=[1e9, 2e10, 5e10], sfr=[0.1, 1.0, 3.0])
    np.testing.assert_allclose(
        galaxy_weights(cat, "2*sfr+1*mass"), 2 * cat.sfr_msun_yr + cat.mass_msun, rtol=1e-15
    )
    np.testing.assert_array_equal(galaxy_weights(cat, "uniform"), [1, 1, 1])
    lb = [1e9, 2e9, 3e9]
    cat_b = catalog([1, 2, 3], [0, 0, 0], [10, 20, 30], lum_b=lb)
    np.testing.assert_array_equal(galaxy_weights(cat_b, "lum_b"), lb)


def test_missing_value_policies():
    cat = catalog([1] * 4, [0] * 4, [10] * 4, mass=[1.0, np.nan, 3.0, 10.0], sfr=[np.nan, 2.0, 4.0, -1.0])
    np.testing.assert_array_equal(galaxy_weights(cat, "mass", "median"), [1, 3, 3, 10])
    np.testing.assert_array_equal(galaxy_weights(cat, "mass", "min"), [1, 1, 3, 10])
    np.testing.assert_array_equal(galaxy_weights(cat, "mass", "zero"), [1, 0, 3, 10])
    np.testing.assert_array_equal(galaxy_weights(cat, "mass", "drop"), [1, np.nan, 3, 10])
    # each term is filled separately; negative values count as missing
    np.testing.assert_array_equal(galaxy_weights(cat, "mass+sfr", "median"), [4, 5, 7, 13])
    np.testing.assert_array_equal(galaxy_weights(cat, "mass+sfr", "drop"), [np.nan, np.nan, 7, np.nan])
    with pytest.raises(PisoError, match="missing="):
        galaxy_weights(cat, "mass", "mean")


def test_entirely_missing_column():
    cat = catalog([1, 2], [0, 0], [10, 20], mass=[1e9, 1e10], name="GLADE-mini")
    with pytest.raises(PisoError, match=r"GLADE-mini has no star-formation rate.*'sfr'.*try.*'mass'"):
        galaxy_weights(cat, "sfr")
    with pytest.raises(PisoError, match="GLADE-mini"):
        galaxy_weights(cat, "2*sfr+mass")


# ----------------------------------------------------- galaxy probabilities


def test_probabilities_3d():
    loc, cat = load_3d()
    res = galaxy_probabilities(loc, cat, "mass", level=0.9)
    assert isinstance(res, GalaxyProbabilities) and res.is_3d and res.scheme == "mass"
    assert res.probability.sum() == pytest.approx(1, abs=1e-12)
    w = galaxy_weights(cat, "mass")
    dpdv = loc.volume_density(cat.ra_deg, cat.dec_deg, cat.distance_mpc)
    np.testing.assert_allclose(res.probability, w * dpdv / np.sum(w * dpdv), rtol=1e-12)
    np.testing.assert_allclose(res.dp_dv, dpdv, rtol=1e-15)
    np.testing.assert_array_equal(
        res.in_region, loc.in_credible_volume(cat.ra_deg, cat.dec_deg, cat.distance_mpc, 0.9)
    )
    # most galaxies drawn from the map are inside the 90 % volume, the far ones are not
    assert 0.8 < res.in_region[:500].mean() < 0.97 and res.in_region[500:].mean() < 0.1
    assert res.region_probability_2d == pytest.approx(0.9, abs=1e-3)


def test_dropped_galaxies_get_zero_probability():
    loc, cat = load_3d()
    res = galaxy_probabilities(loc, cat, "mass", missing="drop")
    dropped = ~np.isfinite(cat.mass_msun)
    assert np.all(res.probability[dropped] == 0) and np.all(np.isnan(res.weight[dropped]))
    assert res.probability.sum() == pytest.approx(1, abs=1e-12)


@settings(max_examples=25, deadline=None)
@given(scale=st.floats(min_value=1e-6, max_value=1e6), scheme=st.sampled_from(["mass", "sfr", "2*sfr+1e-10*mass"]))
def test_scaling_weights_leaves_probabilities_unchanged(scale, scheme):
    loc, cat = load_3d()
    scaled = Catalog(**{**vars(cat), "mass_msun": cat.mass_msun * scale, "sfr_msun_yr": cat.sfr_msun_yr * scale})
    a = galaxy_probabilities(loc, cat, scheme).probability
    b = galaxy_probabilities(loc, scaled, scheme).probability
    np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-300)


def test_empty_region_is_an_error():
    loc, _ = load_3d()
    far = catalog([10, 20], [0, 5], [5000, 6000], mass=[1e10, 1e10], name="far catalog")
    with pytest.raises(PisoError, match=r"no galaxy of far catalog.*5000\.0-6000\.0 Mpc.*event at 276"):
        galaxy_probabilities(loc, far, "mass")


def test_2d_map_needs_distance_range_and_warns(skymaps):
    loc = Localization.read(skymaps / MAP_2D)
    rng = np.random.default_rng(1)
    ra, dec, _ = sample_points(read_sky_map(skymaps / MAP_2D, moc=True), 300, rng)
    dist = rng.uniform(10, 800, ra.size)
    cat = catalog(ra, dec, dist, mass=10 ** rng.uniform(9, 11, ra.size))
    with pytest.raises(PisoError, match="2D sky map.*distance range"):
        galaxy_probabilities(loc, cat, "mass")
    with pytest.warns(PisoWarning, match="no distance information"):
        res = galaxy_probabilities(loc, cat, "mass", distance_range=(100, 500))
    assert not res.is_3d
    inside = (dist >= 100) & (dist <= 500)
    assert np.all(res.probability[~inside] == 0) and np.all(~res.in_region[~inside])
    w = cat.mass_msun * loc.sky_density(ra, dec) * inside
    np.testing.assert_allclose(res.probability, w / w.sum(), rtol=1e-12)
    np.testing.assert_array_equal(res.in_region, loc.in_credible_area(ra, dec) & inside)
