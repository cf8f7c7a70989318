"""mjnav.env: PettingZoo's and Gymnasium's API checks, the observation layout, and the shield's safety."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pettingzoo")
pytest.importorskip("gymnasium")

import gymnasium
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test

import mjnav
import mjnav.env as mjenv
from mjnav import metrics
from mjnav.scenario.parser import loads


def test_parallel_env_passes_pettingzoos_api_and_seed_tests():
    parallel_api_test(mjenv.parallel_env("swap_2", world="unicycle", duration=3), num_cycles=200)
    parallel_seed_test(lambda: mjenv.parallel_env("swap_2", world="unicycle", duration=3))


def test_single_robot_env_passes_gymnasiums_check_and_makes_by_id():
    # unbounded Box observations: gymnasium's advice, not an error
    with pytest.warns(UserWarning, match="Box observation space"):
        check_env(mjenv.single_robot_env("swap_2", world="unicycle", duration=3).unwrapped)
    env = gymnasium.make("mjnav/SingleRobot-v0", scene="swap_2", world="unicycle", duration=1)
    observation, _ = env.reset(seed=1)
    assert observation.shape == env.observation_space.shape
    env.close()


def test_the_core_does_not_import_pettingzoo_or_gymnasium():
    code = ("import sys, mjnav; mjnav.load('swap_2', world='unicycle', duration=0.1).run(); "
            "print(sorted(m for m in ('pettingzoo', 'gymnasium') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def _pair(distance: float):
    """Two robots `distance` apart (one ahead and to the left of the other), sensing 1.5 m."""
    return loads(f'<scenario><sensor radius="1.5"/><robots><robot name="a" pos="0 0" yaw="0.3" goal="3 1"/>'
                 f'<robot name="b" pos="{0.8 * distance:g} {0.6 * distance:g}" goal="-3 0"/></robots></scenario>',
                 base_dir=".")


def test_observation_holds_own_state_goal_and_the_sensed_neighbours_in_the_robots_frame():
    env = mjenv.parallel_env(_pair(1.0), world="unicycle", duration=1, neighbors=3)
    observations, _ = env.reset(seed=0)
    scn = env.scenario
    a, b = scn.robots
    part = env.layout.slices()
    first = observations[a.name]
    own = dict(zip(mjenv.OWN, first[part["own"]], strict=True))
    yaw = a.yaw
    goal = np.asarray(a.goal.center) - np.asarray(a.start)
    ahead = np.array([np.cos(yaw), np.sin(yaw)])
    assert own["goal_x"] == pytest.approx(goal @ ahead, abs=1e-5)
    assert own["goal_distance"] == pytest.approx(np.linalg.norm(goal), abs=1e-5)
    slots = first[part["neighbors"]].reshape(3, len(mjenv.NEIGHBOR))
    present = dict(zip(mjenv.NEIGHBOR, slots[0], strict=True))
    offset = np.asarray(b.start) - np.asarray(a.start)
    assert present["present"] == 1 and present["x"] == pytest.approx(offset @ ahead, abs=1e-5)
    assert present["clearance"] == pytest.approx(a.controller.safety_radius)
    assert np.all(slots[1:] == 0)  # empty slots
    far = mjenv.parallel_env(_pair(3.0), world="unicycle", duration=1, neighbors=3)
    observations, _ = far.reset(seed=0)
    assert np.all(observations[a.name][part["neighbors"]] == 0)  # out of range: not in the observation


def test_line_of_sight_observations_carry_the_scan():
    wall = loads('<scenario><sensor type="line_of_sight" radius="1.5"/><world><geom name="wall" type="box" '
                 'size="0.1 2 0.25" pos="1 0 0.25"/></world><robots><robot name="a" pos="0 0.5" yaw="0.4" goal="0 -3"/>'
                 '<robot name="b" pos="-1 -1" goal="-3 0"/></robots></scenario>', base_dir=".")
    env = mjenv.parallel_env(wall, world="unicycle", duration=1)
    observations, _ = env.reset(seed=0)
    rays = env.layout.slices()["rays"]
    sensed = env.sim.observe()
    seen = 0
    for k, robot in enumerate(env.scenario.robots):
        scan = observations[robot.name][rays]
        count, radius = robot.sensor.params["rays"], robot.sensor.radius
        assert len(scan) == count
        angles = sensed.pose[k, 2] + 2 * np.pi * np.arange(count) / count
        directions = np.column_stack([np.cos(angles), np.sin(angles)])
        # what a scan ray hits first is what it senses: the whole map's first hit, within range
        truth = np.minimum(sensed.static_map[k].ray_distances(sensed.pose[k, :2], directions).min(axis=1), radius)
        assert np.allclose(scan, truth, atol=1e-4)
        seen += int(np.any(scan < radius))
    assert seen > 0  # some robot has the wall in sight


def _wander(env: mjenv.MjnavParallelEnv, seed: int) -> dict:
    """A random policy: every 0.5 s each robot draws a forward speed in [0.2, 1] and a turn in [-0.3, 0.3] of its
    limits; 20 s of circle_15 in MuJoCo."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    steps, touched, corrections = 0, 0, []
    while env.agents:
        if steps % 25 == 0:
            actions = {a: np.array([rng.uniform(0.2, 1.0), rng.uniform(-0.3, 0.3)]) for a in env.possible_agents}
        _, _, _, _, infos = env.step({a: actions[a] for a in env.agents})
        touched += sum(info["contacts"] for info in infos.values())
        corrections += [info.get("shield_correction", 0.0) for info in infos.values()]
        steps += 1
    return {**metrics.compute(env.sim.recording()), "touched": touched, "correction": float(np.mean(corrections))}


