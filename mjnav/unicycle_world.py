"""The ideal robot the controller assumes: kinematic unicycles, integrated exactly.

Same interface as `physics.World`, so `simulation.simulate` can run a scenario on either and
the two runs can be compared (closed-loop fidelity). Wheel speeds are clamped to the limit and
act instantly; nothing collides; there are no obstacles and nothing blocks sight.
"""

from __future__ import annotations

import numpy as np

from mjnav import kinematics, movers, obstacles
from mjnav.physics import Contacts
from mjnav.scenario import Scenario


class UnicycleWorld:
    def __init__(self, scenario: Scenario) -> None:
        robots = scenario.robots
        self._pose = np.array([[*r.start, r.yaw] for r in robots], dtype=float)
        self._radius = np.array([r.body.wheel_radius for r in robots])
        self._track = np.array([r.body.track_width for r in robots])
        self._limit = np.array([r.body.max_wheel_speed for r in robots])[:, None]
        self._wheels = np.zeros((len(robots), 2))
        self._dt = scenario.timestep
        self._steps = 0
        self.tracks = [movers.MoverTrack(m) for m in scenario.movers]
        self.obstacles = obstacles.empty()  # the ideal world has no geometry

    @property
    def time(self) -> float:
        return self._steps * self._dt

    def _unicycle(self) -> tuple[np.ndarray, np.ndarray]:
        return kinematics.wheels_to_unicycle(self._wheels[:, 0], self._wheels[:, 1], self._radius, self._track)

    def positions(self) -> np.ndarray:
        return self._pose[:, :2].copy()

    def poses(self) -> np.ndarray:
        pose = self._pose.copy()
        pose[:, 2] = kinematics.wrap_angle(pose[:, 2])
        return pose

    def velocities(self) -> np.ndarray:
        v, _ = self._unicycle()
        return v[:, None] * np.column_stack([np.cos(self._pose[:, 2]), np.sin(self._pose[:, 2])])

    def wheel_speeds(self) -> np.ndarray:
        return self._wheels.copy()

    def set_wheel_speeds(self, wheels: np.ndarray) -> np.ndarray:
        self._wheels = np.clip(wheels, -self._limit, self._limit)
        return self._wheels.copy()

    def step(self) -> None:
        v, omega = self._unicycle()
        self._pose = kinematics.integrate_arc(self._pose, v, omega, self._dt)
        self._steps += 1

    def mover_states(self) -> tuple[np.ndarray, np.ndarray]:
        return movers.states(self.tracks, self.time)

    def contacts(self) -> Contacts:
        empty = np.empty((0, 2), dtype=int)
        return Contacts(empty, empty, empty)

    def warnings(self) -> dict[str, int]:
        return {}
