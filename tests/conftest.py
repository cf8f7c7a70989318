import os
import textwrap
from pathlib import Path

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


@pytest.fixture
def write_scene(tmp_path: Path):
    def write(text: str, name: str = "scene.xml") -> Path:
        path = tmp_path / name
        path.write_text(text)
        return path

    return write
