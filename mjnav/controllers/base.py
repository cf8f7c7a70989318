"""The controller interface: one robot's own observation in, a unicycle command out.

A controller never sees the simulation: everything it knows arrives in its `Observation`
(own pose and velocity, own goal, the neighbours its sensor reported this step). Whether a
robot has arrived is the task's judgement (`mjnav.task`), not the controller's.
"""

from __future__ import annotations

import abc
import dataclasses
import functools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, ClassVar

import numpy as np

from mjnav.obstacles import Obstacles
from mjnav.params import Param
from mjnav.registry import Registry
from mjnav.spec import FleetBounds, RobotBody, RobotSpec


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
    robot_id: int = 0  # this robot's index among the robots: its priority (lower goes first)
    bounds: FleetBounds | None = None  # declared bounds of the sensed agents; None: unknown


@dataclass(frozen=True)
class Observations:
    """Every robot's own observation at one control step, as arrays: row i is robot i's alone.

    Neighbour arrays are padded to the largest count k of the step; `neighbor_ids` is -1 in the
    padding (so `valid` marks the real entries). `robot(i)` is robot i's `Observation`.
    """

    time: float
    pose: np.ndarray  # (n, 3)
    velocity: np.ndarray  # (n, 2)
    yaw_rate: np.ndarray  # (n,) NaN: unknown
    goal: np.ndarray  # (n, 2)
    goal_axes: np.ndarray  # (n, 2)
    neighbor_ids: np.ndarray  # (n, k) int, -1: padding
    neighbor_positions: np.ndarray  # (n, k, 2)
    neighbor_velocities: np.ndarray  # (n, k, 2)
    neighbor_clearance: np.ndarray  # (n, k)
    neighbor_cooperative: np.ndarray  # (n, k) bool
    neighbor_headings: np.ndarray  # (n, k) NaN for movers or unknown
    neighbor_yaw_rates: np.ndarray  # (n, k)
    neighbor_age: np.ndarray  # (n, k) s
    position_error: np.ndarray  # (n,)
    velocity_error: np.ndarray  # (n,)
    obstacles: tuple[Obstacles | None, ...]  # per robot: its sensed obstacles
    static_map: tuple[Obstacles | None, ...]  # per robot: its static map
    robot_ids: np.ndarray  # (n,) each robot's index among the robots (its priority: lower goes first)
    bounds: FleetBounds | None = None  # declared bounds of the sensed agents (the scenario's); None: unknown

    @property
    def valid(self) -> np.ndarray:
        valid: np.ndarray = self.neighbor_ids >= 0
        return valid

    @functools.cached_property
    def obstacle_counts(self) -> np.ndarray:
        """(n,) how many obstacles each robot sensed."""
        return np.fromiter((0 if o is None else len(o) for o in self.obstacles), dtype=int, count=len(self.obstacles))

    @functools.cached_property
    def map_counts(self) -> np.ndarray:
        """(n,) how many obstacle footprints each robot's static map holds."""
        sizes: dict[int, int] = {}  # robots usually share one map object
        for m in self.static_map:
            if m is not None and id(m) not in sizes:
                sizes[id(m)] = len(m)
        return np.fromiter((0 if m is None else sizes[id(m)] for m in self.static_map), dtype=int,
                           count=len(self.static_map))

    def __len__(self) -> int:
        return len(self.pose)

    def robot(self, i: int) -> Observation:
        keep = self.neighbor_ids[i] >= 0
        return Observation(
            time=self.time, pose=self.pose[i], velocity=self.velocity[i], goal=self.goal[i],
            neighbor_ids=self.neighbor_ids[i, keep], neighbor_positions=self.neighbor_positions[i, keep],
            neighbor_velocities=self.neighbor_velocities[i, keep], neighbor_clearance=self.neighbor_clearance[i, keep],
            obstacles=self.obstacles[i], goal_axes=(float(self.goal_axes[i, 0]), float(self.goal_axes[i, 1])),
            neighbor_cooperative=self.neighbor_cooperative[i, keep], neighbor_headings=self.neighbor_headings[i, keep],
            neighbor_yaw_rates=self.neighbor_yaw_rates[i, keep], yaw_rate=float(self.yaw_rate[i]),
            neighbor_age=self.neighbor_age[i, keep], position_error=float(self.position_error[i]),
            velocity_error=float(self.velocity_error[i]), static_map=self.static_map[i],
            robot_id=int(self.robot_ids[i]), bounds=self.bounds)

    def select(self, rows: np.ndarray) -> Observations:
        """The observations of robots `rows` only (a group sharing a controller type)."""
        def pick(items: tuple[Obstacles | None, ...]) -> tuple[Obstacles | None, ...]:
            return tuple(items[i] for i in rows)

        arrays = {f.name: getattr(self, f.name)[rows] for f in dataclasses.fields(self)
                  if f.name not in ("time", "obstacles", "static_map", "bounds")}
        return Observations(time=self.time, obstacles=pick(self.obstacles), static_map=pick(self.static_map),
                            bounds=self.bounds, **arrays)

    @classmethod
    def stack(cls, observations: Sequence[Observation]) -> Observations:
        """Single observations as one batch (unset optional fields get their documented defaults)."""
        k = max((len(o.neighbor_ids) for o in observations), default=0)
        n = len(observations)

        def padded(values: Callable[[Observation], np.ndarray | None], default: float, shape: tuple[int, ...] = (),
                   dtype: Any = float) -> np.ndarray:
            out = np.full((n, k, *shape), default, dtype=dtype)
            for i, o in enumerate(observations):
                value = values(o)
                if value is not None:
                    out[i, : len(o.neighbor_ids)] = value
            return out

        return cls(
            time=observations[0].time if n else 0.0,
            pose=np.array([o.pose for o in observations], dtype=float).reshape(n, 3),
            velocity=np.array([o.velocity for o in observations], dtype=float).reshape(n, 2),
            yaw_rate=np.array([o.yaw_rate for o in observations], dtype=float),
            goal=np.array([o.goal for o in observations], dtype=float).reshape(n, 2),
            goal_axes=np.array([o.goal_axes for o in observations], dtype=float).reshape(n, 2),
            neighbor_ids=padded(lambda o: o.neighbor_ids, -1, dtype=int),
            neighbor_positions=padded(lambda o: o.neighbor_positions, 0.0, (2,)),
            neighbor_velocities=padded(lambda o: o.neighbor_velocities, 0.0, (2,)),
            # a missing clearance stays NaN: the controller fills in its safety_radius
            neighbor_clearance=padded(lambda o: o.neighbor_clearance, np.nan),
            neighbor_cooperative=padded(lambda o: (o.neighbor_cooperative if o.neighbor_cooperative is not None
                                                   else np.ones(len(o.neighbor_ids), dtype=bool)), False, dtype=bool),
            neighbor_headings=padded(lambda o: o.neighbor_headings, np.nan),
            neighbor_yaw_rates=padded(lambda o: o.neighbor_yaw_rates, np.nan),
            neighbor_age=padded(lambda o: o.neighbor_age, 0.0),
            position_error=np.array([o.position_error for o in observations], dtype=float),
            velocity_error=np.array([o.velocity_error for o in observations], dtype=float),
            obstacles=tuple(o.obstacles for o in observations),
            static_map=tuple(o.static_map for o in observations),
            robot_ids=np.array([o.robot_id for o in observations], dtype=int),
            bounds=observations[0].bounds if n else None,
        )


