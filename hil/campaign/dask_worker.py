"""The Dask worker plugin of a campaign (imported only with a Dask executor)."""

from __future__ import annotations

from distributed.diagnostics.plugin import WorkerPlugin


class HilWorker(WorkerPlugin):
    """A Dask worker plugin (``Client.register_plugin``): the worker process routes its
    SIGINT/SIGTERM/SIGHUP to the stop flag, as a pool worker does, and a worker of a local
    cluster (``parent_pid``: the campaign's process) dies with the campaign, even on its kill -9;
    a run in flight then stops safely at its next tick."""

    name = "hil-worker"

    def __init__(self, parent_pid: int | None = None) -> None:
        self.parent_pid = parent_pid

    def setup(self, worker) -> None:
        from hil.rig import stop as hil_stop

        hil_stop.install()
        if self.parent_pid is not None:
            import signal

            from hil.rig.children import die_with_parent

            die_with_parent(self.parent_pid, signal.SIGTERM, _stop_in_flight)

    def teardown(self, worker) -> None:
        pass


def _stop_in_flight() -> None:
    import time

    from hil.rig import stop as hil_stop

    hil_stop.request()
    time.sleep(1.0)  # the run in flight reaches its safe state (its next tick) and its log closes
