"""Benchmark: cost per robot against the number of robots. Prints a table, writes JSON and a plot; asserts nothing.

    python benchmarks/scaling.py [--sizes 10 100 1000] [--ideal 10000] [--duration 2] [--rate 20] [--repeat 1]
                                 [--controller TYPE]
    python benchmarks/scaling.py --sizes 10 100 1000 3000 10000 --ideal   # the full curve (about 25 min)

Each size runs an antipodal circle (spacing about 0.65 m along the circle) in a fresh process, so
peak memory is that run's own: MuJoCo robots for --sizes, the ideal unicycle world (no physics:
sensing, deciding and recording only) for --ideal. The scene is the default scene: no setting but the
control rate and the sensing radius. For each: the time to build the MuJoCo model (compile_s),
microseconds per robot per control step spent sensing, deciding, in physics and recording, the
real-time factor (simulated over wall seconds of the loop), peak resident memory and MuJoCo's arena
(reserved and used). In the same run, the per-robot OSQP reference path (`solver=osqp`, in the ideal
world: deciding does not depend on it) decides a few steps of the same scene, and navground's ORCA
(if installed: pip install navground) steps the same antipodal layout, for the ratios. With --repeat
K each size runs K times and the fastest run is reported (all real-time factors go to the JSON).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import resource
import time
from pathlib import Path
from typing import Any

from tabulate import tabulate

SPACING = 0.65  # m between neighbours along the circle
SENSING = 1.5  # m


def circle_radius(n: int) -> float:
    return max(3.0, n * SPACING / (2 * math.pi))


def scene(n: int, rate: float, duration: float, solver: str = "exact", controller: str = "ma-clf-qp") -> str:
    return (f'<scenario name="scaling_{n}" duration="{duration:g}">'
            f'<controller type="{controller}" rate="{rate:g}" solver="{solver}"/><sensor radius="{SENSING}"/>'
            f'<robots><circle count="{n}" radius="{circle_radius(n):.3f}"/></robots></scenario>')


def measure(n: int, world: str, rate: float, duration: float, reference_steps: int,
            controller: str = "ma-clf-qp") -> dict[str, Any]:
    """One size in this (fresh) process."""
    from mjnav.scenario.parser import loads
    from mjnav.simulation import Simulation

    sim = Simulation(loads(scene(n, rate, duration, controller=controller)), world=world)
    started = time.perf_counter()
    if world == "mujoco":
        sim.scene  # noqa: B018 -- builds the model, timed apart
    compile_s = time.perf_counter() - started
    sim.reset()
    sim.step()  # warm-up: the first decision loads the compiled solver
    sim.stage_s = dict.fromkeys(sim.stage_s, 0.0)
    begin = sim.time
    started = time.perf_counter()
    steps = 0
    while not sim.done:
        sim.step()
        steps += 1
    loop_s = time.perf_counter() - started
    per = {stage: seconds / (steps * n) * 1e6 for stage, seconds in sim.stage_s.items()}
    row: dict[str, Any] = {"n": n, "world": world, "controller": controller, "rate_hz": rate,
                           "compile_s": round(compile_s, 2) if world == "mujoco" else None,
                           "sim_s": round(sim.time, 3), "control_steps": steps,
                           **{f"{stage}_us": round(value, 3) for stage, value in per.items()},
                           "realtime_factor": round((sim.time - begin) / loop_s, 3),
                           "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)}
    row["reached"] = int(sim.reached.sum())
    row["mujoco_warnings"] = sum(sim.world.warnings().values())
    if world == "mujoco":
        model, data = sim.world.model, sim.world.data
        row |= {"timestep_ms": round(model.opt.timestep * 1e3, 3), "arena_mb": round(model.narena / 2**20, 1),
                "arena_used_mb": round(data.maxuse_arena / 2**20, 1)}
    if reference_steps:
        reference = Simulation(loads(scene(n, rate, duration, solver="osqp", controller=controller)),
                               world="unicycle")
        reference.reset()
        reference.step()  # warm-up: each robot sets up its OSQP workspace
        reference.stage_s["decide"] = 0.0
        for _ in range(reference_steps):
            reference.step()
        osqp_us = reference.stage_s["decide"] / (reference_steps * n) * 1e6
        row["osqp_decide_us"] = round(osqp_us, 2)
        row["osqp_over_batched"] = round(osqp_us / max(per["decide"], 1e-9), 1)
    return row


def orca_us(n: int, rate: float, steps: int = 40) -> float | None:
    """navground ORCA, microseconds per agent per step on the same antipodal layout (None if not installed)."""
    try:
        import navground.sim as ngsim
    except ImportError:
        return None
    yaml = f"""