@dataclass(frozen=True)
class Decision:
    v: float
    omega: float
    status: Status = Status.SOLVED
    solve_us: float = 0.0  # solver time (excluding Python), summed over iterations
    iterations: int = 1
    clf_slack: float = 0.0
    unknown_readings: int = 0  # sensed neighbours with a NaN position or velocity (worst case assumed)
    aim_rule: int = 0  # which rule set the aim (the controller's own codes; 0: the goal)


@dataclass(frozen=True)
class Decisions:
    """Every robot's decision at one control step, as arrays (the fields of `Decision`, per robot)."""

    v: np.ndarray  # (n,) m/s
    omega: np.ndarray  # (n,) rad/s
    status: np.ndarray  # (n,) int8 Status
    solve_us: np.ndarray  # (n,)
    iterations: np.ndarray  # (n,) int
    clf_slack: np.ndarray  # (n,)
    unknown_readings: np.ndarray  # (n,) int
    aim_rule: np.ndarray | None = None  # (n,) int8: which rule set each aim; None: 0 (the goal)

    def __len__(self) -> int:
        return len(self.v)

    @classmethod
    def stack(cls, decisions: Sequence[Decision]) -> Decisions:
        def column(name: str, dtype: Any) -> np.ndarray:
            return np.array([getattr(d, name) for d in decisions], dtype=dtype)

        return cls(column("v", float), column("omega", float), column("status", np.int8), column("solve_us", float),
                   column("iterations", int), column("clf_slack", float), column("unknown_readings", int),
                   column("aim_rule", np.int8))

    @classmethod
    def concatenate(cls, parts: Sequence[tuple[np.ndarray, Decisions]], n: int) -> Decisions:
        """Group decisions put back in robot order: parts of (robot indices, their decisions)."""
        fields = [f.name for f in dataclasses.fields(cls)]
        first = parts[0][1] if parts else None
        out = {name: np.zeros(n, dtype=first.column(name).dtype if first else float) for name in fields}
        for rows, part in parts:
            for name in fields:
                out[name][rows] = part.column(name)
        return cls(**out)

    def column(self, name: str) -> np.ndarray:
        """A field as an array (`aim_rule` left unset reads as zeros)."""
        value = getattr(self, name)
        return np.zeros(len(self.v), dtype=np.int8) if value is None else np.asarray(value)

    def robot(self, i: int) -> Decision:
        return Decision(float(self.v[i]), float(self.omega[i]), Status(int(self.status[i])), float(self.solve_us[i]),
                        int(self.iterations[i]), float(self.clf_slack[i]), int(self.unknown_readings[i]),
                        int(self.column("aim_rule")[i]))


