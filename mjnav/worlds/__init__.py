"""Worlds a scenario can run in, by name: the MuJoCo physics, or ideal unicycles."""

from __future__ import annotations

from collections.abc import Callable

from mjnav.compose import CompiledScene
from mjnav.spec import Scenario
from mjnav.worlds.base import Contacts, RayHits, World
from mjnav.worlds.mujoco import MujocoWorld
from mjnav.worlds.unicycle import UnicycleWorld

WORLDS: dict[str, Callable[[CompiledScene], World]] = {"mujoco": MujocoWorld, "unicycle": UnicycleWorld}
# worlds that can be built from the scenario alone, without compiling the robots' models
FROM_SCENARIO: dict[str, Callable[[Scenario], World]] = {"unicycle": UnicycleWorld}
NEEDS_ROBOT_MODELS = set(WORLDS) - set(FROM_SCENARIO)


def make_world(kind: str, scene: CompiledScene | Scenario) -> World:
    """A world of `kind` from a compiled scene, or (worlds without robot models) from the scenario."""
    try:
        factory = WORLDS[kind]
    except KeyError:
        raise ValueError(f"unknown world {kind!r}; known: {', '.join(WORLDS)}") from None
    if isinstance(scene, Scenario):
        if kind not in FROM_SCENARIO:
            raise ValueError(f"the {kind} world needs the compiled scene")
        return FROM_SCENARIO[kind](scene)
    return factory(scene)


__all__ = ["WORLDS", "Contacts", "MujocoWorld", "RayHits", "UnicycleWorld", "World", "make_world"]