@pytest.mark.slow
def test_a_random_policy_with_the_shield_keeps_apart_and_without_it_collides():
    shielded = _wander(mjenv.parallel_env("circle_15", duration=20, shield=True), seed=0)
    assert shielded["touched"] == 0 and shielded["collisions"] == 0 and shielded["safety_violations"] == 0
    assert shielded["min_separation"] is None or shielded["min_separation"] >= 0.3 - 0.01
    assert shielded["correction"] > 0
    bare = _wander(mjenv.parallel_env("circle_15", duration=20), seed=0)
    assert bare["collisions"] > 0 and bare["touched"] > 0


def _head_for_goals(rewards: dict) -> tuple[dict, set]:
    """swap_2 in the ideal world (the robots pass through each other), each steering for its goal from its
    observation alone: each robot's summed reward, and who terminated."""
    env = mjenv.parallel_env("swap_2", world="unicycle", duration=30, rewards=rewards)
    observations, _ = env.reset(seed=0)
    done: set = set()
    total = dict.fromkeys(env.possible_agents, 0.0)
    while env.agents:
        actions = {}
        for agent in env.agents:
            own = dict(zip(mjenv.OWN, observations[agent][:len(mjenv.OWN)], strict=True))
            bearing = np.arctan2(own["goal_y"], own["goal_x"])
            actions[agent] = np.array([np.clip(own["goal_distance"], 0, 1) * np.cos(bearing), np.clip(bearing, -1, 1)])
        observations, rewards_now, terminations, _, _ = env.step(actions)
        for agent, reward in rewards_now.items():
            total[agent] += reward
        done |= {a for a, t in terminations.items() if t}
    return total, done


def test_rewards_terms_and_termination_on_arrival():
    progress_only, done = _head_for_goals({"time": 0.0, "closeness": 0.0, "contact": 0.0})
    assert done == {"a", "b"}
    for total in progress_only.values():  # 4 m of progress, less what is left inside the goal, and the arrival
        assert 4.0 - 0.15 + 10.0 <= total <= 4.0 + 10.0 + 1e-6
    with_contact, _ = _head_for_goals({"time": 0.0, "closeness": 0.0})
    for agent, total in with_contact.items():  # passing through each other is a contact every step it lasts
        assert total <= progress_only[agent] - 10.0


def test_bad_options_are_clear_errors():
    with pytest.raises(ValueError, match="action must be one of"):
        mjenv.parallel_env("swap_2", action="torque")
    with pytest.raises(ValueError, match="unknown reward term 'speed'"):
        mjenv.parallel_env("swap_2", rewards={"speed": 1.0})
    with pytest.raises(ValueError, match="shield=True"):
        mjenv.parallel_env("swap_2", shield=True, overrides={"controller.type": "orca"})
    env = mjenv.parallel_env("swap_2", world="unicycle", duration=1)
    env.reset()
    with pytest.raises(ValueError, match="no action for live agent"):
        env.step({})


def test_render_gives_a_frame_of_the_scene():
    env = mjenv.parallel_env("swap_2", duration=1, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame is not None and frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 0
    env.close()


def test_wheel_actions_map_to_the_wheel_limits():
    env = mjenv.parallel_env("swap_2", world="unicycle", duration=1, action="wheels")
    env.reset(seed=0)
    body = env.scenario.robots[0].body
    v, omega = env._command(0, np.array([1.0, -1.0]))
    assert v == pytest.approx(0.0) and omega == pytest.approx(2 * body.max_speed / body.track_width)
    assert mjnav.load("swap_2", world="unicycle")  # the env left the library alone


def test_vectorised_envs_and_the_example_rollout_run(tmp_path):
    envs = gymnasium.make_vec("mjnav/SingleRobot-v0", num_envs=2, vectorization_mode="sync", scene="swap_2",
                              world="unicycle", duration=1)
    observations, _ = envs.reset(seed=[0, 1])
    assert observations.shape[0] == 2
    envs.step(envs.action_space.sample())
    envs.close()
    root = Path(__file__).resolve().parents[1]
    video = tmp_path / "rollout.mp4"
    out = subprocess.run([sys.executable, str(root / "examples" / "rollout.py"), "--circle", "4", "--seconds", "1",
                          "--world", "unicycle", "--video", str(video)], capture_output=True, text=True, check=True)
    assert "env steps/s" in out.stdout and video.stat().st_size > 0


def test_unseeded_episodes_differ_and_a_seed_repeats_the_sequence():
    noisy = {"sensor.position_noise": "0.02", "sensor.radius": "5"}  # the two robots see each other
    env = mjenv.parallel_env("swap_2", world="unicycle", duration=1, overrides=noisy)

    def first_observation(seed=None):
        env.reset(seed=seed)
        env.step({a: np.array([0.5, 0.0]) for a in env.agents})
        return env._encode()

    a, b = first_observation(seed=7), first_observation()
    assert not np.array_equal(a, b)  # a new episode draws new noise
    assert np.array_equal(first_observation(seed=7), a) and np.array_equal(first_observation(), b)


def test_unshielded_policy_robots_are_not_counted_on_by_the_others():
    env = mjenv.single_robot_env("circle_15", world="unicycle", duration=1).parallel
    env.reset(seed=0)
    kind = env.sim.sensing.kind
    assert kind[0] != kind[1] and kind[1] == kind[2]
    shielded = mjenv.single_robot_env("circle_15", world="unicycle", duration=1, shield=True).parallel
    shielded.reset(seed=0)
    assert shielded.sim.sensing.kind[0] == shielded.sim.sensing.kind[1]  # the same rows: one kind
