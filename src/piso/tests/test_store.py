"""The GLADE+ catalog store: ingest, queries, resumability, bad lines (issue 4)."""

import json

import astropy.units as u
import healpy as hp
import numpy as np
import pyarrow.parquet as pq
import pytest

from piso.catalogs import ingest as ingest_module
from piso.catalogs import read_glade_plus
from piso.catalogs import store as store_module
from piso.catalogs.store import ingest, is_store, open_store
from piso.catalogs.synthetic_glade import write_synthetic_glade_plus
from piso.errors import PisoError

FIELDS = ("ra_deg", "dec_deg", "distance_mpc", "mag_b", "mag_k", "mass_msun", "sfr_msun_yr")
N_SYNTHETIC = 50_000


def assert_same_catalog(got, want):
    assert len(got) == len(want)
    np.testing.assert_array_equal(got.id, want.id)
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    assert set(got.extra) == set(want.extra)
    for key, value in want.extra.items():
        assert got.extra[key].dtype == value.dtype, key
        np.testing.assert_array_equal(got.extra[key], value, err_msg=key)


def store_tables(path):
    """Every partition file of a store, as {relative path: table}."""
    root = path / "dataset"
    return {str(f.relative_to(root)): pq.read_table(f) for f in sorted(root.rglob("Npix=*.parquet"))}


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """A 50k-line synthetic GLADE+ file and its store (adaptive partitions of <= 3000 rows)."""
    tmp = tmp_path_factory.mktemp("synthetic")
    source = write_synthetic_glade_plus(tmp / "GLADE+.txt", N_SYNTHETIC, seed=3)
    info = ingest(source, tmp / "store", max_rows=3000, chunk_rows=10_000, progress=False)
    return source, tmp / "store", info, read_glade_plus(source)


def test_real_sample_whole_sky_is_read_glade_plus(catalogs, tmp_path):
    source = catalogs / "skyportal_GLADE.txt"
    info = ingest(source, tmp_path / "store", chunk_rows=30, progress=False)
    want = read_glade_plus(source)
    assert info.lines == 101 and info.chunks >= 3
    assert info.rows == len(want) == 101 - info.dropped["no_distance"]
    assert info.dropped["no_distance"] == 1
    store = open_store(tmp_path / "store")
    assert_same_catalog(store.query(), want)
    meta = store.info()
    assert meta["rows"] == len(want) and meta["columns"]["distance"] == "Mpc"
    assert meta["distance_range_mpc"] == [want.distance_mpc.min(), want.distance_mpc.max()]


def test_synthetic_whole_sky_and_drop_counts(synthetic):
    source, path, info, want = synthetic
    fields = [line.split() for line in source.read_text().splitlines()]
    kinds = np.array([f[7] for f in fields])
    no_distance = np.array([f[32] == "null" for f in fields])
    assert info.lines == N_SYNTHETIC
    assert info.dropped["quasars"] == (kinds == "Q").sum() > 0
    assert info.dropped["no_distance"] == ((kinds == "G") & no_distance).sum() > 0
    assert info.rows == len(want)
    store = open_store(path)
    assert_same_catalog(store.query(), want)
    assert len(store.info()["partition_orders"]) >= 1 and store.info()["partitions"] > 12


def test_hats_layout(synthetic):
    _, path, info, _ = synthetic
    props = dict(line.split("=", 1) for line in (path / "hats.properties").read_text().splitlines())
    assert props["hats_nrows"] == str(info.rows) and props["hats_col_healpix"] == "_healpix_29"
    partitions = (path / "partition_info.csv").read_text().splitlines()
    assert partitions[0] == "Norder,Npix" and len(partitions) == info.partitions + 1
    metadata = pq.read_metadata(path / "dataset" / "_metadata")
    assert metadata.num_rows == info.rows
    for rel, table in store_tables(path).items():
        index = table["_healpix_29"].to_numpy()
        # layout 2: sorted by (distance, _healpix_29, _row), so a row group is a distance slab
        keys = [table[k].to_numpy() for k in ("_row", "_healpix_29", "distance")]
        np.testing.assert_array_equal(np.lexsort(keys), np.arange(table.num_rows), err_msg=rel)
        order, pixel = (int(part.split("=")[1].split(".")[0]) for part in rel.split("/")[::2])
        assert np.all(index >> 2 * (29 - order) == pixel), rel
        assert table.schema.field("ra").metadata[b"unit"] == b"deg"


