"""Worlds a scenario can run in, by name: the MuJoCo physics, or ideal unicycles."""

from __future__ import annotations

from collections.abc import Callable

from mjnav.compose import CompiledScene
from mjnav.worlds.base import Contacts, RayHits, World
from mjnav.worlds.mujoco import MujocoWorld
from mjnav.worlds.unicycle import UnicycleWorld

WORLDS: dict[str, Callable[[CompiledScene], World]] = {"mujoco": MujocoWorld, "unicycle": UnicycleWorld}


def make_world(kind: str, scene: CompiledScene) -> World:
    try:
        factory = WORLDS[kind]
    except KeyError:
        raise ValueError(f"unknown world {kind!r}; known: {', '.join(WORLDS)}") from None
    return factory(scene)


__all__ = ["WORLDS", "Contacts", "MujocoWorld", "RayHits", "UnicycleWorld", "World", "make_world"]
