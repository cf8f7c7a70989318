"""Benchmark: per-robot MA-CLF-QP cost and whole-run speed. Prints figures; asserts nothing.

    python benchmarks/qp_solve.py [--scenes circle_15 crossing]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import mjnav
from mjnav.controllers import make_controller
from mjnav.controllers.base import Observation


def random_observations(count: int, seed: int = 0) -> list[Observation]:
    rng = np.random.default_rng(seed)
    result = []
    for _ in range(count):
        k = int(rng.integers(0, 10))
        result.append(Observation(
            0.0, np.array([0.0, 0.0, rng.uniform(-np.pi, np.pi)]), rng.normal(0, 0.3, 2),
            rng.uniform(-4, 4, 2), np.arange(k), rng.uniform(-1.5, 1.5, (k, 2)), rng.normal(0, 0.3, (k, 2)),
        ))
    return result


def controller_figures(count: int) -> None:
    spec = mjnav.load_scenario("circle_15").robots[0]
    ctrl = make_controller(spec.body, spec.controller.settings(), 0.02)
    ctrl.first_step = False
    solve, wall = [], []
    for obs in random_observations(count):
        start = time.perf_counter()
        decision = ctrl.decide(obs)
        wall.append((time.perf_counter() - start) * 1e6)
        solve.append(decision.solve_us)
    print(f"controller on {count} random observations (0-9 neighbours):")
    print(f"  OSQP solve   median {np.median(solve):7.1f} us   p99 {np.percentile(solve, 99):7.1f} us")
    print(f"  whole decide median {np.median(wall):7.1f} us   p99 {np.percentile(wall, 99):7.1f} us")


def scene_figures(names: list[str]) -> None:
    for name in names:
        m = mjnav.load(name).run().metrics
        steps_per_s = m["control_steps"] / max(m["wall_s"], 1e-9)
        print(f"{name}: {m['n_robots']} robots, {m['sim_s']:.1f} sim s in {m['wall_s']:.2f} s "
              f"(x{m['realtime_factor']:.2f} real time), {steps_per_s:,.0f} robot-decisions/s, "
              f"QP median {m['qp_solve_us_median']:.1f} us p99 {m['qp_solve_us_p99']:.1f} us")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=2000, help="random observations")
    parser.add_argument("--scenes", nargs="*", default=["swap_2", "circle_15", "crossing"])
    args = parser.parse_args()
    controller_figures(args.count)
    scene_figures(args.scenes)


if __name__ == "__main__":
    main()
