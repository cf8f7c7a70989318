"""Unicycle kinematics of a differential-drive robot, shared by controller, physics and tests.

Conventions. Wheel speeds (w_r, w_l) in rad/s; unicycle command (v, omega) in m/s and rad/s:
    v = R (w_r + w_l) / 2,        omega = R (w_r - w_l) / L
    w_r = (v + omega L / 2) / R,  w_l = (v - omega L / 2) / R.
The paper writes the same robot with inputs u1 = w_r + w_l and u2 = w_r - w_l:
    x' = R/2 cos(phi) u1,  y' = R/2 sin(phi) u1,  phi' = R/L u2,
so v = R u1 / 2 and omega = R u2 / L. All functions broadcast over leading axes.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

# A scalar or an array of them: every function here broadcasts.
Values = float | np.ndarray


def unicycle_to_wheels(v: npt.ArrayLike, omega: npt.ArrayLike, wheel_radius: Values, track_width: npt.ArrayLike
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(v, omega) -> (w_right, w_left)."""
    half = np.asarray(omega) * np.asarray(track_width) / 2
    return (np.asarray(v) + half) / wheel_radius, (np.asarray(v) - half) / wheel_radius


def wheels_to_unicycle(w_right: npt.ArrayLike, w_left: npt.ArrayLike, wheel_radius: Values, track_width: Values
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(w_right, w_left) -> (v, omega)."""
    w_right, w_left = np.asarray(w_right), np.asarray(w_left)
    return wheel_radius * (w_right + w_left) / 2, wheel_radius * (w_right - w_left) / track_width


def paper_inputs_to_unicycle(u1: npt.ArrayLike, u2: npt.ArrayLike, wheel_radius: Values, track_width: Values
                             ) -> tuple[np.ndarray, np.ndarray]:
    """The paper's (u1, u2) = (w_r + w_l, w_r - w_l) -> (v, omega)."""
    return wheel_radius * np.asarray(u1) / 2, wheel_radius * np.asarray(u2) / track_width


def input_matrix(yaw: float, wheel_radius: float, track_width: float) -> np.ndarray:
    """g(x) of the paper: d(x, y, phi)/dt = g(x) @ (u1, u2)."""
    c, s = np.cos(yaw), np.sin(yaw)
    half = wheel_radius / 2
    return np.array([[half * c, 0.0], [half * s, 0.0], [0.0, wheel_radius / track_width]])


def lookahead_point(pose: np.ndarray, distance: float) -> np.ndarray:
    """X_p = X_r + l (cos phi, sin phi) for pose (..., 3) = (x, y, phi)."""
    pose = np.asarray(pose)
    heading = np.stack([np.cos(pose[..., 2]), np.sin(pose[..., 2])], axis=-1)
    return pose[..., :2] + distance * heading


def point_jacobian(yaw: float, distance: float) -> np.ndarray:
    """d X_p / d(x, y, phi) for the point `distance` ahead of the centre (0 = the centre)."""
    return np.array(
        [[1.0, 0.0, -distance * np.sin(yaw)], [0.0, 1.0, distance * np.cos(yaw)]]
    )


def integrate_arc(pose: npt.ArrayLike, v: npt.ArrayLike, omega: npt.ArrayLike, dt: float) -> np.ndarray:
    """Exact unicycle motion for constant (v, omega) over dt: an arc, or a line when omega = 0.

    Broadcasts: pose (..., 3), v and omega (...).
    """
    pose = np.asarray(pose, dtype=float)
    v, omega = np.asarray(v, dtype=float), np.asarray(omega, dtype=float)
    x, y, phi = pose[..., 0], pose[..., 1], pose[..., 2]
    dphi = omega * dt
    straight = np.abs(dphi) < 1e-9
    # chord factor sin(dphi/2)/(dphi/2) -> 1 for straight motion; the chord points mid-turn
    half = np.where(straight, 1.0, dphi / 2)
    chord = np.where(straight, 1.0, np.sin(half) / half) * v * dt
    mid = phi + dphi / 2
    return np.stack([x + chord * np.cos(mid), y + chord * np.sin(mid), phi + dphi], axis=-1)


def wrap_angle(angle: npt.ArrayLike) -> np.ndarray:
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi
