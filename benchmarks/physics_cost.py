"""Benchmark: what MuJoCo's physics costs per robot per control step under candidate settings, on the same states,
and what each setting does to the fidelity figures. Prints tables; asserts nothing.

    python benchmarks/physics_cost.py [--sizes 100:50 1000:20] [--samples 8] [--scenes circle_15 doorway pillars]
                                      [--skip-fidelity]

For each size N:RATE the antipodal circle of `scaling.py` runs on mjnav's settings, keeping the physics state at
`--samples` evenly spaced control steps; each state is then stepped one control period under each setting (fastest
of three), so the settings are timed on the same states within seconds of one another. A setting changes the
compiled model in place: the physics timestep (the control period in the fewest equal steps no longer than it),
the friction cone, collision filtering (wheels and caster touch only the world's geoms). Then, for each timestep,
the open-loop fidelity suite (`mjnav fidelity`: worst v and omega errors over the manoeuvres) and the closed loop on
shipped scenes (`mjnav fidelity --closed-loop`: MuJoCo's arrivals against the ideal unicycles' at the same step, the
mean time to goal against 2 ms, contacts, closest pair). The scenes' own timestep is replaced by each setting's.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from pathlib import Path

import contact_solver
import mujoco
import numpy as np
from tabulate import tabulate

from mjnav import constants as C
from mjnav import fidelity
from mjnav.scenario.parser import load
from mjnav.simulation import Simulation

STATE = contact_solver.STATE
SCENES = Path(__file__).resolve().parents[1] / "scenes"
Setting = Callable[[mujoco.MjModel, float], None]  # (model, control period) -> the model changed in place


def timestep_at_most(limit: float) -> Setting:
    def apply(model: mujoco.MjModel, period: float) -> None:
        model.opt.timestep = period / math.ceil(period / limit - 1e-9)
    return apply


def elliptic(model: mujoco.MjModel, period: float) -> None:
    model.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC


def wheels_touch_world_only(model: mujoco.MjModel, period: float) -> None:
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(model.ngeom)]
    running = {C.CASTER_GEOM, *C.WHEEL_GEOMS}
    for g, name in enumerate(names):
        if name.rpartition("/")[2] in running:
            model.geom_contype[g], model.geom_conaffinity[g] = 2, 0
        elif model.geom_bodyid[g] == 0 and (model.geom_contype[g] or model.geom_conaffinity[g]):
            model.geom_conaffinity[g] |= 2


def both(*settings: Setting) -> Setting:
    def apply(model: mujoco.MjModel, period: float) -> None:
        for setting in settings:
            setting(model, period)
    return apply


SETTINGS: dict[str, Setting] = {
    "2 ms (now)": timestep_at_most(0.002),
    "<= 4 ms": timestep_at_most(0.004),
    "<= 5 ms": timestep_at_most(0.005),
    "2 ms, elliptic cone": both(timestep_at_most(0.002), elliptic),
    "2 ms, wheels touch world only": both(timestep_at_most(0.002), wheels_touch_world_only),
    "<= 4 ms, wheels touch world only": both(timestep_at_most(0.004), wheels_touch_world_only),
}
TIMESTEPS = {"2 ms (now)": 0.002, "<= 4 ms": 0.004, "<= 5 ms": 0.005}


PROFILED = {"collision": "mjTIMER_POS_COLLISION", "  broad phase": "mjTIMER_COL_BROAD",
            "  narrow phase": "mjTIMER_COL_NARROW", "kinematics": "mjTIMER_POS_KINEMATICS",
            "inertia": "mjTIMER_POS_INERTIA", "constraint rows": "mjTIMER_POS_MAKE",
            "constraint solver": "mjTIMER_CONSTRAINT", "velocity": "mjTIMER_VELOCITY",
            "actuation": "mjTIMER_ACTUATION", "integration": "mjTIMER_ADVANCE"}


def profile(sim: Simulation, states: list[tuple[float, np.ndarray]], robots: int) -> list[dict[str, object]]:
    """MuJoCo's own stage timers over one control period from each sampled state: the share of `mj_step` and
    microseconds per robot per physics step (the timer callback adds a little to each)."""
    model, data = sim.world.model, mujoco.MjData(sim.world.model)
    steps = round(sim.scenario.control_period / model.opt.timestep)
    mujoco.set_mjcb_time(time.perf_counter)
    try:
        totals = dict.fromkeys(["step", *PROFILED], 0.0)
        for _, state in states:
            mujoco.mj_setState(model, data, state, STATE)
            data.timer.duration[:] = 0  # type: ignore[attr-defined]
            mujoco.mj_step(model, data, nstep=steps)
            totals["step"] += data.timer[int(mujoco.mjtTimer.mjTIMER_STEP)].duration
            for label, timer in PROFILED.items():
                totals[label] += data.timer[int(getattr(mujoco.mjtTimer, timer))].duration
    finally:
        mujoco.set_mjcb_time(None)
    per = len(states) * steps * robots
    return [{"stage": label, "share_pct": round(100 * seconds / totals["step"], 1),
             "us_per_robot_per_step": round(seconds / per * 1e6, 2)} for label, seconds in totals.items()]


def sampled_states(robots: int, rate: float, samples: int) -> tuple[Simulation, list[tuple[float, np.ndarray]]]:
    """`contact_solver.sampled_states` over a run long enough for the robots to meet (at most 60 s)."""
    duration = 2.5 * max(3.0, robots * 0.65 / (2 * math.pi)) / 0.5
    return contact_solver.sampled_states(robots, rate, min(duration, 60.0), samples)


def period_cost(model: mujoco.MjModel, data: mujoco.MjData, state: np.ndarray, period: float) -> float:
    """Seconds to step one control period from `state`, fastest of three."""
    steps = round(period / model.opt.timestep)
    best = math.inf
    for _ in range(3):
        mujoco.mj_setState(model, data, state, STATE)
        mujoco.mj_forward(model, data)
        started = time.perf_counter()
        mujoco.mj_step(model, data, nstep=steps)
        best = min(best, time.perf_counter() - started)
    return best


def timing(sim: Simulation, states: list[tuple[float, np.ndarray]], robots: int,
           rate: float) -> list[dict[str, object]]:
    """Each setting on each state in turn (state by state, so a drift in the machine's speed hits all alike)."""
    period = 1 / rate
    models = {}
    for name, setting in SETTINGS.items():
        model = _copy(sim.world.model)
        setting(model, period)
        models[name] = (model, mujoco.MjData(model))
    costs: dict[str, list[float]] = {name: [] for name in SETTINGS}
    for _, state in states:
        for name, (model, data) in models.items():
            costs[name].append(period_cost(model, data, state, period))
    reference = float(np.mean(costs[next(iter(SETTINGS))]))
    return [{"setting": name, "timestep_ms": round(model.opt.timestep * 1e3, 3),
             "us_per_robot_per_control_step": round(float(np.mean(costs[name])) / robots * 1e6, 1),
             "vs now": round(float(np.mean(costs[name])) / reference, 3), "warnings": int(np.sum(data.warning.number))}
            for name, (model, data) in models.items()]


def _copy(model: mujoco.MjModel) -> mujoco.MjModel:
    copied: mujoco.MjModel = model.__copy__()
    return copied


def open_loop() -> list[dict[str, object]]:
    rows = []
    for name, dt in TIMESTEPS.items():
        results = fidelity.report(fidelity.Setup(timestep=dt))
        worst = {key: max((r[key] for r in results if r.get(key) is not None and r["manoeuvre"] != "spin reversals"),
                          default=None) for key in ("v_error_pct", "omega_error_pct", "drift_pct", "slip_mps_max")}
        rows.append({"timestep": name, **worst})
    return rows


def closed_loop(names: list[str]) -> list[dict[str, object]]:
    """Each shipped scene at each timestep, on MuJoCo robots and on ideal unicycles (`mjnav fidelity --closed-loop`):
    arrivals, contacts, the mean time to goal against 2 ms, and how far MuJoCo's arrivals are from the ideal's."""
    rows = []
    for name in names:
        reference = None
        for label, dt in TIMESTEPS.items():
            scn = load(SCENES / f"{name}.xml")
            scn = load(SCENES / f"{name}.xml", overrides={"physics.timestep": repr(_divisor(scn.control_period, dt))})
            physics = Simulation(scn).run()
            ideal = Simulation(scn, world="unicycle").run()
            m = physics.metrics
            reference = reference or m
            arrivals = fidelity.compare(physics.recording, ideal.recording)
            rows.append({"scene": name, "timestep": label, "arrived": f"{m['n_reached']}/{m['n_robots']}",
                         "contacts": m["collisions"] + m["obstacle_collisions"], "closest_m": m["min_separation"],
                         "mean_time_s": m["mean_time_to_goal"], "mean_vs_2ms": _ratio(m["mean_time_to_goal"],
                                                                                     reference["mean_time_to_goal"]),
                         "ideal_mean_time_s": ideal.metrics["mean_time_to_goal"],
                         "arrival_vs_ideal_mean_abs_s": arrivals["mean_abs_arrival_diff_s"],
                         "arrival_vs_ideal_pct": _ratio(arrivals["mean_abs_arrival_diff_s"],
                                                        m["mean_time_to_goal"], percent=True)})
    return rows


def _divisor(period: float, limit: float) -> float:
    return period / math.ceil(period / limit - 1e-9)


def _ratio(value: float | None, reference: float | None, percent: bool = False) -> float | None:
    if value is None or not reference:
        return None
    return round(100 * value / reference, 1) if percent else round(value / reference, 3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", nargs="+", default=["100:50", "1000:20"], help="robots:rate pairs")
    parser.add_argument("--samples", type=int, default=8, help="states to time the settings on")
    parser.add_argument("--scenes", nargs="*", default=["circle_15", "crossing", "doorway", "long_wall", "pedestrians",
                                                         "pillars", "swap_2", "u_trap", "warehouse"])
    parser.add_argument("--skip-fidelity", action="store_true")
    args = parser.parse_args()
    for size in args.sizes:
        robots, rate = (float(v) for v in size.split(":"))
        sim, states = sampled_states(int(robots), rate, args.samples)
        print(f"\nmj_step by stage, N = {robots:g} at {rate:g} Hz, mjnav's settings:")
        print(tabulate(profile(sim, states, int(robots)), headers="keys", tablefmt="github"))
        print(f"\nphysics per robot per control step, N = {robots:g} at {rate:g} Hz, same states:")
        print(tabulate(timing(sim, states, int(robots), rate), headers="keys", tablefmt="github"))
    if args.skip_fidelity:
        return
    print("\nopen loop (worst over the manoeuvres but the spin reversals):")
    print(tabulate(open_loop(), headers="keys", tablefmt="github"))
    if args.scenes:
        print("\nclosed loop, shipped scenes:")
        print(tabulate(closed_loop(args.scenes), headers="keys", tablefmt="github"))


if __name__ == "__main__":
    main()
