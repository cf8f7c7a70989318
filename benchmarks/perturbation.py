"""Benchmark: how far a scene's outcome spreads when every start moves by a hair. Prints a table; asserts nothing.

    python benchmarks/perturbation.py SCENE [--runs 8] [--offset 1e-9] [--workers 2] [--world mujoco]
        [--controller NAME]

Many robots deciding on thresholds make a chaotic system: a nanometre at the start grows to metres
within seconds (see README "Spread of outcomes"). A run's seed changes only what the scene leaves to
chance (sensor noise and dropout; the controller is deterministic), so a scene with exact starts and
exact sensors gives the same run for every seed. Run 0 is the scene as written; run k > 0 moves
every robot's start by a normal offset of standard deviation `--offset` metres (seeded by k).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
from typing import Any

import numpy as np
from tabulate import tabulate

from mjnav.parallel import run_all

KEYS = ("n_reached", "makespan", "mean_wait_s", "min_separation", "collisions", "safety_violations")


def one(item: tuple[str, str, int, float, str | None]) -> dict[str, Any]:
    import mjnav

    scene, world, k, offset, controller = item
    scn = mjnav.load_scenario(scene, None if controller is None else {"controller.type": controller})
    if k:
        shifts = np.random.default_rng(k).normal(0.0, offset, (len(scn.robots), 2))
        robots = tuple(dataclasses.replace(r, start=(r.start[0] + float(dx), r.start[1] + float(dy)))
                       for r, (dx, dy) in zip(scn.robots, shifts, strict=True))
        scn = dataclasses.replace(scn, robots=robots)
    metrics = mjnav.load(scn, world=world).run().metrics
    return {"run": k, **{key: metrics[key] for key in KEYS}}


def closest(rows: list[dict[str, Any]]) -> str:
    gaps = [row["min_separation"] for row in rows if row["min_separation"] is not None]
    return f"{min(gaps):.3f} m" if gaps else "- (no pair ever came close)"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("scene")
    parser.add_argument("--runs", type=int, default=8)
    parser.add_argument("--offset", type=float, default=1e-9, help="standard deviation of the start offsets (m)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--world", default="mujoco", choices=("mujoco", "unicycle"))
    parser.add_argument("--controller", help="run every robot with this controller instead of the scene's")
    args = parser.parse_args()
    items = [(args.scene, args.world, k, args.offset, args.controller) for k in range(args.runs)]
    rows = run_all(one, items, workers=args.workers, progress=lambda row: print(f"run {row['run']} done", flush=True))
    print(tabulate(rows, headers="keys", tablefmt="github"))
    spans = [row["makespan"] for row in rows if row["makespan"] is not None]
    arrived = sum(row["makespan"] is not None for row in rows)
    if spans:
        spread = statistics.stdev(spans) if len(spans) > 1 else 0.0
        print(f"{args.scene}: all arrived in {arrived} of {len(rows)} runs; makespan "
              f"{statistics.mean(spans):.1f} +- {spread:.1f} s ({min(spans):.1f}-{max(spans):.1f}); "
              f"closest pair {closest(rows)}")


if __name__ == "__main__":
    main()
