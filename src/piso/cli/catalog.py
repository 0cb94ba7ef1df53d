"""``piso catalog``: ingest a galaxy catalog (GLADE+) once into an indexed store; describe a store."""

import sys

from ._options import Formatter

DESCRIPTION = """\
Ingest GLADE+ (22.5 million rows, about 6 GB of text; https://glade.elte.hu) once into a
HEALPix-partitioned Parquet store (HATS layout, readable by LSDB), so that a plan reads only
the galaxies near the event. An interrupted ingest resumes where it stopped when rerun.

examples:
  piso catalog ingest GLADE+.txt --out ~/.local/share/piso/glade+
  piso catalog ingest mygalaxies.fits --out ~/.local/share/piso/mine --columns ra=RAJ2000,dec=DEJ2000
  piso catalog info glade+
"""


def add_parser(sub):
    p = sub.add_parser("catalog", help="ingest a galaxy catalog into a store; describe a store",
                       description=DESCRIPTION, formatter_class=Formatter)
    actions = p.add_subparsers(dest="action", metavar="ACTION")
    actions.required = True
    i = actions.add_parser("ingest", help="ingest GLADE+.txt (or a table) into a store (resumable)",
                           description=DESCRIPTION, formatter_class=Formatter)
    i.add_argument("source", help="GLADE+.txt (may be gzipped), or an ECSV/CSV/FITS/HDF5/Parquet table")
    i.add_argument("--out", help="store folder (default: $PISO_CATALOG_DIR/glade+, "
                                 "else ~/.local/share/piso/glade+)")
    i.add_argument("--order", type=int, help="partition at this fixed HEALPix order (0-10) "
                                             "instead of adaptive HATS partitions")
    i.add_argument("--max-rows", type=int, default=None, help="largest adaptive partition (galaxies)")
    i.add_argument("--chunk-rows", type=int, default=None, help="lines parsed at a time (memory)")
    i.add_argument("--columns", help="column mapping for a table, e.g. ra=RAJ2000,dec=DEJ2000,distance=Dist")
    i.add_argument("--force", action="store_true", help="replace a complete store (or start an unfinished one over)")
    i.add_argument("--restart", action="store_true", help="start over instead of resuming an unfinished ingest")
    i.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    n = actions.add_parser("info", help="rows, columns, sky and distance coverage of a store",
                           formatter_class=Formatter)
    n.add_argument("store", help="store folder, or a name such as glade+")
    p.set_defaults(run=run)
    return p


def _ingest(args):
    from ..catalogs import ingest as ingest_module
    from ..catalogs._layout import default_catalog_dir
    from ..catalogs.store import ingest

    columns = None
    if args.columns:
        from ..catalogs import parse_column_map

        columns = parse_column_map(args.columns)
    out = args.out or default_catalog_dir() / "glade+"
    info = ingest(
        args.source, out, order=args.order,
        max_rows=ingest_module.DEFAULT_MAX_ROWS if args.max_rows is None else args.max_rows,
        chunk_rows=ingest_module.DEFAULT_CHUNK_ROWS if args.chunk_rows is None else args.chunk_rows,
        columns=columns, progress=not args.quiet and sys.stderr.isatty(),
        resume=not args.restart, force=args.force,
    )  # fmt: skip
    resumed = f" (resumed after {info.resumed_chunks} of {info.chunks} chunks)" if info.resumed_chunks else ""
    print(info.summary() + resumed)
    print(f"{info.size_bytes / 1e6:.1f} MB in {info.seconds:.1f} s; use it with: piso plan SKYMAP --catalog {out}")
    return 0


def print_info(info, out):
    """Print a store's :meth:`~piso.catalogs.store.CatalogStore.info` as aligned lines."""
    orders = info["partition_orders"]
    d = info["distance_range_mpc"]
    cols = ", ".join(f"{k} [{v}]" if v else k for k, v in info["columns"].items() if not k.startswith("_"))
    dropped = ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in info["dropped"].items() if v) or "none"
    layout = info.get("layout", 1)
    rows = [
        ("store", info["path"]),
        ("catalog", f"{info['name']} from {info['source']}"),
        ("rows", f"{info['rows']:,d}"),
        ("columns", cols),
        ("partitions", f"{info['partitions']} (HEALPix order {min(orders)}-{max(orders)})"
                       if len(orders) > 1 else f"{info['partitions']} (HEALPix order {orders[0]})"),
        ("sky coverage", f"{100 * info['sky_fraction']:.1f}% of the sky (order-8 pixels with a galaxy)"),
        ("distance", f"{d[0]:.3g} to {d[1]:.4g} Mpc" if d else "none"),
        ("dropped at ingest", dropped),
        ("size", f"{info['size_bytes'] / 1e6:.1f} MB"),
        ("layout", f"{layout} (rows by sky index only: queries read every distance; ingest again with --force "
                   "for distance pruning)" if layout < 2 else
                   f"{layout} (row groups of {info.get('row_group_rows')} galaxies, sorted by distance)"),
        ("created", f"{info['created']} by piso {info['piso_version']}"),
    ]
    for key, value in rows:
        print(f"{key + ':':<19}{value}", file=out)


def run(args):
    if args.action == "ingest":
        return _ingest(args)
    from ..catalogs.store import open_store

    print_info(open_store(args.store).info(), sys.stdout)
    return 0
