"""A rendered video decodes with the expected size and frame count, replays exactly and can be read."""

import contextlib

import numpy as np
import pytest

import mjnav
from mjnav import compose, constants, overlay, render, replay, scenario
from mjnav.cli import main
from mjnav.colors import robot_colors
from mjnav.render import Playback, VideoOptions, VideoRecorder
from mjnav.simulation import Simulation
from tests.conftest import read_video, run


def test_video_decodes_with_expected_size_and_frames(tmp_path):
    options = VideoOptions(width=320, height=240, fps=20, sensing_circles=True)
    scn = scenario.load(constants.SCENES_DIR / "swap_2.xml")
    scene = compose.compile_scene(scn)
    fovy, offwidth = scene.model.vis.global_.fovy, scene.model.vis.global_.offwidth
    path = tmp_path / "swap.mp4"
    with VideoRecorder(scene, path, options) as video:
        Simulation(scn, duration=1.5, scene=scene).run(observers=[video])
    # the renderer works on its own copy of the model
    assert (scene.model.vis.global_.fovy, scene.model.vis.global_.offwidth) == (fovy, offwidth)
    size, frames = read_video(path)
    assert size == (320, 240)
    assert len(frames) == video.frames == 30  # t = 0, 0.05, ..., 1.45 (the last recorded state is at 1.48 s)
    first, last = frames[0].astype(int), frames[-1].astype(int)
    assert np.abs(first - last).mean() > 0.1  # the robots moved
    assert first.std() > 5  # not a blank image


def test_follow_camera_renders(tmp_path):
    options = VideoOptions(width=160, height=120, fps=10, follow="a")
    scn = scenario.load(constants.SCENES_DIR / "swap_2.xml")
    scene = compose.compile_scene(scn)
    with VideoRecorder(scene, tmp_path / "follow.mp4", options) as video:
        run(scn, duration=0.5, observers=[video])
    size, frames = read_video(tmp_path / "follow.mp4")
    assert size == (160, 120) and len(frames) == 5  # t = 0 ... 0.4: the last recorded state is at 0.48 s


def test_replay_renders_the_live_frames_exactly(tmp_path):
    options = VideoOptions(width=160, height=120, fps=10, sensing_circles=True, sensed_links=True, labels=True)
    sim = mjnav.load("pedestrians", duration=1.0)
    with VideoRecorder(sim.scene, tmp_path / "live.mp4", options) as video:
        result = sim.run(seed=1, observers=[video])
    recording = result.save(tmp_path)["recording"]
    assert main(["replay", str(recording), "--video", str(tmp_path / "replay.mp4"), "--width", "160",
                 "--height", "120", "--fps", "10", "--sensing-circles", "--sensed-links", "--labels"]) == 0
    _, live = read_video(tmp_path / "live.mp4")
    _, again = read_video(tmp_path / "replay.mp4")
    assert len(live) == len(again) == 10
    for a, b in zip(live, again, strict=True):
        np.testing.assert_array_equal(a, b)
    # the frames themselves, before encoding
    rendered = list(replay.frames(mjnav.load_recording(recording), options))
    assert len(rendered) == 10 and rendered[0].shape == (120, 160, 3)


def first_frame(name, options):
    scn = mjnav.load_scenario(name)
    with Playback(compose.compile_scene(scn), options) as playback:
        poses = np.array([[*r.start, r.yaw] for r in scn.robots])
        return scn, playback, playback.render(0.0, poses, np.empty((0, 2), int))


def test_goal_dots_in_the_robots_colour_and_movers_in_view():
    options = VideoOptions(width=320, height=240)
    scn, playback, frame = first_frame("pedestrians", options)
    view = overlay.Projection.of(playback._renderer.scene, options.width, options.height)
    colors = np.array(robot_colors(len(scn.robots))) * 255
    for (u, v), color in zip(view.pixels(np.array([r.goal.center for r in scn.robots])), colors, strict=True):
        np.testing.assert_allclose(frame[round(v), round(u)], color, atol=2)
    movers = view.pixels(np.array([m.path[0] for m in scn.movers]))
    assert np.all((movers >= 0) & (movers < [options.width, options.height]))


def test_every_robot_in_view_where_the_overlay_projects_it():
    options = VideoOptions(width=640, height=480)
    scn, playback, frame = first_frame("circle_15", options)
    view = overlay.Projection.of(playback._renderer.scene, options.width, options.height)
    centres = view.pixels(np.array([r.start for r in scn.robots]))
    assert np.all((centres >= 0) & (centres < [options.width, options.height])), centres
    reach = 0.5 * scn.robots[0].body.body_radius * view.metres_to_pixels()  # px: inside the chassis
    rows, columns = np.mgrid[: options.height, : options.width]
    floor = np.median(frame.reshape(-1, 3), axis=0)
    for (u, v), color in zip(centres, np.array(robot_colors(len(scn.robots))) * 255, strict=True):
        assert np.abs(color - floor).max() > 50  # the check below cannot pass on bare floor
        patch = frame[np.hypot(columns + 0.5 - u, rows + 0.5 - v) <= reach]
        assert len(patch) > 10 and np.mean(np.abs(patch - color).max(axis=1) <= 4) > 0.6, (u, v, color)


def test_robot_colours_stay_distinct_for_many_robots():
    for n in (10, 20, 100):
        colors = np.array(robot_colors(n))
        gaps = np.linalg.norm(colors[:, None] - colors[None], axis=2) + np.eye(n)
        assert gaps.min() > 0.01, n
    assert robot_colors(15)[:10] != robot_colors(15)[10:]


def test_scale_bar_lengths_are_round():
    assert [overlay.nice_length(x) for x in (0.7, 1.0, 3.9, 7, 12)] == [0.5, 1, 2, 5, 10]


def test_a_renderer_that_fails_to_start_closes_the_video_writer(monkeypatch, tmp_path):
    closed = []

    class Writer:
        def close(self):
            closed.append(True)

    def no_renderer(self):
        raise RuntimeError("no EGL")

    monkeypatch.setattr(render, "video_file", lambda path, options: contextlib.closing(Writer()))
    monkeypatch.setattr(Playback, "__enter__", no_renderer)
    scene = compose.compile_scene(scenario.load(constants.SCENES_DIR / "swap_2.xml"))
    with pytest.raises(RuntimeError, match="no EGL"), VideoRecorder(scene, tmp_path / "x.mp4"):
        pass
    assert closed == [True]
