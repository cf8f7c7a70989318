"""Authoring help: the shipped XML Schema, "did you mean" for misspelt names, placements inside obstacles."""

import pytest
from lxml import etree

import mjnav
from mjnav import resources, xsd
from mjnav.cli import main
from mjnav.scenario.parser import load
from mjnav.spec import ScenarioError
from tests.conftest import scenario_xml

PAIR = '<robot name="a" pos="-1 0" goal="1 0"/><robot name="b" pos="1 0" goal="-1 0"/>'


def test_the_shipped_schema_is_the_generated_one_and_mjnav_schema_prints_it(capsys):
    assert xsd.SHIPPED.read_text() == xsd.generate()
    assert main(["schema"]) == 0
    assert capsys.readouterr().out == xsd.generate()


@pytest.mark.parametrize("name", resources.scene_names())
def test_every_shipped_scene_validates_against_the_schema(name):
    schema = xsd.validator()
    assert schema.validate(etree.parse(str(resources.resolve_scene(name)))), schema.error_log.last_error


def test_a_scene_naming_its_schema_parses_and_validates(write_scene):
    text = scenario_xml(PAIR, head='duration="5" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" '
                                   f'xsi:noNamespaceSchemaLocation="{xsd.SHIPPED.as_uri()}"')
    assert len(load(write_scene(text)).robots) == 2
    assert xsd.validator().validate(etree.fromstring(text.encode()))


def test_the_schema_rejects_a_misspelt_attribute_and_a_missing_goal():
    schema = xsd.validator()
    misspelt = etree.fromstring(scenario_xml(PAIR, controller='safety_radus="0.3"').encode())
    assert not schema.validate(misspelt) and "safety_radus" in str(schema.error_log.last_error)
    no_goal = etree.fromstring(scenario_xml('<robot name="a" pos="0 0"/>').encode())
    assert not schema.validate(no_goal) and "goal" in str(schema.error_log.last_error)


@pytest.mark.parametrize("robots, settings, suggestion", [
    (PAIR, {"controller": 'safety_radus="0.3"'}, "safety_radius"),
    ('<robot name="a" pos="-1 0" goal="1 0" max_wheel_sped="9"/>', {}, "max_wheel_speed"),
    ('<circel count="3" radius="2"/>', {}, "circle"),
    (PAIR, {"sensor": 'type="rang"'}, "range"),
])
def test_unknown_names_suggest_the_closest(write_scene, robots, settings, suggestion):
    with pytest.raises(ScenarioError, match=f"did you mean '{suggestion}'"):
        load(write_scene(scenario_xml(robots, **settings)))


def test_unknown_override_suggests_the_closest():
    with pytest.raises(ScenarioError, match="did you mean 'alpha'"):
        mjnav.load_scenario("swap_2", overrides={"alpah": 0.3})
    with pytest.raises(ScenarioError, match=r"did you mean 'sensor\.radius'"):
        mjnav.load_scenario("swap_2", overrides={"sensor.radios": 2})


@pytest.mark.parametrize("robot, attribute, what", [
    ('<robot name="a" pos="0.05 1" goal="2 -1"/>', "pos", "starts"),
    ('<robot name="a" pos="-2 -1" goal="0.25 1"/>', "goal", "has its goal"),
])
def test_a_start_or_goal_inside_an_obstacle_is_an_error_with_file_and_line(write_scene, capsys, robot, attribute,
                                                                          what):
    world = '<geom name="crate" type="box" size="0.2 0.2 0.2" pos="0 1 0.2"/>'
    path = write_scene(scenario_xml(f'<robot name="b" pos="-2 -2" goal="2 -2"/>\n    {robot}', world=world))
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}:9:" in err and f"attribute '{attribute}'" in err
    assert f"robot 'a' {what} inside obstacle geom 'crate'" in err
    with pytest.raises(ScenarioError, match="inside obstacle"):
        mjnav.load(path, world="unicycle").reset()


@pytest.mark.parametrize("loop, valid", [("yes", True), ("False", True), (" true ", True), ("maybe", False)])
def test_the_schema_and_the_parser_agree_on_bools(write_scene, loop, valid):
    mover = f'<movers><mover radius="0.2" speed="0.3" path="0 3; 1 3" loop="{loop}"/></movers>'
    text = scenario_xml(PAIR).replace("</robots>", f"</robots>\n  {mover}")
    assert xsd.validator().validate(etree.fromstring(text.encode())) == valid
    if valid:
        load(write_scene(text))
    else:
        with pytest.raises(ScenarioError, match="must be true or false"):
            load(write_scene(text))


def test_validate_reports_every_mistake_of_a_file_across_elements(write_scene, capsys):
    """A misspelt attribute, a bad value and a misspelt element, each in its own element: all three,
    each with its line (the robots are parsed for their own errors although the settings failed)."""
    path = write_scene('<scenario name="t" duration="10">\n'
                       '  <controller safty_radius="0.3" rate="fast"/>\n'
                       '  <sensor radius="abc"/>\n'
                       '  <robots>\n'
                       '    <robot name="a" pos="0 0" goal="1 0"/>\n'
                       '    <robt name="b" pos="1 1" goal="2 2"/>\n'
                       '  </robots>\n'
                       '</scenario>\n')
    assert main(["validate", str(path)]) == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if line.startswith("mjnav: error:")]
    assert [e.split(": ")[2].split(":")[1] for e in errors] == ["2", "2", "3", "6"], errors
    assert "'safty_radius': unknown attribute (did you mean 'safety_radius'?)" in errors[0]
    assert "'rate'" in errors[1] and "'radius'" in errors[2] and "got 'abc'" in errors[2]
    assert "<robt name='b'>: unknown element (did you mean 'robot'?)" in errors[3]
