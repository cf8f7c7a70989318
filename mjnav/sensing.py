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

from mjnav.controllers.base import Observation
from mjnav.sensors import SENSORS, Sensor, Snapshot
from mjnav.spec import Scenario
from mjnav.worlds.base import World


@dataclass(frozen=True)
class Sensed:
    """Every robot's reading at one control step."""

    agents: np.ndarray  # (n, n + m) bool: robot i sensed agent j (robots, then movers)
    obstacles: list[np.ndarray]  # per robot: indices into world.obstacles


class Sensing:
    """The sensors of a scenario's robots and the observations built from their readings."""

    def __init__(self, scenario: Scenario, seed: int = 0) -> None:
        robots = scenario.robots
        self.n = len(robots)
        self.goals = np.array([r.goal.center for r in robots], dtype=float)
        self.goal_axes = [r.goal.axes for r in robots]
        self.sensors: list[Sensor] = []
        for k, kind in enumerate(sorted({r.sensor.type for r in robots})):
            members = np.array([i for i, r in enumerate(robots) if r.sensor.type == kind], dtype=int)
            specs = [robots[i].sensor for i in members]
            self.sensors.append(SENSORS.get(kind)(members, specs, seed=seed * 1_000_003 + k))
        self.specs = [r.sensor for r in robots]
        self.period = scenario.control_period
        self.rngs = [np.random.default_rng([seed, i]) for i in range(self.n)]
        self.history: deque[Snapshot] = deque(maxlen=max(s.latency for s in self.specs) + 1)
        self.held: list[dict[int, tuple[np.ndarray, float]]] = [{} for _ in range(self.n)]  # j -> (position, time)
        safety = np.array([r.controller.safety_radius for r in robots])
        body = np.array([r.body.body_radius for r in robots])
        margin = np.array([r.controller.obstacle_margin for r in robots])
        mover_radius = np.array([m.radius for m in scenario.movers])
        # centre distance robot i keeps from agent j: r from robots, body + margin + radius from movers
        # robots share the avoidance only when they run the same rule (type and its avoidance settings)
        kinds = np.array([repr((r.controller.type, r.controller.params.get("preset"),
                                r.controller.params.get("reciprocity"))) for r in robots])
        self.cooperative = np.hstack([kinds[:, None] == kinds[None, :],
                                      np.zeros((self.n, len(scenario.movers)), dtype=bool)])
        self.clearance = np.hstack([
            np.repeat(safety[:, None], self.n, axis=1),
            body[:, None] + margin[:, None] + mover_radius[None, :],
        ])

    def needs(self) -> set[str]:
        """World methods the sensors call beyond the basic state."""
        return {need for sensor in self.sensors for need in sensor.NEEDS}

    def sense(self, world: World, snap: Snapshot) -> Sensed:
        agents = np.zeros((self.n, len(snap.agents)), dtype=bool)
        obstacles: list[np.ndarray] = [np.empty(0, dtype=int)] * self.n
        for sensor in self.sensors:
            reading = sensor.sense(world, snap)
            agents[sensor.robots] = reading.agents
            for row, robot in enumerate(sensor.robots):
                obstacles[robot] = reading.obstacles[row]
        return Sensed(agents, obstacles)

    def observations(self, world: World, snap: Snapshot, sensed: Sensed) -> list[Observation]:
        """Each robot's own observation, built from what it sensed (degraded as its sensor declares)."""
        self.history.append(snap)
        result = []
        for i in range(self.n):
            ids, positions, velocities, headings, rates, age = self._readings(i, snap, np.flatnonzero(sensed.agents[i]))
            spec = self.specs[i]
            result.append(Observation(
                time=snap.time,
                pose=snap.poses[i],
                velocity=snap.velocities[i],
                goal=self.goals[i],
                goal_axes=self.goal_axes[i],
                neighbor_ids=ids,
                neighbor_positions=positions,
                neighbor_velocities=velocities,
                neighbor_clearance=self.clearance[i, ids],
                neighbor_cooperative=self.cooperative[i, ids],
                neighbor_headings=headings,
                neighbor_yaw_rates=rates,
                yaw_rate=float(snap.agent_yaw_rates[i]),
                neighbor_age=age,
                position_error=spec.position_noise,
                velocity_error=spec.velocity_noise,
                obstacles=world.obstacles.subset(sensed.obstacles[i]),
                static_map=world.obstacles,
            ))
        return result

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
