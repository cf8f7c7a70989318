"""Where each robot's CLF aims: the goal, moved by the aim rules in one declared order.

`AIM_RULES` is the order: each rule sees the aim the rules before it set and may replace it;
the last rule that did is recorded per robot and step (`Decisions.aim_rule`, the codes below).
The safety rows never depend on the aim: a rule can only change where a robot wants to go.

- `route` (the static-map planner): on a map with obstacles, the carrot of a cost-to-go field
  round them (`mjnav.routes`).
- `give_way` (the liveness rule): the right-hand rule with a deterministic priority. A robot whose
  straight drive at top speed would come nearer an agent than the pair's room allows (the collision
  cone of a velocity obstacle, Fiorini and Shiller 1998) turns its aim by the least angle that
  clears every agent and the map, right first, left only where no right turn up to a quarter turn
  clears (`swing`). A robot no turn clears is in a deadlock (an equilibrium of the attraction to the
  goal and the rows, Grover et al.), and only then the priority decides: when the braking discs of a
  pair touch, the robot of lower priority gives way, and goes on giving way until the pair's slack
  is back at the swing's reach: it gets off the line of a moving robot, and backs away from a
  stopped one in the direction that loosens its touching constraints (right and back first).
  Priority: the robot in front of a queue goes first (one behind the heading of a moving robot
  yields), face to face (or stopped, or with the heading unknown) the lower index. Movers have the
  way over every robot, and a robot on its goal gives way to robots of its kind coming at it: both
  get off the line of the one with the way (`off_lines`); one whose braking disc touches its own (wherever
  it heads, moving or held still beside it by the rows) it backs away from. The right turn first makes the passing
  side the same for both of a pair met head on (as the right-hand rule of Zhou et al.'s buffered
  Voronoi cells does). A stretch of the route too narrow for two to pass abreast is decided before
  either robot enters it, by the same priority and the same rule: the robot nearer its middle (or in
  it) has the way, and the other gets off its line (`passage_contenders`).
- `slide_along_obstacles`: held against an obstacle the aim pulls into, the aim slides along it;
  pushed inside an obstacle's clearance, the aim points straight out of it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mjnav import jit, passages
from mjnav.controllers.base import Observations
from mjnav.controllers.ma_clf_qp.filter import Agents, maximum, minimum
from mjnav.controllers.ma_clf_qp.settings import Settings, stopping_radius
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
    yielding_to: np.ndarray  # (n,) id of the robot each one gives way to (-1: none)

    @classmethod
    def empty(cls, n: int) -> Memory:
        return cls([None] * n, np.full(n, -1, dtype=np.int64))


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
    """The right-hand rule with a deterministic priority: swing right of agents in the way, give way
    to a robot of higher priority when the braking discs touch, keep off the lines of those with the way."""
    obs, a, s = ctx.obs, ctx.agents, ctx.settings
    toward, dist = _direction(obs, aim.target)
    theirs = np.stack([np.cos(obs.neighbor_headings), np.sin(obs.neighbor_headings)], axis=-1)
    n, k = a.valid.shape
    velocity, closeness, speed = np.empty((n, k, 2)), np.empty((n, k)), np.empty((n, k))
    facing_me, behind, in_front, touching, moving = (np.empty((n, k), dtype=np.bool_) for _ in range(5))
    _relations(a.normal, theirs, toward, a.valid, a.slack, s.touch_slack, s.swing_slack(ctx.bounds),
               obs.neighbor_velocities, s.braking * s.period, velocity, closeness, speed, facing_me, behind, in_front,
               touching, moving)
    passes = swing(ctx, aim, toward, dist, velocity, touching)
    arrived = on_goal(s, obs)[:, None] & a.shares
    # a robot on its goal gives way to a robot of its kind whose braking disc touches its own
    yields = giving_way(ctx, in_front, behind & moving, touching, closeness, arrived)
    yields &= ~passes[:, None] | arrived
    back_away(ctx, aim, yields & (~moving | arrived), touching)
    movers = a.valid & ~a.shares & np.isnan(obs.neighbor_headings) & moving
    # a robot on its goal has nowhere to go: every robot coming at it within the swing's reach has the way
    coming = arrived & facing_me & (closeness > 0)
    line = np.where((coming & ~moving)[..., None], theirs, velocity)
    contends, through = passage_contenders(ctx, theirs)
    line = np.where(contends[..., None], -through[:, None, :], line)
    off_lines(ctx, aim, movers | (yields & moving & ~arrived) | coming | contends, line, speed, touching)


def passage_contenders(ctx: Context, theirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n, k) the robots each one leaves the narrow stretch of its route ahead to, and (n, 2) its
    way through that stretch: the priority of a passage too narrow for two to pass abreast at top
    speed (the way across under 2 (clearance + r / 2 + b(v_max))), decided before either enters it.

    A robot of the same kind contends for it from the other side when it stands in the stretch and
    does not go this robot's way through, or when it is beyond the stretch's middle facing it; it has
    the stretch first when it is in it, or nearer its middle (within both readings' error: the
    lower id). The robot that has it not gets off its line (`off_lines`), as from any robot with the way."""
    obs, a, s = ctx.obs, ctx.agents, ctx.settings
    contends, through = np.zeros(a.valid.shape, dtype=bool), np.zeros((len(obs), 2))
    for i, planned in enumerate(ctx.state.routes):
        if planned is None or not s.route[i] or not planned.reachable(obs.pose[i, :2]):
            continue
        rho = float(s.passage_rho[i])
        ahead = passages.passage_ahead(planned, obs.pose[i, :2], rho, float(s.passage_lookahead[i]))
        others = np.flatnonzero(a.valid[i] & a.shares[i])
        if ahead is None or ahead.inside or not len(others):
            continue
        through[i] = ahead.direction
        offset = a.centre[i, others] - ahead.middle
        distance = np.linalg.norm(offset, axis=1)
        inside = passages.in_stretch(planned.grid, rho, ahead, a.centre[i, others])
        with_us = np.nan_to_num(obs.neighbor_velocities[i, others]) @ ahead.direction > s.braking[i] * s.period
        facing = np.nan_to_num(np.sum(theirs[i, others] * -offset, axis=1)) > 0
        beyond = (offset @ ahead.direction > 0) & facing
        own = float(np.linalg.norm(obs.pose[i, :2] - ahead.middle))
        tie = 2 * obs.position_error[i] + s.touch_slack[i]
        lower = obs.neighbor_ids[i, others] < obs.robot_ids[i]
        nearer = (distance < own - tie) | ((np.abs(distance - own) <= tie) & lower)
        contends[i, others] = (inside & ~with_us) | (beyond & nearer)
    return contends, through


