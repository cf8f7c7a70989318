import os
import textwrap
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from mjnav import constants

MODEL = constants.DEFAULT_ROBOT_MODEL


def scenario_xml(robots: str, controller: str = "", world: str = "", head: str = 'duration="10"',
                 defaults: str = "", physics: str = "", sensor: str = "") -> str:
    """A small scenario document around the given <robots> content."""
    return textwrap.dedent(f"""\
        <scenario {head}>
          <physics {physics}/>
          <robot_defaults model="{MODEL}" {defaults}/>
          <controller type="ma-clf-qp" {controller}/>
          <sensor {sensor}/>
          <world>{world}</world>
          <robots>
            {robots}
          </robots>
        </scenario>
        """)


def run(scn, duration=None, world="mujoco", observers=()):
    """Run a scenario to the end with the public API; returns the `Result`."""
    from mjnav.simulation import Simulation

    return Simulation(scn, world=world, duration=duration).run(observers=observers)


def read_video(path: Path) -> tuple[tuple[int, int], list[np.ndarray]]:
    """(width, height) and the RGB frames of a video file. imageio-ffmpeg decodes it: mediapy.read_video
    passes ffmpeg `-vsync`, which current ffmpeg rejects."""
    reader = imageio_ffmpeg.read_frames(str(path))
    width, height = next(reader)["size"]
    return (width, height), [np.frombuffer(f, np.uint8).reshape(height, width, 3) for f in reader]


@pytest.fixture
def write_scene(tmp_path: Path):
    def write(text: str, name: str = "scene.xml") -> Path:
        path = tmp_path / name
        path.write_text(text)
        return path

    return write
