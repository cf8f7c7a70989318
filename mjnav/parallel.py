"""Many independent runs at once: in local worker processes, or as tasks on a Ray cluster.

Results come back in the order of the items, whatever order they finish in; `progress` is told of
each as it finishes.

A signal that interrupts the calling process (KeyboardInterrupt: Ctrl-C, or `mjnav.stops`) stops every run at once:
the runs not started are dropped, the worker processes are stopped (none is left behind), and `Interrupted` carries
the rows of the runs that finished. Workers ignore SIGINT, SIGHUP and SIGQUIT (the terminal sends them to every
process of the group; the caller decides) and end at once on SIGTERM; an output a stopped worker was writing is
only ever a temporary file (`mjnav.outputs.replacing`), which the caller may remove (`mjnav.sweep` does).
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from typing import Any, TypeVar

Item = TypeVar("Item")
BACKENDS = ("process", "ray")
STOP_WAIT_S = 5.0  # a stopped worker's time to end before it is killed


class Interrupted(KeyboardInterrupt):
    """The runs were interrupted by `signum`; `rows`: those of the runs that finished, in the items' order."""

    def __init__(self, rows: list[dict[str, Any]], signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.rows, self.signum = rows, signum


def default_workers() -> int:
    return max(1, min(2, os.cpu_count() or 1))


def run_all(function: Callable[[Item], dict[str, Any]], items: Sequence[Item], *, workers: int = 2,
            backend: str = "process", progress: Callable[[dict[str, Any]], None] | None = None,
            ray_address: str | None = None) -> list[dict[str, Any]]:
    """`function(item)` for every item; `function` must be importable by name (it runs elsewhere)."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose from {', '.join(BACKENDS)}")
    done = progress or (lambda row: None)
    if backend == "ray":
        return _on_ray(function, items, workers, done, ray_address)
    if workers <= 1:
        rows = []
        try:
            for item in items:
                rows.append(function(item))
                done(rows[-1])
        except KeyboardInterrupt as err:
            raise Interrupted(rows, _signum(err)) from None
        return rows
    return _in_processes(function, items, workers, done)


def _signum(err: KeyboardInterrupt) -> int:
    return int(getattr(err, "signum", signal.SIGINT))


def _in_processes(function: Callable[[Item], dict[str, Any]], items: Sequence[Item], workers: int,
                  done: Callable[[dict[str, Any]], None]) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = [{} for _ in items]
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_worker_signals)
    futures: dict[Future[dict[str, Any]], int] = {}
    try:
        for k, item in enumerate(items):
            futures[pool.submit(function, item)] = k
        for future in as_completed(futures):
            rows[futures[future]] = future.result()
            done(rows[futures[future]])
    except KeyboardInterrupt as err:
        _stop(pool)
        for future, k in futures.items():  # finished as the signal came: its row is kept too
            if future.done() and not future.cancelled() and future.exception() is None:
                rows[k] = future.result()
        raise Interrupted([row for row in rows if row], _signum(err)) from None
    except BaseException:
        _stop(pool)
        raise
    pool.shutdown()
    return rows


def _stop(pool: ProcessPoolExecutor) -> None:
    """Drop the runs not started and stop the workers now: SIGTERM, then SIGKILL."""
    processes = list((pool._processes or {}).values())  # the executor has no public way to stop its workers
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(STOP_WAIT_S)
        if process.is_alive():
            process.kill()
            process.join()


def _worker_signals() -> None:
    """In a worker: the caller decides on SIGINT, SIGHUP and SIGQUIT; SIGTERM ends the worker at once (an exception
    raised at any point of its run could land in a destructor and be swallowed)."""
    for signum in (signal.SIGINT, signal.SIGHUP, signal.SIGQUIT):
        signal.signal(signum, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _on_ray(function: Callable[[Item], dict[str, Any]], items: Sequence[Item], workers: int,
            done: Callable[[dict[str, Any]], None], address: str | None) -> list[dict[str, Any]]:
    """On the cluster at `address`, or on a local Ray with `workers` CPUs started (and stopped) here."""
    try:
        import ray
    except ImportError:
        raise ValueError("the ray backend needs Ray: pip install 'mjnav[ray]'") from None
    started = not ray.is_initialized()
    if started:
        # workers import mjnav as this process does (a checkout on PYTHONPATH, an editable install)
        env = {"env_vars": {"PYTHONPATH": os.environ["PYTHONPATH"]}} if "PYTHONPATH" in os.environ else None
        if address is None:
            ray.init(num_cpus=workers, include_dashboard=False, runtime_env=env, log_to_driver=False)
        else:
            ray.init(address=address, runtime_env=env, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1)(function)
        pending = {task.remote(item): k for k, item in enumerate(items)}
        rows: list[dict[str, Any]] = [{} for _ in items]
        try:
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1)
                for ref in ready:
                    k = pending.pop(ref)
                    rows[k] = ray.get(ref)
                    done(rows[k])
        except KeyboardInterrupt as err:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise Interrupted([row for row in rows if row], _signum(err)) from None
        return rows
    finally:
        if started:
            ray.shutdown()
