"""Limited sensing: what each robot learns about the others, and nothing more.

Range sensing: robot i senses robot j when their centres are within i's sensing radius; it
then receives j's position and velocity. The result is one `Observation` per robot.
"""

from __future__ import annotations

import numpy as np

from mjnav.controllers.base import Observation


def in_range(positions: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(n, n) bool: [i, j] when robot i senses robot j (never itself)."""
    gaps = np.linalg.norm(positions[:, None, :] - positions[None, :, :], axis=-1)
    sensed = gaps <= radii[:, None]
    np.fill_diagonal(sensed, False)
    return sensed


def observations(
    time: float, poses: np.ndarray, velocities: np.ndarray, goals: np.ndarray, sensed: np.ndarray
) -> list[Observation]:
    """Each robot's own observation, built from the sensed mask."""
    result = []
    for i in range(len(poses)):
        ids = np.flatnonzero(sensed[i])
        result.append(
            Observation(
                time=time,
                pose=poses[i],
                velocity=velocities[i],
                goal=goals[i],
                neighbor_ids=ids,
                neighbor_positions=poses[ids, :2],
                neighbor_velocities=velocities[ids],
            )
        )
    return result
