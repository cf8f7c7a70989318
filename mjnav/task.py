"""The navigation task: each robot's goal set, and the one arrival test every controller is scored by."""

from __future__ import annotations

import numpy as np

from mjnav.spec import Scenario


class NavigationTask:
    """A robot has arrived when its centre is inside its goal ellipse (`spec.Goal`)."""

    def __init__(self, scenario: Scenario) -> None:
        self.centers = np.array([r.goal.center for r in scenario.robots], dtype=float)
        self.axes = np.array([r.goal.axes for r in scenario.robots], dtype=float)

    def reached(self, poses: np.ndarray) -> np.ndarray:
        """(n,) bool for poses (n, 3) or positions (n, 2)."""
        scaled = (poses[:, :2] - self.centers) / self.axes
        inside: np.ndarray = np.sum(scaled**2, axis=1) <= 1.0
        return inside
