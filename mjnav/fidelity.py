"""Physics fidelity: how closely the MuJoCo robot follows the unicycle the controller assumes.

Open loop, one robot drives a set of manoeuvres; an exact unicycle integrator replays the same
(clamped) wheel-speed commands and the two are compared step by step. `sweep` repeats this over
timesteps, integrators and robot sizes; `closed_loop` runs a whole scenario with MA-CLF-QP on
both the MuJoCo robots and ideal unicycles.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import mujoco
import numpy as np

from mjnav import compose, config, kinematics, scenario
from mjnav import constants as C
from mjnav.recording import Recording
from mjnav.simulation import Simulation
from mjnav.spec import RobotBody, Scenario
from mjnav.worlds import MujocoWorld

INTEGRATORS = config.INTEGRATORS
TILT_LIMIT_DEG = 5.0  # more roll or pitch than this counts as tipping
RAMP_S = 0.5  # constant manoeuvres ramp up from rest over this long
STEP_AT_S = 2.5  # the speed-step manoeuvre jumps here


@dataclass(frozen=True)
class Setup:
    """One robot and its physics settings."""

    wheel_radius: float = 0.033
    track_width: float = 0.16
    body_radius: float = 0.1
    mass: float = 1.0
    max_wheel_speed: float = 20.0
    max_acceleration: float = 3.0
    timestep: float = C.MAX_DEFAULT_TIMESTEP  # the step a scenario gets by default (its rate is 1 / (10 dt))
    integrator: str = "implicitfast"

    def body(self) -> RobotBody:
        return RobotBody(C.DEFAULT_ROBOT_MODEL, self.wheel_radius, self.track_width, self.body_radius,
                         self.mass, self.max_wheel_speed, self.max_acceleration)


@dataclass(frozen=True)
class Manoeuvre:
    name: str
    duration: float
    wheels: Callable[[float], tuple[float, float]]  # t -> commanded (w_right, w_left)
    steady_from: float  # start of the steady-state window (s)
    step_response: bool = False  # whether the command steps (so a rise time means something)


def manoeuvres(setup: Setup, seed: int = 0) -> list[Manoeuvre]:
    """Straight line, arcs of several radii, spin in place and back and forth, a speed step and a random
    profile."""
    R, L, w_max = setup.wheel_radius, setup.track_width, setup.max_wheel_speed
    v_max = R * w_max

    def const(v: float, omega: float) -> Callable[[float], tuple[float, float]]:
        """Constant (v, omega) after a linear ramp from rest that the torque limit can follow."""
        w = kinematics.unicycle_to_wheels(v, omega, R, L)
        return lambda t: (float(w[0]) * min(1.0, t / RAMP_S), float(w[1]) * min(1.0, t / RAMP_S))

    result = [Manoeuvre("straight", 5.0, const(0.5 * v_max, 0.0), 1.0)]
    for radius in (0.25, 0.5, 1.0, 2.0):
        v = 0.5 * v_max / (1 + L / (2 * radius))  # outer wheel at half the limit
        result.append(Manoeuvre(f"arc r={radius:g}", 5.0, const(v, v / radius), 1.0))
    spin = 0.5 * w_max * 2 * R / L
    result.append(Manoeuvre("spin", 5.0, const(0.0, spin), 1.0))
    result.append(Manoeuvre("spin reversals", 8.0, reversals(setup, spin), 1.0))
    low, high = (float(kinematics.unicycle_to_wheels(f * v_max, 0.0, R, L)[0]) for f in (0.2, 0.6))
    result.append(Manoeuvre("speed step", 5.0, lambda t: (low, low) if t < STEP_AT_S else (high, high), 3.5,
                            step_response=True))
    rng = np.random.default_rng(seed)
    freq, phase = rng.uniform(0.1, 0.5, (2, 3)), rng.uniform(0, 2 * np.pi, (2, 3))

    def smooth(t: float) -> tuple[float, float]:
        w = 0.2 * w_max * np.sum(np.sin(2 * np.pi * freq * t + phase), axis=1) + 0.2 * w_max
        return float(w[0]), float(w[1])

    result.append(Manoeuvre("random smooth", 8.0, smooth, 1.0))
    return result


def reversals(setup: Setup, omega: float) -> Callable[[float], tuple[float, float]]:
    """Turning in place back and forth between +omega and -omega, the yaw rate changing at 2 a / L
    (each wheel at the torque cap's a): the ideal unicycle stays where it is."""
    R, L = setup.wheel_radius, setup.track_width
    alpha = 2 * setup.max_acceleration / L
    quarter = omega / alpha  # from 0 to +omega

    def wheels(t: float) -> tuple[float, float]:
        phase = (t / quarter + 1.0) % 4.0 - 1.0  # in [-1, 3): rising on [-1, 1], falling on [1, 3]
        rate = omega * (phase if phase <= 1.0 else 2.0 - phase)
        w = kinematics.unicycle_to_wheels(0.0, rate, R, L)
        return float(w[0]), float(w[1])

    return wheels


def robot_scenario(setup: Setup, name: str = "fidelity") -> Scenario:
    """A scenario holding one robot at the origin, facing +x, with `setup`'s parameters."""
    b = setup.body()
    body = {k: getattr(b, k) for k in ("model", "wheel_radius", "track_width", "body_radius", "mass",
                                       "max_wheel_speed", "max_acceleration")}
    return scenario.build(  # built as elements: a model path is a value, never XML text
        name=name, duration=10, physics={"timestep": setup.timestep, "integrator": setup.integrator},
        robot_defaults=body, controller={"safety_radius": 2 * b.body_radius + 0.01, "rate": 1 / (10 * setup.timestep)},
        sensor={"radius": 2 * b.body_radius + 1},
        robots=[("robot", {"name": "r", "pos": (0, 0), "yaw": 0.0, "goal": (1, 0)})])


class _Probe:
    """Reads one robot's state and health out of MuJoCo, every physics step."""

    def __init__(self, scene: compose.CompiledScene) -> None:
        m = scene.model
        self.m = m
        self.base = int(scene.robots.base_body[0])
        self.qpos, self.qvel = int(scene.robots.qpos_adr[0]), int(scene.robots.qvel_adr[0])
        self.wheels = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"r/{b}") for b in C.WHEEL_BODIES]
        self.wheel_dofs = (int(scene.robots.wheel_dof_right[0]), int(scene.robots.wheel_dof_left[0]))
        self.chassis = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"r/{C.CHASSIS_GEOM}")
        self.floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self.radius = scene.scenario.robots[0].body.wheel_radius
        self._vel = np.zeros(6)

    def pose(self, d: mujoco.MjData) -> np.ndarray:
        w, x, y, z = d.qpos[self.qpos + 3:self.qpos + 7]
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        return np.array([d.qpos[self.qpos], d.qpos[self.qpos + 1], yaw])

    def rates(self, d: mujoco.MjData, yaw: float) -> tuple[float, float]:
        """Forward speed and world-frame yaw rate of the base."""
        v = d.qvel[self.qvel] * math.cos(yaw) + d.qvel[self.qvel + 1] * math.sin(yaw)
        omega_world = d.xmat[self.base].reshape(3, 3) @ d.qvel[self.qvel + 3:self.qvel + 6]
        return float(v), float(omega_world[2])

    def tilt_deg(self, d: mujoco.MjData) -> float:
        up = d.xmat[self.base].reshape(3, 3)[:, 2]
        return math.degrees(math.acos(min(1.0, up[2])))

    def slip(self, d: mujoco.MjData) -> float:
        """Largest horizontal speed of a wheel's ground-contact point (0 when rolling perfectly)."""
        worst = 0.0
        for body in self.wheels:
            mujoco.mj_objectVelocity(self.m, d, mujoco.mjtObj.mjOBJ_BODY, body, self._vel, 0)
            omega, lin = self._vel[:3], self._vel[3:]
            contact = lin + np.cross(omega, [0.0, 0.0, -self.radius])
            worst = max(worst, math.hypot(contact[0], contact[1]))
        return worst

    def chassis_on_floor(self, d: mujoco.MjData) -> bool:
        geoms = d.contact.geom[: d.ncon]
        return bool(np.any(((geoms[:, 0] == self.chassis) & (geoms[:, 1] == self.floor))
                           | ((geoms[:, 1] == self.chassis) & (geoms[:, 0] == self.floor))))


