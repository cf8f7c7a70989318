"""`social-force`: navground's social force model (Helbing and Molnar 1995)."""

from __future__ import annotations

from typing import ClassVar

from mjnav.controllers.base import register
from mjnav.controllers.baselines.navground import COMMON, NavgroundBehavior
from mjnav.params import Param, non_negative, positive

OWN: dict[str, Param] = {
    "tau": Param("float", 0.5, "navground's tau: relaxation time towards the desired velocity", positive, unit="s"),
    "v_a": Param("float", 2.1, "navground's v_a: the neighbours' potential amplitude", non_negative),
    "v_r": Param("float", 0.3, "navground's v_r: the neighbours' potential length scale", positive, unit="m"),
    "u_a": Param("float", 10.0, "navground's u_a: the obstacles' potential amplitude", non_negative),
    "u_r": Param("float", 0.2, "navground's u_r: the obstacles' potential length scale", positive, unit="m"),
    "phi": Param("float", 1.75, "navground's phi: half the field of sight", positive, unit="rad"),
    "c": Param("float", 0.5, "navground's c: the weight of forces out of sight", non_negative),
    "step_duration": Param("float", 1.0, "navground's step_duration", positive, unit="s"),
}


@register("social-force")
class SocialForce(NavgroundBehavior):
    """navground's social force behaviour (optional extra: mjnav[baselines])."""

    BEHAVIOR = "SocialForce"
    OWN = OWN
    PARAMS: ClassVar[dict[str, Param]] = {**COMMON, **OWN}
