"""Benchmark: MuJoCo's contact-solver settings on the same states of a run. Prints a table; asserts nothing.

    python benchmarks/contact_solver.py [--robots 100] [--rate 50] [--duration 12] [--samples 24]

Runs the antipodal circle of `scaling.py` on mjnav's settings, keeping the physics state at
`--samples` evenly spaced control steps. Each state is then stepped 10 physics steps under each
setting (fastest of three), so every setting is timed on the same states within seconds of the
others: a shared machine's speed drifts more than the settings differ. Settings: constraint
islands on with Newton (MuJoCo's default), one problem with Newton (mjnav's), one problem with
conjugate gradients. Also prints how far each setting moves the robots from MuJoCo's default in
2 s from the first sampled state, the wheel commands held.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
from scaling import scene
from tabulate import tabulate

from mjnav.scenario.parser import loads
from mjnav.simulation import Simulation

ISLAND = int(mujoco.mjtDisableBit.mjDSBL_ISLAND)
NEWTON, CG = int(mujoco.mjtSolver.mjSOL_NEWTON), int(mujoco.mjtSolver.mjSOL_CG)
SETTINGS = {"islands, Newton (MuJoCo default)": (NEWTON, False), "one problem, Newton (mjnav)": (NEWTON, True),
            "one problem, CG": (CG, True)}
STATE = mujoco.mjtState.mjSTATE_INTEGRATION


def sampled_states(robots: int, rate: float, duration: float, samples: int) -> tuple[Simulation, list]:
    sim = Simulation(loads(scene(robots, rate, duration)), world="mujoco")
    sim.reset()
    every = max(1, round(duration * rate / samples))
    m, d = sim.world.model, sim.world.data
    states, step = [], 0
    while not sim.done:
        sim.step()
        step += 1
        if step % every == 0:
            state = np.empty(mujoco.mj_stateSize(m, STATE))
            mujoco.mj_getState(m, d, state, STATE)
            states.append((sim.time, state))
    return sim, states


def apply(model: mujoco.MjModel, setting: tuple[int, bool], flags: int) -> None:
    solver, one_problem = setting
    model.opt.solver = solver
    model.opt.disableflags = (flags | ISLAND) if one_problem else (flags & ~ISLAND)


def step_cost(model: mujoco.MjModel, data: mujoco.MjData, state: np.ndarray) -> float:
    """us per mj_step over 10 steps from `state`, fastest of three."""
    best = np.inf
    for _ in range(3):
        mujoco.mj_setState(model, data, state, STATE)
        mujoco.mj_forward(model, data)
        started = time.perf_counter()
        mujoco.mj_step(model, data, nstep=10)
        best = min(best, time.perf_counter() - started)
    return best / 10 * 1e6


def positions_after(model: mujoco.MjModel, data: mujoco.MjData, state: np.ndarray, sim: Simulation) -> np.ndarray:
    mujoco.mj_setState(model, data, state, STATE)
    mujoco.mj_step(model, data, nstep=1000)
    positions: np.ndarray = data.qpos[sim.world.index.qpos_adr[:, None] + np.arange(2)].copy()
    return positions


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=100)
    parser.add_argument("--rate", type=float, default=50.0, help="control rate (Hz)")
    parser.add_argument("--duration", type=float, default=12.0, help="simulated seconds of the run")
    parser.add_argument("--samples", type=int, default=24, help="states to time the settings on")
    args = parser.parse_args()
    sim, states = sampled_states(args.robots, args.rate, args.duration, args.samples)
    model, data, flags = sim.world.model, mujoco.MjData(sim.world.model), int(sim.world.model.opt.disableflags)
    rows = []
    for t, state in states:
        row: dict[str, float] = {"t (s)": round(t, 2)}
        for name, setting in SETTINGS.items():
            apply(model, setting, flags)
            row[name] = round(step_cost(model, data, state), 1)
        rows.append(row)
    means = {name: round(float(np.mean([row[name] for row in rows])), 1) for name in SETTINGS}
    print(f"us per mj_step, N = {args.robots}, same states:")
    print(tabulate([*rows, {"t (s)": "mean", **means}], headers="keys", tablefmt="github"))
    reference = None
    for name, setting in SETTINGS.items():
        apply(model, setting, flags)
        moved = positions_after(model, data, states[0][1], sim)
        reference = moved if reference is None else reference
        print(f"{name}: robots {np.abs(moved - reference).max():.1e} m from MuJoCo's default after 2 s")


if __name__ == "__main__":
    main()