class Controller(abc.ABC):
    """One robot's controller. Subclasses declare PARAMS (their XML attributes) and may say how the
    wheels are to reach each command (`wheel_profile`)."""

    PARAMS: ClassVar[dict[str, Param]] = {}

    def __init__(self, body: RobotBody, config: dict[str, Any], period: float, seed: int = 0) -> None:
        self.body = body
        self.config = config
        self.period = period
        self.seed = seed  # for any randomness, so runs repeat exactly

    @classmethod
    def profile(cls, config: dict[str, Any]) -> str:
        """How the wheels of a robot with this config reach a command (`mjnav.actuation.PROFILES`):
        "hold" (at once, held for the period) or "ramp" (linearly over the period, to be there at its
        end). The robot's MuJoCo model is built for it (`mjnav.robot_model.max_wheel_torque`)."""
        return "hold"

    @property
    def wheel_profile(self) -> str:
        return self.profile(self.config)

    @classmethod
    def check_robot(cls, robot: RobotSpec) -> tuple[str, str] | None:
        """A problem with a robot this controller would drive, as (attribute, message); None if fine."""
        return None

    @classmethod
    def check_in_fleet(cls, robot: RobotSpec, fleet: FleetBounds, period: float) -> tuple[str, str] | None:
        """A problem with a robot given the scenario's declared fleet bounds and its control period,
        as (attribute, message); None if fine."""
        return None

    def reset(self) -> None:  # noqa: B027 - optional hook, empty by default
        """Forget any memory of earlier steps."""

    @abc.abstractmethod
    def decide(self, obs: Observation) -> Decision: ...

    @classmethod
    def group(cls, controllers: Sequence[Controller]) -> GroupDecider:
        """What decides for several robots of this type in one call; by default each decides alone.

        A type that can decide for many robots at once (vectorised) returns its own decider,
        which keeps the robots' memories; each robot's decision still depends only on its own row
        of the observations.
        """
        return EachAlone(controllers)


class GroupDecider(abc.ABC):
    """Decides for a fixed group of robots (one controller type), one call per control step."""

    @abc.abstractmethod
    def decide(self, obs: Observations) -> tuple[Decisions, np.ndarray | None]:
        """The group's decisions, and each robot's decision time in us if measured apart (else None)."""


class Split(GroupDecider):
    """Sub-groups decided apart, their decisions put back in robot order: parts of (rows, decider)."""

    def __init__(self, parts: Sequence[tuple[np.ndarray, GroupDecider]]) -> None:
        self.parts = list(parts)
        self.n = sum(len(rows) for rows, _ in self.parts)

    def decide(self, obs: Observations) -> tuple[Decisions, np.ndarray | None]:
        decided, times = [], np.full(self.n, np.nan)
        for rows, decider in self.parts:
            started = time.perf_counter()
            part, part_times = decider.decide(obs.select(rows))
            times[rows] = part_times if part_times is not None else (time.perf_counter() - started) * 1e6 / len(rows)
            decided.append((rows, part))
        return Decisions.concatenate(decided, self.n), times


class EachAlone(GroupDecider):
    """The default group: every controller decides on its own observation, one after the other."""

    def __init__(self, controllers: Sequence[Controller]) -> None:
        self.controllers = list(controllers)

    def decide(self, obs: Observations) -> tuple[Decisions, np.ndarray | None]:
        decisions, times = [], np.zeros(len(self.controllers))
        for k, controller in enumerate(self.controllers):
            started = time.perf_counter()
            decisions.append(controller.decide(obs.robot(k)))
            times[k] = (time.perf_counter() - started) * 1e6
        return Decisions.stack(decisions), times


CONTROLLERS: Registry[Controller] = Registry("controller", "mjnav.controllers")
register = CONTROLLERS.register


def goal_wider_than_lookahead(robot: RobotSpec) -> tuple[str, str] | None:
    """`Controller.check_robot` of a controller steering a look-ahead point (`lookahead`, m) into the goal:
    the goal ellipse must be wider than the look-ahead distance."""
    lookahead = robot.controller.params["lookahead"]
    if min(robot.goal.axes) <= lookahead:
        return "goal_axes", (f"the goal ellipse ({robot.goal.axes[0]:g} x {robot.goal.axes[1]:g} m) must be "
                             f"wider than the look-ahead distance {lookahead:g} m: the CLF steers the "
                             "look-ahead point, and the centre must be inside the goal when it is")
    return None
