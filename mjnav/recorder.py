"""What a run leaves behind: per-control-step arrays plus safety bookkeeping at every physics step."""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np


@dataclass
class Recording:
    """Arrays are indexed [control step, robot, ...]; state is sampled before each decision."""

    scenario: str
    names: tuple[str, ...]
    control_period: float
    time: np.ndarray  # (T,)
    pose: np.ndarray  # (T, n, 3) x y yaw
    velocity: np.ndarray  # (T, n, 2)
    command: np.ndarray  # (T, n, 2) v omega
    wheel_command: np.ndarray  # (T, n, 2) right left, as written to the actuators
    wheel_speed: np.ndarray  # (T, n, 2) right left, measured
    status: np.ndarray  # (T, n) Decision.status
    solve_us: np.ndarray  # (T, n) solver time
    decide_us: np.ndarray  # (T, n) wall time of the whole decision (Python included)
    sensed: np.ndarray  # (T, n, n + m) robot i sensed agent j (robots, then movers)
    obstacle_clearance: np.ndarray  # (T, n) body surface to the nearest obstacle footprint
    clf_slack: np.ndarray  # (T, n)
    min_gap: np.ndarray  # (T,) smallest centre distance during each control step
    goals: np.ndarray  # (n, 2)
    safety_radius: np.ndarray  # (n,)
    reach_time: np.ndarray  # (n,) first time inside the goal set, NaN if never
    pair_min_gap: np.ndarray  # (n, n) smallest distance each pair ever had
    contact_pairs: np.ndarray  # (k, 2) distinct robot pairs that touched
    contact_time: np.ndarray  # (k,) first contact time of each pair
    mover_names: tuple[str, ...]
    mover_contact_pairs: np.ndarray  # (k, 2) (robot, mover) pairs that touched
    mover_contact_blamed: np.ndarray  # (k,) the robot was driving towards the mover at first contact
    obstacle_contact_pairs: np.ndarray  # (k, 2) (robot, obstacle geom id) pairs that touched
    sim_s: float
    wall_s: float
    render_s: float
    warnings: dict[str, int] = field(default_factory=dict)

    @property
    def n_robots(self) -> int:
        return len(self.names)

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            arrays[f.name] = json.dumps(value) if isinstance(value, dict) else np.asarray(value)
        np.savez_compressed(path, **arrays)
        return path


BLAME_SPEED = 0.05  # m/s towards a mover at first contact: the robot could have avoided it


class Recorder:
    """Collects a run step by step; `finish` freezes it into a `Recording`."""

    def __init__(self, names: tuple[str, ...], mover_names: tuple[str, ...], goals: np.ndarray,
                 safety_radius: np.ndarray, capacity: int) -> None:
        n, agents = len(names), len(names) + len(mover_names)
        self.names, self.mover_names, self.goals, self.safety_radius = names, mover_names, goals, safety_radius
        self.count = 0
        shape = lambda *tail: np.zeros((capacity, *tail))  # noqa: E731
        self.arrays = {
            "time": shape(), "pose": shape(n, 3), "velocity": shape(n, 2), "command": shape(n, 2),
            "wheel_command": shape(n, 2), "wheel_speed": shape(n, 2),
            "status": np.zeros((capacity, n), dtype=np.int8), "solve_us": shape(n),
            "decide_us": shape(n),
            "clf_slack": shape(n), "min_gap": np.full(capacity, np.inf),
            "sensed": np.zeros((capacity, n, agents), dtype=bool), "obstacle_clearance": shape(n),
        }
        self.mover_contacts: dict[tuple[int, int], bool] = {}
        self.obstacle_contacts: set[tuple[int, int]] = set()
        self.pair_min = np.full((n, n), np.inf)
        self.contacts: dict[tuple[int, int], float] = {}
        self.reach_time = np.full(n, np.nan)
        self._upper = np.triu_indices(n, 1)

    def record(self, **values: Any) -> None:
        k = self.count
        for key, value in values.items():
            self.arrays[key][k] = value
        self.count += 1

    def physics_step(self, time: float, positions: np.ndarray, contacts: np.ndarray) -> None:
        """Safety bookkeeping after every physics step (attributed to the current control step)."""
        if len(positions) > 1:
            gaps = np.linalg.norm(positions[:, None] - positions[None], axis=-1)
            np.minimum(self.pair_min, gaps, out=self.pair_min)
            k = self.count - 1
            self.arrays["min_gap"][k] = min(self.arrays["min_gap"][k], gaps[self._upper].min())
        for i, j in contacts:
            self.contacts.setdefault((int(i), int(j)), time)

    def world_contacts(self, time: float, contacts, velocities: np.ndarray, positions: np.ndarray,
                       mover_positions: np.ndarray) -> None:
        """Contacts with movers (blamed when the robot drove towards the mover) and obstacles."""
        for i, k in contacts.movers:
            if (int(i), int(k)) not in self.mover_contacts:
                towards = mover_positions[k] - positions[i]
                speed = velocities[i] @ towards / max(np.linalg.norm(towards), 1e-9)
                self.mover_contacts[(int(i), int(k))] = bool(speed > BLAME_SPEED)
        self.obstacle_contacts.update((int(i), int(g)) for i, g in contacts.obstacles)

    def reached(self, time: float, at_goal: np.ndarray) -> None:
        first = at_goal & np.isnan(self.reach_time)
        self.reach_time[first] = time

    def finish(self, scenario: str, control_period: float, *, sim_s: float, wall_s: float,
               render_s: float, warnings: dict[str, int]) -> Recording:
        k = self.count
        pairs = sorted(self.contacts)
        return Recording(
            scenario=scenario,
            names=self.names,
            control_period=control_period,
            **{key: value[:k] for key, value in self.arrays.items()},
            goals=self.goals,
            safety_radius=self.safety_radius,
            reach_time=self.reach_time,
            pair_min_gap=self.pair_min,
            contact_pairs=np.array(pairs, dtype=int).reshape(-1, 2),
            contact_time=np.array([self.contacts[p] for p in pairs]),
            mover_names=self.mover_names,
            mover_contact_pairs=np.array(sorted(self.mover_contacts), dtype=int).reshape(-1, 2),
            mover_contact_blamed=np.array([self.mover_contacts[p] for p in sorted(self.mover_contacts)], dtype=bool),
            obstacle_contact_pairs=np.array(sorted(self.obstacle_contacts), dtype=int).reshape(-1, 2),
            sim_s=sim_s,
            wall_s=wall_s,
            render_s=render_s,
            warnings=warnings,
        )