def test_region_query_is_brute_force(synthetic, monkeypatch):
    _, path, _, want = synthetic
    store = open_store(path)
    order = 4
    rng = np.random.default_rng(0)
    pixels = rng.choice(12 * 4**order, 60, replace=False)
    opened = []
    real_open = store_module._open_partition
    monkeypatch.setattr(store_module, "_open_partition", lambda p: opened.append(p) or real_open(p))
    got = store.query(pixels=pixels, order=order, distance_range=(100, 600))

    cell = hp.ang2pix(1 << order, want.ra_deg, want.dec_deg, nest=True, lonlat=True)
    inside = np.isin(cell, pixels) & (want.distance_mpc >= 100) & (want.distance_mpc <= 600)
    assert inside.sum() > 100
    assert_same_catalog(got, want.select(inside))

    # only the partitions that overlap the 60 pixels were opened
    expected = set()
    for o, p, _ in store.manifest["partitions"]:
        covered = (pixels >> 2 * (order - o)) == p if o <= order else (p >> 2 * (o - order)) == pixels
        if covered.any():
            expected.add(path / "dataset" / f"Norder={o}/Dir={p // 10000 * 10000}/Npix={p}.parquet")
    assert set(opened) == expected and len(opened) == len(expected)
    assert len(expected) < len(store.manifest["partitions"])


def test_localization_query_is_brute_force(synthetic, skymaps):
    from piso.localization import Localization

    _, path, _, want = synthetic
    loc = Localization.read(skymaps / "S230518hbayestar.multiorder.fits")
    got = open_store(path).query(loc, level=0.9)
    inside = loc.in_credible_area(want.ra_deg, want.dec_deg, level=0.9)
    assert inside.sum() > 100
    assert_same_catalog(got, want.select(inside))


def test_killed_ingest_refuses_to_open_and_resumes(synthetic, tmp_path, monkeypatch):
    source, reference, _, _ = synthetic
    out = tmp_path / "store"
    kill_after = 2
    real_write = ingest_module._write_shard
    calls = []

    def dying_write(*args):
        if len(calls) == kill_after:
            raise KeyboardInterrupt  # as if killed after two chunks
        calls.append(1)
        return real_write(*args)

    monkeypatch.setattr(ingest_module, "_write_shard", dying_write)
    with pytest.raises(KeyboardInterrupt):
        ingest(source, out, max_rows=3000, chunk_rows=10_000, progress=False)
    assert is_store(out)
    with pytest.raises(PisoError, match="ingest not finished; rerun piso catalog ingest .* to resume"):
        open_store(out)
    journal = json.loads((out / ".ingest" / "journal.json").read_text())
    assert len(journal["chunks"]) == kill_after and not journal["scan_done"]
    resume_at = journal["next"]

    monkeypatch.setattr(ingest_module, "_write_shard", real_write)
    parsed = []
    real_parse = ingest_module._parse_glade_block
    monkeypatch.setattr(ingest_module, "_parse_glade_block",
                        lambda data, first, src: parsed.append(first) or real_parse(data, first, src))
    info = ingest(source, out, max_rows=3000, chunk_rows=10_000, progress=False)
    assert info.resumed_chunks == kill_after
    assert parsed[0] == resume_at["line"] + 1  # the first chunks were not parsed again
    assert len(parsed) == info.chunks - kill_after
    assert not (out / ".ingest").exists()
    one_go, resumed = store_tables(reference), store_tables(out)
    assert one_go.keys() == resumed.keys()
    for rel in one_go:
        assert resumed[rel].equals(one_go[rel]), rel


