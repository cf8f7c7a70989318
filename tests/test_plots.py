"""`mjnav plot` draws a recorded run; footprints are outlined where they are."""

import numpy as np

import mjnav
from mjnav import plots, scenario
from mjnav.cli import main
from mjnav.obstacles import BOX, CIRCLE, Obstacles
from tests.conftest import scenario_xml

PNG = b"\x89PNG\r\n\x1a\n"


def test_plot_writes_every_figure_of_a_recording(tmp_path, write_scene, capsys):
    path = write_scene(scenario_xml('<robot name="a" pos="-1 0" goal="1 0"/><robot name="b" pos="1 0.1" goal="-1 0"/>',
                                    world='<geom type="box" size="0.1 0.1 0.2" pos="0 1.5 0.2"/>',
                                    head='name="pair" duration="1"'))
    result = mjnav.load(path).run()
    recording = result.save(tmp_path)["recording"]
    assert main(["plot", str(recording), "-o", str(tmp_path / "plots")]) == 0
    names = {"trajectories", "separation", "speeds", "solve_time"}
    for name in names:
        assert (tmp_path / "plots" / f"pair_{name}.png").read_bytes()[:8] == PNG
    assert capsys.readouterr().out.count("plot: ") == len(names)


def test_footprint_outlines():
    turned = np.array([[0.0, -1.0], [1.0, 0.0]])  # a quarter turn
    obstacles = Obstacles(np.array([0, 1]), np.array([BOX, CIRCLE]), np.array([[1.0, 2.0], [0.0, 0.0]]),
                          np.array([turned, np.eye(2)]), np.array([[0.5, 0.1], [0.0, 0.0]]), np.array([0.0, 0.3]))
    box = plots.footprint_outline(obstacles, 0)
    np.testing.assert_allclose(box.min(axis=0), [0.9, 1.5])
    np.testing.assert_allclose(box.max(axis=0), [1.1, 2.5])
    np.testing.assert_allclose(np.linalg.norm(plots.footprint_outline(obstacles, 1), axis=1), 0.3)


def test_trajectories_of_a_scenario_built_in_python(tmp_path):
    rec = mjnav.load(scenario.build(robots=[("robot", {"name": "a", "pos": (0, 0), "goal": (1, 0)})]),
                     duration=0.2).run().recording
    assert plots.trajectories(rec, tmp_path / "t.png").read_bytes()[:8] == PNG
