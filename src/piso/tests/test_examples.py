"""The bundled example data are what their README says they are."""

import hashlib

import numpy as np
from astropy.table import Table

from piso.catalogs import read_catalog
from piso.localization import Localization
from piso.pipeline import example_paths


def test_bundled_map_equals_the_gwtc1_flat_map(skymaps):
    """Rasterized to NSIDE 1024, the multi-order copy gives back every value of the original."""
    from ligo.skymap import moc
    from ligo.skymap.io import read_sky_map
    import healpy as hp

    bundled, _ = example_paths()
    raster = moc.rasterize(Table.read(bundled), order=10)
    flat, meta = read_sky_map(str(skymaps / "GW170817_skymap.fits.gz"), nest=True, distances=True)
    np.testing.assert_array_equal(np.asarray(raster["PROBDENSITY"]) * hp.nside2pixarea(1024), flat[0])
    for name, original in zip(("DISTMU", "DISTSIGMA", "DISTNORM"), flat[1:]):
        np.testing.assert_array_equal(np.asarray(raster[name]), original)
    assert Localization.read(bundled).meta["objid"] == "GW170817"


def test_bundled_catalog_is_the_shared_file(catalogs):
    _, cat = example_paths()
    digest = lambda p: hashlib.sha256(p.read_bytes()).hexdigest()  # noqa: E731
    assert digest(cat) == digest(catalogs / "50MGC_catalog_short.fits.gz")
    galaxies = read_catalog(cat)
    assert "NGC4993" in set(galaxies.id)


def test_readme_checksums_match():
    bundled, cat = example_paths()
    readme = (bundled.parent / "README.md").read_text()
    for path in (bundled, cat):
        assert hashlib.sha256(path.read_bytes()).hexdigest() in readme
