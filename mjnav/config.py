"""Declarations of every scenario-wide setting: the one source of their defaults and checks.

Controller, sensor and generator types declare their own parameters next to their code; the
settings every scenario has are declared here. `mjnav.catalog.default_config()` gathers all
of them into plain data.
"""

from __future__ import annotations

import math

from mjnav import constants
from mjnav.params import Param, in_range, non_negative, plain_name, positive

INTEGRATORS = ("euler", "implicitfast", "implicit", "rk4")
MAX_LATENCY = 1000  # control periods of sensor latency
MAX_SEED = 2**63 - 1  # the recording stores the seed as a 64-bit integer


def seed(doc: str, default: int | None = None) -> Param:
    """A seed: any integer a recording can hold."""
    return Param("int", default, doc, seed_range)


def seed_range(value: int) -> str | None:
    return None if 0 <= value <= MAX_SEED else f"must be in [0, 2**63 - 1] (a 64-bit seed), got {value}"


SCENARIO_PARAMS: dict[str, Param] = {
    "name": plain_name("scenario name (defaults to the file name); outputs are named after it"),
    "duration": Param("float", 60.0, "simulated time limit: the run stops at the last whole control period not "
                      "beyond it (at least one period)", positive, unit="s"),
    "seed": seed("seed for anything random in the scenario", 0),
}

PHYSICS_PARAMS: dict[str, Param] = {
    "timestep": Param("float", None, "physics time step; default: the control period cut into the fewest equal "
                      "steps no longer than 2 ms (constants.MAX_DEFAULT_TIMESTEP: 2 ms at 50, 20 and 10 Hz, "
                      "1.96 ms at 30 Hz)",
                      in_range(1e-5, 1.0, "10 us to 1 s: finer steps take forever, coarser ones are not physics"),
                      unit="s"),
    "integrator": Param("str", "implicitfast", "MuJoCo integrator", choices=INTEGRATORS),
}



def default_timestep(rate: float) -> float:
    """The physics step a scenario gets when it names none: a whole number of steps per control period."""
    period = 1.0 / rate
    return period / math.ceil(period / constants.MAX_DEFAULT_TIMESTEP - 1e-9)


ROBOT_PARAMS: dict[str, Param] = {
    "model": Param("str", str(constants.DEFAULT_ROBOT_MODEL), "robot MJCF file"),
    "wheel_radius": Param("float", 0.033, "wheel radius R", positive, unit="m"),
    "track_width": Param("float", 0.16, "distance between the wheels L", positive, unit="m"),
    "body_radius": Param("float", 0.1, "chassis radius", positive, unit="m"),
    "mass": Param("float", 1.0, "total robot mass", positive, unit="kg"),
    "max_wheel_speed": Param("float", 20.0, "wheel speed limit", positive, unit="rad/s"),
    "max_acceleration": Param("float", 3.0, "linear acceleration the wheel torque limit allows", positive,
                              unit="m/s^2"),
}

# The goal set of each robot: an ellipse around its goal point, judged on the robot centre.
GOAL_PARAMS: dict[str, Param] = {
    "goal_axes": Param("vec2", (0.15, 0.15), "semi-axes a b of the goal ellipse around the goal", positive,
                       unit="m"),
}

# Settings every controller has; controller-specific ones are declared by the controller.
CONTROLLER_PARAMS: dict[str, Param] = {
    "type": Param("str", "ma-clf-qp", "controller name in the registry"),
    "rate": Param("float", 50.0, "control rate, shared by all robots",
                  in_range(0.1, 10_000.0, "a control period of 0.1 ms to 10 s"), unit="Hz"),
    "safety_radius": Param("float", 0.3, "minimum centre-to-centre distance r to other robots", positive,
                           unit="m"),
    "obstacle_margin": Param("float", 0.05, "clearance kept from obstacles and movers beyond the body",
                             non_negative, unit="m"),
}

# Settings every sensor has; sensor-specific ones are declared by the sensor.
SENSOR_PARAMS: dict[str, Param] = {
    "type": Param("str", "range", "sensor name in the registry"),
    "radius": Param("float", 1.5, "range within which agents and obstacles are sensed", positive, unit="m"),
    "position_noise": Param("float", 0.0, "bound of the error of a sensed position (uniform in a disc)",
                            non_negative, unit="m"),
    "velocity_noise": Param("float", 0.0, "bound of the error of a sensed velocity (uniform in a disc)",
                            non_negative, unit="m/s"),
    "latency": Param("int", 0, "readings describe the world this many control periods ago",
                     in_range(0, MAX_LATENCY, "past snapshots are kept in memory")),
    "dropout": Param("float", 0.0, "probability that a reading of a tracked agent is lost in a step "
                     "(the last one is held, its velocity unknown)", in_range(0.0, 0.9)),
}

# Attributes that moved: old (element, attribute) -> new (element, attribute). Still read, with a warning.
MOVED = {
    ("controller", "sensing_radius"): ("sensor", "radius"),
    ("controller", "sensing"): ("sensor", "type"),
    ("controller", "rays"): ("sensor", "rays"),
    ("controller", "goal_axes"): ("robot_defaults", "goal_axes"),
}
