"""The validated scenario as frozen data: what the parser produces and everything else reads.

A leaf module: it imports nothing from mjnav, so every other module can depend on it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

Point = tuple[float, float]


class ScenarioError(Exception):
    """A problem with a scenario, located as precisely as the input allows."""

    def __init__(
        self,
        message: str,
        *,
        path: Path | str | None = None,
        line: int | None = None,
        element: str | None = None,
        attribute: str | None = None,
    ) -> None:
        super().__init__(message)
        self.message = message
        self.path = str(path) if path is not None else "<string>"
        self.line = line
        self.element = element
        self.attribute = attribute

    def __str__(self) -> str:
        where = self.path + (f":{self.line}" if self.line else "")
        what = f"<{self.element}>" if self.element else ""
        if self.attribute:
            what += f" attribute '{self.attribute}'"
        return f"{where}: {what + ': ' if what else ''}{self.message}"


def option_source(path: Path | str | None, option: str) -> str:
    """Where a value given as `--set KEY=VALUE` (`option`) on the scenario at `path` came from."""
    return f"{path if path is not None else '<string>'} (--set {option})"


MAX_REPORTED_ERRORS = 50  # problems listed for one file; the rest are counted


class ScenarioErrors(ScenarioError):
    """Several problems with one scenario, reported together; the first one's location is the error's."""

    def __init__(self, errors: Sequence[ScenarioError]) -> None:
        first = errors[0]
        super().__init__(first.message, path=first.path, line=first.line, element=first.element,
                         attribute=first.attribute)
        self.errors = tuple(errors)

    @staticmethod
    def of(errors: Sequence[ScenarioError]) -> ScenarioError:
        """One error for all of `errors`: the error itself when there is only one."""
        flat = [e for err in errors for e in (err.errors if isinstance(err, ScenarioErrors) else (err,))]
        return flat[0] if len(flat) == 1 else ScenarioErrors(flat)

    def __str__(self) -> str:
        lines = [str(e) for e in self.errors[:MAX_REPORTED_ERRORS]]
        if len(self.errors) > MAX_REPORTED_ERRORS:
            lines.append(f"... and {len(self.errors) - MAX_REPORTED_ERRORS} more problems")
        return "\n".join(lines)


class ScenarioWarning(FutureWarning):
    """Something in a scenario still works but should change (shown by default, one line)."""


@dataclass(frozen=True)
class RobotBody:
    """Physical parameters of one robot, as they go into its MuJoCo model."""

    model: Path
    wheel_radius: float
    track_width: float
    body_radius: float
    mass: float
    max_wheel_speed: float
    max_acceleration: float

    @property
    def max_speed(self) -> float:
        """Top linear speed (m/s): both wheels at their limit."""
        return self.wheel_radius * self.max_wheel_speed


@dataclass(frozen=True)
class Goal:
    """The goal set: an ellipse around `center` with semi-axes `axes`, judged on the robot centre."""

    center: Point
    axes: Point


def _frozen(values: Mapping[str, Any]) -> Mapping[str, Any]:
    return MappingProxyType(dict(values))


@dataclass(frozen=True)
class SensorSpec:
    """A robot's sensor: its registered `type`, range, declared error bounds and the type's own parameters."""

    type: str
    radius: float
    params: Mapping[str, Any] = field(default_factory=dict)
    position_noise: float = 0.0  # bound of the position error of a reading (m), uniform in a disc
    velocity_noise: float = 0.0  # bound of the velocity error (m/s), uniform in a disc
    latency: int = 0  # readings describe the world this many control periods ago
    dropout: float = 0.0  # probability that a reading of a tracked agent is lost in a step

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", _frozen(self.params))


@dataclass(frozen=True)
class ControllerSpec:
    """A robot's controller: its registered `type`, the clearances it must keep, its own parameters."""

    type: str
    safety_radius: float  # centre-to-centre distance r kept from other robots (m)
    obstacle_margin: float  # clearance beyond the body kept from obstacles and movers (m)
    params: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", _frozen(self.params))

    @property
    def kind(self) -> tuple[str, Any]:
        """The avoidance rule the robot runs (its type and preset): robots of one kind share the avoidance."""
        return self.type, self.params.get("preset")

    def settings(self) -> dict[str, Any]:
        """Everything the controller is configured with, as one plain dictionary."""
        return {**self.params, "type": self.type, "safety_radius": self.safety_radius,
                "obstacle_margin": self.obstacle_margin}


@dataclass(frozen=True)
class RobotSpec:
    name: str
    start: Point
    yaw: float
    goal: Goal
    body: RobotBody
    sensor: SensorSpec
    controller: ControllerSpec
    line: int | None = None


