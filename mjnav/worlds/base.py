"""The world protocol: everything the simulation loop, the sensors and the probes ask of a world.

Two worlds implement it: `MujocoWorld` (the physics) and `UnicycleWorld` (the ideal kinematic
robots the controller assumes, with the same obstacles, movers, occlusion and contact rules
as geometry). Agents are the robots (0..n-1) followed by the movers (n..n+m-1).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from mjnav.obstacles import Obstacles


@dataclass(frozen=True)
class Contacts:
    """Pairs touching now (rows may repeat): robot-robot (i < j), (robot, mover), (robot, obstacle geom)."""

    robots: np.ndarray
    movers: np.ndarray
    obstacles: np.ndarray


_NONE = np.empty((0, 2), dtype=int)
_NONE.setflags(write=False)
NO_CONTACTS = Contacts(_NONE, _NONE, _NONE)  # shared: asked for every physics step


@dataclass(frozen=True)
class RayHits:
    """What each ray hit first: an agent index or -1, an obstacle index (into `World.obstacles`) or -1."""

    agent: np.ndarray
    obstacle: np.ndarray


class World(Protocol):
    """A running world of n robots and m movers, stepped one physics step at a time."""

    obstacles: Obstacles  # footprints of the static obstacles, fixed for the run

    @property
    def time(self) -> float: ...

    def poses(self) -> np.ndarray:
        """(n, 3): x, y, yaw of every robot."""
        ...

    def positions(self) -> np.ndarray:
        """(n, 2): x, y of every robot."""
        ...

    def velocities(self) -> np.ndarray:
        """(n, 2): linear velocity of every robot in the world frame."""
        ...

    def yaw_rates(self) -> np.ndarray:
        """(n,): yaw rate of every robot in the world frame (rad/s)."""
        ...

    def wheel_speeds(self) -> np.ndarray:
        """(n, 2): measured (right, left) wheel speeds."""
        ...

    def set_wheel_speeds(self, wheels: np.ndarray, slope: np.ndarray | None = None) -> np.ndarray:
        """Command (n, 2) (right, left) wheel speeds, changing at `slope` (rad/s^2; None: held);
        returns what was applied after the limits."""
        ...

    def step(self) -> None:
        """Advance one physics step."""
        ...

    def mover_states(self) -> tuple[np.ndarray, np.ndarray]:
        """(m, 2) positions and velocities of the movers."""
        ...

    def contacts(self) -> Contacts: ...

    def cast_rays(self, robot: int, targets: np.ndarray, cutoff: float) -> RayHits:
        """Rays from `robot`'s centre through each target (k, 2), up to `cutoff` metres."""
        ...

    def warnings(self) -> dict[str, int]:
        """Simulator warnings so far, by name (empty when all is well)."""
        ...