def run_manoeuvre(setup: Setup, man: Manoeuvre) -> dict[str, Any]:
    """Drive one manoeuvre open loop on MuJoCo and on the exact unicycle; compare."""
    scene = compose.compile_scene(robot_scenario(setup))
    world = MujocoWorld(scene)
    d = world.data
    probe = _Probe(scene)
    R, L, dt = setup.wheel_radius, setup.track_width, setup.timestep
    ideal = probe.pose(d)
    steps = round(man.duration / dt)
    log = np.zeros((steps, 12))  # t, sim x y yaw, ideal x y yaw, v, omega, v_cmd, omega_cmd, slip
    tilt, chassis = 0.0, False
    for k in range(steps):
        t = k * dt
        w = world.set_wheel_speeds(np.array([man.wheels(t)]))[0]  # clamped to the wheel limit
        v_cmd, omega_cmd = kinematics.wheels_to_unicycle(w[0], w[1], R, L)
        world.step()
        ideal = kinematics.integrate_arc(ideal, v_cmd, omega_cmd, dt)
        pose = probe.pose(d)
        v, omega = probe.rates(d, pose[2])
        log[k] = [d.time, *pose, *ideal, v, omega, v_cmd, omega_cmd, probe.slip(d)]
        tilt = max(tilt, probe.tilt_deg(d))
        chassis = chassis or probe.chassis_on_floor(d)
    return _summarise(man, log, tilt, chassis, world.warnings())


