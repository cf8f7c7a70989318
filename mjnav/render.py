"""Off-screen video of a run (EGL), written with mediapy as frames arrive.

A top-down free camera framed to fit starts, goals and the world; or a tracking camera that
follows one robot. Goal markers, trails and sensing circles are drawn as extra scene geoms.
"""

from __future__ import annotations

import copy
import itertools
import time as clock
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import imageio_ffmpeg
import mediapy
import mujoco
import numpy as np
from scipy import sparse

from mjnav import constants as C
from mjnav.compose import CompiledScene
from mjnav.simulation import Observer, Simulation
from mjnav.worlds import MujocoWorld

TRAIL_SECONDS = 6.0
RING_SEGMENTS = 32
SLICES, STACKS, SAMPLES = 12, 6, 0  # mesh resolution of round geoms and multisampling of the frames
TRAIL_BUDGET = 1000  # line segments per frame for all trails together: each one is a geom to draw
FRAME_SIDES = (16, 8192)  # px: the off-screen buffer MuJoCo allocates (8192 x 8192 RGB is 200 MB a frame)
MAX_FPS = 240
VIDEO_SUFFIXES = (".mp4", ".mkv", ".mov")  # containers that take the H.264 stream mediapy writes


@dataclass(frozen=True)
class VideoOptions:
    width: int = 640
    height: int = 480
    fps: int = 30
    trails: bool = True
    sensing_circles: bool = False
    follow: str | None = None  # robot name for a tracking camera
    sensed_links: bool = False  # lines from each robot to the agents it sensed last control step

    def __post_init__(self) -> None:
        low, high = FRAME_SIDES
        if not (low <= self.width <= high and low <= self.height <= high):
            raise ValueError(f"video size must be from {low}x{low} to {high}x{high} (mjnav.render.FRAME_SIDES), "
                             f"got {self.width}x{self.height}")
        if not 0 < self.fps <= MAX_FPS:
            raise ValueError(f"fps must be in 1-{MAX_FPS}, got {self.fps}")

    def check_follow(self, names: Sequence[str]) -> None:
        """The robot the camera follows must be one of the scenario's."""
        if self.follow is not None and self.follow not in names:
            shown = ", ".join(names[:10]) + (", ..." if len(names) > 10 else "")
            raise ValueError(f"--follow: no robot named {self.follow!r} (robots: {shown})")


