"""Every MJCF model file is loaded and stepped, and must not raise MuJoCo warnings."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjnav import compose, constants, scenario
from tests.conftest import scenario_xml

MODEL_FILES = sorted(constants.MODELS_DIR.rglob("*.xml"))


@pytest.mark.parametrize("path", MODEL_FILES, ids=lambda p: str(p.relative_to(constants.MODELS_DIR)))
def test_model_file_loads_and_steps_without_warnings(path: Path):
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    data.ctrl[:] = 0.5 * model.actuator_ctrlrange[:, 1]
    mujoco.mj_step(model, data, nstep=1000)
    assert all(w.number == 0 for w in data.warning), [
        mujoco.mjtWarning(k).name for k, w in enumerate(data.warning) if w.number
    ]
    assert np.all(np.isfinite(data.qpos))


def test_model_files_exist():
    names = {p.name for p in MODEL_FILES}
    assert {"diffdrive.xml", "scene.xml"} <= names


def _compiled(robots: str, controller: str = ""):
    scn = scenario.loads(scenario_xml(robots, controller=controller))
    return compose.compile_scene(scn)


def test_scenario_parameters_appear_exactly_in_the_compiled_model():
    scene = _compiled(
        '<robot name="a" pos="0 0" goal="1 0" wheel_radius="0.05" track_width="0.3" body_radius="0.2" '
        'mass="2.5" max_wheel_speed="12"/>'
        '<robot name="b" pos="2 2" goal="3 3"/>',
        controller='safety_radius="0.5"',
    )
    m = scene.model
    for name, (R, L, rb, mass, wmax) in {"a": (0.05, 0.3, 0.2, 2.5, 12.0), "b": (0.033, 0.16, 0.1, 1.0, 20.0)}.items():
        wheel_l, wheel_r = m.geom(f"{name}/wheel_left"), m.geom(f"{name}/wheel_right")
        assert wheel_l.size[:2] == pytest.approx([R, R]) and wheel_r.size[:2] == pytest.approx([R, R])
        assert m.body(f"{name}/wheel_left").pos[1] == pytest.approx(L / 2)
        assert m.body(f"{name}/wheel_right").pos[1] == pytest.approx(-L / 2)
        assert m.body(f"{name}/base").pos[2] == pytest.approx(R)  # axle one wheel radius up
        assert m.geom(f"{name}/chassis").size[0] == pytest.approx(rb)
        assert m.body(f"{name}/base").subtreemass[0] == pytest.approx(mass)
        for side in ("left", "right"):
            assert m.actuator(f"{name}/wheel_{side}").ctrlrange == pytest.approx([-wmax, wmax])


def test_caster_is_frictionless_and_wheels_grip():
    scene = _compiled('<robot name="a" pos="0 0" goal="1 0"/>')
    m, d = scene.model, mujoco.MjData(scene.model)
    mujoco.mj_step(m, d, nstep=200)
    floor = m.geom("floor").id
    contact_dim = {}
    for c in d.contact[: d.ncon]:
        other = c.geom[1] if c.geom[0] == floor else c.geom[0]
        contact_dim[m.geom(other).name] = (int(c.dim), float(c.friction[0]))
    assert set(contact_dim) == {"a/caster", "a/wheel_left", "a/wheel_right"}  # chassis clear of floor
    assert contact_dim["a/caster"][0] == 1  # normal force only: no friction at all
    assert contact_dim["a/wheel_left"] == (3, pytest.approx(1.0))
