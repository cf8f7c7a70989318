"""Figures for the README's scene tables: every shipped scene run headless, one row each.

    python benchmarks/scenes_table.py [names...]
"""

from __future__ import annotations

import sys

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
    names = sys.argv[1:] or list(resources.scene_names())
    print("| scene | " + " | ".join(KEYS) + " |")
    print("|---" * (1 + len(KEYS)) + "|")
    for name in names:
        sim = mjnav.load(name)
        result = {**sim.run().metrics, "lower_bound_s": lower_bound(sim)}
        cells = ["-" if result[k] is None else f"{result[k]:.3g}" if isinstance(result[k], float) else str(result[k])
                 for k in KEYS]
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
