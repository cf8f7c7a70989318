"""`cbf`: the Robotarium's unicycle barrier certificate (Wang, Ames, Egerstedt, IEEE T-RO 2017), decentralised.

The Robotarium (`create_unicycle_barrier_certificate`) drives a point l ahead of each unicycle as a single
integrator and keeps h = |p_i - p_j|^2 - (r + 2 l)^2 >= 0 with dh/dt >= -gamma h^3 for every pair, the
centres then being at least r apart. It solves one QP for all robots; here every robot solves its own,
taking half of each pair's budget as Wang et al. split it between two cooperating robots,

    min |u - u_nom|^2   s.t.   -2 (p_i - p_j) . u <= gamma h^3 / 2      (a robot of its own kind)
                               -2 (p_i - p_j) . u <= gamma h^3 - 2 (p_i - p_j) . v_j   (anything else: the
                                                                        whole budget, its sensed velocity)

with u_nom the `go-to-goal` point controller. A neighbour of another kind, a mover or one whose heading is
unknown is kept r + l from the point (its centre, not a point ahead of it), a sensed obstacle's footprint
body + margin + l. The certificate is continuous-time (no braking or wheel-acceleration bound): it holds
only in the limit of a fast control rate. An infeasible step (a row already broken) stops the robot.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mjnav.controllers import smallqp
from mjnav.controllers.base import FAILED, SOLVED, Decisions, Observations, register
from mjnav.controllers.baselines.go_to_goal import PARAMS as GO_TO_GOAL
from mjnav.controllers.baselines.go_to_goal import Bodies, PointController, decisions, nominal, points, to_unicycle
from mjnav.params import Param, positive
from mjnav.spec import RobotBody

PARAMS: dict[str, Param] = {
    **GO_TO_GOAL,
    "barrier_gain": Param("float", 100.0, "gamma of dh/dt >= -gamma h^3 (the Robotarium's barrier_gain; h in m^2)",
                          positive, unit="1/(m^4 s)"),
}


class CbfBodies(Bodies):
    def __init__(self, bodies: list[RobotBody], configs: list[dict[str, Any]]) -> None:
        super().__init__(bodies, configs)
        self.gain_h = np.array([c["barrier_gain"] for c in configs], dtype=float)
        self.reach = np.array([b.body_radius + c["obstacle_margin"] for b, c in zip(bodies, configs, strict=True)])
        self.safety_radius = np.array([c["safety_radius"] for c in configs], dtype=float)


@register("cbf")
class Cbf(PointController):
    """The Robotarium's unicycle barrier certificate on a go-to-goal nominal, each robot its own QP."""

    PARAMS = PARAMS
    BODIES = CbfBodies

    @classmethod
    def decide_group(cls, obs: Observations, s: Bodies) -> Decisions:
        assert isinstance(s, CbfBodies)
        u_nom = nominal(obs, s)
        rows = np.concatenate([agent_rows(obs, s), obstacle_rows(obs, s)], axis=1)
        G, H = rows[..., :2], rows[..., 2]
        norm = np.linalg.norm(G, axis=2)
        safe = norm > 1e-12
        G = np.where(safe[..., None], G / np.where(safe, norm, 1.0)[..., None], 0.0)
        H = np.where(safe, H / np.where(safe, norm, 1.0), np.inf)
        u, ok = smallqp.project(u_nom, G, H)
        u = np.where(ok[:, None], u, 0.0)
        v, omega = to_unicycle(obs, s, u)
        return decisions(v, omega, np.where(ok, SOLVED, FAILED).astype(np.int8))


def agent_rows(obs: Observations, s: CbfBodies) -> np.ndarray:
    """(n, k, 3) rows [G | H] of the sensed agents."""
    p = points(obs, s)
    l_ = s.lookahead[:, None]
    known = np.isfinite(obs.neighbor_headings) & obs.neighbor_cooperative
    ahead = np.stack([np.cos(obs.neighbor_headings), np.sin(obs.neighbor_headings)], axis=2)
    theirs = obs.neighbor_positions + np.where(known[..., None], l_[..., None] * np.nan_to_num(ahead), 0.0)
    clearance = np.where(np.isfinite(obs.neighbor_clearance), obs.neighbor_clearance, s.safety_radius[:, None])
    reach = clearance + np.where(known, 2 * l_, l_)
    e = p[:, None, :] - theirs
    h = np.einsum("nki,nki->nk", e, e) - reach**2
    budget = s.gain_h[:, None] * h**3
    velocity = np.nan_to_num(obs.neighbor_velocities)
    bound = np.where(obs.neighbor_cooperative, budget / 2, budget - 2 * np.einsum("nki,nki->nk", e, velocity))
    usable = obs.valid & np.all(np.isfinite(obs.neighbor_positions), axis=2)
    rows = np.concatenate([-2 * e, bound[..., None]], axis=2)
    rows[~usable] = (0.0, 0.0, np.inf)
    return rows


def obstacle_rows(obs: Observations, s: CbfBodies) -> np.ndarray:
    """(n, m, 3) rows [G | H] of each robot's sensed obstacles (padded with rows that never bind)."""
    p = points(obs, s)
    m = int(obs.obstacle_counts.max(initial=0))
    rows = np.tile(np.array([0.0, 0.0, np.inf]), (len(p), m, 1))
    for i, sensed in enumerate(obs.obstacles):
        if sensed is None or not len(sensed):
            continue
        surface, distance = sensed.closest(p[i])
        # d(d^2)/dt = 2 sign(d) (p - q) . u: inside a footprint (d < 0) the normal points the other way
        e = (p[i] - surface) * np.where(distance < 0, -1.0, 1.0)[:, None]
        h = distance * np.abs(distance) - (s.reach[i] + s.lookahead[i]) ** 2
        rows[i, : len(sensed), :2] = -2 * e
        rows[i, : len(sensed), 2] = s.gain_h[i] * h**3
    return rows
