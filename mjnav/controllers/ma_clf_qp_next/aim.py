"""Where each robot's CLF aims: the goal, moved by the aim rules in one declared order.

`AIM_RULES` is the order: each rule sees the aim the rules before it set and may replace it;
the last rule that did is recorded per robot and step (`Decisions.aim_rule`, the codes below).
The safety rows never depend on the aim: a rule can only change where a robot wants to go.

- `route` (the static-map planner): on a map with obstacles, the carrot of a cost-to-go field
  round them (`mjnav.routes`).
- `give_way` (the liveness rule): the right-hand rule with a deterministic priority. As the slack
  to an agent ahead (what both robots of a pair compute alike: `filter.agents`) falls below what
  a robot needs to turn a quarter turn while both close at top speed, its aim swings right, up to a
  quarter turn, as far as the map leaves room for. When the braking discs of a pair touch, the
  robot of lower priority backs away from the other, in the direction that loosens its tightest
  touching constraints (right and back first), as the map allows. Priority: the robot in front of
  a queue goes first (one behind the other's heading yields), face to face the lower index; movers
  have the way over every robot (a robot on a mover's line steps off it). A deadlock is an
  equilibrium of attraction to the goal and the rows (Grover et al.); the priority breaks its
  symmetry, the right turn makes the passing side the same for everyone (as the right-hand rule of
  Zhou et al.'s buffered Voronoi cells does), and a robot parked on its goal makes way by the same rule.
- `slide_along_obstacles`: held against an obstacle the aim pulls into, the aim slides along it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mjnav.controllers.base import Observations
from mjnav.controllers.ma_clf_qp_next.filter import Agents
from mjnav.controllers.ma_clf_qp_next.settings import Settings, stopping_radius
from mjnav.routes import Route
from mjnav.spec import FleetBounds

GOAL, ROUTE, GIVE_WAY, SLIDE = 0, 1, 2, 3  # `Decisions.aim_rule` codes


@dataclass
class Aim:
    """The aim of every robot of a group as the rules build it, and who set it."""

    target: np.ndarray  # (n, 2)
    rule: np.ndarray  # (n,) int8


@dataclass
class Memory:
    """What the aim rules remember of each robot between steps."""

    routes: list[Route | None]  # planned once per goal

    @classmethod
    def empty(cls, n: int) -> Memory:
        return cls([None] * n)


@dataclass
class Context:
    settings: Settings
    obs: Observations
    agents: Agents
    bounds: FleetBounds
    state: Memory


def route(ctx: Context, aim: Aim) -> None:
    """The carrot along the route on the static map, for robots with one."""
    obs, s = ctx.obs, ctx.settings
    for i in np.flatnonzero(s.route & (obs.map_counts > 0)):
        static = obs.static_map[i]
        assert static is not None
        planned = ctx.state.routes[i]
        if planned is None or not np.array_equal(planned.goal, obs.goal[i]):
            planned = ctx.state.routes[i] = Route(
                static, obs.pose[i, :2], obs.goal[i], s.clearance[i] + s.body_radius[i] / 2,
                float(s.route_resolution()[i]), 20 * float(s.body_radius[i]))
        if planned.reachable(obs.pose[i, :2]):
            target = planned.target(obs.pose[i, :2])
            if not np.array_equal(target, obs.goal[i]):
                aim.target[i], aim.rule[i] = target, ROUTE


def give_way(ctx: Context, aim: Aim) -> None:
    """The right-hand rule: the aim swings right, up to a quarter turn, as the slack to agents ahead runs out.

    An agent is ahead when it lies in the half-plane towards the aim and nearer than the aim. The
    swing is (pi / 2) (1 - s / W) for the tightest of them, s the pair's slack and W the slack at
    which a robot closing on it at both top speeds still has time to turn a quarter turn before
    their stopping discs meet (`Settings.swing_slack`). A robot on its goal has no way to go, so
    the way it faces is towards a robot coming at it (one whose front half-plane it is in): it
    swings right of that one and makes way; its CLF brings it back.
    """
    obs, a, s = ctx.obs, ctx.agents, ctx.settings
    position = obs.pose[:, :2]
    to_aim = aim.target - position
    dist = np.linalg.norm(to_aim, axis=1)
    toward = to_aim / np.maximum(dist, 1e-9)[:, None]
    reach = s.swing_slack(ctx.bounds)
    closeness = np.where(a.valid, np.clip(1.0 - a.slack / reach[:, None], 0.0, 1.0), 0.0)
    theirs = np.stack([np.cos(obs.neighbor_headings), np.sin(obs.neighbor_headings)], axis=-1)
    facing_me = np.einsum("nkj,nkj->nk", a.normal, theirs) > 0  # NaN heading (movers): False
    parked = on_goal(s, obs)
    coming = np.where(parked[:, None] & facing_me, closeness, 0.0)
    if coming.any():
        k = np.argmax(coming, axis=1)
        rows = np.flatnonzero(coming.max(axis=1) > 0)
        toward[rows] = -a.normal[rows, k[rows]]
        dist[rows] = np.inf
    in_front = np.einsum("nkj,nj->nk", a.normal, toward) < 0
    ahead = in_front & (np.linalg.norm(a.centre - position[:, None], axis=2) < dist[:, None])
    weight = np.where(ahead, closeness, 0.0).max(axis=1, initial=0.0)
    rows = np.flatnonzero(weight > 0)
    span = np.where(np.isfinite(dist[rows]), dist[rows], s.safety_radius[rows])
    turn = -np.pi / 2 * weight[rows]
    aim.target[rows] = position[rows] + span[:, None] * rotated(toward[rows], turn)
    aim.rule[rows] = GIVE_WAY
    for row in np.flatnonzero(knows_obstacles(ctx.obs)[rows]):
        # as far right as the map leaves room for: the full swing, half of it, or none
        robot = int(rows[row])
        for fraction in (1.0, 0.5, 0.0):
            target = position[robot] + span[row] * rotate(toward[robot], fraction * turn[row])
            if fraction == 0.0 or free(ctx, robot, target):
                break
        aim.target[robot] = target
    # braking discs touching: the robot of lower priority backs away from the other, in the direction
    # that loosens its tightest touching constraint fastest (robots and obstacles alike), right first
    touching = a.valid & (a.slack <= s.touch_slack[:, None])
    # priority: the one in front of a queue goes first (this robot is behind the other's heading);
    # face to face, the lower id
    behind = np.einsum("nkj,nkj->nk", a.normal, theirs) < 0
    # (touching, an agent in front is in the way however near the aim is)
    yields = in_front & a.shares & touching & (behind | (obs.neighbor_ids < obs.robot_ids[:, None]))
    for i in np.flatnonzero(yields.any(axis=1)):
        normals = [a.normal[i, touching[i]], *(out[None] for _, out in touched_obstacles(ctx, int(i)))]
        away = a.normal[i, np.argmin(np.where(yields[i], a.slack[i], np.inf))]
        directions = np.array([rotate(away, turn) for turn in ESCAPES])
        score = (directions @ np.vstack(normals).T).min(axis=1)
        best = int(np.argmax(score))  # the first of equals: the ESCAPES order
        if score[best] > 0:
            aim.target[i], aim.rule[i] = position[i] + s.safety_radius[i] * directions[best], GIVE_WAY
    off_movers_lines(ctx, aim)


def off_movers_lines(ctx: Context, aim: Aim) -> None:
    """Movers have the way: a robot on the line a mover walks along, within what it needs to get off it in
    time, aims at the nearer side of that line (the mover's right when on it), a swing reach beyond the
    mover's clearance plus its braking distance at top speed; the other side if the map leaves no room, else
    ahead of the mover along its line. The rows cannot make a robot flee (a mover may walk into a
    stopped robot); this aim keeps robots off movers' ways before it comes to that."""
    obs, a, s = ctx.obs, ctx.agents, ctx.settings
    velocity = np.where(np.isfinite(obs.neighbor_velocities), obs.neighbor_velocities, 0.0)
    speed = np.linalg.norm(velocity, axis=2)
    movers = a.valid & ~a.shares & np.isnan(obs.neighbor_headings) & (speed > 1e-6)
    if not movers.any():
        return
    along_unit = velocity / np.maximum(speed, 1e-12)[..., None]
    relative = obs.pose[:, None, :2] - a.centre
    along = np.einsum("nkj,nkj->nk", relative, along_unit)
    side = along_unit[..., 0] * relative[..., 1] - along_unit[..., 1] * relative[..., 0]  # > 0: on its left
    clearance = np.where(np.isfinite(obs.neighbor_clearance), obs.neighbor_clearance, s.safety_radius[:, None])
    need = clearance + stopping_radius(s.max_speed, s.braking)[:, None]
    reach = need + s.swing_reach[:, None] + speed * need / s.max_speed[:, None]
    threat = movers & (np.abs(side) < need) & (along > 0) & (along < reach)
    for i in np.flatnonzero(threat.any(axis=1)):
        k = int(np.argmin(np.where(threat[i], along[i], np.inf)))
        unit, left = along_unit[i, k], np.array([-along_unit[i, k, 1], along_unit[i, k, 0]])
        foot = a.centre[i, k] + along[i, k] * unit
        first = 1.0 if side[i, k] > 1e-3 else -1.0
        # aimed a swing reach beyond the line it must keep off, so the CLF does not settle short of it
        off = need[i, k] + s.swing_reach[i]
        candidates = [foot + first * off * left, foot - first * off * left,
                      obs.pose[i, :2] + s.swing_reach[i] * unit]
        target = next((c for c in candidates if free(ctx, int(i), c)), candidates[-1])
        aim.target[i], aim.rule[i] = target, GIVE_WAY


# from straight away from the robot given way to, positive to the right: right and back first
ESCAPES = np.radians([0.0, 22.5, -22.5, 45.0, -45.0, 67.5, -67.5, 90.0, -90.0])


def touched_obstacles(ctx: Context, i: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """(closest point, unit normal out of it) of each known obstacle robot i's braking disc touches."""
    s, position = ctx.settings, ctx.obs.pose[i, :2]
    touched = []
    for known in (ctx.obs.static_map[i], ctx.obs.obstacles[i]):
        if known is None or not len(known):
            continue
        surface, distance = known.nearest(position[None])
        if distance[0] - s.clearance[i] <= s.touch_slack[i]:
            out = position - surface[0]
            touched.append((surface[0], out / max(float(np.linalg.norm(out)), 1e-9)))
    return touched


def slide_along_obstacles(ctx: Context, aim: Aim) -> None:
    """A robot whose braking disc touches an obstacle while its aim pulls into it slides along the
    obstacle instead: it aims along the tangent of the closest point, on the aim's side, one swing
    reach on and out by the clearance plus its braking distance at top speed (where it can drive
    at full speed again). The same equilibrium as with robots, broken the same way (Grover et al.)."""
    obs, s = ctx.obs, ctx.settings
    for i in np.flatnonzero(knows_obstacles(obs)):
        toward = aim.target[i] - obs.pose[i, :2]
        pulled = [(point, out) for point, out in touched_obstacles(ctx, int(i)) if toward @ out < 0]
        if not pulled:
            continue
        point, out = pulled[0]
        tangent = np.array([-out[1], out[0]])
        tangent *= 1.0 if toward @ tangent >= 0 else -1.0
        standoff = s.clearance[i] + float(s.swing_reach[i] - s.safety_radius[i])
        aim.target[i], aim.rule[i] = point + standoff * out + s.swing_reach[i] * tangent, SLIDE


def on_goal(s: Settings, obs: Observations) -> np.ndarray:
    """(n,) whether the look-ahead point is inside its CLF ellipse (h <= 0): the robot has arrived."""
    yaw = obs.pose[:, 2]
    point = obs.pose[:, :2] + s.lookahead[:, None] * np.column_stack([np.cos(yaw), np.sin(yaw)])
    result: np.ndarray = np.sum(np.square((point - obs.goal) / s.clf_axes(obs.goal_axes)), axis=1) <= 1.0
    return result


def knows_obstacles(obs: Observations) -> np.ndarray:
    """(n,) whether a robot has a static map or senses an obstacle (only then can the map say no)."""
    result: np.ndarray = (obs.map_counts > 0) | (obs.obstacle_counts > 0)
    return result


def rotated(vectors: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """(n, 2) each vector turned by its angle (counter-clockwise)."""
    c, s = np.cos(angles), np.sin(angles)
    return np.column_stack([c * vectors[:, 0] - s * vectors[:, 1], s * vectors[:, 0] + c * vectors[:, 1]])


def rotate(vector: np.ndarray, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([c * vector[0] - s * vector[1], s * vector[0] + c * vector[1]])


def free(ctx: Context, i: int, target: np.ndarray) -> bool:
    """Whether the segment to `target` (its first swing reach, sampled every half clearance) keeps
    robot i's clearance from its static map and sensed obstacles, or at least never comes nearer
    to them than the robot already is (a robot held against a wall may still slide along it)."""
    start, clearance = ctx.obs.pose[i, :2], ctx.settings.clearance[i]
    offset = target - start
    length = min(float(np.linalg.norm(offset)), float(ctx.settings.swing_reach[i]))
    steps = np.arange(1, int(np.ceil(2 * length / clearance)) + 1) * (clearance / 2)
    points = start + np.minimum(steps, length)[:, None] * offset / max(float(np.linalg.norm(offset)), 1e-9)
    for known in (ctx.obs.static_map[i], ctx.obs.obstacles[i]):
        if known is not None and len(known):
            here = float(known.distance(start[None])[0])
            if known.distance(points).min() < min(clearance, here):
                return False
    return True


AIM_RULES: tuple[Callable[[Context, Aim], None], ...] = (route, give_way, slide_along_obstacles)


def aim(ctx: Context) -> Aim:
    """Every robot's aim after the rules, in their order."""
    result = Aim(np.array(ctx.obs.goal, dtype=float), np.zeros(len(ctx.obs), dtype=np.int8))
    for rule in AIM_RULES:
        rule(ctx, result)
    return result