def _relative_rms(measured: np.ndarray, commanded: np.ndarray) -> float | None:
    scale = np.sqrt(np.mean(commanded**2))
    if scale < 1e-6:
        return None
    return float(100 * np.sqrt(np.mean((measured - commanded) ** 2)) / scale)


def _rise_time(time: np.ndarray, measured: np.ndarray, commanded: np.ndarray) -> float | None:
    """Seconds from the last change of command until 95% of the final command is reached."""
    target = commanded[-1]
    changed = np.flatnonzero(np.abs(np.diff(commanded)) > 1e-9)
    start = changed[-1] + 1 if len(changed) else 0
    reached = np.flatnonzero(measured[start:] * np.sign(target) >= 0.95 * abs(target))
    return float(time[start + reached[0]] - time[start]) if len(reached) else None


def _summarise(man: Manoeuvre, log: np.ndarray, tilt: float, chassis: bool,
               warnings: dict[str, int]) -> dict[str, Any]:
    t, sim, ideal = log[:, 0], log[:, 1:4], log[:, 4:7]
    v, omega, v_cmd, omega_cmd, slip = log[:, 7], log[:, 8], log[:, 9], log[:, 10], log[:, 11]
    steady = t >= man.steady_from
    path = float(np.sum(np.linalg.norm(np.diff(np.vstack([[0.0, 0.0], ideal[:, :2]]), axis=0), axis=1)))
    drift = float(np.linalg.norm(sim[-1, :2] - ideal[-1, :2]))
    rise = _rise_time(t, v, v_cmd) if man.step_response else None
    return {
        "manoeuvre": man.name,
        "duration_s": man.duration,
        "v_error_pct": _relative_rms(v[steady], v_cmd[steady]),
        "omega_error_pct": _relative_rms(omega[steady], omega_cmd[steady]),
        "drift_m": drift,
        "drift_pct": 100 * drift / path if path > 0.01 else None,
        "heading_drift_rad": float(kinematics.wrap_angle(sim[-1, 2] - ideal[-1, 2])),
        "path_m": path,
        "rise_time_s": rise,
        "slip_mps_mean": float(slip[steady].mean()),
        "slip_mps_max": float(slip.max()),
        "max_tilt_deg": tilt,
        "tipped": tilt > TILT_LIMIT_DEG,
        "chassis_touched_floor": chassis,
        "warnings": warnings,
        "trace": {"t": t, "sim": sim, "ideal": ideal},
    }


def report(setup: Setup = Setup(), seed: int = 0, names: Iterable[str] | None = None) -> list[dict[str, Any]]:
    chosen = [m for m in manoeuvres(setup, seed) if names is None or m.name in set(names)]
    return [run_manoeuvre(setup, m) for m in chosen]


def without_traces(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in row.items() if k != "trace"} for row in rows]


REPORT_COLUMNS = ("manoeuvre", "v_error_pct", "omega_error_pct", "drift_pct", "drift_m", "heading_drift_rad",
                  "rise_time_s", "slip_mps_max", "max_tilt_deg", "chassis_touched_floor", "warnings")


def table(rows: list[dict[str, Any]], columns: Iterable[str] = REPORT_COLUMNS) -> str:
    columns = list(columns)
    cells = [[_cell(row[c]) for c in columns] for row in rows]
    widths = [max(len(c), *(len(r[i]) for r in cells)) for i, c in enumerate(columns)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(columns, widths, strict=True))]
    lines += ["  ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)) for r in cells]
    return "\n".join(lines)


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.3g}"
    if isinstance(value, dict):
        return ",".join(f"{k}={v}" for k, v in value.items()) or "none"
    return str(value)


# -- sweeps -----------------------------------------------------------------------------------

SWEEP_MANOEUVRES = ("straight", "arc r=0.5", "spin", "arc r=2")


