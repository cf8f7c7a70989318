"""`orca`: navground's ORCA (van den Berg et al. 2011), with its effective centre for the differential drive."""

from __future__ import annotations

from typing import ClassVar

from mjnav.controllers.base import register
from mjnav.controllers.baselines.navground import COMMON, NavgroundBehavior
from mjnav.params import Param, in_range, positive

OWN: dict[str, Param] = {
    # on, not navground's off: the fairest setting for a non-holonomic robot (Alonso-Mora et al. 2010)
    "effective_center": Param("bool", True, "navground's effective_center: ORCA on a point ahead of the wheel axis, "
                              "for non-holonomic kinematics (navground's default is off)"),
    "time_horizon": Param("float", 10.0, "navground's time_horizon: the velocity obstacles' horizon", positive,
                          unit="s"),
    "static_time_horizon": Param("float", 10.0, "navground's static_time_horizon: the same for static obstacles",
                                 positive, unit="s"),
    "max_neighbors": Param("int", 1000, "navground's max_neighbors: the nearest neighbours it considers",
                           in_range(1, 100_000)),
    "treat_obstacles_as_agents": Param("bool", True, "navground's treat_obstacles_as_agents: discs as still agents"),
}


@register("orca")
class Orca(NavgroundBehavior):
    """navground's ORCA behaviour, effective centre on (optional extra: mjnav[baselines])."""

    BEHAVIOR = "ORCA"
    OWN = OWN
    PARAMS: ClassVar[dict[str, Param]] = {**COMMON, **OWN}
