"""`MjnavParallelEnv`: a PettingZoo ParallelEnv whose agents are a scenario's robots, on real physics.

Each step every live agent's action becomes its unicycle command (or wheel speeds), optionally through the
MA-CLF-QP safety filter (`shield=True`: `Decider.shield`, the least change to the command that keeps the
filter's rows), then the simulation runs one control period (sense, actuate, the physics steps). Robots
not controlled (`controlled`, default all) run the scenario's own controllers.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, ClassVar

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv
from scipy.spatial import cKDTree

import mjnav
from mjnav.controllers.base import Decisions, Observations
from mjnav.env.observation import Layout, encode
from mjnav.env.rewards import REWARDS, StepContacts, check_weights
from mjnav.probes import default_probes
from mjnav.simulation import Simulation
from mjnav.spec import Scenario

ACTIONS = ("unicycle", "wheels")
NEIGHBORS = 8  # neighbour slots of the default observation


class MjnavParallelEnv(ParallelEnv):
    """A scenario's robots as PettingZoo agents (named as the robots); see `mjnav.env.parallel_env`."""

    metadata: ClassVar[dict[str, Any]] = {"name": "mjnav_v0", "render_modes": ["rgb_array"], "render_fps": 25,
                                          "is_parallelizable": True}

    def __init__(self, scene: str | Path | Scenario, *, overrides: Mapping[str, Any] | None = None,
                 world: str = "mujoco", duration: float | None = None, action: str = "unicycle",
                 neighbors: int = NEIGHBORS, shield: bool = False, rewards: Mapping[str, float] | None = None,
                 controlled: Sequence[str] | None = None, render_mode: str | None = None,
                 render_options: Any = None) -> None:
        scenario = scene if isinstance(scene, Scenario) else mjnav.load_scenario(scene, dict(overrides or {}))
        if action not in ACTIONS:
            raise ValueError(f"action must be one of {', '.join(ACTIONS)}, got {action!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if neighbors < 0:
            raise ValueError(f"neighbors must be >= 0, got {neighbors}")
        self.scenario, self.action, self.shield_on = scenario, action, shield
        self.weights = {**REWARDS, **check_weights(rewards or {})}
        self.render_mode, self.render_options = render_mode, render_options
        names = [r.name for r in scenario.robots]
        self.possible_agents = list(names)
        unknown = sorted(set(controlled or ()) - set(names))
        if unknown:
            raise ValueError(f"controlled: no robot named {', '.join(unknown)}")
        self.controlled = np.array([controlled is None or name in controlled for name in names])
        self._rows = np.flatnonzero(self.controlled)
        self._index = {name: k for k, name in enumerate(names)}
        robots = scenario.robots
        self._radius = np.array([r.sensor.radius for r in robots])
        self._ray_counts = np.array([r.sensor.params.get("rays", 0) if r.sensor.type == "line_of_sight" else 0
                                     for r in robots], dtype=int)
        self.layout = Layout(neighbors, int(self._ray_counts.max(initial=0)))
        self._max_speed = np.array([r.body.max_speed for r in robots])
        self._max_turn = 2 * self._max_speed / np.array([r.body.track_width for r in robots])
        self._safety = np.array([r.controller.safety_radius for r in robots])
        if shield:
            self._check_shield()
        self._contacts = StepContacts()
        self.sim = Simulation(scenario, world=world, duration=duration,
                              probes=lambda: [*default_probes(), self._contacts.fresh()])
        self._playback: Any = None
        self._episodes: np.random.Generator | None = None  # the seeds of unseeded episodes
        self.agents: list[str] = []

    # -- spaces --------------------------------------------------------------------------------

    @functools.cache  # noqa: B019 - one space object per agent, as PettingZoo expects
    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        return gymnasium.spaces.Box(-np.inf, np.inf, (self.layout.size,), np.float32)

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        """(v, omega) as fractions of the robot's top speed and top turn rate 2 v_max / L, or the two wheel
        speeds (right, left) as fractions of their limit."""
        return gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)

    # -- the loop ------------------------------------------------------------------------------

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        # a seed starts a reproducible sequence of episodes; without one the next of the sequence is run
        if seed is not None or self._episodes is None:
            self._episodes = np.random.default_rng(self.scenario.seed if seed is None else seed)
            run_seed = self.scenario.seed if seed is None else seed
        else:
            run_seed = int(self._episodes.integers(2**31))
        self.sim.reset(seed=run_seed)
        if not self.shield_on:
            # an unshielded policy shares no avoidance: no controller may count on it as on one of its kind
            self.sim.sensing.kind[self._rows] = self.sim.sensing.kind.max(initial=0) + 1 + np.arange(len(self._rows))
        if self.shield_on:
            self._shield = self._make_shield()
        self._arrived = self.sim.reached.copy()  # a robot may start on its goal
        self.agents = [name for name, mine, done in zip(self.possible_agents, self.controlled, self._arrived,
                                                         strict=True) if mine and not done]
        self._distance = self._goal_distance()
        self._correction = np.zeros(len(self.possible_agents))
        self._close_playback()
        vectors = self._encode()
        return ({a: vectors[self._index[a]] for a in self.agents},
                {a: self._info(self._index[a], np.zeros(len(self.possible_agents), int), self._separation())
                 for a in self.agents})

    def step(self, actions: Mapping[str, np.ndarray]) -> tuple[dict[str, np.ndarray], dict[str, float],
                                                                 dict[str, bool], dict[str, bool],
                                                                 dict[str, dict[str, Any]]]:
        if not self.agents:
            raise RuntimeError("every agent is done: reset() to start again")
        live = list(self.agents)
        commands = np.zeros((len(self.possible_agents), 2))
        for agent in live:
            if agent not in actions:
                raise ValueError(f"no action for live agent {agent!r}")
            commands[self._index[agent]] = self._command(self._index[agent], np.asarray(actions[agent], dtype=float))
        self.sim.step(functools.partial(self._decide, commands))
        vectors = self._encode()
        counts = self._contacts.per_robot(len(self.possible_agents))
        separation = self._separation()
        distance = self._goal_distance()
        reached = self.sim.reached & ~self._arrived
        self._arrived |= self.sim.reached
        rewards, terminations, truncations, observations, infos = {}, {}, {}, {}, {}
        w = self.weights
        for agent in live:
            k = self._index[agent]
            rewards[agent] = float(w["progress"] * (self._distance[k] - distance[k]) + w["arrival"] * reached[k]
                                   + w["contact"] * (counts[k] > 0) + w["time"]
                                   + w["closeness"] * (separation[k] < self._safety[k]))
            terminations[agent] = bool(self._arrived[k])
            truncations[agent] = bool(self.sim.done and not self._arrived[k])  # the duration is up
            observations[agent] = vectors[k]
            infos[agent] = self._info(k, counts, separation)
        self._distance = distance
        self.agents = [a for a in live if not (terminations[a] or truncations[a])]
        return observations, rewards, terminations, truncations, infos

    def _decide(self, commands: np.ndarray, obs: Observations) -> Decisions:
        """Every robot's decision this step: the controlled ones' commands (shielded), the rest their own."""
        if self._rows.size < len(self.possible_agents):
            decisions = self.sim.decide(obs)
            v, omega = decisions.v.copy(), decisions.omega.copy()
        else:
            decisions, v, omega = None, np.zeros(len(commands)), np.zeros(len(commands))
        wanted = commands[self._rows]
        if self.shield_on:
            safe = self._shield.shield(obs.select(self._rows), wanted[:, 0], wanted[:, 1])
            chosen = np.column_stack([safe.v, safe.omega])
            scale = np.column_stack([self._max_speed, self._max_turn])[self._rows]
            self._correction[self._rows] = np.linalg.norm((chosen - wanted) / scale, axis=1)
            status = safe.status
        else:
            chosen, status = wanted, np.zeros(len(self._rows), np.int8)
        v[self._rows], omega[self._rows] = chosen[:, 0], chosen[:, 1]
        n = len(v)
        all_status = np.zeros(n, np.int8) if decisions is None else decisions.status.copy()
        all_status[self._rows] = status
        return Decisions(v=v, omega=omega, status=all_status, solve_us=np.zeros(n), iterations=np.ones(n, int),
                         clf_slack=np.zeros(n), unknown_readings=np.zeros(n, int))

    def _command(self, k: int, action: np.ndarray) -> np.ndarray:
        """An agent's action as (v, omega); an arrived robot's is to stop."""
        if action.shape != (2,) or not np.all(np.isfinite(action)):
            raise ValueError(f"an action is 2 finite numbers in [-1, 1], got {action!r}")
        a = np.clip(action, -1.0, 1.0)
        if self._arrived[k]:
            return np.zeros(2)
        body = self.scenario.robots[k].body
        if self.action == "wheels":
            right, left = a * body.max_wheel_speed
            return np.array([body.wheel_radius * (right + left) / 2, body.wheel_radius * (right - left)
                             / body.track_width])
        return np.array([a[0] * self._max_speed[k], a[1] * self._max_turn[k]])

    # -- what an agent gets back ---------------------------------------------------------------

    def _encode(self) -> np.ndarray:
        return encode(self.sim.observe(), self.layout, self._radius, self._ray_counts)

    def _goal_distance(self) -> np.ndarray:
        poses = self.sim.world.poses()
        goals = np.array([r.goal.center for r in self.scenario.robots], dtype=float).reshape(-1, 2)
        distance: np.ndarray = np.linalg.norm(poses[:, :2] - goals, axis=1)
        return distance

    def _separation(self) -> np.ndarray:
        """(n,) each robot's centre distance to its closest robot or mover (inf alone)."""
        poses = self.sim.world.poses()[:, :2]
        movers, _ = self.sim.world.mover_states()
        points = np.vstack([poses, movers])
        if len(points) < 2:
            return np.full(len(poses), np.inf)
        distance, _ = cKDTree(points).query(poses, k=2)
        result: np.ndarray = distance[:, 1]
        return result

    def _info(self, k: int, counts: np.ndarray, separation: np.ndarray) -> dict[str, Any]:
        info: dict[str, Any] = {"contacts": int(counts[k]), "min_separation": float(separation[k]),
                                "arrived": bool(self._arrived[k])}
        if self.shield_on:
            info["shield_correction"] = float(self._correction[k])
        return info

    # -- the shield ----------------------------------------------------------------------------

    def _check_shield(self) -> None:
        others = sorted({self.scenario.robots[k].controller.type for k in self._rows} - {"ma-clf-qp"})
        if others:
            raise ValueError("shield=True filters through MA-CLF-QP's safety rows, whose model is the wheel ramp "
                             f"of ma-clf-qp robots: the controlled robots run {', '.join(others)}; set "
                             "overrides={'controller.type': 'ma-clf-qp'}")
        if any(self.scenario.robots[k].controller.params.get("preset") == "paper" for k in self._rows):
            raise ValueError("shield=True needs the default preset (preset='paper' has no safety filter)")

    def _make_shield(self) -> Any:
        from mjnav.controllers.ma_clf_qp.decider import Decider
        from mjnav.controllers.ma_clf_qp.settings import Settings, own_bounds

        robots = [self.scenario.robots[k] for k in self._rows]
        settings = Settings.of([r.body for r in robots], [r.controller.settings() for r in robots],
                               self.scenario.control_period)
        return Decider(settings, self.scenario.fleet if self.scenario.robots else own_bounds(robots[0].body))

    # -- rendering -----------------------------------------------------------------------------

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gymnasium.logger.warn("render() without render_mode='rgb_array' draws nothing")
            return None
        from mjnav.render import Playback, VideoOptions

        if self._playback is None:
            self._playback = Playback(self.sim.scene, self.render_options or VideoOptions()).__enter__()
        frame: np.ndarray = self._playback.render(self.sim.time, self.sim.world.poses(), np.empty((0, 2), int))
        return frame

    def _close_playback(self) -> None:
        if self._playback is not None:
            self._playback.__exit__(None, None, None)
            self._playback = None

    def close(self) -> None:
        self._close_playback()
        self.sim.close()