def sweep(timesteps: Sequence[float] = (0.001, 0.002, 0.004, 0.005, 0.01),
          integrators: Sequence[str] = ("euler", "implicitfast", "rk4"),
          radii: Sequence[float] = (0.02, 0.033, 0.05, 0.1), tracks: Sequence[float] = (0.1, 0.16, 0.3, 0.5),
          base: Setup = Setup(),
          progress: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """Worst steady-state errors and drift over the core manoeuvres, for each configuration."""
    configs = [replace(base, timestep=dt, integrator=i) for dt in timesteps for i in integrators]
    for R in radii:
        for L in tracks:
            configs.append(replace(base, wheel_radius=R, track_width=L,
                                   body_radius=max(base.body_radius, L / 2 + C.WHEEL_HALF_WIDTH + 0.01)))
    rows: list[dict[str, Any]] = []
    for setup in configs:
        if progress is not None:
            progress(f"R={setup.wheel_radius:g} L={setup.track_width:g} dt={setup.timestep:g} {setup.integrator}")
        results = report(setup, names=SWEEP_MANOEUVRES)
        rows.append({
            "group": "size" if len(rows) >= len(timesteps) * len(integrators) else "solver",
            "timestep": setup.timestep, "integrator": setup.integrator,
            "wheel_radius": setup.wheel_radius, "track_width": setup.track_width,
            "v_error_pct": _worst(r["v_error_pct"] for r in results),
            "omega_error_pct": _worst(r["omega_error_pct"] for r in results),
            "drift_pct": _worst(r["drift_pct"] for r in results),
            "slip_mps_max": _worst(r["slip_mps_max"] for r in results),
            "misbehaved": any(r["tipped"] or r["chassis_touched_floor"] or r["warnings"] for r in results),
        })
    return rows


def _worst(values: Iterable[float | None]) -> float | None:
    present = [v for v in values if v is not None]
    return max(present) if present else None


SWEEP_COLUMNS = ("timestep", "integrator", "wheel_radius", "track_width", "v_error_pct",
                 "omega_error_pct", "drift_pct", "slip_mps_max", "misbehaved")


# -- closed loop ------------------------------------------------------------------------------

def closed_loop(scn: Scenario, duration: float | None = None) -> dict[str, Any]:
    """The same scenario and controller on MuJoCo robots and on ideal unicycles."""
    scene = compose.compile_scene(scn)
    physics = Simulation(scn, duration=duration, scene=scene).run().recording
    ideal = Simulation(scn, world="unicycle", duration=duration, scene=scene).run().recording
    return compare(physics, ideal)


def compare(physics: Recording, ideal: Recording) -> dict[str, Any]:
    steps = min(len(physics.time), len(ideal.time))
    gap = np.linalg.norm(physics.pose[:steps, :, :2] - ideal.pose[:steps, :, :2], axis=-1)
    robots: list[dict[str, Any]] = []
    for k, name in enumerate(physics.names):
        robots.append({
            "robot": name,
            "arrival_mujoco_s": _nan_to_none(physics.reach_time[k]),
            "arrival_ideal_s": _nan_to_none(ideal.reach_time[k]),
            "arrival_diff_s": _nan_to_none(physics.reach_time[k] - ideal.reach_time[k]),
            "max_deviation_m": float(gap[:, k].max()) if steps else None,
        })
    diffs = [abs(r["arrival_diff_s"]) for r in robots if r["arrival_diff_s"] is not None]
    return {
        "scenario": physics.scenario,
        "reached_mujoco": int(np.sum(~np.isnan(physics.reach_time))),
        "reached_ideal": int(np.sum(~np.isnan(ideal.reach_time))),
        "mean_abs_arrival_diff_s": float(np.mean(diffs)) if diffs else None,
        "max_abs_arrival_diff_s": float(np.max(diffs)) if diffs else None,
        "min_separation_mujoco": _closest(physics.close_pair_gap),
        "min_separation_ideal": _closest(ideal.close_pair_gap),
        "mean_deviation_m": float(gap.mean()) if steps else None,
        "max_deviation_m": float(gap.max()) if steps else None,
        "robots": robots,
        "_paths": (physics.pose[:, :, :2], ideal.pose[:, :, :2]),
    }


def _nan_to_none(value: float) -> float | None:
    return None if math.isnan(value) else float(value)


CLOSED_LOOP_COLUMNS = ("robot", "arrival_mujoco_s", "arrival_ideal_s", "arrival_diff_s", "max_deviation_m")

__all__ = ["Setup", "closed_loop", "compare", "manoeuvres", "report", "sweep", "table"]


def _closest(gaps: np.ndarray) -> float | None:
    """The smallest pair gap; None when no pair came within the tracked range."""
    return float(gaps.min()) if len(gaps) else None
