"""A rendered video decodes with the expected size and frame count."""

import imageio_ffmpeg
import numpy as np

from mjnav import compose, constants, scenario
from mjnav.render import VideoOptions, VideoRecorder
from mjnav.simulation import Simulation
from tests.conftest import run


def decode(path):
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    width, height = meta["size"]
    frames = [np.frombuffer(f, np.uint8).reshape(height, width, 3) for f in reader]
    return (width, height), frames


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
    size, frames = decode(path)
    assert size == (320, 240)
    assert len(frames) == video.frames == 31  # t = 0, 0.05, ..., 1.5
    first, last = frames[0].astype(int), frames[-1].astype(int)
    assert np.abs(first - last).mean() > 0.1  # the robots moved
    assert first.std() > 5  # not a blank image


def test_follow_camera_renders(tmp_path):
    options = VideoOptions(width=160, height=120, fps=10, follow="a")
    scn = scenario.load(constants.SCENES_DIR / "swap_2.xml")
    scene = compose.compile_scene(scn)
    with VideoRecorder(scene, tmp_path / "follow.mp4", options) as video:
        run(scn, duration=0.5, observers=[video])
    size, frames = decode(tmp_path / "follow.mp4")
    assert size == (160, 120) and len(frames) == 6
