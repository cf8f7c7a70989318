"""The controller interface: one robot's own observation in, a unicycle command out.

A controller never sees the simulation: everything it knows arrives in its `Observation`
(own pose and velocity, own goal, the neighbours its sensor reported this step). Whether a
robot has arrived is the task's judgement (`mjnav.task`), not the controller's.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, ClassVar

import numpy as np

from mjnav.obstacles import Obstacles
from mjnav.params import Param
from mjnav.registry import Registry
from mjnav.spec import RobotBody, RobotSpec


class Status(IntEnum):
    SOLVED = 0  # the controller's problem was solved as posed
    RELAXED = 1  # infeasible as posed: the controller's documented safe fallback was used
    FAILED = 2  # no solution at all: the robot was commanded to stop


SOLVED, RELAXED, FAILED = Status.SOLVED, Status.RELAXED, Status.FAILED


@dataclass(frozen=True)
class Observation:
    time: float
    pose: np.ndarray  # (3,) x, y, yaw of the robot centre
    velocity: np.ndarray  # (2,) own linear velocity in the world frame
    goal: np.ndarray  # (2,) centre of the goal set
    neighbor_ids: np.ndarray  # (k,) indices of the sensed agents (robots 0..n-1, then movers)
    neighbor_positions: np.ndarray  # (k, 2)
    neighbor_velocities: np.ndarray  # (k, 2)
    neighbor_clearance: np.ndarray | None = None  # (k,) centre distance to keep; None: safety_radius
    obstacles: Obstacles | None = None  # footprints of the sensed static obstacles
    goal_axes: tuple[float, float] = (0.15, 0.15)  # semi-axes of the goal ellipse (robot centre)
    # (k,) bool: the neighbour runs this controller and shares the avoidance (robots: True,
    # movers: False); None: every neighbour is cooperative
    neighbor_cooperative: np.ndarray | None = None
    # (k,) heading and yaw rate of each sensed robot (NaN for movers or unknown); None: unknown
    neighbor_headings: np.ndarray | None = None
    neighbor_yaw_rates: np.ndarray | None = None
    yaw_rate: float = float("nan")  # own measured yaw rate (rad/s); NaN: unknown
    # (k,) seconds since each reading was true (latency, or a held reading after a dropout); None: 0
    neighbor_age: np.ndarray | None = None
    position_error: float = 0.0  # declared bound of a sensed position's error (m)
    velocity_error: float = 0.0  # declared bound of a sensed velocity's error (m/s)
    # the static map the robot is given in advance (every obstacle footprint of its world, sensed
    # or not), for planning routes; None: no map
    static_map: Obstacles | None = None


@dataclass(frozen=True)
class Decision:
    v: float
    omega: float
    status: Status = Status.SOLVED
    solve_us: float = 0.0  # solver time (excluding Python), summed over iterations
    iterations: int = 1
    clf_slack: float = 0.0
    unknown_readings: int = 0  # sensed neighbours with a NaN position or velocity (worst case assumed)


class Controller(abc.ABC):
    """One robot's controller. Subclasses declare PARAMS (their XML attributes)."""

    PARAMS: ClassVar[dict[str, Param]] = {}

    def __init__(self, body: RobotBody, config: dict[str, Any], period: float, seed: int = 0) -> None:
        self.body = body
        self.config = config
        self.period = period
        self.seed = seed  # for any randomness, so runs repeat exactly

    @classmethod
    def check_robot(cls, robot: RobotSpec) -> tuple[str, str] | None:
        """A problem with a robot this controller would drive, as (attribute, message); None if fine."""
        return None

    def reset(self) -> None:  # noqa: B027 - optional hook, empty by default
        """Forget any memory of earlier steps."""

    @abc.abstractmethod
    def decide(self, obs: Observation) -> Decision: ...


CONTROLLERS: Registry[Controller] = Registry("controller", "mjnav.controllers")
register = CONTROLLERS.register