def _relations(normal: np.ndarray, theirs: np.ndarray, toward: np.ndarray, valid: np.ndarray, slack: np.ndarray,
               touch: np.ndarray, reach: np.ndarray, sensed_velocity: np.ndarray, still: np.ndarray,
               velocity: np.ndarray, closeness: np.ndarray, speed: np.ndarray, facing_me: np.ndarray,
               behind: np.ndarray, in_front: np.ndarray, touching: np.ndarray, moving: np.ndarray) -> None:
    """`give_way`'s view of each sensed agent (n, k), robot by robot: its velocity (unknown: 0), speed and
    whether it moves (faster than `still`, what braking sheds in a period), whether it heads at this
    robot or away (a NaN heading, movers and unknown: neither), whether it is in front (against the aim),
    whether the braking discs touch, and how close the pair's slack is to the swing's reach (0-1)."""
    for i in range(valid.shape[0]):
        for j in range(valid.shape[1]):
            vx, vy = sensed_velocity[i, j, 0], sensed_velocity[i, j, 1]
            vx, vy = (vx if math.isfinite(vx) else 0.0), (vy if math.isfinite(vy) else 0.0)
            velocity[i, j, 0], velocity[i, j, 1] = vx, vy
            speed[i, j] = math.sqrt(vx * vx + vy * vy)
            moving[i, j] = speed[i, j] > still[i]
            along = normal[i, j, 0] * theirs[i, j, 0] + normal[i, j, 1] * theirs[i, j, 1]
            facing_me[i, j], behind[i, j] = along > 0, along < 0
            in_front[i, j] = normal[i, j, 0] * toward[i, 0] + normal[i, j, 1] * toward[i, 1] < 0
            touching[i, j] = valid[i, j] and slack[i, j] <= touch[i]
            closeness[i, j] = minimum(maximum(1.0 - slack[i, j] / reach[i], 0.0), 1.0) if valid[i, j] else 0.0


_relations = jit.njit(_relations)


