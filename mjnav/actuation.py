"""How a robot's wheels follow its controller's commands, as the controller declares
(`Controller.wheel_profile`).

"hold": the wheel servos get each command at once and hold it for the period (the ideal world's
wheels jump to it; MuJoCo's servo reaches it as fast as its time constant and torque cap allow).

"ramp": a command is the wheel speeds the robot is to have at the end of the period. The wheels
ramp linearly to them from where the last ramp ended (a first-order hold), changing by at most
a dt / R in a period (the torque cap: a the robot's `max_acceleration`), so the same commands give
the same motion in both worlds: the ideal world moves its wheels exactly on the ramp, and MuJoCo's
velocity servo is fed the ramp plus its slope times the servo's time constant T, which cancels the
servo's lag (a first-order servo fed w + T w' tracks a ramp w, its error decaying as e^(-t/T)).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mjnav.spec import RobotBody

PROFILES = ("hold", "ramp")


class WheelProfiles:
    """The wheel-speed profiles of n robots over one control period of `substeps` physics steps
    (`ramped`: which robots ramp; the others hold)."""

    def __init__(self, bodies: Sequence[RobotBody], period: float, substeps: int,
                 ramped: Sequence[bool] | None = None) -> None:
        self._limit = np.array([b.max_wheel_speed for b in bodies], dtype=float)[:, None]
        step = np.array([b.max_acceleration * period / b.wheel_radius for b in bodies], dtype=float)[:, None]
        ramps = np.ones(len(bodies), dtype=bool) if ramped is None else np.asarray(ramped, dtype=bool)
        self._step = np.where(ramps[:, None], step, np.inf)
        self._held = ~ramps[:, None]
        self.ramps = bool(ramps.any())  # False: every command is held, nothing changes within a period
        self._period, self._substeps = period, substeps
        self.reset()

    def reset(self) -> None:
        """Robots start at rest."""
        self.start = np.zeros((len(self._limit), 2))
        self.end = self.start.copy()

    def begin(self, target: np.ndarray) -> np.ndarray:
        """Start the period's profile towards (n, 2) wheel speeds; returns the end it will reach
        (within the wheel limit and, when ramped, one period's change)."""
        previous = self.end
        self.end = np.clip(np.clip(target, previous - self._step, previous + self._step), -self._limit, self._limit)
        self.start = np.where(self._held, self.end, previous)  # a held command starts at once
        return self.end.copy()

    @property
    def slope(self) -> np.ndarray:
        """(n, 2) rate of change of the wheel speeds over this period (rad/s^2; 0 when held)."""
        result: np.ndarray = (self.end - self.start) / self._period
        return result

    def at(self, step: int) -> np.ndarray:
        """(n, 2) wheel speeds at the middle of physics step `step` (0-based) of the period: held
        over that step, they move the robot exactly as the ramp does along a line."""
        result: np.ndarray = self.start + (self.end - self.start) * ((step + 0.5) / self._substeps)
        return result
