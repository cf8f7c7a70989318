"""The running MuJoCo simulation: read robot states, write wheel speeds, step, report contacts.

This is the only module that touches `mjData` during a run.
"""

from __future__ import annotations

import mujoco
import numpy as np

from mjnav.compose import CompiledScene


class World:
    def __init__(self, scene: CompiledScene) -> None:
        self.scene = scene
        self.model = scene.model
        self.data = mujoco.MjData(self.model)
        self.index = scene.robots
        mujoco.mj_forward(self.model, self.data)
        qpos = self.index.qpos_adr
        self._pos_cols = np.stack([qpos, qpos + 1], axis=1)
        self._quat_cols = qpos[:, None] + np.arange(3, 7)
        qvel = self.index.qvel_adr
        self._vel_cols = np.stack([qvel, qvel + 1], axis=1)
        self._wheel_cols = np.stack([self.index.wheel_dof_right, self.index.wheel_dof_left], axis=1)
        self._act_cols = np.stack([self.index.actuator_right, self.index.actuator_left], axis=1)
        self._ctrl_range = self.model.actuator_ctrlrange[self._act_cols]  # (n, 2, 2)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def positions(self) -> np.ndarray:
        return self.data.qpos[self._pos_cols].copy()

    def poses(self) -> np.ndarray:
        """(n, 3): x, y, yaw of every robot's base."""
        w, x, y, z = self.data.qpos[self._quat_cols].T
        yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        return np.column_stack([self.data.qpos[self._pos_cols], yaw])

    def velocities(self) -> np.ndarray:
        """(n, 2): linear velocity of every robot's base in the world frame."""
        return self.data.qvel[self._vel_cols].copy()

    def wheel_speeds(self) -> np.ndarray:
        """(n, 2): measured (right, left) wheel speeds."""
        return self.data.qvel[self._wheel_cols].copy()

    def set_wheel_speeds(self, wheels: np.ndarray) -> np.ndarray:
        """Write (n, 2) (right, left) wheel-speed targets, clamped to the actuator range."""
        clamped = np.clip(wheels, self._ctrl_range[..., 0], self._ctrl_range[..., 1])
        self.data.ctrl[self._act_cols] = clamped
        return clamped

    def step(self) -> None:
        mujoco.mj_step(self.model, self.data)

    def robot_contacts(self) -> np.ndarray:
        """(k, 2) robot index pairs (i < j) touching now; a pair may repeat."""
        ncon = self.data.ncon
        if ncon == 0:
            return np.empty((0, 2), dtype=int)
        owners = self.index.geom_robot[self.data.contact.geom[:ncon]]
        robot_pairs = owners[(owners[:, 0] >= 0) & (owners[:, 1] >= 0) & (owners[:, 0] != owners[:, 1])]
        return np.sort(robot_pairs, axis=1)

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised so far, by name."""
        return {
            mujoco.mjtWarning(k).name: int(w.number)
            for k, w in enumerate(self.data.warning)
            if w.number > 0
        }
