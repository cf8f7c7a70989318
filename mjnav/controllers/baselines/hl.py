"""`hl`: navground's HL, the human-like heuristic (Guzzi et al. 2013)."""

from __future__ import annotations

import math
from typing import ClassVar

from mjnav.controllers.base import register
from mjnav.controllers.baselines.navground import COMMON, NavgroundBehavior
from mjnav.params import Param, in_range, non_negative, positive

OWN: dict[str, Param] = {
    "tau": Param("float", 0.125, "navground's tau: relaxation time towards the desired velocity", positive,
                 unit="s"),
    "eta": Param("float", 0.5, "navground's eta: time to collision it keeps", positive, unit="s"),
    "aperture": Param("float", math.pi, "navground's aperture: the angle of directions considered", positive,
                      unit="rad"),
    "resolution": Param("int", 101, "navground's resolution: directions sampled", in_range(1, 10_000)),
    "barrier_angle": Param("float", math.pi / 2, "navground's barrier_angle", non_negative, unit="rad"),
    "epsilon": Param("float", 0.0, "navground's epsilon", non_negative),
}


@register("hl")
class Hl(NavgroundBehavior):
    """navground's HL behaviour (optional extra: mjnav[baselines])."""

    BEHAVIOR = "HL"
    OWN = OWN
    PARAMS: ClassVar[dict[str, Param]] = {**COMMON, **OWN}
