"""The fleet is composed as text (`mjnav.fleet`) and compiles to the model attaching each robot gives."""

from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import MODEL, scenario_xml

from mjnav import compose, fleet
from mjnav.controllers import controller_class
from mjnav.robot_model import build_robot
from mjnav.scenario import load, loads
from mjnav.spec import ScenarioError

SCENES = Path(__file__).resolve().parents[1] / "scenes"
NAMED = {"body": ("nbody", mujoco.mjtObj.mjOBJ_BODY), "geom": ("ngeom", mujoco.mjtObj.mjOBJ_GEOM),
         "joint": ("njnt", mujoco.mjtObj.mjOBJ_JOINT), "actuator": ("nu", mujoco.mjtObj.mjOBJ_ACTUATOR),
         "site": ("nsite", mujoco.mjtObj.mjOBJ_SITE), "material": ("nmat", mujoco.mjtObj.mjOBJ_MATERIAL)}


def attached(scenario):
    """The model MuJoCo builds by attaching each robot's own spec at its start pose (the way before `fleet`)."""
    spec = compose.world_spec(scenario)
    colors = compose.robot_colors(len(scenario.robots))
    for k, robot in enumerate(scenario.robots):
        ramped = controller_class(robot.controller.type).profile(robot.controller.settings()) == "ramp"
        child = build_robot(robot.body, colors[k], robot.controller.params.get("lookahead"), ramped)
        frame = spec.worldbody.add_frame(pos=[*robot.start, 0.0], quat=list(compose._yaw_quat(robot.yaw)))
        for name in fleet.option_fields():  # the scene's options on the robot too: no conflict to warn of
            setattr(child.option, name, getattr(spec.option, name))
        spec.attach(child, frame=frame, prefix=f"{robot.name}/")
    for mover in scenario.movers:
        compose._add_mover(spec, mover)
    return spec.compile()


def differences(a, b, skip=()):
    """Names of the model arrays (and name lists) that differ between `a` and `b`, but those starting with `skip`."""
    out = []
    for name in dir(a):
        value = getattr(a, name, None)
        if name.startswith(("_", *skip)) or not isinstance(value, np.ndarray):
            continue
        other = getattr(b, name)
        if value.shape != other.shape or not np.array_equal(value, other, equal_nan=value.dtype.kind == "f"):
            out.append(name)
    for kind, (count, obj) in NAMED.items():
        if kind.startswith(tuple(skip)):
            continue
        if [mujoco.mj_id2name(a, obj, i) for i in range(getattr(a, count))] != \
                [mujoco.mj_id2name(b, obj, i) for i in range(getattr(b, count))]:
            out.append(f"{kind} names")
    return out


@pytest.mark.parametrize("name", ["circle_15", "pillars", "pedestrians", "warehouse"])
def test_a_shipped_scene_compiles_to_exactly_the_attached_model(name):
    scenario = load(SCENES / f"{name}.xml")
    assert differences(compose.compile_scene(scenario).model, attached(scenario)) == []


def test_robots_of_several_kinds_and_controllers_keep_their_own_sizes_and_order():
    robots = ('<robot name="big" pos="0 0" goal="3 0" wheel_radius="0.05" track_width="0.3" body_radius="0.2" '
              'safety_radius="0.5"/>'
              '<robot name="small" pos="0 1" goal="3 1" type="go-to-goal"/>'
              '<robot name="look" pos="0 2" goal="3 2" lookahead="0.12"/>'
              '<robot name="big2" pos="0 -1" yaw="2.5" goal="3 -1" wheel_radius="0.05" track_width="0.3" '
              'body_radius="0.2" safety_radius="0.5"/>')
    movers = '<movers><mover radius="0.2" speed="0.3" path="0 3; 1 3"/></movers>'
    scenario = loads(scenario_xml(robots).replace("<robots>", movers + "<robots>"))
    built = compose.compile_scene(scenario)
    assert differences(built.model, attached(scenario)) == []
    assert built.robots.names == ("big", "small", "look", "big2")


def test_a_robot_model_with_assets_classes_and_degrees_is_carried_whole(tmp_path):
    model = Path(MODEL).read_text()
    model = model.replace('angle="radian"', 'angle="degree"')
    model = model.replace("<default>", '<asset><texture name="dots" type="2d" builtin="checker" width="8" height="8"/>'
                          '<material name="paint" texture="dots"/></asset><default>')
    model = model.replace('<geom name="chassis"', '<geom name="chassis" material="paint" euler="0 0 90"')
    path = tmp_path / "painted.xml"
    path.write_text(model)
    robots = ''.join(f'<robot name="r{k}" pos="{k} 0" goal="{k} 3"/>' for k in range(3))
    scenario = loads(scenario_xml(robots).replace(f'model="{MODEL}"', f'model="{path}"'))
    built = compose.compile_scene(scenario).model
    reference = attached(scenario)
    # the robots of one kind share one copy of its material and texture (attaching copies them per robot)
    assert differences(built, reference, skip=("mat_", "tex_", "material", "geom_matid", "names", "name_")) == []
    assert reference.nmat - built.nmat == 2  # the floor's material and the robots' one, against one per robot
    chassis = [mujoco.mj_name2id(built, mujoco.mjtObj.mjOBJ_GEOM, f"r{k}/chassis") for k in range(3)]
    paint = mujoco.mj_name2id(built, mujoco.mjtObj.mjOBJ_MATERIAL, "mjnav.kind0/paint")
    assert paint >= 0 and set(built.geom_matid[chassis]) == {paint}
    assert np.allclose(built.geom_quat[chassis], reference.geom_quat[chassis])


