"""Controller registry: controllers are chosen by the `type` attribute of <controller>."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from mjnav.controllers.base import Controller, Decision, Observation
from mjnav.params import Param

if TYPE_CHECKING:
    from mjnav.scenario import RobotBody

_REGISTRY: dict[str, type[Controller]] = {}


def register(name: str):
    def add(cls: type[Controller]) -> type[Controller]:
        if name in _REGISTRY:
            raise ValueError(f"controller {name!r} registered twice")
        _REGISTRY[name] = cls
        return cls

    return add


def controller_names() -> tuple[str, ...]:
    return tuple(sorted(_REGISTRY))


def controller_class(name: str) -> type[Controller]:
    try:
        return _REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown controller {name!r}; known: {', '.join(controller_names())}") from None


def controller_params(name: str) -> dict[str, Param]:
    return controller_class(name).PARAMS


def make_controller(body: RobotBody, config: dict[str, Any], period: float, seed: int = 0) -> Controller:
    return controller_class(config["type"])(body, config, period, seed)


# Register the built-in controllers.
from mjnav.controllers import ma_clf_qp  # noqa: E402,F401

__all__ = ["Controller", "Decision", "Observation", "make_controller", "register"]
