"""Scenario parsing: what valid files become, and the clear error every kind of bad input gets."""

import math
import subprocess
import sys

import pytest

from mjnav import scenario
from mjnav.cli import main
from tests.conftest import MODEL, scenario_xml

ROBOT = '<robot name="a" pos="0 0" goal="2 0"/>'


def test_defaults_and_overrides():
    scn = scenario.loads(scenario_xml(
        ROBOT + '<robot name="b" pos="0 1" yaw="0.5" goal="2 1" wheel_radius="0.05" alpha="2" safety_radius="0.4"/>'
    ))
    a, b = scn.robots
    assert a.body.wheel_radius == 0.033 and b.body.wheel_radius == 0.05
    assert a.controller.params["alpha"] == 1.0 and b.controller.params["alpha"] == 2.0
    assert b.controller.safety_radius == 0.4 and a.controller.safety_radius == 0.3
    assert a.yaw == pytest.approx(0.0) and b.yaw == 0.5  # default yaw faces the goal
    assert scn.control_rate == 50 and scn.substeps == 10 and scn.timestep == pytest.approx(0.002)


@pytest.mark.parametrize(("rate", "substeps"), [(50, 10), (20, 25), (30, 17), (33, 16), (400, 2), (1000, 1)])
def test_the_default_timestep_cuts_the_control_period_into_whole_steps_of_at_most_2_ms(rate, substeps):
    scn = scenario.loads(scenario_xml(ROBOT, controller=f'rate="{rate}"'))
    assert scn.substeps == substeps and scn.timestep * substeps == pytest.approx(1 / rate)
    assert scn.timestep <= 0.002 + 1e-12


def test_circle_generator_sends_each_robot_to_its_antipode():
    scn = scenario.loads(scenario_xml('<circle count="6" radius="2" center="1 1"/>'))
    assert len(scn.robots) == 6
    for r in scn.robots:
        assert math.dist(r.start, (1, 1)) == pytest.approx(2)
        assert r.goal.center == pytest.approx((2 - r.start[0], 2 - r.start[1]))
        assert math.cos(r.yaw) * (1 - r.start[0]) + math.sin(r.yaw) * (1 - r.start[1]) == pytest.approx(2)


def test_line_generator():
    scn = scenario.loads(scenario_xml('<line count="3" from="0 0" to="0 2" shift="5 0" prefix="g"/>'))
    assert [r.name for r in scn.robots] == ["g0", "g1", "g2"]
    assert [r.start for r in scn.robots] == [(0, 0), (0, 1), (0, 2)]
    assert all(r.goal.center[0] == 5 for r in scn.robots)


def error_of(text: str) -> scenario.ScenarioError:
    with pytest.raises(scenario.ScenarioError) as info:
        scenario.loads(text, name="bad.xml")
    return info.value


