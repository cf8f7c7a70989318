"""Issue 26, movers within declared bounds: a radius a person, a cart or a robot could have; a mover never starts
on a robot, and a path through a robot's start is warned of, each at the mover's line."""

import warnings

import pytest
from conftest import scenario_xml

from mjnav import scenario
from mjnav.cli import main
from mjnav.spec import ScenarioError, ScenarioWarning

TWO = '<robot name="a" pos="-1 0" goal="1 0"/><robot name="b" pos="1 0" goal="-1 0"/>'


def with_mover(mover: str) -> str:
    return scenario_xml(TWO).replace("</robots>", f"</robots>\n<movers>{mover}</movers>")


def mover_line(text: str) -> int:
    return next(k for k, row in enumerate(text.splitlines(), 1) if "<mover " in row)


@pytest.mark.parametrize("radius", ["5", "1e9", "2.01"])
def test_a_mover_radius_beyond_the_bound_is_an_error_at_its_line(radius):
    text = with_mover(f'<mover name="m" radius="{radius}" path="0 30"/>')
    with pytest.raises(ScenarioError) as info:
        scenario.loads(text)
    assert info.value.attribute == "radius" and info.value.line == mover_line(text)
    assert "MAX_MOVER_RADIUS" in info.value.message


def test_a_mover_radius_within_the_bound_is_accepted():
    text = scenario_xml(TWO, sensor='radius="3"')  # a 2 m mover is seen in time from 2.4 m
    text = text.replace("</robots>", '</robots>\n<movers><mover name="m" radius="2" path="0 30"/></movers>')
    assert scenario.loads(text).movers[0].radius == 2


def test_a_mover_that_starts_on_a_robot_is_an_error_at_its_line():
    text = with_mover('<mover name="m" path="-1 0.2; 5 5"/>')
    with pytest.raises(ScenarioError) as info:
        scenario.loads(text)
    assert info.value.attribute == "path" and info.value.line == mover_line(text)
    assert "mover 'm' starts on robot 'a'" in info.value.message


@pytest.mark.parametrize("path, loop", [("0 -3; 0 3; 1 3; 1 -3", "false"), ("1 -3; 2 -3; 2 3; 1 3", "true")])
def test_a_mover_path_through_a_robot_start_is_warned_of_at_its_line(path, loop, write_scene, capsys):
    text = with_mover(f'<mover name="m" path="{path}" loop="{loop}"/>')
    with pytest.warns(ScenarioWarning, match="passes within .* of the start of robot"):
        scenario.loads(text)
    scene = write_scene(text)
    assert main(["validate", str(scene)]) == 0
    assert f"mjnav: warning: {scene}:{mover_line(text)}: <mover name='m'> attribute 'path'" in capsys.readouterr().err


def test_a_mover_path_clear_of_the_starts_is_not_warned_of():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        scenario.loads(with_mover('<mover name="m" path="-3 3; 3 3" loop="true"/>'))
        scenario.loads(with_mover('<mover name="m" path="1 -3; 2 -3; 2 3; 1 3" loop="false"/>'))
