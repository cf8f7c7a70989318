"""The controller interface: one robot's own observation in, a unicycle command out.

A controller never sees the simulation: everything it knows arrives in its `Observation`
(own pose and velocity, own goal, the neighbours its sensor reported this step).
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from mjnav.obstacles import Obstacles
from mjnav.params import Param

if TYPE_CHECKING:
    from mjnav.scenario import RobotBody

# Decision.status values
SOLVED = 0  # the controller's problem was solved as posed
RELAXED = 1  # infeasible as posed: the controller's documented safe fallback was used
FAILED = 2  # no solution at all: the robot was commanded to stop
STATUS_NAMES = {SOLVED: "solved", RELAXED: "relaxed", FAILED: "failed"}


@dataclass(frozen=True)
class Observation:
    time: float
    pose: np.ndarray  # (3,) x, y, yaw of the robot centre
    velocity: np.ndarray  # (2,) own linear velocity in the world frame
    goal: np.ndarray  # (2,)
    neighbor_ids: np.ndarray  # (k,) indices of the sensed robots
    neighbor_positions: np.ndarray  # (k, 2)
    neighbor_velocities: np.ndarray  # (k, 2)
    neighbor_clearance: np.ndarray | None = None  # (k,) centre distance to keep; None: safety_radius
    obstacles: Obstacles | None = None  # footprints of the sensed static obstacles


@dataclass(frozen=True)
class Decision:
    v: float
    omega: float
    status: int = SOLVED
    solve_us: float = 0.0  # solver time (excluding Python), summed over iterations
    iterations: int = 1
    clf_slack: float = 0.0


class Controller(abc.ABC):
    """One robot's controller. Subclasses declare PARAMS (their XML attributes)."""

    PARAMS: dict[str, Param] = {}

    def __init__(self, body: RobotBody, config: dict[str, Any], period: float, seed: int = 0) -> None:
        self.body = body
        self.config = config
        self.period = period
        self.seed = seed  # for any randomness, so runs repeat exactly

    def reset(self) -> None:
        """Forget any memory of earlier steps."""

    @abc.abstractmethod
    def decide(self, obs: Observation) -> Decision: ...

    @classmethod
    def reached(cls, obs_pose: np.ndarray, goal: np.ndarray, config: dict[str, Any]) -> bool:
        """Whether this controller considers the goal reached (default: within 5 cm)."""
        return bool(np.linalg.norm(obs_pose[:2] - goal) <= 0.05)