@dataclass(frozen=True)
class MoverSpec:
    """A non-cooperative agent: a kinematic body on a waypoint path at constant speed."""

    name: str
    radius: float
    speed: float
    path: tuple[Point, ...]  # waypoints; the mover starts at the first
    loop: bool  # after the last waypoint: back to the first (true) or stop there (false)
    line: int | None = None


@dataclass(frozen=True)
class StaticGeom:
    """An obstacle a generator adds to the world: data MuJoCo's `MjSpec` builds, never MJCF text."""

    name: str  # a plain name (`mjnav.params.PATTERNS`)
    type: str  # "cylinder" (upright); the names of `mujoco.mjtGeom` without the prefix
    size: tuple[float, float]  # radius and half height
    pos: tuple[float, float, float]
    rgba: tuple[float, float, float, float]
    line: int | None = None  # of the generator element
    element: str | None = None  # the generator element's tag


@dataclass(frozen=True)
class Scenario:
    name: str
    path: Path | None
    duration: float
    seed: int
    timestep: float
    integrator: str
    control_rate: float
    world_xml: str  # MJCF worldbody children, passed through to MuJoCo
    world_line: int | None
    robots: tuple[RobotSpec, ...]
    movers: tuple[MoverSpec, ...] = ()
    source: str = ""  # the scenario text after overrides (what produced this spec)
    line: int | None = None  # of the <scenario> element (its duration, for errors found later)
    duration_option: str | None = None  # "duration=VALUE" when --set gave the duration
    overrides: tuple[tuple[str, str], ...] = ()  # the `--set KEY=VALUE` settings applied to the file
    world_geoms: tuple[StaticGeom, ...] = ()  # obstacles the generators add (pillars), after world_xml's

    @property
    def control_period(self) -> float:
        return 1.0 / self.control_rate

    @property
    def substeps(self) -> int:
        return round(self.control_period / self.timestep)

    @property
    def fleet(self) -> FleetBounds:
        return fleet_bounds(self.robots, self.movers)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(r.name for r in self.robots)

    def robot(self, name: str) -> RobotSpec:
        for spec in self.robots:
            if spec.name == name:
                return spec
        raise KeyError(name)


@dataclass(frozen=True)
class FleetBounds:
    """What every robot may assume of the agents it senses: declared by the scenario, never a robot's own.

    `max_speed` and `max_acceleration` bound every robot (the fleet's fastest and most agile),
    `min_braking` is the weakest robot's braking (its max_acceleration), `max_turn_acceleration`
    bounds the centripetal acceleration |v omega| of a differential drive (v_max^2 / (2 L) over the
    fleet), `mover_speed` the fastest mover's speed and `mover_radius` the largest mover's radius;
    `robots` and `kinds` count the robots and the avoidance rules they run, `max_safety_radius` is
    the largest r (a pair of robots keeps the larger of its two: `mjnav.sensing`).
    """

    max_speed: float
    max_acceleration: float
    min_braking: float
    max_turn_acceleration: float
    mover_speed: float = 0.0
    mover_radius: float = 0.0  # the largest mover's
    robots: int = 1  # how many robots the scenario has
    kinds: int = 1  # how many avoidance rules its robots run (controller type and preset)
    max_safety_radius: float = 0.0  # the largest r: a pair of robots keeps the larger of its two

    @property
    def centre_acceleration(self) -> float:
        """Bound on |d^2 c / dt^2| of any robot's centre: along its heading plus across it."""
        return self.max_acceleration + self.max_turn_acceleration


def fleet_bounds(robots: Sequence[RobotSpec], movers: Sequence[MoverSpec] = ()) -> FleetBounds:
    """The declared bounds of a scenario's robots and movers."""
    bodies = [r.body for r in robots]
    return FleetBounds(
        max_speed=max(b.max_speed for b in bodies),
        max_acceleration=max(b.max_acceleration for b in bodies),
        min_braking=min(b.max_acceleration for b in bodies),
        max_turn_acceleration=max(b.max_speed**2 / (2 * b.track_width) for b in bodies),
        mover_speed=max((m.speed for m in movers), default=0.0),
        mover_radius=max((m.radius for m in movers), default=0.0),
        robots=len(robots),
        kinds=len({r.controller.kind for r in robots}),
        max_safety_radius=max(r.controller.safety_radius for r in robots))


def heading(start: Point, goal: Point) -> float:
    """Yaw that faces from `start` towards `goal`."""
    return math.atan2(goal[1] - start[1], goal[0] - start[0])
