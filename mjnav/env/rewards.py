"""The reward of a step, term by term, and the probe that counts each robot's contacts in it.

    reward = progress * (distance to goal before - after, m)  + arrival * (arrived in this step)
           + contact * (touched anything in this step)        + closeness * (closest agent nearer than r)
           + time (every step)

The weights are `REWARDS` unless given (`rewards={"contact": -50}` changes one, the rest stay).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from mjnav.probes import Probe, Simulation, StepState
from mjnav.worlds.base import Contacts

REWARDS: dict[str, float] = {
    "progress": 1.0,  # per metre closer to the goal's centre
    "arrival": 10.0,  # once, on the step the robot arrives
    "contact": -10.0,  # a step in which the robot touched a robot, a mover or an obstacle
    "closeness": -1.0,  # a step that ends with its closest robot or mover nearer than its r
    "time": -0.01,  # every step
}


def check_weights(weights: Mapping[str, float]) -> dict[str, float]:
    unknown = sorted(set(weights) - set(REWARDS))
    if unknown:
        raise ValueError(f"unknown reward term {', '.join(map(repr, unknown))}; terms: {', '.join(REWARDS)}")
    bad = [k for k, v in weights.items() if not isinstance(v, int | float) or not math.isfinite(v)]
    if bad:
        raise ValueError(f"reward weights must be finite numbers: {', '.join(bad)}")
    return {k: float(v) for k, v in weights.items()}


class StepContacts(Probe):
    """Which robots touched something during the last control period (records nothing)."""

    def __init__(self) -> None:
        self._touched: set[int] = set()

    def fresh(self) -> StepContacts:
        """Itself, emptied: the simulation's probe factory is called on every reset."""
        self._touched = set()
        return self

    def control(self, sim: Simulation, state: StepState) -> None:
        self._touched = set()

    def physics(self, sim: Simulation, contacts: Contacts) -> None:
        for pairs, both in ((contacts.robots, True), (contacts.movers, False), (contacts.obstacles, False)):
            if len(pairs):
                self._touched.update(int(i) for i in pairs[:, 0])
                if both:
                    self._touched.update(int(j) for j in pairs[:, 1])

    def per_robot(self, n: int) -> np.ndarray:
        """(n,) 1 where the robot touched something in the last period."""
        counts = np.zeros(n, dtype=int)
        counts[list(self._touched)] = 1
        return counts
