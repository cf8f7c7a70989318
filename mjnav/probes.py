"""Probes: each recorded quantity owns its arrays; the recording is the union of their outputs.

A probe is told when the run starts (`prepare`), after every control decision (`control`) and
after every physics step (`physics`), and hands over copies of its arrays (`finalize`).
Adding a per-step quantity is one probe: `Simulation(..., probes=lambda: [*default_probes(), Mine()])`.

A run recorded to a file (`Simulation(..., record_to=path)`) streams instead: every few simulated seconds
(`constants.RECORDING_FLUSH_S`), between two control periods, each probe hands over the rows it recorded since
the last time (`take`: per-step rows, or events such as sensed pairs), which it then forgets, and its other
arrays as they are now (`snapshot`: each bounded by the robots, not by the run's length). So a probe's memory
does not grow with the run. A probe that does neither (only `finalize`) has its arrays written at the end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple, Protocol

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

from mjnav import jit
from mjnav.controllers import base as controllers
from mjnav.spec import Scenario
from mjnav.worlds.base import Contacts, World

BLAME_SPEED = 0.05  # m/s towards a mover at first contact: the robot could have avoided it
TRACKED_GAP = 0.5  # m beyond the largest safety radius: robot pairs closer than this are measured


@dataclass(frozen=True)
class StepState:
    """One control step: the state the robots decided on, what they sensed and commanded."""

    time: float
    poses: np.ndarray  # (n, 3) x y yaw, before the decision
    velocities: np.ndarray  # (n, 2)
    sensed: sparse.csr_array  # (n, n + m) bool: robot i sensed agent j
    commands: np.ndarray  # (n, 2) v omega
    wheel_commands: np.ndarray  # (n, 2) right left, as applied after the actuator limits
    decisions: controllers.Decisions
    decide_us: np.ndarray  # (n,) wall time of each decision (a batched group's time, shared evenly)
    reached: np.ndarray  # (n,) bool: arrived by the end of this step


class Simulation(Protocol):
    """What a probe reads of the run it records (`mjnav.simulation.Simulation` is one)."""

    scenario: Scenario
    duration: float
    n_robots: int
    world: World


class Field(NamedTuple):
    """What one recorded array holds: its unit ("" for counts, flags and indices) and a description."""

    unit: str
    description: str


class Probe:
    """Base probe: every hook does nothing; `finalize` returns the probe's arrays by name.

    `FIELDS` declares every array `finalize` returns (recordings store it with the array); `STEP_ARRAYS` those of
    them indexed by control step. A probe that streams (overrides `take` or `snapshot`) returns every array of
    `FIELDS` from the one or the other.
    """

    FIELDS: ClassVar[dict[str, Field]] = {}
    STEP_ARRAYS: ClassVar[frozenset[str]] = frozenset()

    def prepare(self, sim: Simulation) -> None:
        pass

    def control(self, sim: Simulation, state: StepState) -> None:
        pass

    def physics(self, sim: Simulation, contacts: Contacts) -> None:
        pass

    def finalize(self, sim: Simulation) -> dict[str, np.ndarray]:
        return {}

    def take(self, sim: Simulation) -> dict[str, np.ndarray]:
        """A streamed run's rows recorded since the last call (or `prepare`), by array, which the probe then
        forgets; called between control periods. Right after `prepare` the arrays are empty (their dtype and
        row shape make the file's datasets)."""
        return {}

    def snapshot(self, sim: Simulation) -> dict[str, np.ndarray]:
        """A streamed run's other arrays as they are now (each written over the last), without changing the
        probe; called between control periods, after `take`."""
        return {}

    def held_bytes(self) -> int:
        """Bytes of the events `take` would hand over now (rows not per control step, such as sensed pairs): a
        streamed run flushes sooner when they pass `constants.RECORDING_FLUSH_BYTES`."""
        return 0


def control_periods(duration: float, period: float) -> int:
    """Whole control periods a run of `duration` simulates: it stops at the last one not beyond the duration
    (within a nanosecond a period, so 0.3 s at 10 Hz is three)."""
    return math.floor(duration / period + 1e-9)


def control_steps(duration: float, period: float) -> int:
    """Control steps a run of `duration` records, its first state included."""
    return control_periods(duration, period) + 1


class PerStep(Probe):
    """Arrays indexed [control step, robot, ...]: in memory, preallocated for the whole run; streamed to a file,
    a buffer of one flush's rows (`sim.buffer_steps`) that `take` empties."""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls.STEP_ARRAYS = frozenset(cls.FIELDS)

    def prepare(self, sim: Simulation) -> None:
        self.count = 0  # rows in the buffer: the run's, unless `take` emptied it
        whole = control_steps(sim.duration, sim.scenario.control_period)
        self.capacity = min(getattr(sim, "buffer_steps", whole), whole)
        self.arrays = {key: np.zeros((self.capacity, *shape), dtype=dtype)
                       for key, (shape, dtype) in self.layout(sim).items()}

    def step_bytes(self, sim: Simulation) -> int:
        """Bytes of one control step's row of every array."""
        return sum(math.prod(shape) * np.dtype(dtype).itemsize for shape, dtype in self.layout(sim).values())

    def layout(self, sim: Simulation) -> dict[str, tuple[tuple[int, ...], Any]]:
        raise NotImplementedError

    def values(self, sim: Simulation, state: StepState) -> dict[str, Any]:
        raise NotImplementedError

    def control(self, sim: Simulation, state: StepState) -> None:
        if self.count == self.capacity:  # a streamed run's buffer not yet taken: twice the rows
            self.capacity = max(1, 2 * self.capacity)
            self.arrays = {key: np.resize(value, (self.capacity, *value.shape[1:]))
                           for key, value in self.arrays.items()}
        for key, value in self.values(sim, state).items():
            self.arrays[key][self.count] = value
        self.count += 1

    def finalize(self, sim: Simulation) -> dict[str, np.ndarray]:
        return {key: value[: self.count] for key, value in self.arrays.items()}

    def take(self, sim: Simulation) -> dict[str, np.ndarray]:
        rows = {key: value[: self.count].copy() for key, value in self.arrays.items()}
        self.count = 0
        return rows


class Trajectory(PerStep):
    """time (T,), pose (T, n, 3) x y yaw, velocity (T, n, 2), wheel_speed (T, n, 2) right left measured."""

    FIELDS: ClassVar[dict[str, Field]] = {
        "time": Field("s", "simulated time of each control step (state sampled before the decision)"),
        "pose": Field("m, m, rad", "robot pose x, y, yaw [step, robot, 3]"),
        "velocity": Field("m/s", "robot centre velocity x, y in the world frame [step, robot, 2]"),
        "wheel_speed": Field("rad/s", "measured wheel speeds right, left [step, robot, 2]"),
    }

    def layout(self, sim: Simulation) -> dict[str, tuple[tuple[int, ...], Any]]:
        n = sim.n_robots
        return {"time": ((), float), "pose": ((n, 3), float), "velocity": ((n, 2), float),
                "wheel_speed": ((n, 2), float)}

    def values(self, sim: Simulation, state: StepState) -> dict[str, Any]:
        return {"time": state.time, "pose": state.poses, "velocity": state.velocities,
                "wheel_speed": sim.world.wheel_speeds()}


class Decisions(PerStep):
    """command (T, n, 2) v omega, wheel_command (T, n, 2) as applied, status, solve_us, decide_us, clf_slack,
    unknown_readings (sensed neighbours with a NaN position or velocity, taken as the worst case)."""

    FIELDS: ClassVar[dict[str, Field]] = {
        "command": Field("m/s, rad/s", "commanded forward speed v and yaw rate omega [step, robot, 2]"),
        "wheel_command": Field("rad/s", "wheel speeds right, left as applied after the actuator limits "
                                        "[step, robot, 2]"),
        "status": Field("", "controller status code per decision (0: solved) [step, robot]"),
        "solve_us": Field("us", "QP solver time per decision [step, robot]"),
        "decide_us": Field("us", "wall time of each whole decision [step, robot]"),
        "clf_slack": Field("", "slack of the soft CLF row (0: the CLF held) [step, robot]"),
        "unknown_readings": Field("", "sensed neighbours with a NaN position or velocity [step, robot]"),
        "aim_rule": Field("", "which rule set the robot's aim (the controller's codes, e.g. ma-clf-qp: 0 goal, "
                          "1 route, 2 give way, 3 slide; 0 for controllers without aim rules) [step, robot]"),
    }

    def layout(self, sim: Simulation) -> dict[str, tuple[tuple[int, ...], Any]]:
        n = sim.n_robots
        return {"command": ((n, 2), float), "wheel_command": ((n, 2), float), "status": ((n,), np.int8),
                "solve_us": ((n,), float), "decide_us": ((n,), float), "clf_slack": ((n,), float),
                "unknown_readings": ((n,), np.int16), "aim_rule": ((n,), np.int8)}

    def values(self, sim: Simulation, state: StepState) -> dict[str, Any]:
        d = state.decisions
        return {"command": state.commands, "wheel_command": state.wheel_commands, "status": d.status,
                "solve_us": d.solve_us, "decide_us": state.decide_us, "clf_slack": d.clf_slack,
                "unknown_readings": d.unknown_readings, "aim_rule": d.column("aim_rule")}


class SensedAgents(Probe):
    """sensed_pairs (k, 3) int32: (control step, robot, agent) for every agent a robot sensed at that step.

    Sparse, so long runs of many robots stay small; `Recording.sensed` is the dense (T, n, n + m) view.
    """

    FIELDS: ClassVar[dict[str, Field]] = {
        "sensed_pairs": Field("", "(control step, robot, agent) for every agent a robot sensed; agents are "
                                  "the robots, then the movers"),
    }

    def prepare(self, sim: Simulation) -> None:
        self.parts: list[np.ndarray] = []
        self.count = 0
        self.held = 0  # bytes of `parts`

    def control(self, sim: Simulation, state: StepState) -> None:
        pairs = sensed_pairs(state.sensed)
        self.parts.append(np.column_stack([np.full(len(pairs), self.count), pairs]).astype(np.int32))
        self.held += self.parts[-1].nbytes
        self.count += 1

    def finalize(self, sim: Simulation) -> dict[str, np.ndarray]:
        return {"sensed_pairs": np.concatenate([np.empty((0, 3), dtype=np.int32), *self.parts])}

    def take(self, sim: Simulation) -> dict[str, np.ndarray]:
        rows = self.finalize(sim)
        self.parts, self.held = [], 0
        return rows

    def held_bytes(self) -> int:
        return self.held


def sensed_pairs(sensed: sparse.csr_array) -> np.ndarray:
    """(k, 2) (robot, agent) of every nonzero of a (n, n + m) sensed matrix, in storage order."""
    robots = np.repeat(np.arange(sensed.shape[0]), np.diff(sensed.indptr))
    return np.column_stack([robots, sensed.indices])


class ObstacleClearance(PerStep):
    """obstacle_clearance (T, n): body surface to the nearest obstacle footprint (inf without obstacles)."""

    FIELDS: ClassVar[dict[str, Field]] = {
        "obstacle_clearance": Field("m", "robot body surface to the nearest obstacle footprint (inf without "
                                         "obstacles) [step, robot]"),
    }

    def prepare(self, sim: Simulation) -> None:
        super().prepare(sim)
        self.body = np.array([r.body.body_radius for r in sim.scenario.robots])

    def layout(self, sim: Simulation) -> dict[str, tuple[tuple[int, ...], Any]]:
        return {"obstacle_clearance": ((sim.n_robots,), float)}

    def values(self, sim: Simulation, state: StepState) -> dict[str, Any]:
        obstacles = sim.world.obstacles
        if len(obstacles) == 0:
            return {"obstacle_clearance": np.inf}
        return {"obstacle_clearance": obstacles.distance(state.poses[:, :2]) - self.body}


def _closest_squared_loop(positions: np.ndarray, first: np.ndarray, second: np.ndarray, d2: np.ndarray) -> None:
    for p in range(len(first)):
        dx = positions[first[p], 0] - positions[second[p], 0]
        dy = positions[first[p], 1] - positions[second[p], 1]
        value = dx * dx + dy * dy
        if value < d2[p] or value != value:  # NaN sticks, as with np.minimum
            d2[p] = value


_closest_squared_compiled = jit.njit(_closest_squared_loop)


def closest_squared(positions: np.ndarray, first: np.ndarray, second: np.ndarray, d2: np.ndarray) -> None:
    """d2 = min(d2, |positions[first] - positions[second]|^2) in place (compiled with numba: a call costs
    about a third of the numpy version's)."""
    if jit.AVAILABLE:
        _closest_squared_compiled(positions, first, second, d2)
        return
    offset = positions[first] - positions[second]  # pragma: no cover - without numba
    np.minimum(d2, np.einsum("ij,ij->i", offset, offset), out=d2)  # pragma: no cover


class Separation(Probe):
    """min_gap (T,) per control step; close_pairs (k, 2) with close_pair_gap (k,), the smallest centre
    distance ever of each pair that came within TRACKED_GAP of the largest safety radius; contact_pairs
    (k, 2) / contact_time (k,).

    Distances are checked after every physics step, not only at decisions: at each control step a
    k-d tree lists the pairs that could come that close within the period (robots move at most
    their top speed, doubled for margin), and each physics step measures only those (O(n log n) a
    period, not all pairs). A step without such pairs has an infinite min_gap.
    """

    FIELDS: ClassVar[dict[str, Field]] = {
        "min_gap": Field("m", "smallest robot centre distance during each control period, over the tracked "
                              "pairs (inf if none) [step]"),
        "close_pairs": Field("", "robot index pairs (i < j) that came within the tracked range"),
        "close_pair_gap": Field("m", "smallest centre distance ever of each close pair"),
        "contact_pairs": Field("", "robot index pairs that touched (MuJoCo contact or overlapping bodies)"),
        "contact_time": Field("s", "first contact time of each contact pair"),
    }
    STEP_ARRAYS: ClassVar[frozenset[str]] = frozenset({"min_gap"})

    def prepare(self, sim: Simulation) -> None:
        self.n = sim.n_robots
        self.min_gap: list[float] = []
        self.contacts: dict[tuple[int, int], float] = {}
        robots = sim.scenario.robots
        self.cutoff = max((r.controller.safety_radius for r in robots), default=0.0) + TRACKED_GAP
        top_speed = max((r.body.max_wheel_speed * r.body.wheel_radius for r in robots), default=0.0)
        self.reach = self.cutoff + 2 * 2 * top_speed * sim.scenario.control_period
        self.keys, self.gaps = np.empty(0, dtype=np.int64), np.empty(0)  # i * n + j (i < j), sorted
        self.pairs, self.period_d2 = np.empty((0, 2), dtype=np.int64), np.empty(0)
        self.first, self.second = np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64)

    def control(self, sim: Simulation, state: StepState) -> None:
        self._merge()
        self.min_gap.append(np.inf)
        positions = sim.world.positions()
        self.pairs = (cKDTree(positions).query_pairs(self.reach, output_type="ndarray").reshape(-1, 2)
                      if len(positions) > 1 else np.empty((0, 2), dtype=np.int64))
        self.first, self.second = self.pairs[:, 0].copy(), self.pairs[:, 1].copy()  # contiguous index arrays
        self.period_d2 = np.full(len(self.pairs), np.inf)

    def physics(self, sim: Simulation, contacts: Contacts) -> None:
        # every physics step, so as few operations as can be: squared distances, judged at the period's end
        if len(self.pairs):
            closest_squared(sim.world.positions(), self.first, self.second, self.period_d2)
        for i, j in contacts.robots:
            self.contacts.setdefault((int(i), int(j)), sim.world.time)

    def _merge(self) -> None:
        """The period's smallest gap, and its pair gaps folded into the run's (smallest gap per pair)."""
        period_gap = np.sqrt(self.period_d2)
        seen = period_gap <= self.cutoff
        self.period_d2 = np.empty(0)
        if not seen.any():
            return
        self.min_gap[-1] = float(period_gap[seen].min())
        pairs = np.sort(self.pairs[seen], axis=1)
        keys = np.concatenate([self.keys, pairs[:, 0] * self.n + pairs[:, 1]])
        gaps = np.concatenate([self.gaps, period_gap[seen]])
        order = np.argsort(keys, kind="stable")
        keys, gaps = keys[order], gaps[order]
        first = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
        self.keys, self.gaps = keys[first], np.minimum.reduceat(gaps, first)

    def finalize(self, sim: Simulation) -> dict[str, np.ndarray]:
        self._merge()
        return {"min_gap": np.array(self.min_gap, dtype=float), **self.snapshot(sim)}

    def take(self, sim: Simulation) -> dict[str, np.ndarray]:
        # between periods: the period that just ended is folded in, so every gap taken is final (the next
        # `control` has nothing left to fold)
        self._merge()
        gaps, self.min_gap = np.array(self.min_gap, dtype=float), []
        return {"min_gap": gaps}

    def snapshot(self, sim: Simulation) -> dict[str, np.ndarray]:
        pairs = sorted(self.contacts)
        return {"close_pairs": np.column_stack([self.keys // self.n, self.keys % self.n]).astype(int).reshape(-1, 2),
                "close_pair_gap": self.gaps.copy(),
                "contact_pairs": np.array(pairs, dtype=int).reshape(-1, 2),
                "contact_time": np.array([self.contacts[p] for p in pairs], dtype=float)}


class WorldContacts(Probe):
    """mover_contact_pairs (k, 2) with mover_contact_blamed (k,); obstacle_contact_pairs (k, 2) (robot, geom)."""

    FIELDS: ClassVar[dict[str, Field]] = {
        "mover_contact_pairs": Field("", "(robot, mover) index pairs that touched"),
        "mover_contact_blamed": Field("", "the robot drove towards the mover at first contact (faster than "
                                          f"{BLAME_SPEED:g} m/s)"),
        "obstacle_contact_pairs": Field("", "(robot, MuJoCo geom id) pairs that touched"),
    }

    def prepare(self, sim: Simulation) -> None:
        self.movers: dict[tuple[int, int], bool] = {}
        self.obstacles: set[tuple[int, int]] = set()

    def physics(self, sim: Simulation, contacts: Contacts) -> None:
        if len(contacts.movers) == 0 and len(contacts.obstacles) == 0:
            return
        world = sim.world
        positions, velocities, mover_positions = world.positions(), world.velocities(), world.mover_states()[0]
        for i, k in contacts.movers:
            if (int(i), int(k)) not in self.movers:
                towards = mover_positions[k] - positions[i]
                speed = velocities[i] @ towards / max(np.linalg.norm(towards), 1e-9)
                self.movers[(int(i), int(k))] = bool(speed > BLAME_SPEED)
        self.obstacles.update((int(i), int(g)) for i, g in contacts.obstacles)

    def snapshot(self, sim: Simulation) -> dict[str, np.ndarray]:
        return self.finalize(sim)

    def finalize(self, sim: Simulation) -> dict[str, np.ndarray]:
        pairs = sorted(self.movers)
        return {"mover_contact_pairs": np.array(pairs, dtype=int).reshape(-1, 2),
                "mover_contact_blamed": np.array([self.movers[p] for p in pairs], dtype=bool),
                "obstacle_contact_pairs": np.array(sorted(self.obstacles), dtype=int).reshape(-1, 2)}


class Arrival(Probe):
    """reach_time (n,): first time the task judged each robot inside its goal set, NaN if never."""

    FIELDS: ClassVar[dict[str, Field]] = {
        "reach_time": Field("s", "first time each robot's centre was inside its goal set (NaN: never)"),
    }

    def prepare(self, sim: Simulation) -> None:
        self.reach_time = np.full(sim.n_robots, np.nan)

    def update(self, time: float, reached: np.ndarray) -> None:
        first = reached & np.isnan(self.reach_time)
        self.reach_time[first] = time

    def finalize(self, sim: Simulation) -> dict[str, np.ndarray]:
        return {"reach_time": self.reach_time.copy()}

    def snapshot(self, sim: Simulation) -> dict[str, np.ndarray]:
        return self.finalize(sim)


class MoverTrajectory(PerStep):
    """mover_position (T, m, 2): where each mover was at each control step."""

    FIELDS: ClassVar[dict[str, Field]] = {
        "mover_position": Field("m", "mover centre x, y at each control step [step, mover, 2]"),
    }

    def layout(self, sim: Simulation) -> dict[str, tuple[tuple[int, ...], Any]]:
        return {"mover_position": ((len(sim.scenario.movers), 2), float)}

    def values(self, sim: Simulation, state: StepState) -> dict[str, Any]:
        return {"mover_position": sim.world.mover_states()[0]}


def default_probes() -> list[Probe]:
    return [Trajectory(), Decisions(), SensedAgents(), ObstacleClearance(), Separation(), WorldContacts(),
            MoverTrajectory()]
