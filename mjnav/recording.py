"""What a run leaves behind: the union of its probes' arrays, plus what the run was."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np


@dataclass
class Recording:
    """Per-step arrays are indexed [control step, robot, ...]; state is sampled before each decision.

    `arrays` holds every probe's output by name (see `mjnav.probes`); they read as attributes too
    (`recording.pose`).
    """

    scenario: str
    names: tuple[str, ...]
    mover_names: tuple[str, ...]
    control_period: float
    goals: np.ndarray  # (n, 2)
    safety_radius: np.ndarray  # (n,)
    arrays: dict[str, np.ndarray]
    sim_s: float
    wall_s: float | None = None  # None when no stopwatch observed the run
    render_s: float = 0.0
    warnings: dict[str, int] = field(default_factory=dict)
    complete: bool = True  # False when the run stopped early (interrupted, diverged): the arrays end there
    reason: str | None = None  # why it stopped early

    def __getattr__(self, name: str) -> np.ndarray:
        arrays = self.__dict__.get("arrays", {})
        if name in arrays:
            array: np.ndarray = arrays[name]
            return array
        raise AttributeError(f"{type(self).__name__} has no {name!r}")

    @property
    def n_robots(self) -> int:
        return len(self.names)

    @property
    def pair_min_gap(self) -> np.ndarray:
        """(n, n) smallest centre distance ever of each pair, inf if never within the tracked range
        (dense view of `close_pairs` / `close_pair_gap`)."""
        dense = np.full((self.n_robots, self.n_robots), np.inf)
        i, j = self.arrays["close_pairs"].T
        dense[i, j] = dense[j, i] = self.arrays["close_pair_gap"]
        return dense

    def pair_radius(self) -> np.ndarray:
        """(k,) the radius each close pair is judged against: the smaller of the two robots' safety radii."""
        i, j = self.arrays["close_pairs"].T
        radius: np.ndarray = np.minimum(self.safety_radius[i], self.safety_radius[j])
        return radius

    @property
    def sensed(self) -> np.ndarray:
        """(T, n, n + m) bool: robot i sensed agent j at control step t (dense view of `sensed_pairs`)."""
        dense = np.zeros((len(self.arrays["time"]), self.n_robots, self.n_robots + len(self.mover_names)), dtype=bool)
        pairs = self.arrays["sensed_pairs"]
        dense[pairs[:, 0], pairs[:, 1], pairs[:, 2]] = True
        return dense

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {"scenario": self.scenario, "names": list(self.names), "mover_names": list(self.mover_names),
                "control_period": self.control_period, "sim_s": self.sim_s, "wall_s": self.wall_s,
                "render_s": self.render_s, "warnings": self.warnings, "complete": self.complete,
                "reason": self.reason}
        # Any: numpy's stub would let a `**` mapping of arrays bind the `allow_pickle: bool` keyword.
        arrays: dict[str, Any] = self.arrays
        np.savez_compressed(path, meta=json.dumps(meta), goals=self.goals, safety_radius=self.safety_radius,
                            **arrays)
        return path
