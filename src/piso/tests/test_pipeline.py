"""The pipeline's summary figures against independent computations."""

import astropy.units as u
import healpy as hp
import numpy as np
import pytest

from piso.localization import Localization
from piso.pipeline import PlanRequest, example_paths, footprint_probability, prepare, run


def test_footprint_probability_matches_a_fine_grid():
    """2D probability inside two overlapping discs, against a brute-force NSIDE-4096 sum."""
    loc = Localization.read(example_paths()[0])
    ra, dec, radius = [197.45, 197.60], [-23.38, -23.30], 11.64
    got = footprint_probability(loc, ra, dec, radius)
    nside = 4096
    vecs = hp.ang2vec(ra, dec, lonlat=True)
    pix = np.unique(np.concatenate([hp.query_disc(nside, v, np.deg2rad(radius / 60), nest=True) for v in vecs]))
    lon, lat = hp.pix2ang(nside, pix, nest=True, lonlat=True)
    want = np.sum(loc.sky_density(lon, lat)) * hp.nside2pixarea(nside)
    assert got == pytest.approx(want, rel=0.01)
    assert 0 < got < 1


def test_summary_is_consistent_with_the_pointings():
    inputs = prepare(PlanRequest(*example_paths(), time_budget=5 * u.min))
    for method in ("piso", "ranked"):
        plan = run(inputs, method)
        s = plan.summary
        assert s["time_used_s"] <= 300
        assert s["n_pointings"] == len(plan.pointings)
        assert s["n_galaxies"] == sum(p.n_galaxies for p in plan.pointings)
        assert s["probability"] == pytest.approx(sum(p.probability for p in plan.pointings))
        assert s["probability"] <= s["region"]["probability"] + 1e-12
        # galaxy probabilities are normalised over the whole catalog
        assert inputs.probabilities.probability.sum() == pytest.approx(1.0)
        ids = [g for p in plan.pointings for g in p.galaxies["id"]]
        assert len(ids) == len(set(ids))
