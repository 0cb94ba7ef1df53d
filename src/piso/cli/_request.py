"""The :class:`~piso.pipeline.PlanRequest` of parsed ``piso plan`` options (shared by ``piso plan``
and ``piso search`` without importing each other)."""

from ..errors import PisoError


def request_from_args(args):
    from ..pipeline import PlanRequest, example_paths

    skymap, catalog = args.skymap, args.catalog
    if args.example:
        ex_map, ex_cat = example_paths()
        skymap = skymap or ex_map
        catalog = catalog or ex_cat
    if not skymap:
        raise PisoError("give a SKYMAP (or --example)")
    if not catalog:
        raise PisoError("give a galaxy --catalog (e.g. GLADE+; see the README for where to get it)")
    from ..alerts.fetch import resolve_skymap

    skymap = resolve_skymap(skymap)  # an http(s) URL or GraceDB superevent id: a cached local file
    columns = None
    if args.columns:
        from ..catalogs import parse_column_map

        columns = parse_column_map(args.columns)
    return PlanRequest(
        skymap=skymap, catalog=catalog, columns=columns, telescope=args.telescope, band=args.band,
        frequency=args.frequency, beam=args.beam, cutoff=args.cutoff, time_budget=args.time,
        reference_time=args.ref_time, reference_distance=args.ref_distance,
        luminosity=args.luminosity, snr=args.snr, spectral_index=args.spectral_index,
        cap=args.cap, min_exposure=args.min_exposure,
        weight=args.weight, missing=args.missing_weight, level=args.level,
        distance_range=tuple(args.distance_range) if args.distance_range else None,
        objective=args.objective, claim=args.claim, shift_radius=args.shift_radius)
