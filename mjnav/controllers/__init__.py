"""Controller registry: controllers are chosen by the `type` attribute of <controller>."""

from __future__ import annotations

from typing import Any

from mjnav.controllers.base import CONTROLLERS, Controller, Decision, Observation, Status, register
from mjnav.params import Param
from mjnav.spec import RobotBody


def controller_names() -> tuple[str, ...]:
    return CONTROLLERS.names()


def controller_class(name: str) -> type[Controller]:
    return CONTROLLERS.get(name)


def controller_params(name: str) -> dict[str, Param]:
    return CONTROLLERS.params(name)


def make_controller(body: RobotBody, config: dict[str, Any], period: float, seed: int = 0) -> Controller:
    """A controller of type config['type'] for one robot, configured with `config`."""
    return controller_class(config["type"])(body, config, period, seed)


# Register the built-in controllers.
from mjnav.controllers import baselines, ma_clf_qp  # noqa: E402,F401

__all__ = ["CONTROLLERS", "Controller", "Decision", "Observation", "Status", "make_controller", "register"]