type: Antipodal
radius: {circle_radius(n)}
groups:
  - number: {n}
    radius: 0.1
    control_period: {1 / rate}
    behavior: {{type: ORCA, safety_margin: 0.12, optimal_speed: 0.6}}
    kinematics: {{type: 2WDiff, wheel_axis: 0.16, max_speed: 0.66}}
    state_estimation: {{type: Bounded, range: {SENSING}}}
"""
    world = ngsim.World()
    ngsim.load_scenario(yaml).init_world(world)
    world.run(2, 1 / rate)
    started = time.perf_counter()
    world.run(steps, 1 / rate)
    return (time.perf_counter() - started) / (steps * n) * 1e6


def _isolated(args: tuple[int, str, float, float, int, str]) -> dict[str, Any]:
    row = measure(*args)
    orca = orca_us(args[0], args[2])
    row["orca_us"] = None if orca is None else round(orca, 2)
    row["batched_over_orca"] = None if orca is None else round(row["decide_us"] / orca, 2)
    return row


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    """Three log-log panels against N: cost per robot by stage, the model's build time, peak memory."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (cost, build, memory) = plt.subplots(1, 3, figsize=(14, 4))
    for world, marker in (("mujoco", "o"), ("unicycle", "s")):
        chosen = sorted((r for r in rows if r["world"] == world), key=lambda r: r["n"])
        if not chosen:
            continue
        n = [r["n"] for r in chosen]
        for stage in ("sense", "decide", "physics", "record"):
            if world == "unicycle" and stage == "physics":
                continue
            cost.loglog(n, [max(r[f"{stage}_us"], 1e-3) for r in chosen], marker=marker, label=f"{stage} ({world})")
        memory.loglog(n, [r["peak_rss_mb"] for r in chosen], marker=marker, label=f"peak RSS ({world})")
        if world == "mujoco":
            build.loglog(n, [r["compile_s"] for r in chosen], marker=marker, label="build the model")
    orca = sorted((r for r in rows if r.get("orca_us") is not None), key=lambda r: r["n"])
    if orca:
        cost.loglog([r["n"] for r in orca], [r["orca_us"] for r in orca], "k--", label="navground ORCA (decide)")
    built = sorted((r for r in rows if r.get("compile_s")), key=lambda r: r["n"])
    if built:
        first = built[0]
        ns = [r["n"] for r in built]
        build.loglog(ns, [first["compile_s"] * m / first["n"] for m in ns], ":", color="gray", label="linear")
    for ax, label in ((cost, "us per robot per control step"), (build, "seconds"), (memory, "MB")):
        ax.set_xlabel("robots N")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="*", default=[10, 100, 1000], help="MuJoCo runs")
    parser.add_argument("--ideal", type=int, nargs="*", default=[10_000],
                        help="ideal-unicycle (controller-only) runs (none: --ideal with no sizes)")
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds per run")
    parser.add_argument("--rate", type=float, default=20.0, help="control rate (Hz)")
    parser.add_argument("--reference-steps", type=int, default=3, help="control steps of the OSQP reference per size")
    parser.add_argument("--repeat", type=int, default=1,
                        help="runs per size, each in a fresh process; the fastest is reported (a shared machine's "
                             "speed varies: the fastest run is the best estimate of the cost, as with timeit)")
    parser.add_argument("--controller", default="ma-clf-qp", help="controller type of every robot")
    parser.add_argument("--json", type=Path, default=Path("videos/scaling.json"))
    parser.add_argument("--plot", type=Path, default=Path("videos/scaling.png"))
    args = parser.parse_args()
    jobs = [(n, "mujoco", args.rate, args.duration, args.reference_steps, args.controller) for n in args.sizes]
    jobs += [(n, "unicycle", args.rate, args.duration, args.reference_steps, args.controller) for n in args.ideal]
    rows = []
    context = multiprocessing.get_context("spawn")
    for job in jobs:
        print(f"N={job[0]} ({job[1]}) ...", flush=True)
        runs = []
        for _ in range(max(args.repeat, 1)):
            with context.Pool(1) as pool:  # a fresh process per run: its own peak memory
                runs.append(pool.apply(_isolated, (job,)))
        best = max(runs, key=lambda row: row["realtime_factor"])
        rows.append({**best, "runs": len(runs),
                     "realtime_factor_all": [row["realtime_factor"] for row in runs]})
    columns = ["n", "world", "controller", "compile_s", "sense_us", "decide_us", "physics_us", "record_us",
               "realtime_factor", "peak_rss_mb", "arena_mb", "arena_used_mb", "osqp_decide_us", "osqp_over_batched",
               "orca_us", "batched_over_orca", "mujoco_warnings"]
    print(tabulate([[r.get(c) for c in columns] for r in rows], headers=columns, tablefmt="github"))
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(rows, indent=2) + "\n")
    plot(rows, args.plot)
    print(f"wrote {args.json} and {args.plot}")


if __name__ == "__main__":
    main()
