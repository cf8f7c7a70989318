"""`SingleRobotEnv`: one robot of a scenario as a Gymnasium env; the other robots run their own controllers."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium
import numpy as np

import mjnav
from mjnav.env.parallel import MjnavParallelEnv
from mjnav.spec import Scenario


class SingleRobotEnv(gymnasium.Env):
    """The observation, action, reward and info of one robot of `MjnavParallelEnv`; the episode ends when it
    arrives (terminated) or the duration is up (truncated)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}  # noqa: RUF012 - gymnasium.Env declares it

    def __init__(self, scene: str | Path | Scenario, robot: str | None = None, **options: Any) -> None:
        if "controlled" in options:
            raise TypeError("SingleRobotEnv controls one robot: give it as `robot`, not `controlled`")
        overrides = options.pop("overrides", None)
        scenario = scene if isinstance(scene, Scenario) else mjnav.load_scenario(scene, dict(overrides or {}))
        if not scenario.robots:
            raise ValueError("the scenario has no robot to control")
        name = robot if robot is not None else scenario.robots[0].name
        self.parallel = MjnavParallelEnv(scenario, controlled=[name], **options)
        self.robot = name
        self.observation_space = self.parallel.observation_space(name)
        self.action_space = self.parallel.action_space(name)
        self.render_mode = self.parallel.render_mode

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        observations, infos = self.parallel.reset(seed=seed, options=options)
        return observations[self.robot], infos[self.robot]

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        observations, rewards, terminations, truncations, infos = self.parallel.step({self.robot: action})
        r = self.robot
        return observations[r], rewards[r], terminations[r], truncations[r], infos[r]

    def render(self) -> np.ndarray | None:
        return self.parallel.render()

    def close(self) -> None:
        self.parallel.close()
