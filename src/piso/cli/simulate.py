"""``piso simulate``: BAYESTAR localizations of the paper's BNS population."""

import sys

import astropy.units as u

from ._options import Formatter, quantity

DESCRIPTION = """\
Simulate a population of binary-neutron-star mergers and localize every detected one
with BAYESTAR (ligo.skymap), as in Rana & Mooley (2019) §4: 1.4+1.4 Msun, non-spinning,
isotropic, uniform in Euclidean volume to --max-distance; HLV at design sensitivity
(aLIGOZeroDetHighPower, AdvVirgo); TaylorF2 3.5PN from 25 Hz; detected when the SNR is
>= 4 in >= 2 detectors and the network SNR >= 12 (gaussian-noise measurement errors).

The folder gets psd.xml.gz, injections.xml.gz, coinc.xml.gz, truth.csv (one row per
detected event) and skymaps/ID.multiorder.fits. The command is resumable: run it again
(with the same options) and it continues where it stopped; --limit localizes at most
that many events now. Localization costs ~100 CPU-s per event; use --workers (local) or
--scheduler (a Dask cluster sharing the folder's filesystem).

examples:
  piso simulate --n 2000 --max-distance 225Mpc --network H1 L1 V1 --psd design -o campaign/
  piso simulate --n 2000 -o campaign/ --workers 2 --limit 20      # 20 more maps now
  piso simulate --n 2000 -o campaign/ --scheduler tcp://HOST:8786
"""


def add_parser(sub):
    p = sub.add_parser("simulate", help="simulate and localize BNS events with BAYESTAR",
                       description=DESCRIPTION, formatter_class=Formatter)
    p.add_argument("-o", "--output", required=True, help="output folder (created; resumable)")
    g = p.add_argument_group("population")
    g.add_argument("--n", type=int, default=2000, help="number of injected binaries")
    g.add_argument("--max-distance", type=quantity(u.Mpc, "--max-distance"), default="225Mpc",
                   help="largest distance (uniform in Euclidean volume inside)")
    g.add_argument("--min-distance", type=quantity(u.Mpc, "--min-distance"), default="0Mpc")
    g.add_argument("--mass", nargs=2, type=float, default=[1.4, 1.4], metavar=("M1", "M2"),
                   help="component masses (Msun)")
    g.add_argument("--seed", type=int, default=1, help="seed of the population")
    g.add_argument("--hosts", help="galaxy catalog: put the sources in its galaxies (drawn by "
                   "--host-weight) so that a campaign with this --catalog can score the host")
    g.add_argument("--host-weight", default="mass", help="weight of the host draw")
    d = p.add_argument_group("detection")
    d.add_argument("--network", nargs="+", default=["H1", "L1", "V1"], help="detectors")
    d.add_argument("--psd", default="design", help="'design' or a LIGO-LW PSD file")
    d.add_argument("--f-low", type=float, default=25.0, help="low-frequency cutoff (Hz)")
    d.add_argument("--waveform", default="TaylorF2threePointFivePN")
    d.add_argument("--snr-threshold", type=float, default=4.0, help="single-detector SNR threshold")
    d.add_argument("--net-snr-threshold", type=float, default=12.0, help="network SNR threshold")
    d.add_argument("--min-triggers", type=int, default=2, help="detectors above threshold needed")
    d.add_argument("--realize-seed", type=int, default=2, help="seed of the measurement errors")
    loc = p.add_argument_group("localization")
    loc.add_argument("--prior-max-distance", type=quantity(u.Mpc, "--prior-max-distance"),
                     help="distance prior limit (default: BAYESTAR's SNR=4 horizon)")
    loc.add_argument("--f-max", type=float,
                     help="PSD/sample-rate limit in Hz (e.g. 1000: ~1.7x faster, unvalidated)")
    r = p.add_argument_group("running")
    r.add_argument("--workers", type=int, default=1, help="local Dask workers (one event each)")
    r.add_argument("--threads", type=int, default=1, help="OpenMP threads per localization")
    r.add_argument("--scheduler", help="Dask scheduler address (tcp://HOST:8786) or scheduler file")
    r.add_argument("--limit", type=int, help="localize at most this many events in this run")
    r.add_argument("--no-localize", action="store_true", help="stop after truth.csv")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run)
    return p


def settings_from_args(args):
    from ..study.population import Population
    from ..study.simulate import SimulationSettings

    pop = Population(n=args.n, max_distance_mpc=float(args.max_distance.to_value(u.Mpc)),
                     min_distance_mpc=float(args.min_distance.to_value(u.Mpc)),
                     mass1=args.mass[0], mass2=args.mass[1], waveform=args.waveform,
                     f_low=args.f_low, seed=args.seed)
    return SimulationSettings(
        population=pop, network=tuple(args.network), psd=args.psd,
        snr_threshold=args.snr_threshold, net_snr_threshold=args.net_snr_threshold,
        min_triggers=args.min_triggers, realize_seed=args.realize_seed,
        hosts=args.hosts, host_weight=args.host_weight,
        localize_max_distance_mpc=None if args.prior_max_distance is None
        else float(args.prior_max_distance.to_value(u.Mpc)),
        localize_f_high=args.f_max)


def run(args):
    from ..errors import PisoError
    from ..study.simulate import prepare_simulation, simulate

    if args.n < 1:
        raise PisoError(f"--n must be positive, got {args.n}")
    settings = settings_from_args(args)

    def log(msg):
        print(f"piso simulate: {msg}", file=sys.stderr, flush=True)

    if args.no_localize:
        rows = prepare_simulation(args.output, settings, log=log)
        print(f"{len(rows)} detected events in {args.output}/truth.csv")
        return 0
    res = simulate(args.output, settings, scheduler=args.scheduler, workers=args.workers,
                   threads=args.threads, limit=args.limit, progress=not args.quiet, log=log)
    mean = f", {res['mean_localize_s']:.0f} s per map" if res["mean_localize_s"] else ""
    print(f"{res['detected']} detected, {res['localized']} localized "
          f"({res['localized_now']} now{mean}; {res['failed_now']} failed) in {args.output}")
    return 1 if res["failed_now"] else 0