def test_kill_while_writing_partitions_resumes(synthetic, tmp_path, monkeypatch):
    source, reference, _, _ = synthetic
    out = tmp_path / "store"
    real_write = pq.write_table
    calls = []

    def dying_write(*args, **kwargs):
        if len(calls) == 5:
            raise RuntimeError("killed")
        calls.append(1)
        return real_write(*args, **kwargs)

    monkeypatch.setattr(ingest_module.pq, "write_table", dying_write)
    with pytest.raises(RuntimeError, match="killed"):
        ingest(source, out, max_rows=3000, chunk_rows=10_000, progress=False)
    with pytest.raises(PisoError, match="ingest not finished"):
        open_store(out)
    monkeypatch.setattr(ingest_module.pq, "write_table", real_write)
    parsed = []
    monkeypatch.setattr(ingest_module, "_parse_glade_block", lambda *a: parsed.append(1))
    ingest(source, out, max_rows=3000, chunk_rows=10_000, progress=False)
    assert not parsed  # the scan was finished: nothing read again
    one_go, resumed = store_tables(reference), store_tables(out)
    assert one_go.keys() == resumed.keys()
    assert all(resumed[rel].equals(one_go[rel]) for rel in one_go)


def test_bad_lines_are_counted_and_reported(catalogs, tmp_path):
    lines = (catalogs / "skyportal_GLADE.txt").read_text().splitlines()
    fields = lines[20].split()
    fields[8] = "abc"  # non-numeric RA
    bad_ra = " ".join(fields)
    fields = lines[30].split()
    fields[8] = "400.0"  # RA out of range: a bad value, not a bad line
    out_of_range = " ".join(fields)
    edited = lines[:4] + [" ".join(lines[4].split()[:39])] + lines[5:20] + [bad_ra] + lines[21:30] + [out_of_range] + lines[31:]
    source = tmp_path / "bad.txt"
    source.write_text("\n".join(edited) + "\n")
    info = ingest(source, tmp_path / "store", chunk_rows=40, progress=False)
    assert info.dropped["bad_lines"] == 2
    assert info.bad_lines[0].startswith("line 5: 39 fields")
    assert info.bad_lines[1].startswith("line 21: column 9 (RA): cannot read 'abc'")
    assert info.dropped["invalid"] == 1 and "line 31" in info.notes[0]
    assert "2 bad lines" in info.summary()
    got = open_store(tmp_path / "store").query()
    good = read_glade_plus(catalogs / "skyportal_GLADE.txt")
    keep = ~np.isin(good.id, [lines[4].split()[0], lines[20].split()[0], lines[30].split()[0]])
    assert info.rows == keep.sum()
    assert_same_catalog(got, good.select(keep))


def test_open_named_store_missing(tmp_path, monkeypatch):
    monkeypatch.setenv("PISO_CATALOG_DIR", str(tmp_path))
    with pytest.raises(PisoError, match=r"glade\+.*piso catalog ingest.*https://glade\.elte\.hu"):
        open_store("glade+")
    assert not is_store("glade+")


def test_named_store_and_overwrite(catalogs, tmp_path, monkeypatch):
    monkeypatch.setenv("PISO_CATALOG_DIR", str(tmp_path))
    source = catalogs / "skyportal_GLADE.txt"
    ingest(source, tmp_path / "glade+", progress=False)
    assert is_store("glade+") and len(open_store("glade+")) == 100
    with pytest.raises(PisoError, match="complete catalog store; use --force"):
        ingest(source, tmp_path / "glade+", progress=False)
    ingest(source, tmp_path / "glade+", order=2, force=True, progress=False)
    assert open_store("glade+").info()["partition_orders"] == [2]
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "mine.txt").write_text("x")
    with pytest.raises(PisoError, match="not a piso catalog store"):
        ingest(source, tmp_path / "other", progress=False)


