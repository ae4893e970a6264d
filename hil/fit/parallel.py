"""The fit's replays on both cores: a pool of forked workers that hold the problem (its logs,
its windows) and return one log's residuals for a set of parameter values.

The Jacobian's columns and a scan's grid points are independent replays, so they run side by
side. The workers are :func:`hil.rig.children.plain_worker` processes: they die with the fit,
and an operator's stop ends them at once (the fit's own stop closes the pool and kills them).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from hil.fit.problem import Problem, Window

_PROBLEM: Problem | None = None


def _start(parent: int, problem: Problem) -> None:
    from hil.rig.children import plain_worker

    plain_worker(parent)
    global _PROBLEM
    _PROBLEM = problem


def _residuals(values: dict[str, float], item: int, wins, roles) -> np.ndarray:
    pr = _PROBLEM
    assert pr is not None
    arrays, own = pr.items[item]
    return pr.log_residuals(pr.model(values), arrays, own if wins is None else wins, roles)


Task = tuple[dict[str, float], int, Sequence[Window] | None, Sequence[str] | None]


class Replays:
    """Residuals of many (values, log) tasks: on ``workers`` forked processes, or in this one."""

    def __init__(self, problem: Problem, workers: int) -> None:
        self.problem = problem
        self.pool = None
        if workers > 1:
            ctx = multiprocessing.get_context("fork")
            self.pool = ProcessPoolExecutor(
                workers, mp_context=ctx, initializer=_start, initargs=(os.getpid(), problem)
            )

    def run(self, tasks: Sequence[Task]) -> list[np.ndarray]:
        pr = self.problem
        if self.pool is None:  # (the problem counts its own replays)
            out = []
            for values, item, wins, roles in tasks:
                arrays, own = pr.items[item]
                out.append(
                    pr.log_residuals(pr.model(values), arrays, own if wins is None else wins, roles)
                )
            return out
        pr.evaluations += len(tasks)
        futures = [self.pool.submit(_residuals, *t) for t in tasks]
        return [f.result() for f in futures]

    def close(self) -> None:
        """Stop the workers now (after the fit, or on a stop: nothing of theirs is kept)."""
        if self.pool is None:
            return
        procs = list(getattr(self.pool, "_processes", {}).values())
        self.pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            if p.is_alive():
                p.kill()
        for p in procs:
            p.join(timeout=1.0)
        self.pool = None
