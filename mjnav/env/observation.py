"""What a learning robot observes: its own `Observation`, flattened into one float32 vector.

Layout (`Layout.slices()` names each part), every vector in the robot's own frame (x ahead, y to its left):

    own         speed, lateral_speed (m/s), yaw_rate (rad/s), cos_heading, sin_heading (world heading),
                goal_x, goal_y (m, the goal's centre), goal_distance (m)                             8 values
    neighbours  k slots, nearest first: x, y (m), vx, vy (m/s, its velocity), clearance (m, the centre
                distance to keep from it), present (1, or 0 for an empty slot, all zeros)      6 k values
    rays        under line-of-sight sensing, the distance (m) along each of the sensor's scan rays
                (evenly spaced from the heading, counter-clockwise) to the obstacles it saw, the
                sensor radius where a ray saw none                                              rays values

Only what the robot's sensor reported enters: a neighbour out of range, out of sight or at an unknown place
(a lost reading) is an empty slot; an unknown velocity reads 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjnav.controllers.base import Observations

OWN = ("speed", "lateral_speed", "yaw_rate", "cos_heading", "sin_heading", "goal_x", "goal_y", "goal_distance")
NEIGHBOR = ("x", "y", "vx", "vy", "clearance", "present")


@dataclass(frozen=True)
class Layout:
    neighbors: int  # k slots
    rays: int  # 0 without line-of-sight sensing

    @property
    def size(self) -> int:
        return len(OWN) + len(NEIGHBOR) * self.neighbors + self.rays

    def slices(self) -> dict[str, slice]:
        own, slots = len(OWN), len(NEIGHBOR) * self.neighbors
        return {"own": slice(0, own), "neighbors": slice(own, own + slots),
                "rays": slice(own + slots, own + slots + self.rays)}


def _to_robot_frame(vectors: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(n, ..., 2) world vectors in each robot's frame (yaw (n,))."""
    c, s = np.cos(yaw), np.sin(yaw)
    shape = (len(yaw),) + (1,) * (vectors.ndim - 2)
    c, s = c.reshape(shape), s.reshape(shape)
    x, y = vectors[..., 0], vectors[..., 1]
    return np.stack([c * x + s * y, -s * x + c * y], axis=-1)


def encode(obs: Observations, layout: Layout, sensor_radius: np.ndarray, ray_counts: np.ndarray) -> np.ndarray:
    """(n, layout.size) float32: every robot's observation vector (`ray_counts` (n,): its scan rays, 0 if none)."""
    n, yaw = len(obs), obs.pose[:, 2]
    out = np.zeros((n, layout.size), dtype=np.float32)
    parts = layout.slices()
    velocity = _to_robot_frame(np.nan_to_num(obs.velocity), yaw)
    goal = _to_robot_frame(obs.goal - obs.pose[:, :2], yaw)
    own = np.column_stack([velocity, np.nan_to_num(obs.yaw_rate), np.cos(yaw), np.sin(yaw), goal,
                           np.linalg.norm(goal, axis=1)])
    out[:, parts["own"]] = own
    out[:, parts["neighbors"]] = _neighbors(obs, layout.neighbors, yaw).reshape(n, -1)
    if layout.rays:
        out[:, parts["rays"]] = _rays(obs, layout.rays, sensor_radius, ray_counts)
    return out


def _neighbors(obs: Observations, k: int, yaw: np.ndarray) -> np.ndarray:
    n = len(obs)
    slots = np.zeros((n, k, len(NEIGHBOR)))
    if k == 0 or obs.neighbor_ids.shape[1] == 0:
        return slots
    known = obs.valid & np.all(np.isfinite(obs.neighbor_positions), axis=2)
    offset = np.where(known[..., None], obs.neighbor_positions - obs.pose[:, None, :2], 0.0)
    distance = np.where(known, np.linalg.norm(offset, axis=2), np.inf)
    order = np.argsort(distance, axis=1, kind="stable")[:, :k]
    taken = np.take_along_axis(known, order, axis=1)
    rel = _to_robot_frame(np.take_along_axis(offset, order[..., None], axis=1), yaw)
    velocity = np.nan_to_num(np.take_along_axis(obs.neighbor_velocities, order[..., None], axis=1))
    clearance = np.nan_to_num(np.take_along_axis(obs.neighbor_clearance, order, axis=1))
    filled = np.concatenate([rel, _to_robot_frame(velocity, yaw), clearance[..., None],
                             np.ones((*order.shape, 1))], axis=2)
    width = order.shape[1]
    slots[:, :width] = np.where(taken[..., None], filled, 0.0)
    return slots


def _rays(obs: Observations, rays: int, radius: np.ndarray, counts: np.ndarray) -> np.ndarray:
    n = len(obs)
    scan = np.zeros((n, rays))
    for i in range(n):
        if counts[i] == 0:
            continue
        scan[i, : counts[i]] = radius[i]
        sensed = obs.obstacles[i]
        if sensed is None or not len(sensed):
            continue
        angles = obs.pose[i, 2] + 2 * np.pi * np.arange(counts[i]) / counts[i]
        directions = np.column_stack([np.cos(angles), np.sin(angles)])
        hits = sensed.ray_distances(obs.pose[i, :2], directions).min(axis=1)
        scan[i, : counts[i]] = np.minimum(hits, radius[i])
    return scan
