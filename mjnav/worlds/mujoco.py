"""The running MuJoCo simulation: read robot states, write wheel speeds, step, report contacts.

This is the only module that touches `mjData` during a run.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator

import mujoco
import numpy as np

from mjnav import movers, obstacles
from mjnav.compose import CompiledScene
from mjnav.worlds.base import NO_CONTACTS, Contacts, RayHits

RAY_GROUPS = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)  # rays see geom group 0 only


class MujocoWorld:
    """The `World` of MuJoCo robots: torque-limited velocity actuators on the wheels, real contacts."""

    def __init__(self, scene: CompiledScene) -> None:
        self.scene = scene
        self.model = scene.model
        self.data = mujoco.MjData(self.model)
        self.index = scene.robots
        qpos = self.index.qpos_adr
        self._pos_cols = np.stack([qpos, qpos + 1], axis=1)
        self._quat_cols = qpos[:, None] + np.arange(3, 7)
        qvel = self.index.qvel_adr
        self._vel_cols = np.stack([qvel, qvel + 1], axis=1)
        self._wheel_cols = np.stack([self.index.wheel_dof_right, self.index.wheel_dof_left], axis=1)
        self._act_cols = np.stack([self.index.actuator_right, self.index.actuator_left], axis=1)
        self._ctrl_range = self.model.actuator_ctrlrange[self._act_cols]  # (n, 2, 2)
        self.mover_index = scene.movers
        self.tracks = [movers.MoverTrack(m) for m in scene.scenario.movers]
        self._place_movers()
        mujoco.mj_forward(self.model, self.data)
        self.servo_time_constants = self._servo_time_constants()
        self.obstacles = obstacles.from_model(self.model, self.data)
        self._static = np.zeros(self.model.ngeom, dtype=bool)
        self._static[self.obstacles.geom_ids] = True
        self._tracked = (self._static | (self.index.geom_robot >= 0)) | (self.mover_index.geom_mover >= 0)
        self._obstacle_of_geom = np.full(self.model.ngeom, -1)
        self._obstacle_of_geom[self.obstacles.geom_ids] = np.arange(len(self.obstacles))
        chassis = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, f"{name}/chassis")
                   for name in self.index.names]
        self._sensor_height = np.array([self.data.geom_xpos[g][2] if g >= 0 else 0.05 for g in chassis])

    @property
    def time(self) -> float:
        return float(self.data.time)

    def positions(self) -> np.ndarray:
        positions: np.ndarray = self.data.qpos[self._pos_cols].copy()
        return positions

    def poses(self) -> np.ndarray:
        """(n, 3): x, y, yaw of every robot's base."""
        w, x, y, z = self.data.qpos[self._quat_cols].T
        yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        poses: np.ndarray = np.column_stack([self.data.qpos[self._pos_cols], yaw])
        return poses

    def velocities(self) -> np.ndarray:
        """(n, 2): linear velocity of every robot's base in the world frame."""
        velocities: np.ndarray = self.data.qvel[self._vel_cols].copy()
        return velocities

    def yaw_rates(self) -> np.ndarray:
        """(n,): world-frame yaw rate of every robot's base (free-joint angular velocity is local)."""
        omega = self.data.qvel[self._vel_cols[:, :1] + np.arange(3, 6)]  # (n, 3) in the base frame
        zrow = self.data.xmat[self.index.base_body].reshape(-1, 3, 3)[:, 2, :]
        rates: np.ndarray = np.einsum("nk,nk->n", zrow, omega)
        return rates

    def wheel_speeds(self) -> np.ndarray:
        """(n, 2): measured (right, left) wheel speeds."""
        wheels: np.ndarray = self.data.qvel[self._wheel_cols].copy()
        return wheels

    def _servo_time_constants(self) -> np.ndarray:
        """(n, 2) each wheel servo's time constant: what it turns (half its robot's mass at the rim,
        its own spin inertia and armature: the mass matrix's diagonal) over its gain kv."""
        robots = self.scene.scenario.robots
        rim = np.array([r.body.mass * r.body.wheel_radius**2 / 2 for r in robots])[:, None]
        diagonal = self.model.M_rowadr + self.model.M_rownnz - 1  # a row's last entry (CSR, lower triangle)
        spin = self.data.M[diagonal[self._wheel_cols]]
        result: np.ndarray = (rim + spin) / self.model.actuator_gainprm[self._act_cols, 0]
        return result

    def set_wheel_speeds(self, wheels: np.ndarray, slope: np.ndarray | None = None) -> np.ndarray:
        """Write (n, 2) (right, left) wheel-speed targets, clamped to the actuator range; a `slope`
        is fed forward over the servo's time constant, so the wheels track a ramp without lag."""
        lead = wheels if slope is None else wheels + self.servo_time_constants * slope
        clamped: np.ndarray = np.clip(lead, self._ctrl_range[..., 0], self._ctrl_range[..., 1])
        self.data.ctrl[self._act_cols] = clamped
        return clamped

    def step(self) -> None:
        mujoco.mj_step(self.model, self.data)
        self._place_movers()

    def _place_movers(self) -> None:
        if self.tracks:
            pos, _ = movers.states(self.tracks, self.data.time)
            self.data.mocap_pos[self.mover_index.mocap, :2] = pos

    def mover_states(self) -> tuple[np.ndarray, np.ndarray]:
        return movers.states(self.tracks, self.data.time)

    def contacts(self) -> Contacts:
        ncon = self.data.ncon
        if ncon == 0:
            return NO_CONTACTS
        geoms = self.data.contact.geom[:ncon]
        # most contacts are wheels and casters on the floor: keep those between two agents or an obstacle
        # (called every physics step: two 1-D lookups and a fast exit are about half the cost of one 2-D)
        tracked = self._tracked[geoms[:, 0]] & self._tracked[geoms[:, 1]]
        if not tracked.any():
            return NO_CONTACTS
        geoms = geoms[tracked]
        robot = self.index.geom_robot[geoms]
        mover = self.mover_index.geom_mover[geoms]
        static = self._static[geoms]
        pairs = robot[(robot[:, 0] >= 0) & (robot[:, 1] >= 0) & (robot[:, 0] != robot[:, 1])]
        return Contacts(np.sort(pairs, axis=1), _mixed(robot, mover), _mixed(robot, np.where(static, geoms, -1)))

    def cast_rays(self, robot: int, targets: np.ndarray, cutoff: float) -> RayHits:
        geoms = self._first_hits(robot, targets, cutoff)
        return RayHits(self._geom_owner(geoms), np.where(geoms >= 0, self._obstacle_of_geom[geoms], -1))

    def _first_hits(self, robot: int, targets: np.ndarray, cutoff: float) -> np.ndarray:
        """Geom first hit by a ray from `robot`'s chassis centre through each target (x, y); -1 none."""
        origin = np.array([*self.data.qpos[self._pos_cols[robot]], self._sensor_height[robot]])
        offsets = np.column_stack([targets - origin[:2], np.zeros(len(targets))])
        norms = np.maximum(np.linalg.norm(offsets, axis=1, keepdims=True), 1e-12)
        directions = np.ascontiguousarray((offsets / norms).ravel())
        geomid = np.zeros(len(targets), dtype=np.int32)
        dist = np.zeros(len(targets))
        mujoco.mj_multiRay(self.model, self.data, origin, directions, RAY_GROUPS, 1,
                           int(self.index.base_body[robot]), geomid, dist, None, len(targets), cutoff)
        return geomid

    def _geom_owner(self, geoms: np.ndarray) -> np.ndarray:
        """Agent index of each geom: robots 0..n-1, movers n..n+m-1, -1 for anything else."""
        robot = self.index.geom_robot[geoms]
        mover = self.mover_index.geom_mover[geoms]
        owner = np.where(robot >= 0, robot, np.where(mover >= 0, len(self.index) + mover, -1))
        return np.where(geoms >= 0, owner, -1)

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised so far, by name."""
        if not self.data.warning.number.any():  # checked every control step: the cheap test first
            return {}
        return {
            mujoco.mjtWarning(k).name: int(w.number)
            for k, w in enumerate(self.data.warning)
            if w.number > 0
        }


def _mixed(robot: np.ndarray, other: np.ndarray) -> np.ndarray:
    """(k, 2) (robot index, other id) for contacts between a robot geom and an `other` geom."""
    first = (robot[:, 0] >= 0) & (other[:, 1] >= 0)
    second = (robot[:, 1] >= 0) & (other[:, 0] >= 0)
    return np.vstack([np.column_stack([robot[first, 0], other[first, 1]]),
                      np.column_stack([robot[second, 1], other[second, 0]])]).astype(int)


@contextlib.contextmanager
def warnings_to_stderr() -> Iterator[None]:
    """MuJoCo's own warnings as warning lines, instead of its default MUJOCO_LOG.TXT in the working directory
    (they are counted in the metrics either way)."""
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda message: print(f"mjnav: warning: MuJoCo: {message}", file=sys.stderr))
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)
