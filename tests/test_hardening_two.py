"""Issue 26, hardening round two: each class of bad input closed at its root, with a clear error."""

from xml.sax.saxutils import quoteattr

import mujoco
import pytest
from conftest import scenario_xml
from lxml import etree

from mjnav import compose, scenario, xsd
from mjnav.cli import main
from mjnav.spec import ScenarioError

TWO = '<robot name="a" pos="-1 0" goal="1 0"/><robot name="b" pos="1 0" goal="-1 0"/>'
INJECTED = 'x" type="sphere" size="0.1"/><body name="evil"><freejoint/><geom size="0.1"/></body><geom name="'


def cli(capsys, *argv):
    """Exit status and the `mjnav: error:` lines of `mjnav argv` (never a traceback)."""
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, [line for line in err.splitlines() if line.startswith("mjnav: error:")]


# -- 1. names reaching MJCF are plain names; generated geoms are built through MjSpec -------------


@pytest.mark.parametrize("element, attribute", [
    ("pillars", "prefix"), ("circle", "prefix"), ("robot", "name"), ("mover", "name"),
])
def test_a_name_holding_mjcf_is_refused_with_file_and_line(write_scene, capsys, element, attribute):
    made = {
        "pillars": f'<pillars count="2" pillars="2" prefix={quoteattr(INJECTED)}/>',
        "circle": f'<circle count="2" radius="2" prefix={quoteattr(INJECTED)}/>',
        "robot": f'<robot name={quoteattr(INJECTED)} pos="-1 0" goal="1 0"/>',
        "mover": TWO,
    }[element]
    text = scenario_xml(made)
    if element == "mover":
        text = text.replace("</robots>", f'</robots><movers><mover name={quoteattr(INJECTED)} path="0 3"/></movers>')
    path = write_scene(text)
    line = next(k for k, row in enumerate(text.splitlines(), 1) if "evil" in row)
    code, errors = cli(capsys, "validate", path)
    assert code == 2 and errors[0].startswith(f"mjnav: error: {path}:{line}: <{element}")
    assert f"attribute '{attribute}'" in errors[0] and "plain name" in errors[0]
    schema = xsd.validator()
    assert not schema.validate(etree.parse(str(path))) and attribute in str(schema.error_log.last_error)


@pytest.mark.parametrize("name, ok", [("a", True), ("r.0_x-1", True), ("a..b", False), ("a/b", False),
                                      ("-a", False), ("a b", False), ('a"', False), ("é", False),
                                      ("a" * 100, True), ("a" * 101, False)])
def test_the_parser_and_the_schema_agree_on_robot_names(name, ok):
    text = scenario_xml(f'<robot name={quoteattr(name)} pos="-1 0" goal="1 0"/>')
    assert xsd.validator().validate(etree.fromstring(text.encode())) == ok
    if ok:
        assert scenario.loads(text).names == (name,)
    else:
        with pytest.raises(ScenarioError, match="plain name"):
            scenario.loads(text)


def test_an_empty_prefix_is_still_allowed():
    assert scenario.loads(scenario_xml('<circle count="2" radius="2" prefix=""/>')).names == ("0", "1")


def test_pillars_are_built_as_geoms_not_pasted_as_text():
    scn = scenario.loads(scenario_xml('<pillars count="2" pillars="3" prefix="p" pillar_radius="0.2"/>'))
    assert scn.world_xml == "" and [g.name for g in scn.world_geoms] == ["ppillar_0", "ppillar_1", "ppillar_2"]
    model = compose.compile_world(scn)
    pillar = model.geom("ppillar_1")
    assert model.nbody == 1 and model.njnt == 0 and model.ngeom == 4  # three pillars and the floor
    assert pillar.type[0] == mujoco.mjtGeom.mjGEOM_CYLINDER and pillar.size[0] == 0.2
    assert tuple(pillar.pos[:2]) == scn.world_geoms[1].pos[:2]


def test_a_generated_geom_name_taken_in_the_world_names_the_generator(write_scene):
    path = write_scene(scenario_xml('<pillars count="2" pillars="3" prefix="p"/>',
                                    world='<geom name="ppillar_1" size="0.1" pos="30 0 0"/>'))
    with pytest.raises(ScenarioError) as info:
        compose.compile_world(scenario.load(path))
    assert info.value.line == 8 and info.value.element == "pillars" and info.value.attribute == "prefix"
    assert "'ppillar_1' is already used" in info.value.message


def test_world_mjcf_that_is_not_whole_elements_cannot_leave_the_worldbody():
    import dataclasses

    scn = scenario.loads(scenario_xml(TWO))
    bad = dataclasses.replace(scn, world_xml='</worldbody><worldbody><body><freejoint/><geom size="1"/></body>')
    with pytest.raises(ScenarioError, match="invalid MJCF"):
        compose.compile_world(bad)
