"""The ideal robot the controller assumes: kinematic unicycles, integrated exactly.

Same `World` protocol as `MujocoWorld`, so a scenario runs on either and the two runs can be
compared (closed-loop fidelity). Wheel speeds are clamped to the limit and act instantly; a
controller that declares the ramp gets them ramped over the period (`mjnav.actuation`). The
geometry is the compiled scene's: the same obstacle footprints, movers and robot discs block
rays (occlusion), and "contacts" are overlaps of those shapes.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from mjnav import kinematics, movers, obstacles
from mjnav.compose import CompiledScene, compile_world
from mjnav.spec import Scenario
from mjnav.worlds.base import Contacts, RayHits


class UnicycleWorld:
    def __init__(self, scene: CompiledScene | Scenario) -> None:
        """From a compiled scene, or a scenario (then only its static world is compiled)."""
        scenario = scene if isinstance(scene, Scenario) else scene.scenario
        model = compile_world(scene) if isinstance(scene, Scenario) else scene.model
        robots = scenario.robots
        self._pose = np.array([[*r.start, r.yaw] for r in robots], dtype=float)
        self._radius = np.array([r.body.wheel_radius for r in robots])
        self._track = np.array([r.body.track_width for r in robots])
        self._limit = np.array([r.body.max_wheel_speed for r in robots])[:, None]
        self._body = np.array([r.body.body_radius for r in robots])
        self._mover_radius = np.array([m.radius for m in scenario.movers])
        self._wheels = np.zeros((len(robots), 2))
        self._slope: np.ndarray | None = None
        self._dt = scenario.timestep
        self._steps = 0
        self.tracks = [movers.MoverTrack(m) for m in scenario.movers]
        self.obstacles = obstacles.of_model(model)

    @property
    def time(self) -> float:
        return self._steps * self._dt

    def _unicycle(self) -> tuple[np.ndarray, np.ndarray]:
        return kinematics.wheels_to_unicycle(self._wheels[:, 0], self._wheels[:, 1], self._radius, self._track)

    def positions(self) -> np.ndarray:
        positions: np.ndarray = self._pose[:, :2].copy()
        return positions

    def poses(self) -> np.ndarray:
        pose: np.ndarray = self._pose.copy()
        pose[:, 2] = kinematics.wrap_angle(pose[:, 2])
        return pose

    def velocities(self) -> np.ndarray:
        v, _ = self._unicycle()
        velocities: np.ndarray = v[:, None] * np.column_stack([np.cos(self._pose[:, 2]), np.sin(self._pose[:, 2])])
        return velocities

    def yaw_rates(self) -> np.ndarray:
        rates: np.ndarray = self._unicycle()[1].copy()
        return rates

    def wheel_speeds(self) -> np.ndarray:
        wheels: np.ndarray = self._wheels.copy()
        return wheels

    def set_wheel_speeds(self, wheels: np.ndarray, slope: np.ndarray | None = None) -> np.ndarray:
        self._wheels = np.clip(wheels, -self._limit, self._limit)
        self._slope = slope
        applied: np.ndarray = self._wheels.copy()
        return applied

    def step(self) -> None:
        """One physics step on the arc of the wheel speeds set (a ramp's mean over the step), after
        which the wheels are at the step's end of the ramp."""
        v, omega = self._unicycle()
        self._pose = kinematics.integrate_arc(self._pose, v, omega, self._dt)
        if self._slope is not None:
            self._wheels = np.clip(self._wheels + self._slope * self._dt / 2, -self._limit, self._limit)
            self._slope = None
        self._steps += 1

    def mover_states(self) -> tuple[np.ndarray, np.ndarray]:
        return movers.states(self.tracks, self.time)

    def _discs(self) -> tuple[np.ndarray, np.ndarray]:
        """Centres and radii of every agent: robots, then movers."""
        return np.vstack([self._pose[:, :2], self.mover_states()[0]]), np.concatenate([self._body, self._mover_radius])

    def contacts(self) -> Contacts:
        """Overlapping discs and footprints; candidate pairs from a k-d tree, not all pairs."""
        pos = self._pose[:, :2]
        tree = cKDTree(pos)
        reach = 2 * float(self._body.max(initial=0.0))
        pairs = tree.query_pairs(reach, output_type="ndarray").reshape(-1, 2)
        gap = np.linalg.norm(pos[pairs[:, 0]] - pos[pairs[:, 1]], axis=1) - self._body[pairs].sum(axis=1)
        robots = np.sort(pairs[gap < 0], axis=1)
        robots = robots[np.lexsort((robots[:, 1], robots[:, 0]))]
        mover_pos = self.mover_states()[0]
        touching_movers = []
        for k, (centre, radius) in enumerate(zip(mover_pos, self._mover_radius, strict=True)):
            near = np.array(tree.query_ball_point(centre, radius + reach / 2), dtype=int)
            inside = near[np.linalg.norm(pos[near] - centre, axis=1) < self._body[near] + radius]
            touching_movers += [(int(i), k) for i in sorted(inside)]
        robot, geom = (np.nonzero(self.obstacles.closest_many(pos)[1] < self._body[:, None]) if len(self.obstacles)
                       else (np.empty(0, dtype=int), np.empty(0, dtype=int)))
        touching = np.column_stack([robot, self.obstacles.geom_ids[geom]])
        return Contacts(robots.reshape(-1, 2), np.array(touching_movers, dtype=int).reshape(-1, 2),
                        np.array(touching, dtype=int).reshape(-1, 2))

    def cast_rays(self, robot: int, targets: np.ndarray, cutoff: float) -> RayHits:
        origin = self._pose[robot, :2]
        offsets = targets - origin
        directions = offsets / np.maximum(np.linalg.norm(offsets, axis=1, keepdims=True), 1e-12)
        all_centres, all_radii = self._discs()
        # only agents a ray of length `cutoff` can reach
        near = np.flatnonzero(np.linalg.norm(all_centres - origin, axis=1) <= cutoff + all_radii)
        near = near[near != robot]  # a robot's rays start inside its own body
        agent_t = obstacles.ray_circles(origin, directions, all_centres[near], all_radii[near])
        wall_t = self.obstacles.ray_distances(origin, directions)
        nearest_agent = np.argmin(agent_t, axis=1) if agent_t.shape[1] else np.zeros(len(targets), int)
        agent_d = agent_t[np.arange(len(targets)), nearest_agent] if agent_t.shape[1] else np.full(len(targets), np.inf)
        nearest_wall = np.argmin(wall_t, axis=1) if wall_t.shape[1] else np.zeros(len(targets), int)
        wall_d = wall_t[np.arange(len(targets)), nearest_wall] if wall_t.shape[1] else np.full(len(targets), np.inf)
        agent_first = (agent_d < wall_d) & (agent_d <= cutoff)
        wall_first = (wall_d <= agent_d) & (wall_d <= cutoff)
        agent = near[nearest_agent] if len(near) else np.full(len(targets), -1)
        return RayHits(np.where(agent_first, agent, -1), np.where(wall_first, nearest_wall, -1))

    def warnings(self) -> dict[str, int]:
        return {}
