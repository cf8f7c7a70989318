"""Limited sensing: each robot's sensor reading, and the observation its controller gets from it.

Robots are grouped by sensor type (`mjnav.sensors`); each group is sensed in one call. The
observation of robot i holds its own state and goal, and only the agents and obstacles its
sensor reported, with the clearance i must keep from each.

Every sensor type can declare imperfect readings (`<sensor position_noise velocity_noise
latency dropout>`): the state of a sensed agent is read `latency` control periods late, with
an error uniform in a disc of the declared bound, seeded per robot. A dropped reading of an
agent seen before is held at its last position, with an unknown (NaN) velocity and its age; a
dropped first sighting is simply not made yet. The observation carries the bounds and ages, so
the controller can keep the margin they call for.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy import sparse

from mjnav.controllers.base import Observations
from mjnav.obstacles import Obstacles
from mjnav.sensors import SENSORS, Sensor, Snapshot
from mjnav.spec import Scenario
from mjnav.worlds.base import World


@dataclass(frozen=True)
class Sensed:
    """Every robot's reading at one control step."""

    agents: sparse.csr_array  # (n, n + m) bool: robot i sensed agent j (robots, then movers)
    obstacles: list[np.ndarray]  # per robot: indices into world.obstacles


class Sensing:
    """The sensors of a scenario's robots and the observations built from their readings."""

    def __init__(self, scenario: Scenario, seed: int = 0) -> None:
        robots = scenario.robots
        self.n = len(robots)
        self.goals = np.array([r.goal.center for r in robots], dtype=float).reshape(-1, 2)
        self.goal_axes = np.array([r.goal.axes for r in robots], dtype=float).reshape(-1, 2)
        self.sensors: list[Sensor] = []
        for k, kind in enumerate(sorted({r.sensor.type for r in robots})):
            members = np.array([i for i, r in enumerate(robots) if r.sensor.type == kind], dtype=int)
            specs = [robots[i].sensor for i in members]
            self.sensors.append(SENSORS.get(kind)(members, specs, seed=seed * 1_000_003 + k))
        self._order = np.argsort(np.concatenate([s.robots for s in self.sensors])) if self.sensors else None
        self.specs = [r.sensor for r in robots]
        self.bounds = scenario.fleet if robots else None
        self.period = scenario.control_period
        self.rngs = [np.random.default_rng([seed, i]) for i in range(self.n)]
        self.history: deque[Snapshot] = deque(maxlen=max((s.latency for s in self.specs), default=0) + 1)
        self.held: list[dict[int, tuple[np.ndarray, float]]] = [{} for _ in range(self.n)]  # j -> (position, time)
        self.noisy = np.array([bool(s.latency or s.position_noise or s.velocity_noise or s.dropout)
                               for s in self.specs], dtype=bool)
        self.position_error = np.array([s.position_noise for s in self.specs], dtype=float)
        self.velocity_error = np.array([s.velocity_noise for s in self.specs], dtype=float)
        # centre distance robot i keeps from agent j: the pair's larger r from robots, body + margin +
        # radius from movers
        self.safety = np.array([r.controller.safety_radius for r in robots], dtype=float)
        self.mover_reach = np.array([r.body.body_radius + r.controller.obstacle_margin for r in robots], dtype=float)
        self.mover_radius = np.array([m.radius for m in scenario.movers], dtype=float)
        # robots share the avoidance only when they run the same rule (`ControllerSpec.kind`)
        kinds = [repr(r.controller.kind) for r in robots]
        self.kind = np.unique(kinds, return_inverse=True)[1] if robots else np.empty(0, dtype=int)

    def needs(self) -> set[str]:
        """World methods the sensors call beyond the basic state."""
        return {need for sensor in self.sensors for need in sensor.NEEDS}

    def clearance(self, robots: np.ndarray, agents: np.ndarray) -> np.ndarray:
        """Centre distance each robot keeps from each agent it sensed (arrays of pairs)."""
        mover = agents >= self.n
        radius = self.mover_radius[np.where(mover, agents - self.n, 0)] if len(self.mover_radius) else 0.0
        # a pair of robots keeps the larger of their safety radii, the same for both (one barrier per pair)
        other = self.safety[np.where(mover, 0, agents)] if len(self.safety) else 0.0
        result: np.ndarray = np.where(mover, self.mover_reach[robots] + radius,
                                      np.maximum(self.safety[robots], other))
        return result

    def cooperative(self, robots: np.ndarray, agents: np.ndarray) -> np.ndarray:
        """Whether each sensed agent runs the same avoidance rule as the robot (movers never do)."""
        robot = agents < self.n
        result: np.ndarray = robot & (self.kind[robots] == self.kind[np.where(robot, agents, 0)])
        return result

    def sense(self, world: World, snap: Snapshot) -> Sensed:
        readings = [sensor.sense(world, snap) for sensor in self.sensors]
        obstacles: list[np.ndarray] = [np.empty(0, dtype=int)] * self.n
        for sensor, reading in zip(self.sensors, readings, strict=True):
            for row, robot in enumerate(sensor.robots):
                obstacles[robot] = reading.obstacles[row]
        if len(readings) == 1 and np.array_equal(self.sensors[0].robots, np.arange(self.n)):
            agents = readings[0].agents
        else:
            agents = sparse.csr_array(sparse.vstack([r.agents for r in readings], format="csr")[self._order])
        return Sensed(agents, obstacles)

    def observations(self, world: World, snap: Snapshot, sensed: Sensed) -> Observations:
        """Each robot's own observation, built from what it sensed (degraded as its sensor declares)."""
        self.history.append(snap)
        csr = sensed.agents
        counts = np.diff(csr.indptr)
        rows = np.repeat(np.arange(self.n), counts)
        slots = np.arange(len(csr.indices)) - csr.indptr[rows]
        k = int(counts.max(initial=0))
        ids = np.full((self.n, k), -1, dtype=int)
        ids[rows, slots] = csr.indices
        fields = {"positions": snap.agents, "velocities": snap.agent_velocities, "headings": snap.agent_headings,
                  "yaw_rates": snap.agent_yaw_rates}
        out = {name: np.zeros((self.n, k, *value.shape[1:])) for name, value in fields.items()}
        for name, value in fields.items():
            out[name][rows, slots] = value[csr.indices]
        age = np.zeros((self.n, k))
        for i in np.flatnonzero(self.noisy):
            row = self._readings(int(i), snap, csr.indices[csr.indptr[i]:csr.indptr[i + 1]])
            count = len(row[0])
            ids[i] = -1
            ids[i, :count] = row[0]
            for name, value in zip(("positions", "velocities", "headings", "yaw_rates"), row[1:5], strict=True):
                out[name][i, :count] = value
            age[i, :count] = row[5] if row[5] is not None else 0.0
        valid = ids >= 0
        robot_of = np.broadcast_to(np.arange(self.n)[:, None], ids.shape)
        safe_ids = np.where(valid, ids, 0)
        static = world.obstacles
        seen: list[Obstacles | None] = [None] * self.n
        if len(static):
            for r in range(self.n):
                if len(sensed.obstacles[r]):
                    seen[r] = static.subset(sensed.obstacles[r])
        return Observations(
            time=snap.time, pose=snap.poses, velocity=snap.velocities, yaw_rate=snap.agent_yaw_rates[: self.n],
            goal=self.goals, goal_axes=self.goal_axes, neighbor_ids=ids,
            neighbor_positions=out["positions"], neighbor_velocities=out["velocities"],
            neighbor_clearance=np.where(valid, self.clearance(robot_of, safe_ids), np.nan),
            neighbor_cooperative=valid & self.cooperative(robot_of, safe_ids),
            neighbor_headings=out["headings"], neighbor_yaw_rates=out["yaw_rates"], neighbor_age=age,
            position_error=self.position_error, velocity_error=self.velocity_error,
            obstacles=tuple(seen), static_map=(static,) * self.n, robot_ids=np.arange(self.n), bounds=self.bounds)

    def _readings(self, i: int, snap: Snapshot, ids: np.ndarray) -> tuple[
            np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """Ids, positions, velocities, headings, yaw rates and ages of what robot i sensed.

        Exact, or degraded as its sensor declares.
        """
        spec = self.specs[i]
        if not (spec.latency or spec.position_noise or spec.velocity_noise or spec.dropout):
            return (ids, snap.agents[ids], snap.agent_velocities[ids], snap.agent_headings[ids],
                    snap.agent_yaw_rates[ids], None)
        rng = self.rngs[i]
        past = self.history[max(len(self.history) - 1 - spec.latency, 0)]
        positions = past.agents[ids] + _disc(rng, len(ids), spec.position_noise)
        velocities = past.agent_velocities[ids] + _disc(rng, len(ids), spec.velocity_noise)
        headings, rates = past.agent_headings[ids].copy(), past.agent_yaw_rates[ids].copy()
        age = np.full(len(ids), snap.time - past.time)
        lost = rng.random(len(ids)) < spec.dropout
        held = self.held[i]
        keep = np.ones(len(ids), dtype=bool)
        for row in np.flatnonzero(lost):
            j = int(ids[row])
            if j in held:  # a tracked agent: hold its last reading, velocity unknown
                positions[row], seen = held[j]
                velocities[row], headings[row], rates[row] = np.nan, np.nan, np.nan
                age[row] = snap.time - seen
            else:  # never read yet: not detected this step
                keep[row] = False
        # hold only what is tracked: an agent this robot did not read (or hold) this step is forgotten
        self.held[i] = {int(ids[row]): (held[int(ids[row])] if lost[row] else (positions[row].copy(), past.time))
                        for row in np.flatnonzero(keep)}
        return ids[keep], positions[keep], velocities[keep], headings[keep], rates[keep], age[keep]


def _disc(rng: np.random.Generator, count: int, bound: float) -> np.ndarray:
    """`count` points uniform in the disc of radius `bound` (zeros when the bound is 0)."""
    if bound <= 0:
        return np.zeros((count, 2))
    angle = rng.uniform(0, 2 * np.pi, count)
    radius = bound * np.sqrt(rng.uniform(0, 1, count))
    return np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])
