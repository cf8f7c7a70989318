"""The public surface: the README's Python example, stepping, Python-built scenarios, plugins, listings."""

import ast
import dataclasses
import os
import re
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

import mjnav
from mjnav import scenario
from mjnav.cli import main
from mjnav.controllers.base import CONTROLLERS
from mjnav.spec import ScenarioError, ScenarioWarning
from tests.conftest import scenario_xml

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "mjnav"


def readme_python_example() -> str:
    text = (REPO / "README.md").read_text()
    section = text[text.index("## Python"):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


@pytest.mark.slow
def test_the_readme_python_example_runs_as_written(monkeypatch):
    namespace: dict = {}
    exec(compile(readme_python_example(), "README.md", "exec"), namespace)
    result = namespace["result"]
    assert result.metrics["n_reached"] == 15 and result.metrics["collisions"] == 0


def test_step_by_step_matches_run_and_seeds_repeat():
    sim = mjnav.load("swap_2", duration=1.0)
    sim.reset(seed=4)
    states = []
    while not sim.done:
        states.append(sim.step())
    assert len(states) == 50 and states[-1].time == pytest.approx(0.98)
    assert states[0].poses.shape == (2, 3) and states[0].commands.shape == (2, 2)
    assert states[0].sensed.shape == (2, 2)
    stepped = sim.result()
    again = mjnav.load("swap_2", duration=1.0).run(seed=4)
    np.testing.assert_array_equal(stepped.recording.pose, again.recording.pose)
    with pytest.raises(RuntimeError, match="done"):
        sim.step()


def test_result_save_writes_recording_and_metrics(tmp_path):
    result = mjnav.load("swap_2", duration=0.5).run()
    paths = result.save(tmp_path)
    assert paths["recording"].name == "swap_2.h5" and paths["metrics"].name == "swap_2.json"
    assert mjnav.load_recording(paths["recording"]).pose.shape == (25, 2, 3)


def test_a_scenario_built_in_python_equals_the_same_file():
    built = scenario.build(name="pair", duration=5, controller={"rate": 50, "alpha": 0.5},
                           sensor={"radius": 2.0},
                           robots=[("robot", {"name": "a", "pos": (-1, 0), "goal": (1, 0)}),
                                   ("circle", {"count": 3, "radius": 2, "prefix": "c"})])
    text = scenario_xml('<robot name="a" pos="-1 0" goal="1 0"/><circle count="3" radius="2" prefix="c"/>',
                        controller='rate="50" alpha="0.5"', sensor='radius="2.0"',
                        head='name="pair" duration="5"').replace(f'model="{built.robots[0].body.model}"', "")
    parsed = scenario.loads(text)
    def unlined(robots):
        return [dataclasses.replace(r, line=None) for r in robots]

    assert unlined(built.robots) == unlined(parsed.robots) and built.duration == parsed.duration == 5


def test_a_python_scenario_gets_the_same_error_as_a_file():
    with pytest.raises(ScenarioError) as built:
        scenario.build(robots=[("robot", {"name": "a", "pos": (0, 0), "goal": (1, 0), "wheel_radius": -1})])
    with pytest.raises(ScenarioError) as parsed:
        scenario.loads(scenario_xml('<robot name="a" pos="0 0" goal="1 0" wheel_radius="-1"/>'))
    assert built.value.message == parsed.value.message
    assert (built.value.element, built.value.attribute) == (parsed.value.element, parsed.value.attribute)


def test_old_attribute_places_still_work_with_a_one_line_warning():
    text = scenario_xml('<robot name="a" pos="0 0" goal="2 0"/>',
                        controller='sensing_radius="2.5" sensing="line_of_sight" rays="12" goal_axes="0.05 0.05"')
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = scenario.loads(text.replace("<sensor />", "")).robots[0]
    messages = [str(w.message) for w in caught if issubclass(w.category, ScenarioWarning)]
    assert robot.sensor.radius == 2.5 and robot.sensor.type == "line_of_sight" and robot.sensor.params["rays"] == 12
    assert robot.goal.axes == pytest.approx((0.15, 0.15))  # the look-ahead point's 5 cm is the centre's 15 cm
    assert any("<sensor radius=...>" in m for m in messages)
    assert any("<robot_defaults goal_axes=...>" in m for m in messages)
    assert all("\n" not in m for m in messages)


def test_the_task_judges_arrival_for_every_controller():
    result = mjnav.load("swap_2").run()
    final = result.recording.pose[-1]
    # arrival is the centre inside the goal ellipse, whatever the controller thought
    assert result.metrics["n_reached"] == 2
    assert np.all(np.linalg.norm(final[:, :2] - result.recording.goals, axis=1) <= 0.15 + 0.01)


PLUGIN = '''
from mjnav.controllers import Controller, Decision, register
from mjnav.params import Param


@register("straight-line")
class StraightLine(Controller):
    """Drives at a constant speed towards its goal's side (a test plugin)."""

    PARAMS = {"speed": Param("float", 0.2, "forward speed", unit="m/s")}

    def decide(self, obs):
        return Decision(self.config["speed"], 0.0)
'''


def test_a_controller_from_a_users_module_runs_from_the_cli(tmp_path, capsys, monkeypatch):
    # the plugin's type leaves the registry after the test (or the shipped schema would list its "speed")
    monkeypatch.setattr(CONTROLLERS, "_types", dict(CONTROLLERS._types))
    (tmp_path / "my_controllers.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    scene = tmp_path / "s.xml"
    scene.write_text(scenario_xml('<robot name="a" pos="0 0" yaw="0" goal="1 0"/>')
                     .replace('type="ma-clf-qp"', 'type="straight-line" speed="0.5"'))
    assert main(["--plugin", "my_controllers", "run", str(scene), "--no-video", "--quiet", "--duration", "3"]) == 0
    assert re.search(r"n_reached\s+1", capsys.readouterr().out)
    assert main(["--plugin", "my_controllers", "list"]) == 0
    listing = capsys.readouterr().out
    assert "controller straight-line: Drives at a constant speed" in listing
    assert re.search(r"speed\s+float\s+0.2\s+m/s\s+forward speed", listing)


def test_entry_point_plugins_are_found(tmp_path):
    (tmp_path / "ep_controllers.py").write_text(PLUGIN.replace("straight-line", "ep-straight"))
    dist = tmp_path / "ep_controllers-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: ep-controllers\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[mjnav.controllers]\nep = ep_controllers\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), str(REPO)])}
    out = subprocess.run([sys.executable, "-m", "mjnav", "list"], capture_output=True, text=True, env=env, check=True)
    assert "controller ep-straight" in out.stdout


def test_list_shows_every_registry_with_types_defaults_and_units(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for heading in ("controller ma-clf-qp", "sensor range", "sensor line_of_sight", "generator circle",
                    "generator line", "generator random", "generator pillars", "<sensor>", "<controller>"):
        assert heading in out, heading
    assert re.search(r"radius\s+float\s+1.5\s+m\s+range within which", out)
    assert re.search(r"lookahead\s+float\s+0.1\s+m\s+look-ahead distance", out)


def test_scenes_lists_the_shipped_scenes(capsys):
    assert main(["scenes"]) == 0
    names = capsys.readouterr().out.split()
    assert {"circle_15", "swap_2", "crossing", "pillars", "warehouse"} <= set(names)


def test_closed_loop_fidelity_runs_on_a_scene_with_line_of_sight_and_obstacles(capsys):
    assert main(["fidelity", "--closed-loop", "warehouse", "--duration", "2"]) == 0
    assert "reached_mujoco" in capsys.readouterr().out


def test_random_field_is_seeded_and_spaced():
    text = scenario_xml('<random count="12" area="-3 -3 3 3" min_spacing="0.9"/>', head='seed="5"')
    a, b = scenario.loads(text), scenario.loads(text)
    assert a.robots == b.robots
    other = scenario.loads(text.replace('seed="5"', 'seed="6"'))
    assert [r.start for r in other.robots] != [r.start for r in a.robots]
    starts = np.array([r.start for r in a.robots])
    gaps = np.linalg.norm(starts[:, None] - starts[None], axis=-1) + np.eye(12) * 9
    assert gaps.min() >= 0.9 - 1e-3 and np.all(np.abs(starts) <= 3)


def test_an_overcrowded_random_field_is_a_located_error():
    with pytest.raises(ScenarioError) as info:
        scenario.loads(scenario_xml('<random count="50" area="0 0 1 1"/>'), name="crowd.xml")
    assert info.value.element == "random" and info.value.attribute == "count" and "cannot place" in info.value.message


def _module_imports(path: Path, module: str) -> set[str]:
    """Modules of mjnav imported at module level (not inside functions or TYPE_CHECKING blocks)."""
    tree = ast.parse(path.read_text())
    found = set()
    for node in tree.body:
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            continue
        for sub in ast.walk(node) if not isinstance(node, (ast.FunctionDef, ast.ClassDef)) else ():
            if isinstance(sub, ast.ImportFrom) and sub.module and sub.level == 0:
                if sub.module == "mjnav":
                    found.update(f"mjnav.{a.name}" for a in sub.names)
                elif sub.module.startswith("mjnav."):
                    found.add(sub.module)
            elif isinstance(sub, ast.Import):
                found.update(a.name for a in sub.names if a.name.startswith("mjnav"))
    return found - {module}


def import_graph() -> dict[str, set[str]]:
    graph = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(REPO).with_suffix("").parts
        module = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        graph[module] = _module_imports(path, module)
    return graph


def test_the_import_graph_has_no_cycle():
    graph = import_graph()
    state: dict[str, int] = {}

    def visit(node: str, trail: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            # a package's submodule implies its package; an edge to a package means its __init__
            if state.get(nxt) == 1:
                raise AssertionError("import cycle: " + " -> ".join([*trail, node, nxt]))
            if nxt in graph and state.get(nxt) is None:
                visit(nxt, [*trail, node])
        state[node] = 2

    for module in sorted(graph):
        if state.get(module) is None:
            visit(module, [])


def test_spec_is_a_leaf():
    assert import_graph()["mjnav.spec"] == set()
    code = textwrap.dedent("""
        import sys, mjnav.spec
        assert not [m for m in sys.modules if m.startswith("mjnav.") and m != "mjnav.spec"], sys.modules
    """)
    subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO)


def test_everything_the_docs_show_is_reachable_after_a_plain_import_mjnav():
    code = ("import mjnav; mjnav.scenario.build; mjnav.observers.ProgressBar; mjnav.controllers.register; "
            "mjnav.render.VideoRecorder; mjnav.sensors.register; mjnav.scenario.generators.register; "
            "mjnav.load_recording; print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_a_video_recorder_works_as_a_plain_observer(tmp_path):
    sim = mjnav.load("swap_2", duration=0.5)
    video = mjnav.render.VideoRecorder(sim.scene, tmp_path / "plain.mp4")
    sim.run(observers=[video])
    assert video.error is None and video.frames > 0 and (tmp_path / "plain.mp4").stat().st_size > 0


def test_the_example_plugin_package_registers_its_controller_and_runs(monkeypatch):
    plugin = REPO / "examples" / "plugin"
    pyproject = (plugin / "pyproject.toml").read_text()
    assert 'potential-field = "mjnav_potential.controller"' in pyproject  # the entry point names the module
    monkeypatch.syspath_prepend(str(plugin))
    monkeypatch.setattr(CONTROLLERS, "_types", dict(CONTROLLERS._types))  # the registry as it was, afterwards
    monkeypatch.delitem(sys.modules, "mjnav_potential.controller", raising=False)
    from mjnav.registry import load_plugin

    load_plugin("mjnav_potential.controller")
    assert "potential-field" in CONTROLLERS.names()
    metrics = mjnav.load("swap_2", {"controller.type": "potential-field"}, world="unicycle", duration=20).run().metrics
    assert metrics["n_reached"] == 2 and metrics["collisions"] == 0
