"""The alert listener: GCN Kafka messages, each handled as ``piso alert`` handles a notice.

:func:`listen` takes any object with the ``consume(num_messages, timeout)`` method of
a ``confluent_kafka``/``gcn_kafka`` consumer, whose messages have ``value()``,
``error()``, ``topic()`` (and ``offset()``), so it is tested with recorded notices
and run with :func:`kafka_consumer`. A message that cannot be decoded, fails the
schema or breaks a plan is reported on one line and the loop goes on. Notices
already handled are in the output folder's ledger (:class:`piso.alerts.handle.Ledger`),
so a restarted listener that is sent them again does not plan them again.
"""

import hashlib
import logging
import sys
import time

from ..errors import PisoError
from .handle import handle_notice
from .notice import decode_notice

__all__ = ["listen", "kafka_consumer", "handle_message", "FileConsumer"]

log = logging.getLogger("piso.alerts")


def _where(message):
    topic = message.topic() if hasattr(message, "topic") else "?"
    offset = message.offset() if hasattr(message, "offset") else None
    return f"{topic}" + (f"@{offset}" if offset is not None else "")


def handle_message(message, config, *, extra=(), stream=None, allow_mock=False):
    """Handle one Kafka message; returns the outcome's one line (never raises for bad input)."""
    where = _where(message)
    err = message.error()
    if err is not None:
        return "error", f"piso: warning: {where}: Kafka error: {err}"
    try:
        notice = decode_notice(message.value(), source=where)
        outcome = handle_notice(notice, config, allow_mock=allow_mock, extra=extra, stream=stream)
        return outcome.status, outcome.line
    except PisoError as exc:
        return "error", f"piso: error: {' '.join(str(exc).split())}"
    except Exception as exc:  # one bad message never stops the listener
        log.debug("message %s", where, exc_info=True)
        return "error", f"piso: error: {where}: unexpected {type(exc).__name__}: {' '.join(str(exc).split())}"


def listen(consumer, config, *, extra=(), stream=None, out=None, batch=10, timeout=1.0,
           idle_stop=None, allow_mock=False):
    """Consume messages until interrupted (or, with ``idle_stop``, after that many empty polls).

    Returns
    -------
    dict
        Counts of outcomes by status (``planned``, ``skipped``, ``retracted``, ``duplicate``, ``error``).
    """
    out = sys.stdout if out is None else out
    counts = {}
    idle = 0
    while idle_stop is None or idle < idle_stop:
        messages = consumer.consume(num_messages=batch, timeout=timeout)
        if not messages:
            idle += 1
            continue
        idle = 0
        for message in messages:
            status, line = handle_message(message, config, extra=extra, stream=stream, allow_mock=allow_mock)
            counts[status] = counts.get(status, 0) + 1
            print(line, file=out, flush=True)
            if hasattr(consumer, "store_offsets") and message.error() is None:
                try:
                    consumer.store_offsets(message)
                except Exception as exc:  # offsets are an optimisation; the ledger dedupes
                    print(f"piso: warning: {_where(message)}: cannot store the offset: {exc}", file=out)
    return counts


class _FileMessage:
    def __init__(self, path, offset):
        self.path, self._offset = path, offset

    def value(self):
        return self.path.read_bytes()

    def error(self):
        return None

    def topic(self):
        return str(self.path)

    def offset(self):
        return None


class FileConsumer:
    """The ``consume()`` interface over notice files: replay recorded notices through :func:`listen`."""

    def __init__(self, paths):
        from pathlib import Path

        self.queue = [_FileMessage(Path(p), i) for i, p in enumerate(paths)]

    def consume(self, num_messages=1, timeout=-1):
        batch, self.queue = self.queue[:num_messages], self.queue[num_messages:]
        return batch


def kafka_consumer(settings):
    """A subscribed ``gcn_kafka.Consumer`` from :class:`~piso.alerts.criteria.KafkaSettings`.

    The consumer group is fixed (``group_id``, default ``piso-`` + a hash of the client
    id), so a restart resumes after the last message handled; offsets are stored only
    once a message has been handled.
    """
    try:
        import gcn_kafka
    except ModuleNotFoundError:
        raise PisoError("piso listen needs gcn-kafka: pip install 'piso[alerts]' (or pip install gcn-kafka)") from None
    client_id, secret = settings.credentials()
    group = settings.group_id or "piso-" + hashlib.sha256(client_id.encode()).hexdigest()[:12]
    config = {"group.id": group, "enable.auto.offset.store": False, "auto.offset.reset": "latest",
              **settings.config}
    consumer = gcn_kafka.Consumer(config=config, client_id=client_id, client_secret=secret,
                                  domain=settings.domain)
    consumer.subscribe(list(settings.topics))
    return consumer


def run_forever(settings, config, **kwargs):
    """:func:`listen` on GCN Kafka, reconnecting after a broken connection."""
    while True:
        consumer = kafka_consumer(settings)
        try:
            return listen(consumer, config, **kwargs)
        except KeyboardInterrupt:
            raise
        except Exception as exc:  # librdkafka raises KafkaException on a lost broker
            print(f"piso: warning: Kafka: {type(exc).__name__}: {exc}; reconnecting in 30 s", file=sys.stderr)
            time.sleep(30)
        finally:
            try:
                consumer.close()
            except Exception:
                pass
