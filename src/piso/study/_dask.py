"""Dask plumbing shared by the simulation and the campaign."""

import contextlib
import logging
import sys

from ..errors import PisoError

__all__ = ["dask_client", "progress_iter"]


@contextlib.contextmanager
def dask_client(scheduler=None, workers=1, threads_per_worker=1, processes=True):
    """A ``dask.distributed`` client: on ``scheduler`` (``tcp://HOST:8786`` or a scheduler
    file ``*.json``) if given, else on a LocalCluster of ``workers`` workers."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise PisoError("the campaign needs dask.distributed: pip install distributed") from None
    # a failed task is reported by the caller in one line: no "Compute Failed ... Traceback" block
    for name in ("distributed", "distributed.worker", "distributed.scheduler", "distributed.nanny",
                 "distributed.core", "distributed.http.proxy", "distributed.client"):
        logging.getLogger(name).setLevel(logging.CRITICAL)
    if scheduler:
        try:
            if str(scheduler).endswith(".json"):
                client = Client(scheduler_file=str(scheduler), timeout="30s")
            else:
                client = Client(str(scheduler), timeout="30s")
        except OSError as exc:
            raise PisoError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        try:
            yield client
        finally:
            client.close()
        return
    cluster = LocalCluster(n_workers=int(workers), threads_per_worker=int(threads_per_worker),
                           processes=bool(processes), dashboard_address=":0",
                           silence_logs=logging.CRITICAL)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def progress_iter(futures, label, enabled=True):
    """Yield futures as they finish, with a progress bar on stderr."""
    from distributed import as_completed

    bar = None
    if enabled and futures:
        try:
            from tqdm.auto import tqdm

            bar = tqdm(total=len(futures), desc=label, unit="event", file=sys.stderr,
                       mininterval=1.0, dynamic_ncols=True)
        except ImportError:
            bar = None
    n = 0
    try:
        for fut in as_completed(futures):
            n += 1
            if bar is not None:
                bar.update(1)
            yield fut
    finally:
        if bar is not None:
            bar.close()
