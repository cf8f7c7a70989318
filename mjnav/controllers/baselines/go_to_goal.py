"""`go-to-goal`: no avoidance at all, the floor of every comparison.

A point at distance l ahead of the robot (the Robotarium's projection distance) is driven to the goal
as a single integrator, u = k (goal - p) with |u| at most the top speed, and u maps to the unicycle
exactly: v = u . h, omega = u . h_perp / l (h the heading). The wheels are scaled together to their
limit, so the command keeps its direction (the Robotarium's `threshold`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from mjnav.controllers.base import (
    Controller,
    Decision,
    Decisions,
    GroupDecider,
    Observation,
    Observations,
    goal_wider_than_lookahead,
    register,
)
from mjnav.params import Param, positive
from mjnav.spec import RobotBody, RobotSpec

PARAMS: dict[str, Param] = {
    "lookahead": Param("float", 0.05, "distance l of the driven point ahead of the robot (the Robotarium's "
                       "projection_distance)", positive, unit="m"),
    "gain": Param("float", 1.0, "proportional gain k of the point's velocity towards the goal (the Robotarium's "
                  "si position controller's velocity gain)", positive, unit="1/s"),
}


class Bodies:
    """The arrays of a group's bodies and look-ahead settings that the point controller needs."""

    def __init__(self, bodies: list[RobotBody], configs: list[dict[str, Any]]) -> None:
        self.wheel_radius = np.array([b.wheel_radius for b in bodies])
        self.track = np.array([b.track_width for b in bodies])
        self.max_wheel_speed = np.array([b.max_wheel_speed for b in bodies])
        self.max_speed = self.wheel_radius * self.max_wheel_speed
        self.lookahead = np.array([c["lookahead"] for c in configs], dtype=float)
        self.gain = np.array([c["gain"] for c in configs], dtype=float)

    def __len__(self) -> int:
        return len(self.track)


def heading(obs: Observations) -> np.ndarray:
    """(n, 2) unit heading of every robot."""
    return np.stack([np.cos(obs.pose[:, 2]), np.sin(obs.pose[:, 2])], axis=1)


def points(obs: Observations, s: Bodies) -> np.ndarray:
    """(n, 2) the driven point of every robot, l ahead of its centre."""
    result: np.ndarray = obs.pose[:, :2] + s.lookahead[:, None] * heading(obs)
    return result


def nominal(obs: Observations, s: Bodies) -> np.ndarray:
    """(n, 2) the point's velocity towards the goal, k (goal - p), at most the top speed."""
    u = s.gain[:, None] * (obs.goal - points(obs, s))
    norm = np.linalg.norm(u, axis=1)
    scale = np.minimum(1.0, s.max_speed / np.maximum(norm, 1e-12))
    result: np.ndarray = u * scale[:, None]
    return result


def to_unicycle(obs: Observations, s: Bodies, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The point's velocity u as (v, omega), both wheels scaled together to their limit."""
    h = heading(obs)
    v = np.einsum("ni,ni->n", u, h)
    omega = (h[:, 0] * u[:, 1] - h[:, 1] * u[:, 0]) / s.lookahead
    wheel = (np.abs(v) + np.abs(omega) * s.track / 2) / s.wheel_radius
    scale = np.minimum(1.0, s.max_wheel_speed / np.maximum(wheel, 1e-12))
    return v * scale, omega * scale


def decisions(v: np.ndarray, omega: np.ndarray, status: np.ndarray | None = None) -> Decisions:
    n = len(v)
    return Decisions(v=v, omega=omega, status=np.zeros(n, np.int8) if status is None else status,
                     solve_us=np.zeros(n), iterations=np.ones(n, int), clf_slack=np.zeros(n),
                     unknown_readings=np.zeros(n, int))


class PointController(Controller):
    """A controller of the point ahead, decided for a whole group at once (`decide_group`)."""

    BODIES: ClassVar[type[Bodies]] = Bodies

    @classmethod
    def check_robot(cls, robot: RobotSpec) -> tuple[str, str] | None:
        return goal_wider_than_lookahead(robot)

    @classmethod
    def decide_group(cls, obs: Observations, s: Bodies) -> Decisions:
        raise NotImplementedError

    @classmethod
    def group(cls, controllers: Sequence[Controller]) -> GroupDecider:
        return PointGroup(cls, cls.BODIES([c.body for c in controllers], [c.config for c in controllers]))

    def decide(self, obs: Observation) -> Decision:
        return self.group([self]).decide(Observations.stack([obs]))[0].robot(0)


class PointGroup(GroupDecider):
    def __init__(self, kind: type[PointController], bodies: Bodies) -> None:
        self.kind, self.bodies = kind, bodies

    def decide(self, obs: Observations) -> tuple[Decisions, np.ndarray | None]:
        return self.kind.decide_group(obs, self.bodies), None


@register("go-to-goal")
class GoToGoal(PointController):
    """Straight for the goal, no avoidance: the floor of every comparison."""

    PARAMS = PARAMS

    @classmethod
    def decide_group(cls, obs: Observations, s: Bodies) -> Decisions:
        return decisions(*to_unicycle(obs, s, nominal(obs, s)))
