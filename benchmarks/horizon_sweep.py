"""Figures for the README's paper-preset table: a scene under several horizons and avoid points.

    python benchmarks/horizon_sweep.py [--scene circle_15] [--horizons 0.02 0.5] [--preset paper]
"""

from __future__ import annotations

import argparse
import itertools

import mjnav
from mjnav import resources

KEYS = ("n_reached", "collisions", "safety_violations", "min_separation", "makespan", "infeasible_steps")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="circle_15")
    parser.add_argument("--horizons", nargs="+", default=["0.02", "0.2", "0.3", "0.4"])
    parser.add_argument("--avoid-points", nargs="+", default=["lookahead", "center"])
    parser.add_argument("--tie-breaks", nargs="+", default=["right"])
    parser.add_argument("--preset", default="paper", choices=("paper", "default"))
    args = parser.parse_args()
    print("| horizon | avoid_point | tie_break | " + " | ".join(KEYS) + " |")
    print("|---" * (3 + len(KEYS)) + "|")
    for horizon, point, tie in itertools.product(args.horizons, args.avoid_points, args.tie_breaks):
        overrides = {"preset": args.preset, "horizon": horizon, "avoid_point": point, "tie_break": tie}
        result = mjnav.load(args.scene, overrides).run().metrics
        cells = ["-" if result[k] is None else f"{result[k]:.3g}" if isinstance(result[k], float) else str(result[k]) for k in KEYS]
        print(f"| {horizon} | {point} | {tie} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
