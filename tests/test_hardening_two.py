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


# -- 2. tracebacks instead of errors -------------------------------------------------------------

SWAP = "swap_2"


@pytest.mark.parametrize("seed, words", [("9" * 30, "must be an integer of at most 20 digits"),
                                         ("99999999999999999999", "must be in [0, 2**63 - 1]")])
def test_a_seed_option_beyond_64_bits_is_a_usage_error(tmp_path, capsys, seed, words):
    with pytest.raises(SystemExit) as info:
        main(["run", SWAP, "--no-video", "--quiet", "--out", str(tmp_path), "--seed", seed])
    assert info.value.code == 2 and f"argument --seed: {words}" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_a_scenario_seed_beyond_64_bits_is_an_error_before_the_run(tmp_path, capsys):
    code, errors = cli(capsys, "run", SWAP, "--no-video", "--quiet", "--out", tmp_path,
                       "--set", "seed=99999999999999999999")
    assert code == 2 and "attribute 'seed': must be in [0, 2**63 - 1]" in errors[0]
    assert list(tmp_path.iterdir()) == []


def test_the_largest_seed_runs_and_is_recorded(tmp_path, capsys):
    import mjnav

    code, errors = cli(capsys, "run", SWAP, "--no-video", "--quiet", "--duration", "0.1", "--out", tmp_path,
                       "--seed", str(2**63 - 1))
    assert code == 0 and not errors
    assert mjnav.load_recording(tmp_path / "swap_2.h5").run.seed == 2**63 - 1


def test_the_api_refuses_a_seed_a_recording_cannot_hold():
    import mjnav

    sim = mjnav.Simulation(mjnav.load_scenario(SWAP), world="unicycle", duration=0.1)
    with pytest.raises(ValueError, match="seed: must be in"):
        sim.reset(seed=2**64)


@pytest.mark.parametrize("text, words", [("0-99999999999999999999", "must be in [0, 2**63 - 1]"),
                                         ("0-1000000", "more than 100000 seeds"), ("5-3", "holds no seed"),
                                         ("x", "must be an integer")])
def test_sweep_seeds_are_bounded(text, words):
    from mjnav import stress

    with pytest.raises(ValueError, match=words.replace("[", r"\[").replace("*", r"\*")):
        stress.parse_seeds(text)
    assert stress.parse_seeds("0-2,7") == [0, 1, 2, 7]


@pytest.mark.parametrize("module", [".x", "..", "../../etc/passwd", "a/b", ""])
def test_a_plugin_that_is_not_a_module_name_is_a_clear_error(capsys, module):
    code, errors = cli(capsys, "--plugin", module, "list")
    assert code == 2 and "is not a module name" in errors[0]


@pytest.mark.parametrize("world", [
    '<geom name="w" type="box" size="1 1 1" pos="inf 0 0"/>',
    '<geom name="w" type="box" size="1 1 1" pos="1e300 5 0"/>',
    '<geom name="w" type="box" size="1e30 1 1" pos="0 5 0"/>',
    '<body pos="1e20 0 0"><geom name="w" type="box" size="1 1 1"/></body>',
    '<include file="far.xml"/>',
])
def test_a_world_geom_out_of_bounds_is_an_error_at_the_world(write_scene, capsys, world):
    write_scene('<mujoco><geom name="w" type="box" size="1 1 1" pos="inf 0 0"/></mujoco>', "far.xml")
    path = write_scene(scenario_xml(TWO, world=world))
    for argv in (["validate", path], ["run", path, "--no-video", "--quiet", "--duration", "0.1"]):
        code, errors = cli(capsys, *argv)
        assert code == 2 and errors[0].startswith(f"mjnav: error: {path}:6: <world>: geom 'w'")
        assert "must be finite and at most 1e+09 m" in errors[0]


def test_a_robot_model_that_is_a_symlink_loop_is_not_found(tmp_path, capsys):
    (tmp_path / "loop1.xml").symlink_to(tmp_path / "loop2.xml")
    (tmp_path / "loop2.xml").symlink_to(tmp_path / "loop1.xml")
    path = tmp_path / "s.xml"
    path.write_text(scenario_xml(TWO).replace(f'model="{compose.C.DEFAULT_ROBOT_MODEL}"', 'model="loop1.xml"'))
    code, errors = cli(capsys, "validate", path)
    assert code == 2 and "<robot_defaults> attribute 'model': robot model file not found" in errors[0]


ENTITY = '<!DOCTYPE mujoco [<!ENTITY x SYSTEM "file:///etc/passwd">]>'


@pytest.mark.parametrize("included", [
    f'{ENTITY}<mujoco><geom name="w" type="box" size="1 1 1" pos="0 5 0"/>&x;</mujoco>',
    '<!DOCTYPE mujoco [<!ENTITY x "y">]><mujoco><geom type="sphere" size="1" pos="0 5 0"/></mujoco>',
])
def test_a_dtd_or_entity_in_a_world_include_is_refused_at_the_include(write_scene, capsys, included):
    write_scene(included, "inc.xml")
    path = write_scene(scenario_xml(TWO, world='<include file="inc.xml"/>'))
    code, errors = cli(capsys, "validate", path)
    assert code == 2 and errors[0].startswith(f"mjnav: error: {path}:6: <include> attribute 'file'")
    assert "a DOCTYPE is not allowed" in errors[0]


