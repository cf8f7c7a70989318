"""MA-CLF-QP's declared parameters and the one typed object every derived quantity comes from.

A scenario reaches the controller only through `PARAMS` (and the settings every controller has:
`rate`, `safety_radius`, `obstacle_margin`); everything else the controller uses is computed
here from those and from the robot's body, so no behaviour constant hides in a module.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mjnav import jit
from mjnav.params import Param, in_range, positive
from mjnav.spec import FleetBounds, RobotBody, SensorSpec

MAX_ROWS = 1000
ROWS_LIMIT = "rows of one robot's QP, preallocated"

PARAMS: dict[str, Param] = {
    "preset": Param("str", "default", "the braking-aware safety filter with the give-way rule (default), or the "
                    "paper's MA-CLF-QP literally: hard CLF, SCP-linearised avoidance of the states propagated one "
                    "period, the goal's own ellipse, nothing else (paper; no guarantee)", choices=("default", "paper")),
    "lookahead": Param("float", 0.1, "look-ahead distance l of the CLF point", positive, unit="m"),
    "alpha": Param("float", 1.0, "CLF decay rate alpha", positive, unit="1/s"),
    "finite_time_gain": Param("float", 16.0, "kappa of alpha(h) = alpha h + kappa sqrt(h): the look-ahead point "
                              "reaches its ellipse in finite time (0: the paper's alpha h, which only approaches "
                              "it); near the goal the CLF asks for about kappa a' / 2 m/s", in_range(0.0, 1e3)),
    "route": Param("str", "grid", "plan a route on the static map around its obstacles (grid) or head straight for "
                   "the goal (none)", choices=("grid", "none")),
    "solver": Param("str", "exact", "every robot's QP solved exactly, vectorised over the group (exact), or each "
                    "with OSQP (osqp, the reference)", choices=("exact", "osqp")),
    "max_neighbors": Param("int", 32, "sensed agents constrained; the nearest are kept",
                           in_range(1, MAX_ROWS, ROWS_LIMIT)),
    "max_obstacles": Param("int", 12, "sensed obstacles constrained; the nearest are kept",
                           in_range(1, MAX_ROWS, ROWS_LIMIT)),
    "short_range": Param("str", "error", "a sensor radius below the least the safety guarantee needs "
                         "(`least_sensing_radius`) is an error in validate (error) or accepted without the "
                         "guarantee (allow)", choices=("error", "allow")),
}

SLACK_WEIGHT_PER_WHEEL_SPEED = 50.0  # rho / w_max: well above the CLF row's largest multiplier, 2 |u|max


def stopping_radius(speed: np.ndarray | float, braking: np.ndarray | float) -> np.ndarray:
    """v^2 / (2 a): how far a robot ramping its speed down by a dt a period (`mjnav.actuation`) moves
    its point half a period ahead (`filter`) until it stops."""
    speed = np.abs(np.asarray(speed, dtype=float))
    result: np.ndarray = speed**2 / (2 * np.asarray(braking))
    return result


def disc_radius(speed: Any, braking: Any, kappa: float, tau: float, floor: float) -> Any:
    """b = (1 + kappa) v^2 / (2 a) + tau |v| + floor (`disc_terms`) of speed = |v| >= 0: floats in the
    compiled loops (`disc_radius_compiled`), arrays in `Settings.disc`; v^2 / (2 a) is `stopping_radius`."""
    return (1 + kappa) * (speed**2 / (2 * braking)) + tau * speed + floor


disc_radius_compiled = jit.njit(disc_radius)


def disc_terms(period: float, braking: np.ndarray, track: np.ndarray, max_speed: np.ndarray
               ) -> tuple[float, float, float]:
    """(kappa, tau, floor) of the braking disc b(v) = (1 + kappa) v^2 / (2 a) + tau |v| + floor
    (`filter`), the largest over the robots given:

    kappa = dt omega_max / 2 pays for the turn of the point half a period ahead while braking turns,
    tau = a dt^3 / (3 L) + omega_max dt^2 / 6 for a period's path departing from the model at a
    yaw rate other than the last, and floor = a dt^2 / 4 + dt^2 v_max^2 / (16 L) keeps the robot
    itself in its disc between the steps (the ramp's lead on the chord and the arc's sagitta);
    omega_max = 2 v_max / L."""
    dt = period
    top_rate = 2 * max_speed / track
    kappa = float(np.max(dt * top_rate / 2, initial=0.0))
    tau = float(np.max(braking * dt**3 / (3 * track) + top_rate * dt**2 / 6, initial=0.0))
    floor = float(np.max(braking * dt**2 / 4 + dt**2 * max_speed**2 / (16 * track), initial=0.0))
    return kappa, tau, floor


@dataclass(frozen=True)
class Settings:
    """Everything a group of MA-CLF-QP robots decides with, as arrays over its robots (row i: robot i).

    Never changed once made: the derived arrays (`max_speed`, `wheel_step`, ...) are computed once."""

    period: float
    lookahead: np.ndarray
    alpha: np.ndarray
    kappa: np.ndarray
    route: np.ndarray  # bool
    osqp: np.ndarray  # bool: solved with OSQP instead of the exact solver
    max_neighbors: int
    max_obstacles: int
    wheel_radius: np.ndarray
    track: np.ndarray
    max_wheel_speed: np.ndarray
    braking: np.ndarray  # a: the torque cap's linear acceleration, also the braking used (m/s^2)
    body_radius: np.ndarray
    safety_radius: np.ndarray
    clearance: np.ndarray  # kept from obstacles beyond the centre: body radius + obstacle margin

    @classmethod
    def of(cls, bodies: Sequence[RobotBody], configs: Sequence[dict[str, Any]], period: float) -> Settings:
        def column(get: Any) -> np.ndarray:
            return np.array([get(b, c) for b, c in zip(bodies, configs, strict=True)], dtype=float)

        return cls(
            period=period,
            lookahead=column(lambda b, c: c["lookahead"]),
            alpha=column(lambda b, c: c["alpha"]),
            kappa=column(lambda b, c: c["finite_time_gain"]),
            route=np.array([c["route"] == "grid" for c in configs], dtype=bool),
            osqp=np.array([c["solver"] == "osqp" for c in configs], dtype=bool),
            max_neighbors=max((int(c["max_neighbors"]) for c in configs), default=1),
            max_obstacles=max((int(c["max_obstacles"]) for c in configs), default=1),
            wheel_radius=column(lambda b, c: b.wheel_radius),
            track=column(lambda b, c: b.track_width),
            max_wheel_speed=column(lambda b, c: b.max_wheel_speed),
            braking=column(lambda b, c: b.max_acceleration),
            body_radius=column(lambda b, c: b.body_radius),
            safety_radius=column(lambda b, c: c["safety_radius"]),
            clearance=column(lambda b, c: b.body_radius + c["obstacle_margin"]),
        )

    def __len__(self) -> int:
        return len(self.lookahead)

    @functools.cached_property
    def max_speed(self) -> np.ndarray:
        result: np.ndarray = self.wheel_radius * self.max_wheel_speed
        return result

    @functools.cached_property
    def disc_terms(self) -> tuple[float, float, float]:
        """(kappa, tau, floor) of this group's braking disc (`disc_terms`)."""
        return disc_terms(self.period, self.braking, self.track, self.max_speed)

    def disc(self, speed: np.ndarray | float, braking: np.ndarray | float | None = None) -> np.ndarray:
        """The braking disc's radius b(v) round the point half a period ahead (`disc_terms`), with each
        robot's own braking by default."""
        a = self.braking if braking is None else braking
        result: np.ndarray = disc_radius(np.abs(np.asarray(speed, dtype=float)), np.asarray(a), *self.disc_terms)
        return result

    @functools.cached_property
    def wheel_step(self) -> np.ndarray:
        """Largest change of a wheel speed in one control period (rad/s): a dt / R."""
        result: np.ndarray = self.braking * self.period / self.wheel_radius
        return result

    @functools.cached_property
    def slack_weight(self) -> np.ndarray:
        result: np.ndarray = SLACK_WEIGHT_PER_WHEEL_SPEED * self.max_wheel_speed
        return result

    def clf_axes(self, goal_axes: np.ndarray) -> np.ndarray:
        """(n, 2) semi-axes of the CLF ellipse of the look-ahead point: the goal's, shrunk by l, so that
        the centre is inside the goal when the look-ahead point is inside its ellipse."""
        scale = 1.0 - self.lookahead / goal_axes.min(axis=1)
        result: np.ndarray = goal_axes * scale[:, None]
        return result

    def swing_slack(self, bounds: FleetBounds) -> np.ndarray:
        """The slack W below which the right-hand rule swings the aim: both stopping discs at top speed,
        and what the pair closes at both top speeds while this robot turns a quarter turn from rest
        (yaw acceleration 2 a / L: in sqrt(pi L / (2 a)))."""
        discs = self.disc(self.max_speed) + self.disc(bounds.max_speed, bounds.min_braking)
        turn = np.sqrt(np.pi * self.track / (2 * self.braking))
        result: np.ndarray = discs + (self.max_speed + bounds.max_speed) * turn
        return result

    def premise(self, eps: np.ndarray | float = 0.0) -> np.ndarray:
        """(n,) the left side of the filter's premise, which must be at most 1/2 for braking to satisfy
        every row by construction (`filter`, last paragraph):

            v_max (7 dt / (6 L) + 2 sin(eps / 2) / (a dt)) + kappa / 2 <= 1/2,   kappa = dt v_max / L

        eps is the angle a neighbour's direction is known within (0 for exact sensing)."""
        dt, v, a, L = self.period, self.max_speed, self.braking, self.track
        kappa = self.disc_terms[0]  # the group's
        result: np.ndarray = v * (7 * dt / (6 * L) + 2 * np.sin(np.asarray(eps) / 2) / (a * dt)) + kappa / 2
        return result

    @functools.cached_property
    def touch_slack(self) -> np.ndarray:
        """Slack at or below which braking discs (or a disc and an obstacle) touch: a dt^2, what one
        period of the wheel box changes."""
        result: np.ndarray = self.braking * self.period**2
        return result

    @functools.cached_property
    def swing_reach(self) -> np.ndarray:
        """How far ahead a swung aim must be free: the robot's braking distance at top speed plus r."""
        result: np.ndarray = self.disc(self.max_speed) + self.safety_radius
        return result

    @functools.cached_property
    def passage_rho(self) -> np.ndarray:
        """Half the way across a passage needs for two robots to pass abreast at top speed: clearance,
        half of r and the braking disc at top speed (`aim.passage_contenders`)."""
        result: np.ndarray = self.clearance + self.safety_radius / 2 + self.disc(self.max_speed)
        return result

    @functools.cached_property
    def passage_lookahead(self) -> np.ndarray:
        """How far along its route a robot looks for a narrow stretch: as far as it gets off the line of
        a robot coming out of it at top speed (`aim.off_lines`: twice r and the braking distance at top
        speed, and the swing reach)."""
        result: np.ndarray = 2 * (self.safety_radius + stopping_radius(self.max_speed, self.braking)) + self.swing_reach
        return result

    def route_resolution(self) -> np.ndarray:
        """Cell size of the route grid: half a body radius."""
        result: np.ndarray = self.body_radius / 2
        return result


