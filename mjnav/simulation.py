"""The simulation loop: sense -> decide -> actuate -> step, recorded as it goes."""

from __future__ import annotations

import math
import time as clock
from typing import Protocol

import numpy as np
from tqdm import tqdm

from mjnav import kinematics, sensing
from mjnav.compose import CompiledScene
from mjnav.controllers import controller_class, make_controller
from mjnav.physics import World
from mjnav.recorder import Recorder, Recording


class FrameSink(Protocol):
    """Something that wants the simulation's state at its own times (e.g. a video)."""

    next_time: float

    def capture(self, world: World, sensed: np.ndarray | None = None) -> None: ...


class SimWorld(Protocol):
    """What the loop needs from a world: `physics.World` (MuJoCo) or `UnicycleWorld` (ideal)."""

    @property
    def time(self) -> float: ...
    def poses(self) -> np.ndarray: ...
    def positions(self) -> np.ndarray: ...
    def velocities(self) -> np.ndarray: ...
    def wheel_speeds(self) -> np.ndarray: ...
    def set_wheel_speeds(self, wheels: np.ndarray) -> np.ndarray: ...
    def step(self) -> None: ...
    def mover_states(self) -> tuple[np.ndarray, np.ndarray]: ...
    def contacts(self): ...
    def warnings(self) -> dict[str, int]: ...


def simulate(
    scene: CompiledScene,
    *,
    duration: float | None = None,
    frames: FrameSink | None = None,
    progress: bool = False,
    world: SimWorld | None = None,
) -> Recording:
    """Run `scene` on MuJoCo (default) or on another `world` built from the same scenario."""
    scenario = scene.scenario
    robots = scenario.robots
    duration = scenario.duration if duration is None else duration
    period, substeps = scenario.control_period, scenario.substeps
    world = World(scene) if world is None else world
    controllers = [make_controller(r.body, r.controller, period, seed=scenario.seed * 100_003 + k)
                   for k, r in enumerate(robots)]
    goal_checks = [controller_class(r.controller["type"]).reached for r in robots]
    goals = np.array([r.goal for r in robots], dtype=float)
    setup = sensing.SensorSetup.of(scenario)
    body_radius = np.array([r.body.body_radius for r in robots])
    wheel_radius = np.array([r.body.wheel_radius for r in robots])
    track_width = np.array([r.body.track_width for r in robots])
    recorder = Recorder(
        scene.robots.names, scene.movers.names, goals,
        np.array([r.controller["safety_radius"] for r in robots]),
        capacity=math.ceil(duration / period - 1e-9) + 1,
    )

    def at_goal(poses: np.ndarray) -> np.ndarray:
        return np.array([check(p, g, r.controller) for check, p, g, r in zip(goal_checks, poses, goals, robots)])

    render_s = 0.0

    sensed_now = None

    def capture() -> None:
        nonlocal render_s
        if frames is not None and world.time + 1e-9 >= frames.next_time:
            start = clock.perf_counter()
            frames.capture(world, sensed_now)
            render_s += clock.perf_counter() - start

    started = clock.perf_counter()
    capture()
    bar = tqdm(total=round(duration, 6), unit="sim s", disable=not progress, leave=False, mininterval=0.5,
               bar_format="{desc} {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]",
               desc=scenario.name)
    n = len(robots)
    decide_us = np.zeros(n)
    while world.time < duration - 1e-9:
        poses, velocities = world.poses(), world.velocities()
        reached = at_goal(poses)
        recorder.reached(world.time, reached)
        if reached.all():
            break
        mover_pos, mover_vel = world.mover_states()
        agents, agent_vel = np.vstack([poses[:, :2], mover_pos]), np.vstack([velocities, mover_vel])
        reading = sensing.sense(world, poses, agents, setup)
        sensed_now = reading.agents
        observations = sensing.observations(world.time, poses, velocities, goals, agents, agent_vel,
                                            reading, setup, world.obstacles)
        decisions = []
        for k, obs in enumerate(observations):
            t0 = clock.perf_counter()
            decisions.append(controllers[k].decide(obs))
            decide_us[k] = (clock.perf_counter() - t0) * 1e6
        command = np.array([(d.v, d.omega) for d in decisions])
        wheels = np.column_stack(kinematics.unicycle_to_wheels(command[:, 0], command[:, 1], wheel_radius, track_width))
        applied = world.set_wheel_speeds(wheels)
        recorder.record(
            time=world.time, pose=poses, velocity=velocities, command=command,
            wheel_command=applied, wheel_speed=world.wheel_speeds(),
            status=[d.status for d in decisions], solve_us=[d.solve_us for d in decisions],
            decide_us=decide_us, sensed=reading.agents,
            clf_slack=[d.clf_slack for d in decisions],
            obstacle_clearance=reading.obstacle_distance.min(axis=1, initial=np.inf) - body_radius,
        )
        for _ in range(substeps):
            world.step()
            contacts = world.contacts()
            recorder.physics_step(world.time, world.positions(), contacts.robots)
            if len(contacts.movers) or len(contacts.obstacles):
                recorder.world_contacts(world.time, contacts, world.velocities(), world.positions(),
                                        world.mover_states()[0])
            capture()
        bar.update(period)
    recorder.reached(world.time, at_goal(world.poses()))
    bar.close()
    wall_s = clock.perf_counter() - started
    return recorder.finish(scenario.name, period, sim_s=world.time, wall_s=wall_s,
                           render_s=render_s, warnings=world.warnings())
