"""Figures for the README's scene tables: every shipped scene run headless, one row each.

    python benchmarks/scenes_table.py [names...]
"""

from __future__ import annotations

import sys

import mjnav
from mjnav import resources

KEYS = ("n_reached", "n_robots", "collisions", "safety_violations", "min_separation", "obstacle_collisions",
        "min_obstacle_clearance", "mover_collisions", "mover_collisions_blamed", "makespan", "mean_time_to_goal",
        "infeasible_steps", "realtime_factor")


def main() -> None:
    names = sys.argv[1:] or list(resources.scene_names())
    print("| scene | " + " | ".join(KEYS) + " |")
    print("|---" * (1 + len(KEYS)) + "|")
    for name in names:
        result = mjnav.load(name).run().metrics
        cells = ["-" if result[k] is None else f"{result[k]:.3g}" if isinstance(result[k], float) else str(result[k])
                 for k in KEYS]
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
