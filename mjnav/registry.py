"""Named registries of extension types (controllers, sensors, generators), with plugin loading.

Every extension point of mjnav is a `Registry`: types register under a name with the
`register` decorator and declare their XML attributes as `PARAMS`. Third-party packages add
types through the entry-point groups `mjnav.controllers`, `mjnav.sensors` and
`mjnav.generators` (each entry point names a module to import, or the class itself), or from
the command line with `--plugin MODULE`.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator
from importlib import metadata
from typing import Any, ClassVar, Generic, Protocol, TypeVar

from mjnav.params import Param


class Declared(Protocol):
    PARAMS: ClassVar[dict[str, Param]]


T = TypeVar("T", bound=Declared)


class Registry(Generic[T]):
    """Types of one kind, by name. `entry_point_group` is where plugins announce more."""

    def __init__(self, kind: str, entry_point_group: str) -> None:
        self.kind = kind
        self.entry_point_group = entry_point_group
        self._types: dict[str, type[T]] = {}
        self._plugins_loaded = False

    def register(self, name: str) -> Callable[[type[T]], type[T]]:
        def add(cls: type[T]) -> type[T]:
            if name in self._types and self._types[name] is not cls:
                raise ValueError(f"{self.kind} {name!r} registered twice")
            self._types[name] = cls
            return cls

        return add

    def names(self) -> tuple[str, ...]:
        self.load_plugins()
        return tuple(sorted(self._types))

    def get(self, name: str) -> type[T]:
        self.load_plugins()
        try:
            return self._types[name]
        except KeyError:
            raise KeyError(f"unknown {self.kind} {name!r}; known: {', '.join(self.names())}") from None

    def __contains__(self, name: str) -> bool:
        return name in self.names()

    def params(self, name: str) -> dict[str, Param]:
        return self.get(name).PARAMS

    def doc(self, name: str) -> str:
        """First line of the type's docstring."""
        text = (self.get(name).__doc__ or "").strip()
        return text.splitlines()[0] if text else ""

    def __iter__(self) -> Iterator[tuple[str, type[T]]]:
        return iter((name, self._types[name]) for name in self.names())

    def load_plugins(self) -> None:
        """Import every entry point of this registry's group, once."""
        if self._plugins_loaded:
            return
        self._plugins_loaded = True
        for entry in metadata.entry_points(group=self.entry_point_group):
            loaded = entry.load()
            if isinstance(loaded, type) and hasattr(loaded, "PARAMS") and loaded not in self._types.values():
                self.register(entry.name)(loaded)


def load_plugin(module: str) -> Any:
    """Import a user's module so that the types it registers become available (`--plugin`)."""
    if not all(part.isidentifier() for part in module.split(".")):
        raise ValueError(f"--plugin: {module!r} is not a module name: give dotted Python names importable from "
                         "the Python path (e.g. mypackage.controllers), not a file path")
    try:
        return importlib.import_module(module)
    except ImportError as err:
        raise ValueError(f"--plugin: cannot import {module!r}: {err}") from None
