"""Bad input, interrupted runs, divergence and output paths: clean errors, nothing lost, nothing misplaced."""

import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import MODEL, read_video, scenario_xml

import mjnav
from mjnav import constants, fuzz, scenario
from mjnav.cli import main
from mjnav.observers import Observer
from mjnav.scenario.parser import _Parser
from mjnav.simulation import RunInterrupted, RunStopped, Simulation

SWAP = str(constants.SCENES_DIR / "swap_2.xml")
TWO = '<robot name="a" pos="-1 0" goal="1 0"/><robot name="b" pos="1 0" goal="-1 0"/>'


def cli(capsys, *argv):
    """Exit status and stderr of `mjnav argv`, run in this process."""
    return cli_out(capsys, *argv)[::2]


def cli_out(capsys, *argv):
    """Exit status, stdout and stderr of `mjnav argv`."""
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def error_lines(err):
    lines = [line for line in err.splitlines() if line.startswith("mjnav: error:")]
    assert lines and "Traceback" not in err
    return lines


# -- 1. the scenario name is not a path ---------------------------------------------------------


@pytest.mark.parametrize("name", ["/elsewhere/owned", "../..", "a/b", "..", ".hidden", "a" * 101, "a b"])
def test_scenario_name_must_be_a_plain_name(name):
    with pytest.raises(scenario.ScenarioError) as info:
        scenario.loads(scenario_xml(TWO, head=f'name="{name}"'))
    assert info.value.attribute == "name" and "plain name" in info.value.message