def test_cli_catalog(catalogs, tmp_path, capsys):
    import argparse

    from piso.cli import catalog

    parser = argparse.ArgumentParser(prog="piso")
    catalog.add_parser(parser.add_subparsers(dest="tool"))
    out = tmp_path / "store"
    args = parser.parse_args(["catalog", "ingest", str(catalogs / "skyportal_GLADE.txt"), "--out", str(out), "-q"])
    assert args.run(args) == 0
    assert "100 galaxies from 101 rows" in capsys.readouterr().out
    args = parser.parse_args(["catalog", "info", str(out)])
    assert args.run(args) == 0
    text = capsys.readouterr().out
    assert "rows:              100" in text and "distance [Mpc]" in text and "sky coverage" in text
    assert "layout:            2 (row groups of 4096 galaxies, sorted by distance)" in text


def test_planner_with_a_store_equals_the_same_galaxies_from_a_table(tmp_path, skymaps):
    """Issue 4: the plan made from the store is the plan made from a plain table of what it returns."""
    from piso.catalogs import read_catalog
    from piso.catalogs.store import ingest, open_store
    from piso.catalogs.synthetic_glade import write_synthetic_glade_plus
    from piso.localization import Localization
    from piso.pipeline import PlanRequest, _read_galaxies, prepare, run

    src = write_synthetic_glade_plus(tmp_path / "GLADE+.txt", 60_000, seed=5, max_distance_mpc=500.0)
    ingest(src, tmp_path / "store", progress=False)
    sky = skymaps / "S230518hbayestar.multiorder.fits"
    request = PlanRequest(str(sky), str(tmp_path / "store"))
    galaxies = _read_galaxies(request.catalog, request, Localization.read(sky))
    assert len(galaxies) > 100
    table = tmp_path / "same.ecsv"
    galaxies.to_table().write(table)
    plans = []
    for catalog in (str(tmp_path / "store"), str(table)):
        inputs = prepare(PlanRequest(str(sky), catalog, time_budget=2 * u.h))
        plans.append({m: run(inputs, m) for m in ("piso", "ranked")})
    for m in ("piso", "ranked"):
        a, b = plans[0][m], plans[1][m]
        assert a.summary["probability"] > 0
        assert [p.name for p in a.pointings] == [p.name for p in b.pointings]
        np.testing.assert_allclose([p.ra_deg for p in a.pointings], [p.ra_deg for p in b.pointings], atol=1e-9)
        assert [list(p.galaxies["id"]) for p in a.pointings] == [list(p.galaxies["id"]) for p in b.pointings]
        assert a.summary["probability"] == pytest.approx(b.summary["probability"], rel=1e-12)
    # and the store holds every galaxy of the source file that lies in the queried region
    full = read_catalog(src)
    store = open_store(tmp_path / "store")
    assert set(galaxies.id) <= set(full.id)
    assert store.info()["rows"] == len(full)


# ------------------------------------------------------------------ issue 12: distance pushdown


@pytest.fixture(scope="module")
def layouts(synthetic, tmp_path_factory):
    """The synthetic source in the old layout (1: rows by sky index) and in layout 2 with small
    row groups (256 rows: many distance slabs per partition)."""
    source, _, _, want = synthetic
    tmp = tmp_path_factory.mktemp("layouts")
    stores = {}
    for layout in (1, 2):
        ingest(source, tmp / f"l{layout}", max_rows=3000, chunk_rows=10_000, progress=False, layout=layout,
               row_group_rows=256 if layout == 2 else 16_384)
        stores[layout] = open_store(tmp / f"l{layout}")
    return stores, want


@pytest.fixture(scope="module")
def maps(skymaps):
    from piso.localization import Localization

    return {name: Localization.read(skymaps / name)
            for name in ("S230518hbayestar.multiorder.fits", "S190425z_bayestar.fits.gz")}


