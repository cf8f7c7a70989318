"""Non-cooperative moving agents: kinematic (mocap) bodies on waypoint paths at constant speed."""

from __future__ import annotations

import numpy as np

from mjnav.spec import MoverSpec


class MoverTrack:
    """Position and velocity along a polyline at constant speed."""

    def __init__(self, spec: MoverSpec) -> None:
        points = np.array(spec.path, dtype=float)
        if spec.loop and len(points) > 1:
            points = np.vstack([points, points[:1]])
        self.points = points
        self.speed = spec.speed
        self.loop = spec.loop
        seg = np.diff(points, axis=0)
        self.lengths = np.linalg.norm(seg, axis=1)
        self.cumulative = np.concatenate([[0.0], np.cumsum(self.lengths)])
        self.total = float(self.cumulative[-1])

    def state(self, time: float) -> tuple[np.ndarray, np.ndarray]:
        if self.total <= 0 or self.speed <= 0:
            return self.points[0].copy(), np.zeros(2)
        s = self.speed * time
        if self.loop:
            s %= self.total
        elif s >= self.total:
            return self.points[-1].copy(), np.zeros(2)
        k = min(int(np.searchsorted(self.cumulative, s, side="right")) - 1, len(self.lengths) - 1)
        direction = (self.points[k + 1] - self.points[k]) / max(self.lengths[k], 1e-12)
        return self.points[k] + direction * (s - self.cumulative[k]), direction * self.speed


def states(tracks: list[MoverTrack], time: float) -> tuple[np.ndarray, np.ndarray]:
    """(m, 2) positions and velocities of every mover at `time`."""
    if not tracks:
        return np.empty((0, 2)), np.empty((0, 2))
    pos, vel = zip(*(t.state(time) for t in tracks), strict=True)
    return np.array(pos), np.array(vel)