def _direction(obs: Observations, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n, 2) unit vectors towards the targets and (n,) their distances."""
    to_aim = target - obs.pose[:, :2]
    dist = np.linalg.norm(to_aim, axis=1)
    return to_aim / np.maximum(dist, 1e-9)[:, None], dist


# turns of the aim tried, in order: right first, the least first, then left (counter-clockwise positive)
SWINGS = np.radians(np.concatenate([-np.arange(0.0, 91.0, 7.5), np.arange(7.5, 91.0, 7.5)]))


def swing(ctx: Context, aim: Aim, toward: np.ndarray, dist: np.ndarray, velocity: np.ndarray,
          touching: np.ndarray) -> np.ndarray:
    """The right-hand rule; returns (n,) whether each robot's aim passes every agent.

    The aim turns by the least angle in `SWINGS` (right first) whose straight drive at top speed
    clears every agent nearer than the aim by the pair's room d - s (r, both braking discs and the
    estimate's error: `filter.agents`) while the agents keep their velocity, and that the map leaves
    free. Where none clears, the aim takes the least blocked turn that does not press into a
    touching disc (or stays), and the robot is stuck: `giving_way` decides who goes."""
    obs, a, s = ctx.obs, ctx.agents, ctx.settings
    position = obs.pose[:, :2]
    n, turns = len(obs), len(SWINGS)
    heading, margin, presses = np.empty((n, turns, 2)), np.empty((n, turns)), np.empty((n, turns), dtype=np.bool_)
    _swing_margins(position, a.centre, a.slack, a.valid, a.normal, touching, toward, dist, velocity, s.max_speed,
                   np.cos(SWINGS), np.sin(SWINGS), heading, margin, presses)
    clear = margin > 0  # touching (margin 0 at best) is not passing
    # none clear: the least blocked (the least turn of equals) that does not press into a touching disc
    best = np.argmax(np.where(presses, -np.inf, margin), axis=1)
    fallback = ~clear.any(axis=1) & ~presses[np.arange(len(best)), best]
    clear[np.arange(len(best)), best] |= fallback
    maps = knows_obstacles(obs)
    passes = margin[:, 0] > 0
    plain = np.flatnonzero(~passes & ~maps & clear.any(axis=1))  # the first clear turn: nothing else to check
    first = np.argmax(clear[plain], axis=1)
    aim.target[plain], aim.rule[plain] = position[plain] + dist[plain, None] * heading[plain, first], GIVE_WAY
    passes[plain] = margin[plain, first] > 0
    for robot in np.flatnonzero(~passes & maps):  # the first clear turn the map leaves free
        tried = np.flatnonzero(clear[robot])
        targets = position[robot] + dist[robot] * heading[robot, tried]
        ok = free_all(ctx, int(robot), targets)
        tried, targets = tried[ok], targets[ok]
        if len(tried):
            aim.target[robot], aim.rule[robot] = targets[0], GIVE_WAY
            passes[robot] = margin[robot, tried[0]] > 0
    result: np.ndarray = passes
    return result


def _swing_margins(position: np.ndarray, centre: np.ndarray, slack: np.ndarray, valid: np.ndarray, normal: np.ndarray,
                   touching: np.ndarray, toward: np.ndarray, dist: np.ndarray, velocity: np.ndarray,
                   max_speed: np.ndarray, cos: np.ndarray, sin: np.ndarray, heading: np.ndarray, margin: np.ndarray,
                   presses: np.ndarray) -> None:
    """`swing`'s turns robot by robot, into heading (n, K, 2), margin (n, K) and presses (n, K): the
    least of miss - room over the agents nearer than the aim for a straight drive at top speed
    along each turn, and whether the turn heads into a touching disc. A robot whose aim passes
    (margin > 0 unturned) gets only that turn: the others are never read."""
    for i in range(position.shape[0]):
        for t in range(cos.shape[0]):
            hx = cos[t] * toward[i, 0] - sin[t] * toward[i, 1]
            hy = sin[t] * toward[i, 0] + cos[t] * toward[i, 1]
            heading[i, t, 0], heading[i, t, 1] = hx, hy
            least, pressed = math.inf, False
            for k in range(centre.shape[1]):
                if not valid[i, k]:
                    continue
                ox, oy = centre[i, k, 0] - position[i, 0], centre[i, k, 1] - position[i, 1]
                distance = math.sqrt(ox * ox + oy * oy)
                pressed = pressed or (touching[i, k] and normal[i, k, 0] * hx + normal[i, k, 1] * hy < 0)
                if distance >= dist[i]:
                    continue
                rx, ry = max_speed[i] * hx - velocity[i, k, 0], max_speed[i] * hy - velocity[i, k, 1]
                meet = (ox * rx + oy * ry) / max(rx * rx + ry * ry, 1e-12)
                meet = meet if meet > 0 else 0.0
                mx, my = ox - rx * meet, oy - ry * meet
                least = min(least, math.sqrt(mx * mx + my * my) - (distance - max(slack[i, k], 0.0)))
            margin[i, t], presses[i, t] = least, pressed
            if t == 0 and least > 0:
                margin[i, 1:], presses[i, 1:] = -math.inf, True
                break


_swing_margins = jit.njit(_swing_margins)


def giving_way(ctx: Context, in_front: np.ndarray, behind: np.ndarray, touching: np.ndarray,
               closeness: np.ndarray, parked: np.ndarray) -> np.ndarray:
    """(n, k) the robot each one would give way to (at most one), remembered in `Memory.yielding_to`;
    `give_way` lets only a robot the swing cannot pass, or one on its goal, act on it.

    It starts when the braking discs touch and the other, in front, has priority: the one in front of a queue goes
    first (this robot is behind the heading of the other, which moves: a stopped robot leads no queue); face to
    face, or stopped, or with its heading unknown, the lower id; and a robot on its goal gives way to any robot
    of its kind (`parked`): it has nowhere to go, the other somewhere, and the other, held still by the rows
    beside it, may not be moving at all (a robot held 30 s beside one parked in pillars). Once started
    it is remembered until the pair's slack is back at the swing's reach W or the other is no longer in front (or
    this robot no longer on its goal), through the steps where the robot can
    pass too: a robot that gives way, finds a way for a step and is stuck again goes on giving way (without the band
    it backs off a touch, drives in again and chatters at the touching slack; forgetting it the moment a way clears
    left four robots of the doorway short of their goals)."""
    obs, a = ctx.obs, ctx.agents
    first = behind | (obs.neighbor_ids < obs.robot_ids[:, None])  # an unknown heading: the ids
    starts = (in_front & a.shares & first | parked) & touching
    remembered = a.valid & (obs.neighbor_ids == ctx.state.yielding_to[:, None])
    kept = remembered & (in_front | parked) & a.shares & (closeness > 0)
    candidates = np.where(starts.any(axis=1)[:, None], starts, kept)
    yields: np.ndarray = np.zeros_like(candidates)
    ctx.state.yielding_to[:] = -1
    for i in np.flatnonzero(candidates.any(axis=1)):
        k = int(np.argmin(np.where(candidates[i], a.slack[i], np.inf)))
        yields[i, k], ctx.state.yielding_to[i] = True, obs.neighbor_ids[i, k]
    return yields


def back_away(ctx: Context, aim: Aim, yields: np.ndarray, touching: np.ndarray) -> None:
    """A robot giving way to one that is stopped (so has no line to get off) backs away from it, in
    the direction that loosens every touching constraint (robots and obstacles) most: straight away,
    and right first (`ESCAPES`), as far as they leave room for."""
    a, s, position = ctx.agents, ctx.settings, ctx.obs.pose[:, :2]
    for i in np.flatnonzero(yields.any(axis=1)):
        normals = [a.normal[i, touching[i] | yields[i]], *(out[None] for _, out in touched_obstacles(ctx, int(i)))]
        away = a.normal[i, int(np.argmax(yields[i]))]
        directions = np.array([rotate(away, turn) for turn in ESCAPES])
        score = (directions @ np.vstack(normals).T).min(axis=1)
        best = int(np.argmax(score))  # the first of equals: the ESCAPES order
        if score[best] > 0:
            aim.target[i], aim.rule[i] = position[i] + s.safety_radius[i] * directions[best], GIVE_WAY


def off_lines(ctx: Context, aim: Aim, has_way: np.ndarray, line: np.ndarray, speed: np.ndarray,
              touching: np.ndarray) -> None:
    """Agents with the way (movers, robots of higher priority a robot gives way to, robots coming at a
    robot on its goal) keep it: a robot on the line such an agent moves along (`line`, (n, k, 2): its
    velocity, or its heading when stopped; `speed` (n, k) its sensed speed), within what it needs to
    get off it in time, aims at the
    nearer side of that line (the agent's right when on it), a swing reach beyond the agent's
    clearance plus its own braking distance at top speed; the other side if the map leaves no room or,
    off a robot's line, the way there closes on a braking disc it touches (the rows would hold it still),
    else ahead of the agent along its line. The rows cannot make a robot flee (a mover may walk into a
    stopped robot), and backing away along a robot's path only leads it on: off its line, it passes."""
    if not has_way.any():
        return
    obs, a, s = ctx.obs, ctx.agents, ctx.settings
    along_unit = line / np.maximum(np.linalg.norm(line, axis=2), 1e-12)[..., None]
    relative = obs.pose[:, None, :2] - a.centre
    along = np.einsum("nkj,nkj->nk", relative, along_unit)
    side = along_unit[..., 0] * relative[..., 1] - along_unit[..., 1] * relative[..., 0]  # > 0: on its left
    clearance = np.where(np.isfinite(obs.neighbor_clearance), obs.neighbor_clearance, s.safety_radius[:, None])
    need = clearance + stopping_radius(s.max_speed, s.braking)[:, None]
    reach = need + s.swing_reach[:, None] + speed * need / s.max_speed[:, None]
    threat = has_way & (np.abs(side) < need) & (along > 0) & (along < reach)
    for i in np.flatnonzero(threat.any(axis=1)):
        k = int(np.argmin(np.where(threat[i], along[i], np.inf)))
        unit, left = along_unit[i, k], np.array([-along_unit[i, k, 1], along_unit[i, k, 0]])
        foot = a.centre[i, k] + along[i, k] * unit
        first = 1.0 if side[i, k] > 1e-3 else -1.0
        # aimed a swing reach beyond the line it must keep off, so the CLF does not settle short of it
        off = need[i, k] + s.swing_reach[i]
        candidates = [foot + first * off * left, foot - first * off * left,
                      obs.pose[i, :2] + s.swing_reach[i] * unit]
        # off a robot's line, not by closing on a disc it touches; off a mover's line, whatever it touches
        touched = a.normal[i, touching[i]] if a.shares[i, k] else np.empty((0, 2))
        target = next((c for c in candidates[:2] if free(ctx, int(i), c)
                       and np.all(touched @ (c - obs.pose[i, :2]) >= 0)), candidates[-1])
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
    """A robot pushed inside an obstacle's clearance (its row broken: model error, a push) aims
    straight out of it, along the normal, a swing reach beyond the clearance: its rows let a stopped
    robot speed up only where that takes its braking disc away from the obstacle (`filter`), so
    facing out first is the way out. A robot whose braking disc touches an obstacle while its aim
    pulls into it slides along the obstacle instead: it aims along the tangent of the closest point,
    on the aim's side, one swing reach on and out by the clearance plus its braking distance at top
    speed (where it can drive at full speed again). The same equilibrium as with robots, broken the
    same way (Grover et al.)."""
    obs, s = ctx.obs, ctx.settings
    for i in np.flatnonzero(knows_obstacles(obs)):
        toward = aim.target[i] - obs.pose[i, :2]
        touched = touched_obstacles(ctx, int(i))
        inside = [(point, out) for point, out in touched if np.linalg.norm(obs.pose[i, :2] - point) < s.clearance[i]]
        if inside:  # its row is broken: out along the normal first, where driving restores it soonest
            point, out = inside[0]
            aim.target[i], aim.rule[i] = point + (s.clearance[i] + s.swing_reach[i]) * out, SLIDE
            continue
        pulled = [(point, out) for point, out in touched if toward @ out < 0]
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


def free_all(ctx: Context, i: int, targets: np.ndarray) -> np.ndarray:
    """(m,) `free` for each of m targets of robot i at once."""
    if not len(targets):
        return np.zeros(0, dtype=bool)
    start, clearance = ctx.obs.pose[i, :2], ctx.settings.clearance[i]
    offset = targets - start
    length = np.maximum(np.linalg.norm(offset, axis=1), 1e-9)
    reach = np.minimum(length, float(ctx.settings.swing_reach[i]))
    count = int(np.ceil(2 * reach.max(initial=0.0) / clearance))
    steps = np.arange(1, count + 1) * (clearance / 2)
    points = start + (np.minimum(steps[None], reach[:, None])[..., None] * (offset / length[:, None])[:, None])
    ok = np.ones(len(targets), dtype=bool)
    for known in (ctx.obs.static_map[i], ctx.obs.obstacles[i]):
        if known is not None and len(known):
            here = float(known.distance(start[None])[0])
            ok &= known.distance(points.reshape(-1, 2)).reshape(len(targets), -1).min(axis=1) >= min(clearance, here)
    return ok


AIM_RULES: tuple[Callable[[Context, Aim], None], ...] = (route, give_way, slide_along_obstacles)


def aim(ctx: Context) -> Aim:
    """Every robot's aim after the rules, in their order."""
    result = Aim(np.array(ctx.obs.goal, dtype=float), np.zeros(len(ctx.obs), dtype=np.int8))
    for rule in AIM_RULES:
        rule(ctx, result)
    return result