def test_layout_versions(layouts):
    stores, _ = layouts
    assert stores[1].manifest["format_version"] == 1 and stores[2].manifest["format_version"] == 2
    assert stores[2].manifest["row_order"] == ["distance", "_healpix_29", "_row"]
    for rel, table in store_tables(stores[2].path).items():
        groups = pq.ParquetFile(stores[2].path / "dataset" / rel).metadata
        assert all(groups.row_group(g).num_rows <= 256 for g in range(groups.num_row_groups))


@pytest.mark.parametrize("level", [0.5, 0.9, 0.99])
def test_volume_query_is_the_credible_volume_in_both_layouts(layouts, maps, level):
    """The pushed-down volume query returns exactly the galaxies with dP/dV >= the threshold,
    in input order, whatever the layout; layout 2 reads fewer rows."""
    stores, want = layouts
    for loc in maps.values():
        inside = loc.in_credible_volume(want.ra_deg, want.dec_deg, want.distance_mpc, level)
        assert inside.sum() > 5
        got = {k: store.query(loc, level=level, volume=True) for k, store in stores.items()}
        read = {k: store.last_query["rows_read"] for k, store in stores.items()}
        for k in stores:
            assert_same_catalog(got[k], want.select(inside))
        assert read[2] < read[1] / 3, read  # whole distance slabs skipped


def test_area_and_distance_range_query_same_in_both_layouts(layouts, maps):
    stores, want = layouts
    loc = maps["S190425z_bayestar.fits.gz"]
    inside = loc.in_credible_area(want.ra_deg, want.dec_deg, 0.9)
    near = inside & (want.distance_mpc >= 80) & (want.distance_mpc <= 250)
    for store in stores.values():
        assert_same_catalog(store.query(loc, level=0.9), want.select(inside))
        assert_same_catalog(store.query(loc, level=0.9, distance_range=(80, 250) * u.Mpc), want.select(near))
    assert stores[2].last_query["rows_read"] < stores[1].last_query["rows_read"] / 3


def test_query_reads_only_the_columns_asked_for(layouts, maps, monkeypatch):
    stores, want = layouts
    loc = maps["S230518hbayestar.multiorder.fits"]
    full = stores[2].query(loc, level=0.9, volume=True)
    read = []
    real = pq.ParquetFile.read_row_groups
    def spy(self, groups, columns=None, **kw):
        read.append(columns)
        return real(self, groups, columns, **kw)

    monkeypatch.setattr(pq.ParquetFile, "read_row_groups", spy)
    slim = stores[2].query(loc, level=0.9, volume=True, columns=("mass",), extra=("distance_err",))
    assert read and all(set(c) == {"_healpix_29", "_row", "id", "ra", "dec", "distance", "mass", "distance_err"}
                        for c in read)
    np.testing.assert_array_equal(slim.id, full.id)
    for name in ("ra_deg", "dec_deg", "distance_mpc", "mass_msun"):
        np.testing.assert_array_equal(getattr(slim, name), getattr(full, name))
    assert np.isnan(slim.mag_b).all() and np.isnan(slim.sfr_msun_yr).all()
    assert list(slim.extra) == ["distance_err"]
    with pytest.raises(PisoError, match="no stored column"):
        stores[2].query(loc, level=0.9, columns=("nope",))


def test_volume_query_needs_a_3d_map(layouts, skymaps):
    from piso.localization import Localization

    stores, _ = layouts
    flat = Localization.read(skymaps / "S200129m-3-Initial.fits.gz")  # PROB only
    assert not flat.is_3d
    with pytest.raises(PisoError, match="2D sky map has no credible volume"):
        stores[2].query(flat, level=0.9, volume=True)


