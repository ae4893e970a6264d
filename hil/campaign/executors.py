"""Where a campaign's jobs run: the local process pool (the default), an existing Dask cluster,
or a Dask ``LocalCluster`` started and stopped for one campaign.

Dask enters through its own API only: ``distributed.Client(ADDRESS).get_executor()`` is a
``concurrent.futures.Executor``, which the runner takes like the local pool. Its scheduler
re-runs the job of a worker that dies on another worker (up to its ``allowed-failures``), so a
killed worker loses no row and duplicates none: each job's future resolves once. A local
cluster listens on 127.0.0.1 only and starts no dashboard.
"""

from __future__ import annotations

import contextlib
import logging
import os
import tempfile
from collections.abc import Iterator
from concurrent.futures import Executor

EXECUTORS = ("local", "dask", "dask-local")  # the keys of _EXECUTORS, for the CLI


def stop_workers(executor) -> None:
    """Set the stop flag in every worker of a Dask executor (the runs in flight stop at their
    next tick, safely); nothing for another executor."""
    client = getattr(executor, "_client", None)
    if client is None:
        return
    from hil.rig import stop as hil_stop

    try:
        client.run(hil_stop.request, wait=True)
    except Exception:  # noqa: BLE001 - a cluster that is going away: its runs stop with it
        pass


def clear_workers(executor) -> None:
    """Clear the stop flag in every worker of a Dask executor (a new campaign on a cluster that
    a stopped one left with the flag set)."""
    client = getattr(executor, "_client", None)
    if client is not None:
        from hil.rig import stop as hil_stop

        client.run(hil_stop.clear)


class ExecutorError(RuntimeError):
    """The chosen executor cannot start (no scheduler at the address, ...); one line."""


@contextlib.contextmanager
def _own_pool(scheduler: str | None, jobs: int | None) -> Iterator[Executor | None]:
    yield None  # the runner's own process pool


@contextlib.contextmanager
def _dask_cluster(scheduler: str | None, jobs: int | None) -> Iterator[Executor | None]:
    """The Dask cluster at ``scheduler``, its workers with the stop plugin."""
    from distributed import Client

    from hil.campaign.dask_worker import HilWorker

    if not scheduler:
        raise ExecutorError("--executor dask needs --scheduler tcp://HOST:PORT")
    try:
        client = Client(scheduler, timeout=10)
    except ValueError as exc:  # distributed's address parser
        raise ExecutorError(
            f"--scheduler {scheduler!r}: not an address ({exc}; allowed: tcp://HOST:PORT)"
        ) from None
    except (OSError, TimeoutError) as exc:
        raise ExecutorError(f"no Dask scheduler at {scheduler}: {exc}") from None
    try:
        client.register_plugin(HilWorker())  # hil.campaign.dask_worker
        yield client.get_executor(pure=False)
    finally:
        client.close()


@contextlib.contextmanager
def _dask_local(scheduler: str | None, jobs: int | None) -> Iterator[Executor | None]:
    """A Dask cluster of ``jobs`` worker processes on this machine, tied to this process."""
    from distributed import Client, LocalCluster

    from hil.campaign.dask_worker import HilWorker

    scratch = tempfile.TemporaryDirectory(prefix="hil-dask-")  # not dask's own, left behind
    cluster = LocalCluster(
        n_workers=jobs or 1,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=logging.ERROR,
        local_directory=scratch.name,
    )
    try:
        client = Client(cluster)
        try:
            client.register_plugin(HilWorker(os.getpid()))
            yield client.get_executor(pure=False)
        finally:
            client.close()
    finally:
        cluster.close()
        scratch.cleanup()


_EXECUTORS = {"local": _own_pool, "dask": _dask_cluster, "dask-local": _dask_local}


@contextlib.contextmanager
def campaign_executor(
    kind: str, scheduler: str | None = None, jobs: int | None = None
) -> Iterator[Executor | None]:
    """The executor for ``kind`` (None: the runner's own local pool), closed afterwards."""
    start = _EXECUTORS.get(kind)
    if start is None:
        raise ExecutorError(f"executor {kind!r}: allowed {', '.join(EXECUTORS)}")
    with start(scheduler, jobs) as executor:
        yield executor
