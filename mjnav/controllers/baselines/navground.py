"""The adapter to navground's behaviours (Guzzi et al., navground 0.7): theirs, not re-implemented.

A navground behaviour takes an agent's pose, twist, target and the neighbours and obstacles it perceives,
and returns a twist. Each robot here owns one behaviour of navground's "2WDiff" kinematics with our wheel
axis and top speed, so its commands fit our wheel limits (`enforce_feasibility`). How our settings map:

    navground            mjnav
    radius               the robot's body_radius
    safety_margin        the controller's obstacle_margin
    neighbour radius     the clearance the robot keeps from it (r from a robot, body + margin + radius from a
                         mover) minus radius and safety_margin: navground keeps radius + safety_margin +
                         neighbour radius between centres, which is then exactly our clearance
    optimal_speed        `optimal_speed` (default: the robot's top speed)
    horizon              `horizon`
    target               Point(goal, tolerance = half the goal ellipse's smaller semi-axis)
    obstacles            the sensed footprints: a circle is a Disc, a box four LineSegments, a stadium two
                         Discs and two LineSegments
    neighbours           the sensed agents (position, velocity; an unknown velocity is taken as 0 and counted)

navground is an optional extra: pip install 'mjnav[baselines]'. Without it the types are listed and a
scenario that uses one fails validation saying so.
"""

from __future__ import annotations

import math
from types import ModuleType
from typing import Any, ClassVar

import numpy as np

from mjnav.controllers.base import Controller, Decision, Observation
from mjnav.obstacles import BOX, CIRCLE, Obstacles
from mjnav.params import Param, positive
from mjnav.spec import RobotBody, RobotSpec

INSTALL = "pip install 'mjnav[baselines]'"
KINEMATICS = "2WDiff"  # navground's differential drive: wheel_axis and max_speed

COMMON: dict[str, Param] = {
    "optimal_speed": Param("float", None, "navground's optimal_speed: the speed the behaviour prefers (default: "
                           "the robot's top speed)", positive, unit="m/s"),
    "horizon": Param("float", 5.0, "navground's horizon: how far ahead the behaviour looks (navground's default)",
                     positive, unit="m"),
}


def core() -> ModuleType:
    """navground.core, or a ValueError saying how to install it."""
    try:
        import navground.core
    except ImportError:
        raise ValueError(f"navground's behaviours need navground: {INSTALL}") from None
    return navground.core


def available() -> bool:
    try:
        core()
    except ValueError:
        return False
    return True


class NavgroundBehavior(Controller):
    """One navground behaviour per robot; subclasses name it (`BEHAVIOR`) and declare its own properties
    (`OWN`, with navground's defaults unless the issue of a fair comparison says otherwise)."""

    BEHAVIOR: ClassVar[str] = ""
    OWN: ClassVar[dict[str, Param]] = {}

    def __init__(self, body: RobotBody, config: dict[str, Any], period: float, seed: int = 0) -> None:
        super().__init__(body, config, period, seed)
        self.ng = core()
        self.behavior = self._make()

    def _make(self) -> Any:
        ng = self.ng
        behavior = ng.Behavior.make_type(self.BEHAVIOR)
        kinematics = ng.Kinematics.make_type(KINEMATICS)
        kinematics.set("wheel_axis", self.body.track_width)
        kinematics.max_speed = self.body.max_speed
        behavior.kinematics = kinematics
        behavior.radius = self.body.body_radius
        behavior.safety_margin = self.config["obstacle_margin"]
        behavior.optimal_speed = self.config["optimal_speed"] or self.body.max_speed
        behavior.horizon = self.config["horizon"]
        for name in self.OWN:
            behavior.set(name, self.config[name])
        return behavior

    @classmethod
    def check_robot(cls, robot: RobotSpec) -> tuple[str, str] | None:
        if not available():
            return "type", f"controller {robot.controller.type!r} is navground's {cls.BEHAVIOR}: {INSTALL}"
        return None

    def reset(self) -> None:
        self.behavior = self._make()

    def decide(self, obs: Observation) -> Decision:
        ng, behavior = self.ng, self.behavior
        behavior.pose = ng.Pose2(obs.pose[:2], float(obs.pose[2]))
        yaw_rate = obs.yaw_rate if math.isfinite(obs.yaw_rate) else 0.0
        behavior.twist = ng.Twist2(obs.velocity, yaw_rate, ng.Frame.absolute)
        behavior.actuated_twist = behavior.twist  # what the wheels carry out: the measured twist
        behavior.target = ng.Target.Point(obs.goal, 0.5 * min(obs.goal_axes))
        state = behavior.environment_state
        neighbors, unknown = self._neighbors(obs)
        state.neighbors = neighbors
        discs, lines = footprints(ng, obs.obstacles)
        state.static_obstacles, state.line_obstacles = discs, lines
        # navground 0.7's first answer to a state can depend on memory it has not initialised (a run would
        # not repeat exactly); the second, to the same state, does not. The first answer is taken as actuated
        # (assume_cmd_is_actuated): the measured twist is put back, or HL would relax twice a step
        behavior.compute_cmd(self.period, ng.Frame.relative, True)
        behavior.actuated_twist = ng.Twist2(obs.velocity, yaw_rate, ng.Frame.absolute)
        cmd = behavior.compute_cmd(self.period, ng.Frame.relative, True)
        return Decision(v=float(cmd.velocity[0]), omega=float(cmd.angular_speed), unknown_readings=unknown)

    def _neighbors(self, obs: Observation) -> tuple[list[Any], int]:
        own = self.body.body_radius + self.config["obstacle_margin"]
        clearance = (obs.neighbor_clearance if obs.neighbor_clearance is not None
                     else np.full(len(obs.neighbor_ids), self.config["safety_radius"]))
        neighbors, unknown = [], 0
        for k, agent in enumerate(obs.neighbor_ids):
            position, velocity = obs.neighbor_positions[k], obs.neighbor_velocities[k]
            if not np.all(np.isfinite(position)):
                unknown += 1
                continue
            if not np.all(np.isfinite(velocity)):
                unknown += 1
                velocity = np.zeros(2)
            radius = max(float(clearance[k]) - own, 0.0)
            neighbors.append(self.ng.Neighbor(position, radius, velocity, int(agent)))
        return neighbors, unknown


def footprints(ng: ModuleType, obstacles: Obstacles | None) -> tuple[list[Any], list[Any]]:
    """Sensed footprints as navground's Discs and LineSegments."""
    discs: list[Any] = []
    lines: list[Any] = []
    if obstacles is None:
        return discs, lines
    for k in range(len(obstacles)):
        center, axes, half, radius = (obstacles.center[k], obstacles.axes[k], obstacles.half[k],
                                      float(obstacles.radius[k]))
        if obstacles.kind[k] == CIRCLE:
            discs.append(ng.Disc(center, radius))
        elif obstacles.kind[k] == BOX:
            corners = [center + axes @ (sx * half[0], sy * half[1]) for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))]
            lines.extend(ng.LineSegment(corners[i], corners[(i + 1) % 4]) for i in range(4))
        else:  # a stadium: a segment along the local x, thickened by its radius
            along, across = axes[:, 0] * half[0], axes[:, 1] * radius
            discs.extend(ng.Disc(center + sign * along, radius) for sign in (1, -1))
            lines.extend(ng.LineSegment(center - along + side, center + along + side) for side in (across, -across))
    return discs, lines
