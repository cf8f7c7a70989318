"""preset="paper": MA-CLF-QP exactly as the paper states it, and nothing else.

Khan, Baranwal, Sukumar, AAMAS 2024, Definition 1 and Algorithm 1: every robot, every step,

    min |u|^2   s.t.   L_g h(X_p) u <= -alpha h(X_p)                      (5b, hard)
                       lin(|x~_i - x~_j|) >= r   for every sensed agent j   (5c)
                       u in U

with h the goal's ellipse (its own axes) round the look-ahead point X_p, x~ = x + x' dt the state
propagated one control period, the neighbour's with its sensed velocity, and (4) linearised around
this robot's previous solution (one SCP iterate a step, as Algorithm 1 runs it). The first step
omits (5c) (Algorithm 1, line 3). The paper does not give U; with the wheel limits as U the hard CLF
is infeasible whenever the goal is far (h large), so U is the plane and the wheels saturate at their
limit as any command does. The paper says nothing of an infeasible QP: the robot is
commanded to stop and the step counts as FAILED. It has no static obstacles either: the one
addition is that an obstacle's closest point enters (5c) as a still agent at the clearance, so
that a map does not void the comparison. No braking, no wheel acceleration limit, no aim rule.
"""

from __future__ import annotations

import numpy as np

from mjnav.controllers import smallqp
from mjnav.controllers.base import FAILED, SOLVED, Decisions, GroupDecider, Observations
from mjnav.controllers.ma_clf_qp.decider import clf_row, nearest
from mjnav.controllers.ma_clf_qp.filter import nearest_obstacles
from mjnav.controllers.ma_clf_qp.settings import Settings


class PaperDecider(GroupDecider):
    """A group of robots running the paper's MA-CLF-QP; keeps each robot's previous solution."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.reset()

    def reset(self) -> None:
        self.u_prev = np.zeros((len(self.settings), 2))
        self.first = True

    def decide(self, obs: Observations) -> tuple[Decisions, np.ndarray | None]:
        s = self.settings
        obs = nearest(obs, s.max_neighbors)
        c, b = clf_row(s, obs, obs.goal, obs.goal_axes, kappa=np.zeros(len(s)))
        if self.first:
            G, H = np.zeros((len(s), 1, 2)), np.full((len(s), 1), np.inf)
        else:
            G, H = propagated_rows(s, obs, self.u_prev)
        u, _, ok = smallqp.solve(G, H, c, b, 1.0, hard=True)
        u = np.where(ok[:, None], u, 0.0)
        self.u_prev, self.first = u, False
        n = len(u)
        decisions = Decisions(v=s.wheel_radius * u[:, 0] / 2, omega=s.wheel_radius * u[:, 1] / s.track,
                              status=np.where(ok, SOLVED, FAILED).astype(np.int8), solve_us=np.zeros(n),
                              iterations=np.ones(n, int), clf_slack=np.zeros(n),
                              unknown_readings=np.zeros(n, int), aim_rule=np.zeros(n, np.int8))
        return decisions, None


def propagated_rows(s: Settings, obs: Observations, u_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(4)-(5c) as rows G u <= H: |x~_i - x~_j| linearised round u_prev is at least r (or the clearance)."""
    dt = s.period
    yaw = obs.pose[:, 2]
    # d x~_i / d u: the centre moves R u1 / 2 along the heading for dt; u2 turns it, not moving it in one Euler step
    jac = np.zeros((len(s), 2, 2))
    jac[:, 0, 0], jac[:, 1, 0] = dt * s.wheel_radius / 2 * np.cos(yaw), dt * s.wheel_radius / 2 * np.sin(yaw)
    mine = obs.pose[:, :2] + np.einsum("nij,nj->ni", jac, u_prev)
    velocity = np.where(np.isfinite(obs.neighbor_velocities), obs.neighbor_velocities, 0.0)
    theirs = obs.neighbor_positions + velocity * dt
    clearance = np.where(np.isfinite(obs.neighbor_clearance), obs.neighbor_clearance, s.safety_radius[:, None])
    points, bound = [theirs], [clearance]
    valid = [obs.valid & np.all(np.isfinite(obs.neighbor_positions), axis=2)]
    for extra in obstacle_points(s, obs):
        points.append(extra[0])
        bound.append(extra[1])
        valid.append(extra[2])
    others, radius, ok = np.concatenate(points, axis=1), np.concatenate(bound, axis=1), np.concatenate(valid, axis=1)
    delta = mine[:, None, :] - np.where(ok[..., None], others, 0.0)
    distance = np.maximum(np.linalg.norm(delta, axis=2), 1e-12)
    grad = np.einsum("nij,nki->nkj", jac, delta / distance[..., None])  # (d x~_i / d u)^T unit(delta)
    # |delta| + grad . (u - u_prev) >= r   <=>   -grad . u <= |delta| - r - grad . u_prev
    H = distance - radius - np.einsum("nkj,nj->nk", grad, u_prev)
    return np.where(ok[..., None], -grad, 0.0), np.where(ok, H, np.inf)


def obstacle_points(s: Settings, obs: Observations) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Each robot's sensed obstacles as their closest points (still), kept at the clearance."""
    surface, _, valid = nearest_obstacles(s, obs)
    if not valid.shape[1]:
        return []
    return [(surface, np.where(valid, s.clearance[:, None], 0.0), valid)]
