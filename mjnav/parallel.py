"""Many independent runs at once: in local worker processes, or as tasks on a Ray cluster.

Results come back in the order of the items, whatever order they finish in; `progress` is told of
each as it finishes.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, TypeVar

Item = TypeVar("Item")
BACKENDS = ("process", "ray")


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
        for item in items:
            rows.append(function(item))
            done(rows[-1])
        return rows
    return _in_processes(function, items, workers, done)


def _in_processes(function: Callable[[Item], dict[str, Any]], items: Sequence[Item], workers: int,
                  done: Callable[[dict[str, Any]], None]) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = [{} for _ in items]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(function, item): k for k, item in enumerate(items)}
        for future in as_completed(futures):
            rows[futures[future]] = future.result()
            done(rows[futures[future]])
    return rows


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
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                k = pending.pop(ref)
                rows[k] = ray.get(ref)
                done(rows[k])
        return rows
    finally:
        if started:
            ray.shutdown()
