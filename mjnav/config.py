"""Default settings as plain data, and the declarations the scenario parser validates against."""

from __future__ import annotations

from typing import Any

from mjnav import constants
from mjnav.params import Param, at_least, defaults, non_negative, positive

INTEGRATORS = ("euler", "implicitfast", "implicit", "rk4")

PHYSICS_PARAMS: dict[str, Param] = {
    "timestep": Param("float", 0.002, "physics time step (s)", positive),
    "integrator": Param("str", "implicitfast", "MuJoCo integrator", choices=INTEGRATORS),
}

ROBOT_PARAMS: dict[str, Param] = {
    "model": Param("str", str(constants.DEFAULT_ROBOT_MODEL), "robot MJCF file"),
    "wheel_radius": Param("float", 0.033, "wheel radius R (m)", positive),
    "track_width": Param("float", 0.16, "distance between the wheels L (m)", positive),
    "body_radius": Param("float", 0.1, "chassis radius (m)", positive),
    "mass": Param("float", 1.0, "total robot mass (kg)", positive),
    "max_wheel_speed": Param("float", 20.0, "wheel speed limit (rad/s)", positive),
    "max_acceleration": Param(
        "float", 3.0, "linear acceleration the wheel torque limit allows (m/s^2)", positive
    ),
}

# Settings every controller has; controller-specific ones are declared by the controller.
CONTROLLER_PARAMS: dict[str, Param] = {
    "type": Param("str", "ma-clf-qp", "controller name in the registry"),
    "rate": Param("float", 50.0, "control rate (Hz), shared by all robots", positive),
    "sensing_radius": Param("float", 1.5, "range within which other robots are sensed (m)", positive),
    "safety_radius": Param("float", 0.3, "minimum centre-to-centre distance r (m)", positive),
    "sensing": Param("str", "range", "who is sensed: all within range, or only those in sight",
                     choices=("range", "line_of_sight")),
    "rays": Param("int", 36, "rays of the obstacle range scan (line_of_sight)", at_least(4)),
    "obstacle_margin": Param("float", 0.05, "clearance kept from obstacles and movers beyond the body (m)",
                             non_negative),
}

SCENARIO_PARAMS: dict[str, Param] = {
    "name": Param("str", None, "scenario name (defaults to the file name)"),
    "duration": Param("float", 60.0, "simulated time limit (s)", positive),
    "seed": Param("int", 0, "seed for anything random in the scenario", at_least(0)),
}

def default_config() -> dict[str, Any]:
    """Every default in one plain dictionary (what a scenario gets when it says nothing)."""
    from dataclasses import asdict

    from mjnav.controllers import controller_params
    from mjnav.render import VideoOptions

    return {
        "scenario": defaults(SCENARIO_PARAMS),
        "physics": defaults(PHYSICS_PARAMS),
        "robot": defaults(ROBOT_PARAMS),
        "controller": {**defaults(CONTROLLER_PARAMS), **defaults(controller_params("ma-clf-qp"))},
        "video": asdict(VideoOptions()),
    }