PYRAMID = "v -0.02 -0.02 0\nv 0.02 -0.02 0\nv 0.02 0.02 0\nv -0.02 0.02 0\nv 0 0 0.03\n" + \
    "f 1 2 3\nf 1 3 4\nf 1 2 5\nf 2 3 5\nf 3 4 5\nf 4 1 5\n"


def test_a_robot_models_mesh_files_are_found_from_its_own_folder_wherever_the_run_starts(tmp_path, monkeypatch):
    (tmp_path / "robot" / "meshes").mkdir(parents=True)
    (tmp_path / "robot" / "meshes" / "hat.obj").write_text(PYRAMID)
    model = Path(MODEL).read_text().replace('autolimits="true"/>', 'autolimits="true" meshdir="meshes"/>'
                                            '<asset><mesh name="hat" file="hat.obj"/></asset>')
    model = model.replace('<geom name="chassis"', '<geom name="hat" type="mesh" mesh="hat" class="visual" '
                          'pos="0 0 0.05"/><geom name="chassis"')
    (tmp_path / "robot" / "hatted.xml").write_text(model)
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")  # a hat.obj here must not be the one found
    (tmp_path / "elsewhere" / "hat.obj").write_text(PYRAMID.replace("0.03", "0.3"))
    robots = '<robot name="a" pos="0 0" goal="1 0"/><robot name="b" pos="0 1" goal="1 1"/>'
    scenario = loads(scenario_xml(robots).replace(f'model="{MODEL}"', f'model="{tmp_path / "robot" / "hatted.xml"}"'))
    built = compose.compile_scene(scenario).model
    assert built.nmesh == 1  # one mesh for the kind
    reference = attached(scenario)  # a mesh per robot, each with its own bounding-volume tree
    assert differences(built, reference, skip=("mesh_", "bvh_", "geom_dataid", "geom_quat", "names", "name_")) == []
    assert np.allclose(built.geom_quat, reference.geom_quat)
    assert np.ptp(built.mesh_vert, axis=0).max() < 0.1  # the robot's 3 cm pyramid, not the 30 cm one beside the run


def test_a_robot_model_with_a_keyframe_is_refused_naming_what_it_holds(tmp_path):
    model = Path(MODEL).read_text().replace("</mujoco>", '<keyframe><key name="k" time="0"/></keyframe></mujoco>')
    path = tmp_path / "keyed.xml"
    path.write_text(model)
    scenario = loads(scenario_xml('<robot name="a" pos="0 0" goal="1 0"/>').replace(f'model="{MODEL}"',
                                                                                   f'model="{path}"'))
    with pytest.raises(ScenarioError, match="keyframe"):
        compose.compile_scene(scenario)


def test_mujocos_text_of_a_spec_reads_back_to_the_same_numbers():
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(pos=[0.1 + 0.2, 1 / 3, 2 / 7])
    body.add_geom(size=[1 / 9, 0, 0])
    again = mujoco.MjSpec.from_string(fleet.to_xml(spec)).compile()
    assert differences(again, spec.compile()) == []


def test_a_pile_up_of_robots_stays_well_inside_the_arena_the_rule_reserves():
    """go-to-goal robots on a circle all drive through its centre and push: the contacts and their rows at their
    most, against the per-robot part of `compose.arena_bytes` (the rest is the broad phase's pair buffers)."""
    from mjnav.simulation import Simulation

    robots = '<circle count="30" radius="1.5"/>'
    text = scenario_xml(robots, controller='rate="20" safety_radius="0.2"', head='duration="4"')
    scenario = loads(text.replace('type="ma-clf-qp"', 'type="go-to-goal"'))
    sim = Simulation(scenario, world="mujoco")
    sim.reset()
    model, data = sim.world.model, sim.world.data
    contacts = 0
    while not sim.done:
        sim.step()
        contacts = max(contacts, data.ncon)
    beyond_pairs = (data.maxuse_arena - 4 * model.nbody**2) / len(scenario.robots)
    assert contacts > 3 * 30  # robots touched each other, not only the floor
    assert sim.world.warnings() == {} and beyond_pairs < compose.C.ARENA_BYTES_PER_ROBOT / 3
