"""Learning environments on real physics: a PettingZoo ParallelEnv and a Gymnasium single-agent env.

    env = mjnav.env.parallel_env("circle_15", shield=True)
    observations, infos = env.reset(seed=0)
    while env.agents:
        actions = {agent: env.action_space(agent).sample() for agent in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)

Needs the optional extra: pip install 'mjnav[env]' (PettingZoo and Gymnasium); the core never imports them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mjnav.spec import Scenario

try:
    import gymnasium
    import pettingzoo  # noqa: F401
except ImportError as err:
    raise ImportError(f"mjnav.env needs PettingZoo and Gymnasium: pip install 'mjnav[env]' ({err})") from None

from mjnav.env.observation import NEIGHBOR, OWN, Layout
from mjnav.env.parallel import MjnavParallelEnv
from mjnav.env.rewards import REWARDS
from mjnav.env.single import SingleRobotEnv

# gymnasium.make("mjnav/SingleRobot-v0", scene="circle_15", ...) as well
if "mjnav/SingleRobot-v0" not in gymnasium.registry:
    gymnasium.register(id="mjnav/SingleRobot-v0", entry_point="mjnav.env.single:SingleRobotEnv")


def parallel_env(scene: str | Path | Scenario, **options: Any) -> MjnavParallelEnv:
    """A PettingZoo ParallelEnv of a scenario (file, shipped name or `Scenario`); options: `overrides`
    (as --set), `world` ("mujoco" or "unicycle"), `duration`, `action` ("unicycle" or "wheels"), `neighbors`
    (observation slots, 8), `shield` (MA-CLF-QP's safety filter on every action), `rewards` (weights,
    `REWARDS`), `controlled` (robot names; the others run their controllers), `render_mode` ("rgb_array")."""
    return MjnavParallelEnv(scene, **options)


def single_robot_env(scene: str | Path | Scenario, robot: str | None = None, **options: Any) -> SingleRobotEnv:
    """A Gymnasium env of one robot of a scenario (default: its first) among the others, which run their own
    controllers; the options of `parallel_env`."""
    return SingleRobotEnv(scene, robot, **options)


__all__ = ["NEIGHBOR", "OWN", "REWARDS", "Layout", "MjnavParallelEnv", "SingleRobotEnv", "parallel_env",
           "single_robot_env"]