def sensing_needs(body: RobotBody, safety_radius: float, obstacle_margin: float, sensor: SensorSpec,
                  period: float, fleet: FleetBounds) -> dict[str, float]:
    """The sensor radius the filter's guarantee needs for each kind of agent the scenario has.

    An agent must first be sensed while the invariant still holds (`filter.agents`): an obstacle,
    while the robot can still stop clear of it; a robot of the same kind, while the pair has room
    for both stopping discs; a mover, or a robot running another controller (neither shares the
    rows), while the robot can still stop clear of where it can go. Since the last unsensed instant
    the two may have closed at both top speeds for a period plus the reading's age, and the reading
    is off by the sensor's declared errors. A reading lost to dropout at first sight is not covered.
    """
    age = sensor.latency * period
    speed, braking = body.max_speed, body.max_acceleration
    kappa, tau, floor = disc_terms(period, np.asarray(braking), np.asarray(body.track_width), np.asarray(speed))

    def disc(v: float, a: float) -> float:
        return float((1 + kappa) * stopping_radius(v, a)) + tau * v + floor

    lead = period / 2  # both discs are round the points half a period ahead (`filter`)
    own = disc(speed, braking) + lead * speed
    pair = max(safety_radius, fleet.max_safety_radius)  # a pair of robots keeps the larger r (`mjnav.sensing`)
    needs = {"obstacles": body.body_radius + obstacle_margin + sensor.position_noise + own + speed * (period + age)}
    if fleet.robots > 1:
        error = (sensor.position_noise + sensor.velocity_noise * age
                 + fleet.centre_acceleration * age * (age + 2 * period) / 2)
        error += sensor.velocity_noise * lead
        needs["robots"] = (pair + error + own + disc(fleet.max_speed, fleet.min_braking) + lead * fleet.max_speed
                           + (speed + fleet.max_speed) * (period + age))

    def passive(clearance: float, other: float, known_error: float) -> float:
        # the agent closes at `other` while the robot stops (`filter.rows`: V |v'| / a and V dt)
        return (clearance + sensor.position_noise + known_error * age + own + other * speed / braking + other * period
                + (speed + other) * (period + age))

    if fleet.mover_speed > 0:
        mover = fleet.mover_speed + sensor.velocity_noise
        needs["movers"] = passive(body.body_radius + obstacle_margin + fleet.mover_radius, mover,
                                  sensor.velocity_noise)
    if fleet.kinds > 1:
        fastest = max(fleet.mover_speed, fleet.max_speed)
        needs["robots of another controller"] = passive(pair, fastest, fastest)
    return needs


def least_sensing_radius(body: RobotBody, safety_radius: float, obstacle_margin: float, sensor: SensorSpec,
                         period: float, fleet: FleetBounds) -> float:
    """The smallest sensor radius for which the filter's guarantee holds (README, "Safety")."""
    return max(sensing_needs(body, safety_radius, obstacle_margin, sensor, period, fleet).values())


def own_bounds(body: RobotBody) -> FleetBounds:
    """A fleet of one robot: what a controller used outside a scenario may assume of itself alone."""
    return FleetBounds(body.max_speed, body.max_acceleration, body.max_acceleration,
                       body.max_speed**2 / (2 * body.track_width))
