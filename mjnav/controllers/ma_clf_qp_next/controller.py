"""The registered `ma-clf-qp-next` controller: thin, its groups are decided by `Decider`."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from mjnav.controllers.base import (
    Controller,
    Decision,
    GroupDecider,
    Observation,
    Observations,
    goal_wider_than_lookahead,
    register,
)
from mjnav.controllers.ma_clf_qp_next.decider import Decider
from mjnav.controllers.ma_clf_qp_next.settings import PARAMS, Settings, own_bounds
from mjnav.spec import RobotBody, RobotSpec


@register("ma-clf-qp-next")
class MaClfQpNext(Controller):
    """MA-CLF-QP with the braking-aware safety filter and the give-way rule (issue 21, in progress):
    a minimum-effort QP with a CLF on the look-ahead point and, for every sensed agent and
    obstacle, rows that braking always satisfies. Not yet the default: `ma-clf-qp` is."""

    PARAMS = PARAMS

    def __init__(self, body: RobotBody, config: dict[str, Any], period: float, seed: int = 0) -> None:
        super().__init__(body, config, period, seed)
        self._alone: GroupDecider | None = None

    def reset(self) -> None:
        self._alone = None

    @classmethod
    def check_robot(cls, robot: RobotSpec) -> tuple[str, str] | None:
        return goal_wider_than_lookahead(robot)

    @classmethod
    def group(cls, controllers: Sequence[Controller]) -> GroupDecider:
        ours = [c for c in controllers if isinstance(c, MaClfQpNext)]
        if len(ours) != len(controllers):
            raise TypeError("a group of ma-clf-qp-next robots holds only ma-clf-qp-next controllers")
        settings = Settings.of([c.body for c in ours], [c.config for c in ours], ours[0].period)
        # outside a scenario (no declared bounds in the observations) a robot knows only itself
        return Decider(settings, own_bounds(ours[0].body))

    def decide(self, obs: Observation) -> Decision:
        """This robot alone: a group of one."""
        if self._alone is None:
            self._alone = type(self).group([self])
        return self._alone.decide(Observations.stack([obs]))[0].robot(0)
