"""Limited sensing: what each robot learns about the others and the world, and nothing more.

Agents are the robots (0..n-1) and the movers (n..n+m-1). Robot i senses agent j when their
centres are within i's `sensing_radius` and, with `sensing="line_of_sight"`, a ray from i's
chassis centre towards j first hits j (walls, shelves and other bodies block it). Obstacles are
sensed when within range (`range`) or when hit by one of the robot's `rays` scan rays
(`line_of_sight`), so an obstacle hidden behind another stays unknown.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjnav.controllers.base import Observation
from mjnav.obstacles import Obstacles
from mjnav.scenario import Scenario


@dataclass(frozen=True)
class SensorSetup:
    radius: np.ndarray  # (n,)
    line_of_sight: np.ndarray  # (n,) bool
    rays: np.ndarray  # (n,) scan rays for obstacles
    clearance: np.ndarray  # (n, n + m) centre distance robot i keeps from agent j

    @classmethod
    def of(cls, scenario: Scenario) -> SensorSetup:
        robots = scenario.robots
        safety = np.array([r.controller["safety_radius"] for r in robots])
        body = np.array([r.body.body_radius for r in robots])
        margin = np.array([r.controller["obstacle_margin"] for r in robots])
        mover_radius = np.array([m.radius for m in scenario.movers])
        clearance = np.hstack([
            np.repeat(safety[:, None], len(robots), axis=1),
            body[:, None] + margin[:, None] + mover_radius[None, :],
        ])
        return cls(
            radius=np.array([r.controller["sensing_radius"] for r in robots]),
            line_of_sight=np.array([r.controller["sensing"] == "line_of_sight" for r in robots]),
            rays=np.array([r.controller["rays"] for r in robots]),
            clearance=clearance,
        )


@dataclass(frozen=True)
class Reading:
    agents: np.ndarray  # (n, n + m) bool: robot i senses agent j
    obstacles: list[np.ndarray]  # per robot: indices into the world's obstacles
    obstacle_distance: np.ndarray  # (n, k) centre to every obstacle footprint (ground truth)


def in_range(positions: np.ndarray, radii: np.ndarray, others: np.ndarray | None = None) -> np.ndarray:
    """(n, n + m) bool: robot i has agent j within its radius (never itself)."""
    others = positions if others is None else others
    gaps = np.linalg.norm(positions[:, None, :] - others[None, :, :], axis=-1)
    sensed = gaps <= radii[:, None]
    n = len(positions)
    sensed[np.arange(n), np.arange(n)] = False
    return sensed


def sense(world, poses: np.ndarray, agents: np.ndarray, setup: SensorSetup) -> Reading:
    """What every robot senses now. `world` answers rays (physics.World) or has no geometry."""
    sensed = in_range(poses[:, :2], setup.radius, agents)
    obstacles: Obstacles = world.obstacles
    if len(obstacles):
        reach = np.array([obstacles.closest(p)[1] for p in poses[:, :2]])  # (n, k)
        in_reach = reach <= setup.radius[:, None]
    else:
        in_reach = np.zeros((len(poses), 0), dtype=bool)
    seen_obstacles = []
    for i in range(len(poses)):
        if setup.line_of_sight[i]:
            sensed[i] = _visible(world, i, agents, sensed[i], setup.radius[i])
            seen_obstacles.append(_scan(world, i, poses[i], setup.rays[i], setup.radius[i]) if len(obstacles)
                                  else np.empty(0, dtype=int))
        else:
            seen_obstacles.append(np.flatnonzero(in_reach[i]))
    return Reading(sensed, seen_obstacles, reach if len(obstacles) else np.zeros((len(poses), 0)))


def _visible(world, i: int, agents: np.ndarray, candidates: np.ndarray, radius: float) -> np.ndarray:
    ids = np.flatnonzero(candidates)
    visible = np.zeros_like(candidates)
    if len(ids):
        owners = world.geom_owner(world.first_hits(i, agents[ids], radius + 1.0))
        visible[ids] = owners == ids
    return visible


def _scan(world, i: int, pose: np.ndarray, rays: int, radius: float) -> np.ndarray:
    angles = pose[2] + 2 * np.pi * np.arange(rays) / rays
    targets = pose[:2] + np.column_stack([np.cos(angles), np.sin(angles)])
    hits = world.first_hits(i, targets, radius)
    static = hits[world.static_geom(hits)]
    return np.flatnonzero(np.isin(world.obstacles.geom_ids, static))


def observations(time: float, poses: np.ndarray, velocities: np.ndarray, goals: np.ndarray,
                 agents: np.ndarray, agent_velocities: np.ndarray, reading: Reading,
                 setup: SensorSetup, obstacles: Obstacles) -> list[Observation]:
    """Each robot's own observation, built from what it sensed."""
    result = []
    for i in range(len(poses)):
        ids = np.flatnonzero(reading.agents[i])
        result.append(Observation(
            time=time,
            pose=poses[i],
            velocity=velocities[i],
            goal=goals[i],
            neighbor_ids=ids,
            neighbor_positions=agents[ids],
            neighbor_velocities=agent_velocities[ids],
            neighbor_clearance=setup.clearance[i, ids],
            obstacles=obstacles.subset(reading.obstacles[i]),
        ))
    return result