def test_newer_store_layout_is_refused_with_a_hint(layouts, tmp_path):
    import shutil

    stores, _ = layouts
    copy = tmp_path / "future"
    shutil.copytree(stores[1].path, copy)
    manifest = json.loads((copy / "piso_store.json").read_text())
    manifest["format_version"] = 99
    (copy / "piso_store.json").write_text(json.dumps(manifest))
    with pytest.raises(PisoError, match="layout version 99.*piso catalog ingest"):
        open_store(copy)


from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(order=st.integers(0, 5), seed=st.integers(0, 2**32 - 1), n=st.integers(1, 40),
       d=st.tuples(st.floats(0, 1100), st.floats(0, 1100)))
def test_pixel_query_with_distance_range_is_brute_force(layouts, order, seed, n, d):
    """Any region of NESTED pixels and any distance range: the query is the brute-force cut."""
    stores, want = layouts
    rng = np.random.default_rng(seed)
    pixels = rng.choice(12 * 4**order, min(n, 12 * 4**order), replace=False)
    d_lo, d_hi = sorted(d)
    cell = hp.ang2pix(1 << order, want.ra_deg, want.dec_deg, nest=True, lonlat=True)
    inside = np.isin(cell, pixels) & (want.distance_mpc >= d_lo) & (want.distance_mpc <= d_hi)
    assert_same_catalog(stores[2].query(pixels=pixels, order=order, distance_range=(d_lo, d_hi)),
                        want.select(inside))


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(level=st.floats(0.05, 0.999), which=st.sampled_from(["S230518hbayestar.multiorder.fits",
                                                            "S190425z_bayestar.fits.gz"]))
def test_volume_query_at_any_level_is_brute_force(layouts, maps, level, which):
    stores, want = layouts
    loc = maps[which]
    inside = loc.in_credible_volume(want.ra_deg, want.dec_deg, want.distance_mpc, level)
    assert_same_catalog(stores[2].query(loc, level=level, volume=True), want.select(inside))


@pytest.mark.parametrize("scheme", ["mass", "lum_k", "2*lum_b+1*mass", "uniform"])
def test_columns_for_weight_give_the_same_probabilities(layouts, maps, scheme):
    """A plan's galaxy probabilities from only the columns its weight needs equal those from every column."""
    from piso.catalogs.store import columns_for_weight
    from piso.weighting import galaxy_probabilities

    stores, _ = layouts
    loc = maps["S230518hbayestar.multiorder.fits"]
    full = stores[2].query(loc, level=0.99, distance_range=(0, 700))
    slim = stores[2].query(loc, level=0.99, distance_range=(0, 700), columns=columns_for_weight(scheme))
    a = galaxy_probabilities(loc, full, scheme=scheme, level=0.9)
    b = galaxy_probabilities(loc, slim, scheme=scheme, level=0.9)
    np.testing.assert_array_equal(a.probability, b.probability)
    np.testing.assert_array_equal(a.in_region, b.in_region)


def test_ingest_started_before_layout_2_resumes(synthetic, tmp_path, monkeypatch):
    """An unfinished ingest whose journal predates layout 2 resumes and gives the same galaxies."""
    source, _, _, want = synthetic
    out = tmp_path / "store"
    real_write = ingest_module._write_shard
    calls = []

    def dying_write(*args):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(1)
        return real_write(*args)

    monkeypatch.setattr(ingest_module, "_write_shard", dying_write)
    with pytest.raises(KeyboardInterrupt):
        ingest(source, out, max_rows=3000, chunk_rows=10_000, progress=False)
    path = out / ".ingest" / "journal.json"
    journal = json.loads(path.read_text())
    del journal["identity"]["layout"], journal["identity"]["row_group_rows"]
    path.write_text(json.dumps(journal))
    monkeypatch.setattr(ingest_module, "_write_shard", real_write)
    info = ingest(source, out, max_rows=3000, chunk_rows=10_000, progress=False)
    assert info.resumed_chunks == 2
    store = open_store(out)
    assert store.manifest["format_version"] == 2
    assert_same_catalog(store.query(), want)
