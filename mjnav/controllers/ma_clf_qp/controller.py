"""The registered `ma-clf-qp` controller: thin, its groups are decided by `Decider`."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from mjnav.controllers.base import (
    Controller,
    Decision,
    GroupDecider,
    Observation,
    Observations,
    Split,
    goal_wider_than_lookahead,
    register,
)
from mjnav.controllers.ma_clf_qp.decider import Decider
from mjnav.controllers.ma_clf_qp.paper import PaperDecider
from mjnav.controllers.ma_clf_qp.settings import PARAMS, Settings, own_bounds, sensing_needs
from mjnav.spec import FleetBounds, RobotBody, RobotSpec


@register("ma-clf-qp")
class MaClfQp(Controller):
    """MA-CLF-QP with the braking-aware safety filter and the give-way rule: a minimum-effort QP
    with a CLF on the look-ahead point and, for every sensed agent and obstacle, rows that
    braking always satisfies."""

    PARAMS = PARAMS

    @classmethod
    def profile(cls, config: dict[str, Any]) -> str:
        """The filter's model (`filter`) is the ramp; the paper propagates held commands."""
        return "hold" if config["preset"] == "paper" else "ramp"

    def __init__(self, body: RobotBody, config: dict[str, Any], period: float, seed: int = 0) -> None:
        super().__init__(body, config, period, seed)
        self._alone: GroupDecider | None = None

    def reset(self) -> None:
        self._alone = None

    @classmethod
    def check_robot(cls, robot: RobotSpec) -> tuple[str, str] | None:
        return goal_wider_than_lookahead(robot)

    @classmethod
    def check_in_fleet(cls, robot: RobotSpec, fleet: FleetBounds, period: float) -> tuple[str, str] | None:
        params = robot.controller.params  # parsed: every declared parameter, defaults filled in
        if params["short_range"] == "allow" or params["preset"] == "paper":
            return None
        needs = sensing_needs(robot.body, robot.controller.safety_radius, robot.controller.obstacle_margin,
                              robot.sensor, period, fleet)
        binding = max(needs, key=lambda kind: needs[kind])
        if robot.sensor.radius >= needs[binding]:
            return None
        return "radius", (f"<sensor radius=\"{robot.sensor.radius:g}\"> is below the {needs[binding]:.3f} m the safety "
                          f"guarantee needs for {binding} (r or the clearance, both stopping distances at top speed "
                          f"and what a period plus the sensor's latency and errors close); raise it, or set "
                          f"<controller short_range=\"allow\"> to run without the guarantee")

    @classmethod
    def group(cls, controllers: Sequence[Controller]) -> GroupDecider:
        ours = [c for c in controllers if isinstance(c, MaClfQp)]
        if len(ours) != len(controllers):
            raise TypeError("a group of ma-clf-qp robots holds only ma-clf-qp controllers")
        paper = np.array([c.config["preset"] == "paper" for c in ours])
        parts: list[tuple[np.ndarray, GroupDecider]] = []
        for rows, decider in ((np.flatnonzero(~paper), Decider), (np.flatnonzero(paper), PaperDecider)):
            if len(rows):
                chosen = [ours[i] for i in rows]
                settings = Settings.of([c.body for c in chosen], [c.config for c in chosen], ours[0].period)
                # outside a scenario (no declared bounds in the observations) a robot knows only itself
                parts.append((rows, Decider(settings, own_bounds(chosen[0].body)) if decider is Decider
                              else PaperDecider(settings)))
        return parts[0][1] if len(parts) == 1 else Split(parts)

    def decide(self, obs: Observation) -> Decision:
        """This robot alone: a group of one."""
        if self._alone is None:
            self._alone = type(self).group([self])
        return self._alone.decide(Observations.stack([obs]))[0].robot(0)
