"""`potential-field`: attraction to the goal, repulsion from every sensed agent and obstacle (Khatib 1986).

A plugin controller is a `mjnav.controllers.Controller` subclass registered under a name: it declares its
XML attributes (`PARAMS`) and turns its own `Observation` into a `Decision` (v, omega) every control step.
"""

from __future__ import annotations

import math

import numpy as np

from mjnav.controllers import Controller, Decision, Observation, register
from mjnav.params import Param, positive


@register("potential-field")
class PotentialField(Controller):
    """Goal attraction plus repulsion within `influence` of each sensed agent and obstacle."""

    PARAMS = {
        "gain": Param("float", 1.0, "attraction: desired velocity per metre to the goal", positive, unit="1/s"),
        "repulsion": Param("float", 0.3, "repulsion strength", positive, unit="m^2/s"),
        "influence": Param("float", 0.8, "range of the repulsion beyond the clearance", positive, unit="m"),
    }

    def decide(self, obs: Observation) -> Decision:
        c = self.config
        position, yaw = obs.pose[:2], float(obs.pose[2])
        wanted = c["gain"] * (obs.goal - position)
        clearance = obs.neighbor_clearance if obs.neighbor_clearance is not None else np.full(
            len(obs.neighbor_ids), c["safety_radius"])
        for other, keep in zip(obs.neighbor_positions, clearance, strict=True):
            if np.all(np.isfinite(other)):
                wanted += self._push(position - other, float(keep))
        if obs.obstacles is not None and len(obs.obstacles):
            surface, _ = obs.obstacles.closest(position)
            for point in surface:
                wanted += self._push(position - point, self.body.body_radius + c["obstacle_margin"])
        speed = min(float(np.linalg.norm(wanted)), self.body.max_speed)
        heading_error = math.atan2(wanted[1], wanted[0]) - yaw
        heading_error = math.atan2(math.sin(heading_error), math.cos(heading_error))
        omega = 4.0 * heading_error
        v = speed * max(math.cos(heading_error), 0.0)
        # both wheels within their limit, the turn kept
        scale = min(1.0, self.body.max_wheel_speed * self.body.wheel_radius
                    / max(abs(v) + abs(omega) * self.body.track_width / 2, 1e-9))
        return Decision(v=v * scale, omega=omega * scale)

    def _push(self, offset: np.ndarray, keep: float) -> np.ndarray:
        distance = float(np.linalg.norm(offset))
        gap = distance - keep
        if distance < 1e-9 or gap > self.config["influence"]:
            return np.zeros(2)
        strength = self.config["repulsion"] * (1.0 / max(gap, 0.02) - 1.0 / self.config["influence"])
        return strength * offset / distance