def test_set_name_cannot_write_outside_out(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, err = cli(capsys, "run", SWAP, "--no-video", "--quiet", "--duration", "0.1", "--out", "out",
                    "--set", "name=../escaped")
    assert code == 2 and "(--set name=../escaped)" in error_lines(err)[0]
    assert list(tmp_path.rglob("*")) == []


# -- 2. bounds on resources ----------------------------------------------------------------------


@pytest.mark.parametrize("setting, words", [
    ("max_neighbors=1000000000", "must be in [1, 1000]"),
    ("latency=100000", "must be in [0, 1000]"),
    ("rate=0.001", "must be in [0.1, 10000]"),
])
def test_settings_have_upper_bounds(capsys, setting, words):
    code, err = cli(capsys, "run", SWAP, "--no-video", "--set", setting)
    assert code == 2 and words in error_lines(err)[0]


@pytest.mark.parametrize("robots, words", [
    ('<circle count="1e8" radius="3"/>', "must be an integer"),
    ('<circle count="100000" radius="1e4"/>', f"must be in [1, {constants.MAX_ROBOTS}]"),
    ('<pillars count="1" pillars="100000"/>', f"must be in [0, {constants.MAX_PILLARS}]"),
])
def test_generator_counts_are_bounded(robots, words):
    with pytest.raises(scenario.ScenarioError) as info:
        scenario.loads(scenario_xml(robots))
    assert info.value.attribute in ("count", "pillars") and words in info.value.message


def test_total_robot_count_is_bounded():
    circles = "".join(f'<circle count="{constants.MAX_ROBOTS // 2}" radius="{100 + 400 * k}" prefix="c{k}_"/>'
                      for k in range(3))
    with pytest.raises(scenario.ScenarioError) as info:
        scenario.loads(scenario_xml(circles))
    assert f"more than {constants.MAX_ROBOTS} robots" in str(info.value)


def test_nested_replicate_in_world_is_bounded():
    world = ('<replicate count="1000" offset="0.1 0 0"><replicate count="1000" offset="0 0.1 0">'
             '<geom type="sphere" size="0.01"/></replicate></replicate>')
    with pytest.raises(scenario.ScenarioError) as info:
        scenario.loads(scenario_xml(TWO, world=world))
    assert info.value.attribute == "count" and "1000000 copies" in info.value.message


def test_recording_memory_is_estimated_before_allocating(capsys):
    scn = scenario.loads(scenario_xml(TWO, head='duration="1e9"'))
    with pytest.raises(scenario.ScenarioError) as info:
        Simulation(scn)
    assert info.value.attribute == "duration" and "GiB" in info.value.message
    with pytest.raises(ValueError, match="GiB"):
        Simulation(scenario.loads(scenario_xml(TWO)), duration=1e8)
    code, err = cli(capsys, "run", SWAP, "--no-video", "--duration", "1e8")
    assert code == 2 and "MAX_RECORDING_BYTES" in error_lines(err)[0]
    code, err = cli(capsys, "run", SWAP, "--set", "duration=1e8")
    assert code == 2 and "swap_2.xml (--set duration=1e8): <scenario> attribute 'duration'" in error_lines(err)[0]


def test_pair_checks_find_the_same_pairs_as_all_pairs():
    points = np.round(np.random.default_rng(0).uniform(-4, 4, (80, 4)), 3)
    robots = [f'<robot name="r{k}" pos="{x} {y}" goal="{gx} {gy}"/>' for k, (x, y, gx, gy) in enumerate(points)]
    with pytest.raises(scenario.ScenarioError) as info:
        scenario.loads(scenario_xml("".join(robots)))
    found = {tuple(line.split("'")[3:6:2]) for line in str(info.value).splitlines()}
    starts = np.linalg.norm(points[:, None, :2] - points[None, :, :2], axis=2)
    goals = np.linalg.norm(points[:, None, 2:] - points[None, :, 2:], axis=2)
    close = [(f"r{i}", f"r{j}") for i in range(80) for j in range(i + 1, 80) if starts[i, j] < 0.2 or goals[i, j] < 0.3]
    assert close and found == set(close)


def test_ten_thousand_spread_robots_parse_quickly():
    robots = f'<line count="{constants.MAX_ROBOTS}" from="-3000 0" to="3000 0" shift="0 5"/>'
    started = time.perf_counter()
    scn = scenario.loads(scenario_xml(robots))
    assert len(scn.robots) == constants.MAX_ROBOTS
    assert time.perf_counter() - started < 30  # all pairs in Python took minutes
    pairs = _Parser.close_pairs(scn.robots)
    assert pairs == []


def test_random_fields_are_drawn_without_all_pairs_loops():
    started = time.perf_counter()
    scn = scenario.loads(scenario_xml('<random count="3000" area="-100 -100 100 100" seed="1"/>'))
    assert len(scn.robots) == 3000 and time.perf_counter() - started < 30
    with pytest.raises(scenario.ScenarioError, match="cannot place 5000 points") as info:
        scenario.loads(scenario_xml('<random count="5000" area="0 0 10 10"/>'))  # no room: refused at once
    assert info.value.attribute == "count"


def test_seeds_may_be_large_integers():
    scn = scenario.loads(scenario_xml('<random count="3" area="-3 -3 3 3" seed="1451547300123"/>',
                                      head='seed="98765432109876"'))
    assert scn.seed == 98765432109876


# -- 3. interrupted runs keep what they recorded -------------------------------------------------


class InterruptAt(Observer):
    def __init__(self, step: int) -> None:
        self.step, self.count = step, 0

    def on_step(self, sim, state):
        self.count += 1
        if self.count == self.step:
            raise KeyboardInterrupt


def test_an_interrupted_run_returns_its_partial_result():
    sim = mjnav.load(SWAP)
    with pytest.raises(RunInterrupted) as info:
        sim.run(observers=[InterruptAt(10)])
    result = info.value.result
    assert info.value.signum == signal.SIGINT and "SIGINT" in info.value.reason
    assert result.metrics["complete"] is False and result.metrics["reason"] == info.value.reason
    assert len(result.recording.time) == 10 and result.recording.complete is False


@pytest.mark.slow
@pytest.mark.parametrize("signum, video", [(signal.SIGINT, False), (signal.SIGTERM, True)])
def test_a_signal_writes_partial_results_and_closes_the_video(tmp_path, signum, video):
    out, metrics_path, video_path = tmp_path / "out", tmp_path / "m.json", tmp_path / "v.mp4"
    # slow wheels: nobody arrives for minutes, so the signal comes mid-run
    argv = [sys.executable, "-m", "mjnav", "run", "circle_15", "--set", "max_wheel_speed=0.5", "--out", str(out),
            "--metrics", str(metrics_path)]
    argv += ["--video", str(video_path), "--width", "64", "--height", "48"] if video else ["--no-video"]
    process = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert process.stderr is not None
    seen = ""
    while not re.search(r"[1-9][0-9.]*/[0-9.]+ sim s", seen):  # the progress bar: the loop has run a while
        char = process.stderr.read(1)
        assert char, f"the run ended before the signal: {seen}"
        seen += char
    process.send_signal(signum)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 128 + signum, err
    assert "Traceback" not in err and "marked incomplete" in err
    report = json.loads(metrics_path.read_text())
    assert report["complete"] is False and signal.Signals(signum).name in report["reason"]
    recording = mjnav.load_recording(out / "circle_15.h5")
    assert recording.complete is False and signal.Signals(signum).name in recording.reason
    assert 0 < len(recording.time) < 3001
    if video:
        _, frames = read_video(video_path)  # the header reads: the file was closed cleanly
        assert frames


# -- 4. and 6. errors instead of tracebacks ------------------------------------------------------


def test_non_utf8_bytes_are_a_clean_error(tmp_path, capsys):
    path = tmp_path / "bad.xml"
    path.write_bytes(b'<scenario name="\xff"/>')
    code, err = cli(capsys, "validate", path)
    assert code == 2 and "bad.xml:1: malformed XML" in error_lines(err)[0]


@pytest.mark.parametrize("section, text", [
    ("physics", 'timestep="1e-320"'), ("controller", 'rate="5e-324"'), ("defaults", 'wheel_radius="1e300"'),
    ("robot", 'goal="1e308 0"'), ("robot", 'pos="1e15 0"'),
])
def test_extreme_numbers_are_clean_errors(section, text):
    attribute = text.split("=")[0]
    robot = {"pos": "0 0", "goal": "1 0"} | ({attribute: text.split('"')[1]} if section == "robot" else {})
    robots = "<robot " + " ".join(f'{k}="{v}"' for k, v in robot.items()) + "/>"
    with pytest.raises(scenario.ScenarioError) as info:
        scenario.loads(scenario_xml(robots, **({} if section == "robot" else {section: text})))
    assert info.value.line is not None and info.value.attribute == attribute
    assert "in magnitude" in info.value.message


def test_bad_cli_options_are_clean_errors(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["run", SWAP, "--no-video", "--duration", "1e300"])
    assert exit_.value.code == 2 and "in magnitude" in capsys.readouterr().err
    code, err = cli(capsys, "run", SWAP, "--no-video", "--follow", "nosuchrobot")
    assert code == 2 and "no robot named 'nosuchrobot' (robots: a, b)" in error_lines(err)[0]


# -- 5. divergence -------------------------------------------------------------------------------


def test_divergence_stops_the_run_with_a_message_and_keeps_the_recording(tmp_path, capsys, monkeypatch):
    from mjnav.worlds.mujoco import MujocoWorld

    step = MujocoWorld.step

    def kick(world):  # a state MuJoCo cannot integrate, as a stiff or oversized scene reaches
        if world.data.time > 0.1:
            world.data.qvel[:] = 1e30
        step(world)

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(MujocoWorld, "step", kick)
    code, err = cli(capsys, "run", SWAP, "--no-video", "--quiet",
                    "--out", tmp_path, "--metrics", tmp_path / "m.json")
    assert code == 2 and "diverged" in error_lines(err)[0]
    assert "mjnav: warning: MuJoCo: Nan, Inf or huge value in QVEL" in err
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()  # the working directory is not an output
    report = json.loads((tmp_path / "m.json").read_text())
    assert report["complete"] is False and "mjWARN_BADQVEL" in report["reason"]
    assert len(mjnav.load_recording(tmp_path / "swap_2.h5").time) >= 1


def test_a_far_obstacle_is_a_clean_error_not_an_allocation():
    text = Path(SWAP).read_text().replace("../models", str(constants.MODELS_DIR))
    text = text.replace("<robots>", '<world><geom type="box" size="0.1 0.1 0.1" pos="1e15 0 0.1"/></world><robots>')
    with pytest.raises(scenario.ScenarioError, match=r"placed at 1e\+15 0 0.1 .* at most 1e\+09 m"):
        Simulation(scenario.loads(text)).run()  # refused when the world is built, before any grid


class Blowup(Observer):
    def on_step(self, sim, state):
        if sim.time > 0.1:
            sim.world.data.qvel[:] = np.nan  # what a state that left the float range looks like


def test_a_non_finite_state_is_divergence(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # where MuJoCo's default handler logs its warning
    with pytest.raises(RunStopped) as info:
        mjnav.load(SWAP).run(observers=[Blowup()])
    assert "diverged" in info.value.reason
    assert info.value.result.metrics["complete"] is False


# -- 7. nothing is silently ignored ---------------------------------------------------------------


@pytest.mark.parametrize("robots, words", [
    ('<robot pos="0 0" goal="1 0">hello</robot>', "text is not allowed"),
    ('<robot pos="0 0" goal="1 0"/> stray <robot pos="2 0" goal="3 0"/>', "text is not allowed"),
    ('<robot pos="0 0" goal="1 0"><robot pos="3 3" goal="4 4"/></robot>', "may hold one <sensor>"),
    ('<circle count="3" radius="2"><foo/></circle>', "may hold one <sensor>"),
    ('<line count="2" from="0 0" to="0 1" shift="2 0"><x/></line>', "may hold one <sensor>"),
])
def test_children_and_text_are_not_ignored(robots, words):
    with pytest.raises(scenario.ScenarioError) as info:
        scenario.loads(scenario_xml(robots))
    assert words in str(info.value) and info.value.line is not None


def test_mover_children_and_world_attributes_are_errors():
    text = scenario_xml(TWO).replace("<robots>", '<movers><mover path="0 3; 1 3"><x/></mover></movers><robots>')
    with pytest.raises(scenario.ScenarioError, match="takes attributes only"):
        scenario.loads(text)
    with pytest.raises(scenario.ScenarioError, match="takes no attributes"):
        scenario.loads(scenario_xml(TWO).replace("<world>", '<world foo="1">'))


@pytest.mark.parametrize("value", ["1_0", "\u0661\u0662", "\uff11", "0x10", "inf", "nan", "1e5000"])
def test_lenient_numbers_are_rejected(value):
    for attribute in ('duration', 'seed'):
        with pytest.raises(scenario.ScenarioError) as info:
            scenario.loads(scenario_xml(TWO, head=f'{attribute}="{value}"'))
        assert info.value.attribute == attribute


# -- 8. the robot model --------------------------------------------------------------------------


@pytest.mark.parametrize("edit, missing", [
    (lambda m: m.replace('<site name="lookahead"', '<site name="ahead"'), "site 'lookahead'"),
    (lambda m: m.replace('<freejoint name="root"/>', "<freejoint/>"), "a free joint named 'root'"),
    (lambda m: m.replace('<joint name="wheel_left"', '<joint name="wl"'), "a hinge joint named 'wheel_left'"),
])
def test_robot_model_parts_are_checked(tmp_path, capsys, edit, missing):
    model = tmp_path / "robot.xml"
    model.write_text(edit(MODEL.read_text()))
    scene = tmp_path / "s.xml"
    scene.write_text(scenario_xml(TWO, defaults="").replace(f'model="{MODEL}"', 'model="robot.xml"'))
    code, err = cli(capsys, "validate", scene)
    line = error_lines(err)[0]
    assert code == 2 and missing in line and "attribute 'model'" in line and "s.xml:" in line


# -- 9. output paths -----------------------------------------------------------------------------


def test_outputs_are_checked_before_simulating(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(Simulation, "run", lambda *a, **k: pytest.fail("simulated before checking outputs"))
    afile = tmp_path / "afile"
    afile.write_text("")
    for options, words in [
        (["--no-video", "--metrics", afile / "m.json"], "is not a directory"),
        (["--no-video", "--out", afile], "is not a directory"),
        (["--video", tmp_path / "v.txt"], "must end in .mp4"),
        (["--video", tmp_path], "must end in"),
        (["--width", "100000"], "video size"),
        (["--no-video", "--metrics", tmp_path / ("m" * 300 + ".json")], "too long"),
        (["--no-video", "--metrics", tmp_path / "x.h5", "--out", tmp_path, "--set", "name=x"], "different files"),
    ]:
        code, err = cli(capsys, "run", SWAP, "--quiet", *options)
        assert code == 2 and words in error_lines(err)[0], options


def test_inputs_are_never_overwritten(tmp_path, capsys):
    scene = tmp_path / "s.xml"
    scene.write_text(scenario_xml(TWO))
    before = scene.read_text()
    for argv in (["export", scene, "-o", scene], ["run", scene, "--no-video", "--metrics", scene],
                 ["run", scene, "--no-video", "--metrics", MODEL]):
        code, err = cli(capsys, *argv)
        assert code == 2 and "refusing to overwrite an input" in error_lines(err)[0]
    assert scene.read_text() == before


def test_replacing_an_output_is_said(tmp_path, capsys):
    out = tmp_path / "m.json"
    out.write_text("{}")
    assert main(["run", SWAP, "--no-video", "--quiet", "--duration", "0.1", "--metrics", str(out)]) == 0
    assert f"metrics: {out} (replaced the existing file)" in capsys.readouterr().out


def test_a_failing_recording_keeps_the_metrics(tmp_path, capsys, monkeypatch):
    def broken(self, path, metrics=None):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(mjnav.recording.Recording, "save", broken)
    code, err = cli(capsys, "run", SWAP, "--no-video", "--quiet", "--duration", "0.1", "--out", tmp_path / "o",
                    "--metrics", tmp_path / "m.json")
    assert code == 2 and "No space left on device" in error_lines(err)[0]
    assert json.loads((tmp_path / "m.json").read_text())["complete"] is True


# -- 10. the smaller ones ------------------------------------------------------------------------


def test_validate_reports_every_file_and_every_error(tmp_path, capsys):
    bad = tmp_path / "bad.xml"
    bad.write_text(scenario_xml('<robot pos="0 0" goal="1 0" yaw="x"/>\n<robot pos="2 0" goal="1_0 0"/>',
                                physics='timestep="-1"'))
    floor = tmp_path / "floor.xml"
    floor.write_text(scenario_xml(TWO, world='<geom name="floor" type="box" size="1 1 1" pos="5 5 1"/>'))
    code, out, err = cli_out(capsys, "validate", bad, floor, SWAP)
    lines = error_lines(err)
    assert code == 2 and len(lines) == 4
    assert all(line.startswith(f"mjnav: error: {bad}:") for line in lines[:3])
    assert {"'timestep'", "'yaw'", "'goal'"} == {line.split(" attribute ")[1].split(":")[0] for line in lines[:3]}
    assert lines[3].startswith(f"mjnav: error: {floor}:") and "repeated name 'floor'" in lines[3]
    assert "swap_2.xml: ok: 2 robots" in out


def test_world_include_is_relative_to_the_scenario(tmp_path, monkeypatch):
    (tmp_path / "box.xml").write_text('<mujoco><geom name="box" type="box" size="0.1 0.1 0.1" pos="0 3 0.1"/></mujoco>')
    scene = tmp_path / "s.xml"
    scene.write_text(scenario_xml(TWO, world='<include file="box.xml"/>'))
    monkeypatch.chdir("/")
    model = mjnav.compose.compile_scene(mjnav.load_scenario(scene)).model
    assert model.geom("box").id >= 0
    with pytest.raises(scenario.ScenarioError, match="included file not found") as info:
        scenario.loads(scenario_xml(TWO, world='<include file="nowhere.xml"/>'), base_dir=tmp_path)
    assert info.value.attribute == "file"


def test_all_at_goal_metrics_are_strict_json(tmp_path):
    scn = scenario.loads(scenario_xml('<robot name="a" pos="0 0" goal="0 0"/>'))
    result = Simulation(scn, world="unicycle").run()
    path = mjnav.metrics.write_json(result.metrics, tmp_path / "m.json")

    def refuse(constant):
        raise AssertionError(f"not JSON: {constant}")

    assert json.loads(path.read_text(), parse_constant=refuse)["n_reached"] == 1


def test_over_long_paths_are_clean_errors(capsys):
    code, err = cli(capsys, "validate", "a" * 5000)
    assert code == 2 and error_lines(err)
    with pytest.raises(scenario.ScenarioError) as info:
        scenario.loads(scenario_xml(TWO).replace(f'model="{MODEL}"', f'model="{"m" * 5000}.xml"'))
    assert info.value.attribute == "model"


def test_set_errors_name_the_option_not_a_line(capsys):
    code, err = cli(capsys, "run", SWAP, "--set", "wheel_radius=abc")
    line = error_lines(err)[0]
    assert code == 2 and "swap_2.xml (--set wheel_radius=abc): <robot_defaults> attribute 'wheel_radius'" in line


# -- XML attacks stay blocked ---------------------------------------------------------------------


@pytest.mark.parametrize("attack, words", list(zip(fuzz.ATTACKS, ["external entity", "amplification", "XInclude"],
                                                    strict=True)))
def test_xml_attacks_are_refused(attack, words):
    with pytest.raises(scenario.ScenarioError) as info:
        scenario.loads(attack.decode())
    assert words in str(info.value) and "root:" not in str(info.value)


def test_fuzz_case_outcomes_are_classified(tmp_path):
    """The harness itself: a good scene is accepted, a bad one a clean error, a hang is caught."""
    good = fuzz.Case(0, "none", Path(SWAP).read_bytes().replace(b"../models", str(constants.MODELS_DIR).encode()))
    bad = fuzz.Case(1, "bad", b"<scenario")
    worker = fuzz.Worker(fuzz.MEMORY_LIMIT)
    try:
        assert fuzz.run_case(worker, good, tmp_path, 60).kind == "accepted"
        assert fuzz.run_case(worker, bad, tmp_path, 60).kind == "clean"
        # goals 500 m away: the run lasts its whole 1000 s, whatever the machine's speed
        far = good.text.replace(b'goal="2 0"', b'goal="500 0"').replace(b'goal="-2 0"', b'goal="-500 0"')
        assert far != good.text
        slow = fuzz.Case(2, "slow", far, ["--duration", "1000"])
        assert fuzz.run_case(worker, slow, tmp_path, 0.5).kind == "hang"
    finally:
        worker.close()