def test_a_dtd_declaring_an_entity_used_in_the_world_is_refused(write_scene, capsys):
    path = write_scene(f'{ENTITY}\n' + scenario_xml(TWO, world="&x;"))
    code, errors = cli(capsys, "validate", path)
    assert code == 2 and errors == [f"mjnav: error: {path}:1: a DOCTYPE is not allowed: mjnav never reads DTDs or "
                                    "expands entities"]


@pytest.mark.parametrize("world, included, attribute", [
    ('<replicate count="+1000000"><geom type="sphere" size="0.1" pos="0 5 0"/></replicate>', None, "count"),
    ('<include file="inc.xml"/>', '<replicate count="+1000000"><geom size="0.1" pos="0 5 0"/></replicate>', "file"),
    ('<replicate count="200"><include file="inc.xml"/></replicate>',
     '<replicate count="100"><geom size="0.1" pos="0 5 0"/></replicate>', "file"),
])
def test_replicate_copies_are_counted_with_a_sign_and_through_includes(write_scene, world, included, attribute):
    if included is not None:
        write_scene(f"<mujoco>{included}</mujoco>", "inc.xml")
    with pytest.raises(ScenarioError, match="copies") as info:
        scenario.load(write_scene(scenario_xml(TWO, world=world)))
    assert info.value.line == 6 and info.value.attribute == attribute


def test_an_included_file_including_another_is_refused(write_scene):
    write_scene('<mujoco><include file="other.xml"/></mujoco>', "inc.xml")
    with pytest.raises(ScenarioError, match="must not include others"):
        scenario.load(write_scene(scenario_xml(TWO, world='<include file="inc.xml"/>')))


def test_a_route_grid_too_large_to_hold_is_refused_before_allocating():
    import numpy as np

    from mjnav import obstacles, routes

    with pytest.raises(ValueError, match=r"about 6.* GB of memory, more than 2000000 cells .*coarser route_resolution"):
        routes.build_grid(obstacles.empty(), np.array([-5.0, -3.0]), np.array([5.0, 3.0]), 0.2, 0.0025)


# -- 3. accepted but silently wrong --------------------------------------------------------------


@pytest.mark.parametrize("world, shown", [("hello", "'hello'"), ("<![CDATA[x]]>", "'x'"),
                                          ('<geom size="1" pos="0 5 0"/>tail', "'tail'"),
                                          ('<body pos="0 5 0">inner<geom size="1"/></body>', "'inner'")])
def test_text_or_cdata_in_the_world_is_refused(world, shown):
    with pytest.raises(ScenarioError, match="text is not allowed in <world>") as info:
        scenario.loads(scenario_xml(TWO, world=world))
    assert info.value.line == 6 and shown in info.value.message


def test_a_deprecated_sensing_radius_beside_a_sensor_radius_is_refused_not_guessed():
    with pytest.warns(FutureWarning), pytest.raises(ScenarioError, match="set twice") as info:
        scenario.loads(scenario_xml(TWO, controller='sensing_radius="0.6"', sensor='radius="2"'))
    assert info.value.line == 4 and info.value.attribute == "sensing_radius" and "line 5" in info.value.message
    with pytest.warns(FutureWarning), pytest.raises(ScenarioError, match="set twice"):
        scenario.loads(scenario_xml('<robot name="a" pos="-1 0" goal="1 0" sensing_radius="0.6">'
                                    '<sensor radius="2"/></robot>'))
    with pytest.warns(FutureWarning):  # alone, the old place still holds
        assert scenario.loads(scenario_xml(TWO, controller='sensing_radius="0.6"')).robots[0].sensor.radius == 0.6


# -- 4. recordings are checked before anything is named after them or drawn from them ------------


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    import mjnav

    out = tmp_path_factory.mktemp("rec")
    mjnav.Simulation(mjnav.load_scenario(SWAP), world="unicycle", duration=0.2).run().recording.save(out / "r.h5")
    return out / "r.h5"


def _tampered(recorded, tmp_path, change):
    import shutil

    import h5py

    path = tmp_path / "t.h5"
    shutil.copy(recorded, path)
    with h5py.File(path, "r+") as h5:
        change(h5)
    return path


@pytest.mark.parametrize("change, words", [
    (lambda h5: h5.attrs.__setitem__("scenario", "../../x"), "recorded scenario name must be a plain name"),
    (lambda h5: h5.attrs.__setitem__("format_version", 0), "recording format 0 does not exist"),
    (lambda h5: h5.attrs.__setitem__("format_version", -1), "recording format -1 does not exist"),
    (lambda h5: h5.attrs.__setitem__("control_period", 0.0), "control_period must be a number > 0"),
    (lambda h5: h5["arrays/pose"].__setitem__((0, 0, 0), float("nan")), "poses are not all finite"),
])
def test_plot_and_replay_refuse_a_tampered_recording_and_write_nothing(recorded, tmp_path, capsys, monkeypatch,
                                                                        change, words):
    path = _tampered(recorded, tmp_path, change)
    (tmp_path / "out").mkdir()
    monkeypatch.chdir(tmp_path / "out")
    for argv in (["plot", path, "-o", tmp_path / "out"], ["replay", path]):
        code, errors = cli(capsys, *argv)
        assert code == 2 and words in errors[0]
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["out", "t.h5"]


def test_a_truncated_recording_is_a_clear_error(recorded, tmp_path, capsys):
    path = tmp_path / "cut.h5"
    data = recorded.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    for argv in (["plot", path, "-o", tmp_path], ["replay", path, "--video", tmp_path / "v.mp4"]):
        code, errors = cli(capsys, *argv)
        assert code == 2 and str(path) in errors[0]
        assert "damaged or truncated" in errors[0] or "not an mjnav" in errors[0]
