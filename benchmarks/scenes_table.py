"""Figures for the README's scene tables: every shipped scene run headless, one row each.

    python benchmarks/scenes_table.py [--controllers TYPE,TYPE...] [--world mujoco|unicycle] [names...]

With several controller types every scene runs once with each (`controller.type` overridden), one
row per pair, so a before/after table comes from one command.
"""

from __future__ import annotations

import argparse

import numpy as np

import mjnav
from mjnav import resources

KEYS = ("n_reached", "n_robots", "collisions", "safety_violations", "min_separation", "obstacle_collisions",
        "min_obstacle_clearance", "mover_collisions", "mover_collisions_blamed", "makespan", "mean_time_to_goal",
        "mean_wait_s", "infeasible_steps", "realtime_factor", "lower_bound_s")


def lower_bound(sim: mjnav.Simulation) -> float:
    """The straight-line makespan bound: the longest start-to-goal distance at the robot's top speed."""
    return max(float(np.hypot(*(np.asarray(r.goal.center) - np.asarray(r.start))))
               / (r.body.wheel_radius * r.body.max_wheel_speed) for r in sim.scenario.robots)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="shipped scene names (default: all)")
    parser.add_argument("--controllers", default="", help="comma-separated controller types (default: the scenes' own)")
    parser.add_argument("--world", choices=("mujoco", "unicycle"), default="mujoco")
    args = parser.parse_args()
    names = args.names or list(resources.scene_names())
    controllers = [c for c in args.controllers.split(",") if c] or [None]
    print("| scene | controller | " + " | ".join(KEYS) + " |")
    print("|---" * (2 + len(KEYS)) + "|")
    for name in names:
        for controller in controllers:
            sim = mjnav.load(name, {"controller.type": controller} if controller else None, world=args.world)
            result = {**sim.run().metrics, "lower_bound_s": lower_bound(sim)}
            cells = ["-" if result[k] is None else f"{result[k]:.3g}" if isinstance(result[k], float)
                     else str(result[k]) for k in KEYS]
            print(f"| {name} | {controller or 'default'} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
