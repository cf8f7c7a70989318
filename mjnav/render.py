"""Off-screen video of a run (EGL), written with mediapy as frames arrive.

Every frame is drawn from recorded state: robot poses sampled at control steps (interpolated to
the frame's time) and the movers' positions on their paths. The live video (`VideoRecorder`, an
observer) and a replay from a recording (`mjnav.replay`) feed the same `Playback`, so the same
options give the same frames.

A top-down free camera framed to fit starts, goals, movers' paths and the world; or a tracking
camera that follows one robot. Goal sets, trails and sensing circles are extra scene geoms; time,
scale bar, legend, goal dots and names are drawn over the image (`mjnav.overlay`).
"""

from __future__ import annotations

import contextlib
import copy
import itertools
import time as clock
import warnings
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import imageio_ffmpeg
import mediapy
import mujoco
import numpy as np

from mjnav.colors import robot_colors
from mjnav.compose import CompiledScene
from mjnav.movers import MoverTrack, states
from mjnav.outputs import replacing
from mjnav.overlay import Overlay, Projection, ortho_fovy
from mjnav.probes import sensed_pairs
from mjnav.simulation import Observer, RunInterrupted, RunStopped, Simulation, StepState
from mjnav.worlds import MujocoWorld

TRAIL_SECONDS = 6.0
RING_SEGMENTS = 32
SLICES, STACKS, SAMPLES = 12, 6, 0  # mesh resolution of round geoms and multisampling of the frames
TRAIL_BUDGET = 1000  # line segments per frame for all trails together: each one is a geom to draw
FRAME_SIDES = (16, 8192)  # px: the off-screen buffer MuJoCo allocates (8192 x 8192 RGB is 200 MB a frame)
MAX_FPS = 240
LINE_Z = 0.005  # m: trails, rings and links just above the floor
_IDENTITY, _ZERO = np.eye(3).ravel(), np.zeros(3)
TIME_EPS = 1e-9  # s: a frame due at a sample's time is drawn from that sample


@dataclass(frozen=True)
class VideoOptions:
    width: int = 640
    height: int = 480
    fps: int = 30
    trails: bool = True
    sensing_circles: bool = False
    follow: str | None = None  # robot name for a tracking camera
    sensed_links: bool = False  # lines from each robot to the agents it sensed last control step
    labels: bool = False  # robot names next to the robots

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


@dataclass(frozen=True)
class Sample:
    """The recorded state at one control step: what a frame is drawn from."""

    time: float
    poses: np.ndarray  # (n, 3) x y yaw
    sensed: np.ndarray  # (k, 2) (robot, agent) pairs sensed at this step


