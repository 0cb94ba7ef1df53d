"""``piso listen``: plan every IGWN alert as it arrives on GCN Kafka."""

from ..errors import PisoError
from ._options import Formatter

DESCRIPTION = """\
Listen to the GCN Kafka topic igwn.gwalert and hand each notice to the same code as
`piso alert` (criteria, then one plan per configured telescope in
OUT/SUPEREVENT/NN-ALERTTYPE/). A bad message is reported on one line and the
listener goes on; notices already handled (OUT/ledger.jsonl) are not planned again
after a restart. Mock events (MS...) are skipped from Kafka unless the config sets
allow_mock = true; --replay plans them unless it sets allow_mock = false.

Credentials: [kafka] client_id/client_secret in the config file, or the environment
variables GCN_KAFKA_CLIENT_ID and GCN_KAFKA_CLIENT_SECRET (never printed). Needs the
gcn-kafka package: pip install 'piso[alerts]'.

examples:
  piso alert --write-config piso.toml      # then edit it
  piso listen --config piso.toml --replay MS181101ab-*.json   # try it on recorded notices
  piso listen --config piso.toml
"""


def add_parser(sub):
    p = sub.add_parser("listen", help="plan IGWN alerts from GCN Kafka as they arrive",
                       description=DESCRIPTION, formatter_class=Formatter)
    p.add_argument("--config", required=True, help="TOML file: criteria, telescopes, catalog, output, [kafka]")
    p.add_argument("-o", "--out", help="output folder (default: [alerts] out of the config)")
    p.add_argument("--replay", nargs="+", metavar="NOTICE",
                   help="feed these notice files through the listener instead of Kafka (to try a config)")
    p.set_defaults(run=run)
    return p


def run(args):
    from pathlib import Path

    from ..alerts.criteria import load_config
    from ..alerts.handle import check_setups
    from ..alerts.listen import run_forever

    config = load_config(args.config)
    if args.out:
        config.out = Path(args.out)
    check_setups(config)
    if args.replay:
        from ..alerts.listen import FileConsumer, listen

        missing = [p for p in args.replay if not Path(p).is_file()]
        if missing:
            raise PisoError(f"{missing[0]}: no such notice file")
        # files chosen by hand: mock events planned unless the config says no (as piso alert)
        counts = listen(FileConsumer(args.replay), config, timeout=0, idle_stop=1, allow_mock=True)
        print("piso listen: " + ", ".join(f"{n} {k}" for k, n in sorted(counts.items())))
        return 0
    config.kafka.credentials()  # refuse before connecting
    print(f"piso listen: topics {', '.join(config.kafka.topics)} on {config.kafka.domain}; plans in {config.out}",
          flush=True)
    try:
        run_forever(config.kafka, config)
    except PisoError:
        raise
    return 0
