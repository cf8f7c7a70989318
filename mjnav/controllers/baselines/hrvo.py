"""`hrvo`: navground's HRVO, hybrid reciprocal velocity obstacles (Snape et al. 2011)."""

from __future__ import annotations

from typing import ClassVar

from mjnav.controllers.base import register
from mjnav.controllers.baselines.navground import COMMON, NavgroundBehavior
from mjnav.params import Param, in_range, non_negative

OWN: dict[str, Param] = {
    "uncertainty_offset": Param("float", 0.0, "navground's uncertainty_offset: how much the velocity obstacles "
                                "are widened", non_negative),
    "max_neighbors": Param("int", 1000, "navground's max_neighbors: the nearest neighbours it considers",
                           in_range(1, 100_000)),
}


@register("hrvo")
class Hrvo(NavgroundBehavior):
    """navground's HRVO behaviour (optional extra: mjnav[baselines])."""

    BEHAVIOR = "HRVO"
    OWN = OWN
    PARAMS: ClassVar[dict[str, Param]] = {**COMMON, **OWN}