class Playback:
    """Renders the frames at t = k / fps from samples given in time order (`add`, then `finish`).

    A frame between two samples shows the robots interpolated between them; movers are placed on
    their paths at the frame's time. Sensed links show the last step at or before the frame.
    """

    def __init__(self, scene: CompiledScene, options: VideoOptions) -> None:
        options.check_follow(scene.robots.names)
        self.scene, self.options = scene, options
        self.model = _render_model(scene.model, options)
        self.data = mujoco.MjData(self.model)
        self.frames = 0
        self._last: Sample | None = None
        robots = scene.scenario.robots
        self._colors = robot_colors(len(robots))
        self._goals = np.array([r.goal.center for r in robots]).reshape(-1, 2)
        self._goal_axes = [r.goal.axes for r in robots]
        self._sensing = np.array([r.sensor.radius for r in robots])
        self._tracks = [MoverTrack(m) for m in scene.scenario.movers]
        self._trails: list[deque[np.ndarray]] = [deque(maxlen=int(TRAIL_SECONDS * options.fps)) for _ in robots]
        self._overlay = Overlay(scene.robots.names, self._colors, self._goals,
                                np.array([r.body.body_radius for r in robots]), options.labels, bool(self._tracks))
        self.camera = self._camera(scene, options)

    def __enter__(self) -> Playback:
        o = self.options
        self._renderer = mujoco.Renderer(self.model, o.height, o.width, max_geom=20000)
        flags = self._renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
        return self

    def __exit__(self, *exc: Any) -> None:
        self._renderer.close()

    def add(self, sample: Sample) -> list[np.ndarray]:
        """The frames from the previous sample's time up to (not including) this one's."""
        last, self._last = self._last, sample
        frames: list[np.ndarray] = []
        if last is None:
            return frames
        span = sample.time - last.time
        while (t := self.frames / self.options.fps) < sample.time - TIME_EPS:
            poses = _interpolate(last.poses, sample.poses, (t - last.time) / span) if span > 0 else last.poses
            frames.append(self.render(t, poses, last.sensed))
        return frames

    def finish(self) -> list[np.ndarray]:
        """The frames still due at the last sample's time."""
        last, frames = self._last, []
        while last is not None and self.frames / self.options.fps <= last.time + TIME_EPS:
            frames.append(self.render(self.frames / self.options.fps, last.poses, last.sensed))
        return frames

    def render(self, time: float, poses: np.ndarray, sensed: np.ndarray) -> np.ndarray:
        """One frame of the scene with the robots at `poses` and the movers where they are at `time`."""
        self._place(time, poses)
        positions = poses[:, :2]
        for trail, p in zip(self._trails, _lifted(positions), strict=True):
            trail.append(p)
        scn = self._renderer.scene
        self._renderer.update_scene(self.data, camera=self.camera)
        self._decorate(scn, positions)
        if self.options.sensed_links and len(sensed):
            agents = _lifted(np.vstack([positions, self.data.mocap_pos[self.scene.movers.mocap, :2]]))
            for i, j in sensed:
                self._segment(scn, agents[i], agents[j], np.array([*self._colors[i], 0.6], np.float32), 1.0)
        frame = self._overlay.draw(self._renderer.render(), time, Projection.of(scn, self.options.width,
                                                                               self.options.height), positions)
        self.frames += 1
        return frame

    def _place(self, time: float, poses: np.ndarray) -> None:
        m, d, index = self.model, self.data, self.scene.robots
        adr = index.qpos_adr
        d.qpos[:] = m.qpos0
        d.qpos[adr], d.qpos[adr + 1] = poses[:, 0], poses[:, 1]
        d.qpos[adr + 3], d.qpos[adr + 6] = np.cos(poses[:, 2] / 2), np.sin(poses[:, 2] / 2)
        d.qpos[adr + 4] = d.qpos[adr + 5] = 0.0
        if self._tracks:
            d.mocap_pos[self.scene.movers.mocap, :2] = states(self._tracks, time)[0]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_camlight(m, d)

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
        cam.distance = 2 * half_h + 5.0
        self.model.vis.global_.fovy = ortho_fovy(self.model, 2 * half_h, cam.distance)
        return cam

    # -- markers --------------------------------------------------------------------------

    def _decorate(self, scn: mujoco.MjvScene, positions: np.ndarray) -> None:
        for k, color in enumerate(self._colors):
            a, b = self._goal_axes[k]
            self._add(scn, mujoco.mjtGeom.mjGEOM_CYLINDER, [a, b, 0.002],  # the goal set
                      [*self._goals[k], 0.002], [*color, 0.45])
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
                            _IDENTITY, np.asarray(rgba, np.float32))
        geom.category = mujoco.mjtCatBit.mjCAT_DECOR
        scn.ngeom += 1
        return geom

    def _segment(self, scn: mujoco.MjvScene, start: np.ndarray, end: np.ndarray, rgba: np.ndarray,
                 width: float) -> None:
        """A line between two points (x y z, z = LINE_Z) in float32 `rgba` (called ~1000 times a frame)."""
        if scn.ngeom >= scn.maxgeom:
            return
        geom = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, _ZERO, _ZERO, _IDENTITY, rgba)
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, width, start, end)
        scn.ngeom += 1

    def _trail(self, scn: mujoco.MjvScene, trail: deque[np.ndarray], color: Sequence[float]) -> None:
        # every second frame's position, fewer when many robots share the budget
        stride = max(2, -(-len(self._trails) * (trail.maxlen or 1) // TRAIL_BUDGET))
        # sampled on absolute frame numbers, so the vertices stay put from frame to frame
        first = (-(self.frames - len(trail))) % stride
        points = list(trail)[first::stride] + ([trail[-1]] if trail else [])
        rgba = np.array([*color, 0.8], np.float32)
        for start, end in itertools.pairwise(points):
            self._segment(scn, start, end, rgba, 2.0)

    def _ring(self, scn: mujoco.MjvScene, center: np.ndarray, radius: float, color: Sequence[float]) -> None:
        angles = np.linspace(0, 2 * np.pi, RING_SEGMENTS + 1)
        ring = _lifted(center + radius * np.column_stack([np.cos(angles), np.sin(angles)]))
        rgba = np.array([*color, 0.5], np.float32)
        for start, end in itertools.pairwise(ring):
            self._segment(scn, start, end, rgba, 1.0)


class VideoRecorder(Observer):
    """Renders and encodes a run at its own frame rate, as an observer of the simulation.

    It draws from the states the recording holds (poses at control steps, movers on their paths),
    through its own copy of the model (sized for the frame), never the one it is given. In a `with` block
    the video replaces `path` only if the block ends well (`__exit__`); given to `sim.run(observers=[...])`
    alone, the run opens it at its reset and writes it at its end, whatever the end.
    """

    def __init__(self, scene: CompiledScene, path: str | Path, options: VideoOptions = VideoOptions()) -> None:
        self.path, self.options = Path(path), options
        self.playback = Playback(scene, options)
        self.render_s = 0.0
        self.error: Exception | None = None  # why the video could not be written (the run went on without it)
        self._open: contextlib.ExitStack | None = None
        self._opened_by_run = False  # used as a plain observer, not in a `with`: the run opens and closes it

    @property
    def frames(self) -> int:
        return self.playback.frames

    def on_step(self, sim: Simulation, state: StepState) -> None:
        if not isinstance(sim.world, MujocoWorld):
            raise ValueError("video needs the mujoco world")
        # the links are the only use of what was sensed: the pairs are built only when drawn
        links = sensed_pairs(state.sensed) if self.options.sensed_links else np.empty((0, 2), dtype=int)
        sample = Sample(state.time, state.poses, links)
        self._write(lambda: self.playback.add(sample))

    def on_reset(self, sim: Simulation) -> None:
        if self._open is None:
            self.__enter__()
            self._opened_by_run = True

    def on_close(self, sim: Simulation) -> None:
        if self._open is None:
            return
        self._write(self.playback.finish)
        if self._opened_by_run:
            self._opened_by_run = False
            self.__exit__(None, None, None)

    def _write(self, frames: Callable[[], list[np.ndarray]]) -> None:
        if self.error is not None:
            return
        start = clock.perf_counter()
        for frame in frames():
            try:
                self._writer.add_image(frame)
            except (OSError, RuntimeError) as err:  # a full disk, ffmpeg gone: the run goes on without a video
                self._failed(err)
                break
        self.render_s += clock.perf_counter() - start

    def _failed(self, err: Exception) -> None:
        self.error = err
        warnings.warn(f"cannot write the video {self.path}: {err}; the run goes on without it", stacklevel=2)

    def __enter__(self) -> VideoRecorder:
        with contextlib.ExitStack() as stack:  # a renderer that fails to start closes the writer
            self._writer = stack.enter_context(video_file(self.path, self.options))
            stack.enter_context(self.playback)
            self._open = stack.pop_all()
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None, tb: Any) -> None:
        """Each closed even if the other fails to. The video replaces `path` when it is whole: the run ended, or
        stopped early with its partial result (`RunStopped`, `RunInterrupted`: the video shows the run so far);
        after any other error, or a failed write, `path` is left as it was."""
        kept = kind is None or issubclass(kind, RunStopped | RunInterrupted)
        opened, self._open = self._open, None
        if opened is None:  # closed already (the run that opened it ended)
            return
        if self.error is None and kept:
            try:
                opened.__exit__(None, None, None)
            except (OSError, RuntimeError) as err:  # the encoder failed at the end: nothing replaced
                self._failed(err)
            return
        failure = value if value is not None else self.error
        assert failure is not None
        with contextlib.suppress(OSError, RuntimeError):  # the run's own error (or the write's) is the one told
            opened.__exit__(type(failure), failure, failure.__traceback__)


@contextlib.contextmanager
def video_file(path: Path, options: VideoOptions) -> Iterator[mediapy.VideoWriter]:
    """An open mp4 writer for frames of the options' size and rate. It writes a temporary file that replaces
    `path` once the block ends without error and the encoder has finished (`outputs.replacing`); after an
    error `path` is left as it was."""
    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
    with replacing(path) as temp, mediapy.VideoWriter(temp, shape=(options.height, options.width),
                                                      fps=options.fps) as writer:
        yield writer


def _render_model(model: mujoco.MjModel, options: VideoOptions) -> mujoco.MjModel:
    model = copy.deepcopy(model)
    model.vis.global_.offwidth = max(options.width, model.vis.global_.offwidth)
    model.vis.global_.offheight = max(options.height, model.vis.global_.offheight)
    # software rendering (EGL on llvmpipe) pays for every triangle and sample: robots a few
    # pixels wide need neither 28-slice spheres nor 4x multisampling (100 robots: 67 -> 23 ms a frame,
    # `benchmarks/render_speed.py 100`)
    quality = model.vis.quality
    quality.numslices, quality.numstacks, quality.offsamples = SLICES, STACKS, SAMPLES
    return model


def _lifted(points: np.ndarray) -> np.ndarray:
    """(k, 3) floor points at the height lines are drawn at."""
    return np.column_stack([points, np.full(len(points), LINE_Z)])


def _interpolate(a: np.ndarray, b: np.ndarray, fraction: float) -> np.ndarray:
    """Poses a fraction of the way from a to b, yaw the short way round."""
    turn = (b[:, 2] - a[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return np.column_stack([a[:, :2] + fraction * (b[:, :2] - a[:, :2]), a[:, 2] + fraction * turn])


def _scene_bounds(scene: CompiledScene) -> tuple[np.ndarray, np.ndarray]:
    """x-y box holding every start and goal (with a robot-size margin), every mover's path (with its
    radius) and the world's objects."""
    robots = scene.scenario.robots
    pts = np.array([p for r in robots for p in (r.start, r.goal.center)])
    margin = max(r.body.body_radius for r in robots) + 0.4
    lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
    for mover in scene.scenario.movers:
        path = np.array(mover.path)
        lo = np.minimum(lo, path.min(axis=0) - mover.radius - 0.2)
        hi = np.maximum(hi, path.max(axis=0) + mover.radius + 0.2)
    m = scene.model
    static = (m.body_weldid[m.geom_bodyid] == 0) & (m.geom_type != mujoco.mjtGeom.mjGEOM_PLANE)
    if static.any():
        data = mujoco.MjData(m)
        mujoco.mj_kinematics(m, data)
        centres, reach = data.geom_xpos[static, :2], m.geom_rbound[static, None]
        lo = np.minimum(lo, (centres - reach).min(axis=0))
        hi = np.maximum(hi, (centres + reach).max(axis=0))
    return lo, hi