@pytest.mark.parametrize(
    "text,element,attribute,words",
    [
        (scenario_xml(ROBOT, controller='sensing_radus="2"'), "controller", "sensing_radus", "unknown attribute"),
        (scenario_xml('<robot name="a" pos="0 0" goal="2 0" wheel_radus="0.1"/>'), "robot name='a'", "wheel_radus",
         "unknown attribute"),
        (scenario_xml(ROBOT).replace("<world>", "<wrld>").replace("</world>", "</wrld>"), "wrld", None,
         "unknown element"),
        (scenario_xml('<robt pos="0 0" goal="1 1"/>'), "robt", None, "unknown element"),
        (scenario_xml('<robot name="a" pos="0 zero" goal="2 0"/>'), "robot name='a'", "pos", "2 numbers"),
        (scenario_xml('<robot name="a" pos="0 0 0" goal="2 0"/>'), "robot name='a'", "pos", "got 3"),
        (scenario_xml('<robot name="a" pos="0 0"/>'), "robot name='a'", "goal", "required"),
        (scenario_xml(ROBOT, controller='max_neighbors="1.5"'), "controller", "max_neighbors", "integer"),
        (scenario_xml(ROBOT, controller='route="middle"'), "controller", "route", "one of"),
        (scenario_xml(ROBOT).replace('type="ma-clf-qp"', 'type="orka"'), "controller", "type", "unknown controller"),
        (scenario_xml(ROBOT, defaults='wheel_radius="0"'), "robot_defaults", "wheel_radius", "> 0"),
        (scenario_xml(ROBOT, defaults='wheel_radius="-0.03"'), "robot_defaults", "wheel_radius", "> 0"),
        (scenario_xml(ROBOT, controller='safety_radius="0.15"'), "robot", "safety_radius", "two body radii"),
        (scenario_xml(ROBOT, sensor='radius="0.2"'), "robot name='a'", "radius", "exceed"),
        (scenario_xml(ROBOT + '<robot name="b" pos="0.1 0.05" goal="2 2"/>'), "robot", "pos", "overlapping"),
        (scenario_xml(ROBOT + '<robot name="b" pos="0 2" goal="2.1 0"/>'), "robot", "goal", "cannot be reached"),
        (scenario_xml(ROBOT + '<robot name="a" pos="0 2" goal="2 2"/>'), "robot", "name", "duplicate"),
        (scenario_xml(ROBOT, controller='rate="33"', physics='timestep="0.002"'), "controller", "rate",
         "whole number"),
        (scenario_xml('<robot name="a" pos="0 0" goal="2 0" rate="10"/>'), "robot name='a'", "rate", "per robot"),
        (scenario_xml(ROBOT, defaults='track_width="0.5"'), "robot_defaults", "track_width", "fit inside"),
        (scenario_xml(ROBOT, head='duration="-1"'), "scenario", "duration", "> 0"),
    ],
)
def test_bad_values_name_element_and_attribute(text, element, attribute, words):
    err = error_of(text)
    assert err.element == element
    assert err.attribute == attribute
    assert words in err.message
    assert err.line is not None
    assert str(err).startswith(f"bad.xml:{err.line}: <{element}>")


def test_missing_model_file_is_named():
    err = error_of(scenario_xml(ROBOT, defaults='model="nowhere/robot.xml"').replace(f'model="{MODEL}"', ""))
    assert err.attribute == "model" and "nowhere/robot.xml" in err.message


def test_malformed_xml_gives_file_and_line(write_scene):
    path = write_scene('<scenario>\n  <robots>\n    <robot pos="0 0" goal="1 1">\n</scenario>\n')
    with pytest.raises(scenario.ScenarioError) as info:
        scenario.load(path)
    assert info.value.path == str(path) and info.value.line == 4
    assert "malformed XML" in str(info.value)


def test_bad_world_mjcf_names_the_line(write_scene):
    from mjnav import compose

    text = scenario_xml(ROBOT, world='\n    <geom type="box" size="1 1 1" pos="5 5 0"/>'
                                     '\n    <geom type="boxx" size="1"/>\n')
    path = write_scene(text)
    scn = scenario.load(path)
    with pytest.raises(scenario.ScenarioError) as info:
        compose.compile_scene(scn)
    assert info.value.element == "world"
    assert text.splitlines()[info.value.line - 1].strip().startswith('<geom type="boxx"')


def test_cli_reports_bad_input_with_exit_status_2_and_no_traceback(write_scene):
    path = write_scene(scenario_xml(ROBOT, controller='alpha="fast"'))
    proc = subprocess.run([sys.executable, "-m", "mjnav.cli", "validate", str(path)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert f"{path}:" in proc.stderr and "<controller> attribute 'alpha'" in proc.stderr


def test_cli_missing_scene_file(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.xml"), "--no-video"]) == 2
    assert "no such scenario file" in capsys.readouterr().err


def test_default_config_is_plain_data_matching_what_an_empty_scenario_gets():
    from mjnav.catalog import default_config

    cfg = default_config()
    assert set(cfg) == {"scenario", "physics", "robot", "controller", "sensor", "video"}
    spec = scenario.loads(scenario_xml(ROBOT)).robots[0]
    for key, value in cfg["controller"].items():
        if key != "rate":  # the clock is the scenario's
            assert spec.controller.settings()[key] == value, key
    assert cfg["sensor"]["radius"] == spec.sensor.radius and cfg["sensor"]["type"] == spec.sensor.type
    assert cfg["robot"]["goal_axes"] == spec.goal.axes
    assert cfg["robot"]["wheel_radius"] == spec.body.wheel_radius
    assert all(isinstance(v, (int, float, str, bool, tuple, type(None))) for v in cfg["controller"].values())
