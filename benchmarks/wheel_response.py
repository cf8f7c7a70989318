"""Benchmark: how the MuJoCo robot's wheels and centre follow commands the ideal unicycle follows exactly.
Prints tables.

    python benchmarks/wheel_response.py [--rates 50,10]

Two departures of the default robot (scenes/swap_2.xml's robot "a", alone) from the ideal world,
both behind pairs below r that ma-clf-qp's filter, exact in the ideal world, lets through in
MuJoCo (README, "Safety: what is proven, and for which model", the measured part):

1. The wheel servo's lag. Each control period the command changes by the wheel box's a dt / R
   (ramping up to 0.45 m/s, then braking to rest): what fraction of that change the wheel makes by
   the period's end, and the servo's time constant as built (half the mass at the rim plus the
   wheel's spin inertia and armature over kv) against the declared WHEEL_TIME_CONSTANT.
2. Turn reversals. The robot spins in place, its yaw rate swinging between +omega and -omega at a
   given yaw acceleration (2 a / L is what the wheel box allows); the ideal unicycle stays put.
   Printed: how far the centre has moved after 6 s, and with the wheel torque cap doubled.
"""

from __future__ import annotations

import argparse

import mujoco
import numpy as np
from tabulate import tabulate

from mjnav import constants, kinematics
from mjnav.compose import compile_scene
from mjnav.scenario import load
from mjnav.spec import Scenario
from mjnav.worlds.mujoco import MujocoWorld

SCENE = constants.SCENES_DIR / "swap_2.xml"
REVERSAL_S = 6.0


def world(rate: float, torque_scale: float = 1.0) -> tuple[Scenario, MujocoWorld]:
    scn = load(SCENE, {"controller.rate": f"{rate:g}"})
    w = MujocoWorld(compile_scene(scn))
    w.model.actuator_forcerange[:] *= torque_scale
    return scn, w


def servo_lag(rate: float) -> list[object]:
    scn, w = world(rate)
    body = scn.robots[0].body
    R, step = body.wheel_radius, body.max_acceleration / rate / body.wheel_radius
    top = 0.45 / R
    targets = [min(k * step, top) for k in range(12)] + [max(top - k * step, 0.0) for k in range(1, 12)]
    made = []
    for previous, target in zip([0.0, *targets], targets, strict=False):
        before = w.wheel_speeds()[0, 0]
        w.set_wheel_speeds(np.array([[target, target], [0.0, 0.0]]))
        for _ in range(scn.substeps):
            w.step()
        if abs(target - previous) > 0.99 * step:
            made.append((w.wheel_speeds()[0, 0] - before) / (target - previous))
    return [f"{rate:g}", f"{w.servo_time_constants[0, 0]:.4f}", f"{constants.WHEEL_TIME_CONSTANT:.4f}",
            f"{np.min(made):.2f}", f"{np.mean(made):.2f}"]


def reversal_drift(omega: float, fraction: float, torque_scale: float) -> float:
    """Metres the centre moves in REVERSAL_S of spin reversals at `fraction` of the box's 2 a / L."""
    scn, w = world(50.0, torque_scale)
    body = scn.robots[0].body
    R, L, dt = body.wheel_radius, body.track_width, scn.control_period
    alpha = fraction * 2 * body.max_acceleration / L
    start, rate, sign = w.positions()[0].copy(), 0.0, 1.0
    for _ in range(round(REVERSAL_S / dt)):
        if abs(rate - sign * omega) < 1e-9:
            sign = -sign
        rate += float(np.clip(sign * omega - rate, -alpha * dt, alpha * dt))
        w.set_wheel_speeds(np.array([kinematics.unicycle_to_wheels(0.0, rate, R, L), (0.0, 0.0)]))
        for _ in range(scn.substeps):
            w.step()
    return float(np.linalg.norm(w.positions()[0] - start))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rates", default="50,10", help="control rates (Hz) of the servo table")
    args = parser.parse_args()
    mujoco.set_mju_user_warning(None)
    print("Wheel servo: the fraction of each box-sized change of command a wheel makes within the period")
    print(tabulate([servo_lag(float(r)) for r in args.rates.split(",")],
                   headers=["rate Hz", "servo T as built s", "declared T s", "fraction made (least)", "(mean)"]))
    print(f"\nTurn reversals at 50 Hz: centre drift (mm) in {REVERSAL_S:g} s; the ideal unicycle: 0")
    rows = []
    for omega in (2.0, 4.0, 7.0):
        for fraction in (1.0, 0.5, 0.25):
            rows.append([f"{omega:g}", f"{fraction:g}", *(f"{1000 * reversal_drift(omega, fraction, t):.1f}"
                                                          for t in (1.0, 2.0))])
    print(tabulate(rows, headers=["omega rad/s", "yaw acceleration / (2 a / L)", "drift", "drift, torque cap x2"]))


if __name__ == "__main__":
    main()