class VideoRecorder(Observer):
    """Renders and encodes a run at its own frame rate, as an observer of the simulation.

    It draws from its own copy of the model (sized for the frame), never the one it is given.
    """

    def __init__(self, scene: CompiledScene, path: str | Path, options: VideoOptions = VideoOptions()) -> None:
        options.check_follow(scene.robots.names)
        self.scene, self.path, self.options = scene, Path(path), options
        self.model = copy.deepcopy(scene.model)
        self.model.vis.global_.offwidth = max(options.width, self.model.vis.global_.offwidth)
        self.model.vis.global_.offheight = max(options.height, self.model.vis.global_.offheight)
        # software rendering (EGL on llvmpipe) pays for every triangle and sample: robots a few
        # pixels wide need neither 28-slice spheres nor 4x multisampling (100 robots: 67 -> 23 ms a frame)
        quality = self.model.vis.quality
        quality.numslices, quality.numstacks, quality.offsamples = SLICES, STACKS, SAMPLES
        self.next_time = 0.0
        self.frames = 0
        self.render_s = 0.0
        robots = scene.scenario.robots
        self._colors = [C.ROBOT_COLORS[k % len(C.ROBOT_COLORS)] for k in range(len(robots))]
        self._goals = np.array([r.goal.center for r in robots])
        self._goal_axes = [r.goal.axes for r in robots]
        self._sensing = np.array([r.sensor.radius for r in robots])
        self._trails: list[deque[np.ndarray]] = [deque(maxlen=int(TRAIL_SECONDS * options.fps)) for _ in robots]
        self.camera = self._camera(scene, options)

    def on_physics_step(self, sim: Simulation) -> None:
        if sim.world.time + 1e-9 >= self.next_time:
            self._timed_capture(sim)

    def on_reset(self, sim: Simulation) -> None:
        self._timed_capture(sim)

    def _timed_capture(self, sim: Simulation) -> None:
        if not isinstance(sim.world, MujocoWorld):
            raise ValueError("video needs the mujoco world")
        start = clock.perf_counter()
        self.capture(sim.world, sim.last_state.sensed if sim.last_state is not None else None)
        self.render_s += clock.perf_counter() - start

    def __enter__(self) -> VideoRecorder:
        mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
        self.path.parent.mkdir(parents=True, exist_ok=True)
        o = self.options
        self._renderer = mujoco.Renderer(self.model, o.height, o.width, max_geom=20000)
        flags = self._renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
        self._writer = mediapy.VideoWriter(self.path, shape=(o.height, o.width), fps=o.fps)
        self._writer.__enter__()
        return self

    def __exit__(self, *exc: Any) -> None:
        self._writer.__exit__(*exc)
        self._renderer.close()

    def capture(self, world: MujocoWorld, sensed: sparse.csr_array | None = None) -> None:
        positions = world.positions()
        for trail, p in zip(self._trails, positions, strict=True):
            trail.append(p.copy())
        self._renderer.update_scene(world.data, camera=self.camera)
        self._decorate(self._renderer.scene, positions)
        if self.options.sensed_links and sensed is not None:
            agents = np.vstack([positions, world.mover_states()[0]])
            for i, j in zip(*sensed.nonzero(), strict=True):
                self._segment(self._renderer.scene, positions[i], agents[j], [*self._colors[i], 0.6], 1.0)
        self._writer.add_image(self._renderer.render())
        self.frames += 1
        self.next_time = self.frames / self.options.fps

    # -- camera ---------------------------------------------------------------------------

    def _camera(self, scene: CompiledScene, options: VideoOptions) -> mujoco.MjvCamera:
        cam = mujoco.MjvCamera()
        cam.elevation, cam.azimuth = -90.0, 90.0  # top-down, +x to the right, +y up
        if options.follow is not None:
            cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            k = scene.robots.names.index(options.follow)
            cam.trackbodyid = int(scene.robots.base_body[k])
            cam.distance = 4.0
            return cam
        # orthographic top-down view: tall shelves and walls do not hide robots in their lee
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.orthographic = 1
        lo, hi = _scene_bounds(scene)
        cam.lookat[:] = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.0]
        aspect = options.width / options.height
        half_h = max((hi[1] - lo[1]) / 2, (hi[0] - lo[0]) / 2 / aspect)
        self.model.vis.global_.fovy = 2 * half_h  # orthographic: the vertical extent in metres
        cam.distance = 2 * half_h + 5.0
        return cam

    # -- markers --------------------------------------------------------------------------

    def _decorate(self, scn: mujoco.MjvScene, positions: np.ndarray) -> None:
        for k, color in enumerate(self._colors):
            a, b = self._goal_axes[k]
            self._add(scn, mujoco.mjtGeom.mjGEOM_CYLINDER, [a, b, 0.002],  # the goal ellipse
                      [*self._goals[k], 0.002], [*color, 0.55])
            self._add(scn, mujoco.mjtGeom.mjGEOM_SPHERE, [0.025, 0, 0], [*self._goals[k], 0.01],
                      [*color, 1.0])
            if self.options.trails:
                self._trail(scn, self._trails[k], color)
            if self.options.sensing_circles:
                self._ring(scn, positions[k], self._sensing[k], color)

    def _add(self, scn: mujoco.MjvScene, kind: mujoco.mjtGeom, size: Sequence[float], pos: Sequence[float],
             rgba: Sequence[float]) -> mujoco.MjvGeom | None:
        if scn.ngeom >= scn.maxgeom:
            return None
        geom = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(geom, kind, np.asarray(size, float), np.asarray(pos, float),
                            np.eye(3).ravel(), np.asarray(rgba, np.float32))
        geom.category = mujoco.mjtCatBit.mjCAT_DECOR
        scn.ngeom += 1
        return geom

    def _segment(self, scn: mujoco.MjvScene, start: np.ndarray, end: np.ndarray, rgba: Sequence[float],
                 width: float) -> None:
        if scn.ngeom >= scn.maxgeom:
            return
        geom = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3),
                            np.eye(3).ravel(), np.asarray(rgba, np.float32))
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, width,
                             np.array([start[0], start[1], 0.005]), np.array([end[0], end[1], 0.005]))
        scn.ngeom += 1

    def _trail(self, scn: mujoco.MjvScene, trail: deque[np.ndarray], color: Sequence[float]) -> None:
        # every second frame's position, fewer when many robots share the budget
        stride = max(2, -(-len(self._trails) * (trail.maxlen or 1) // TRAIL_BUDGET))
        # sampled on absolute frame numbers, so the vertices stay put from frame to frame
        first = (-(self.frames - len(trail))) % stride
        points = list(trail)[first::stride] + ([trail[-1]] if trail else [])
        for start, end in itertools.pairwise(points):
            self._segment(scn, start, end, [*color, 0.8], 2.0)

    def _ring(self, scn: mujoco.MjvScene, center: np.ndarray, radius: float, color: Sequence[float]) -> None:
        angles = np.linspace(0, 2 * np.pi, RING_SEGMENTS + 1)
        ring = center + radius * np.column_stack([np.cos(angles), np.sin(angles)])
        for start, end in itertools.pairwise(ring):
            self._segment(scn, start, end, [*color, 0.5], 1.0)


def _scene_bounds(scene: CompiledScene) -> tuple[np.ndarray, np.ndarray]:
    """x-y box holding every start and goal (with a robot-size margin) and the world's objects."""
    robots = scene.scenario.robots
    pts = np.array([p for r in robots for p in (r.start, r.goal.center)])
    margin = max(r.body.body_radius for r in robots) + 0.4
    lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
    m = scene.model
    static = (m.body_weldid[m.geom_bodyid] == 0) & (m.geom_type != mujoco.mjtGeom.mjGEOM_PLANE)
    if static.any():
        data = mujoco.MjData(m)
        mujoco.mj_kinematics(m, data)
        centres, reach = data.geom_xpos[static, :2], m.geom_rbound[static, None]
        lo = np.minimum(lo, (centres - reach).min(axis=0))
        hi = np.maximum(hi, (centres + reach).max(axis=0))
    return lo, hi
