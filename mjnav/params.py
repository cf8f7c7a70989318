"""Typed parameter declarations: what an XML attribute may hold, its default, and its checks.

A `Param` turns an attribute string into a value or raises `ValueError` with a message that
reads well after "attribute 'x': ". Robot, physics and controller settings are all declared
this way, so the scenario parser validates every one of them with the same code.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

Check = Callable[[Any], str | None]  # returns an error message, or None when the value is fine


def positive(value: Any) -> str | None:
    values = value if isinstance(value, tuple) else (value,)
    return None if all(v > 0 for v in values) else f"must be > 0, got {_fmt(value)}"


def non_negative(value: Any) -> str | None:
    values = value if isinstance(value, tuple) else (value,)
    return None if all(v >= 0 for v in values) else f"must be >= 0, got {_fmt(value)}"


def at_least(bound: float) -> Check:
    def check(value: Any) -> str | None:
        return None if value >= bound else f"must be >= {bound:g}, got {_fmt(value)}"

    return check


def in_range(low: float, high: float) -> Check:
    def check(value: Any) -> str | None:
        return None if low <= value <= high else f"must be in [{low:g}, {high:g}], got {_fmt(value)}"

    return check


def _fmt(value: Any) -> str:
    if isinstance(value, tuple):
        return " ".join(f"{v:g}" for v in value)
    return f"{value:g}" if isinstance(value, float) else str(value)


@dataclass(frozen=True)
class Param:
    """One attribute: `kind` is float, int, bool, str or 'vecN' (N floats); `default` None = optional."""

    kind: str
    default: Any
    doc: str
    check: Check | None = None
    choices: Sequence[str] = field(default=())
    unit: str = ""  # SI unit of the value, for listings ("" for plain numbers and words)

    def parse(self, text: str) -> Any:
        value = self._convert(text.strip())
        if self.choices and value not in self.choices:
            raise ValueError(f"must be one of {', '.join(self.choices)}; got {text!r}")
        if self.check is not None and (problem := self.check(value)):
            raise ValueError(problem)
        return value

    def _convert(self, text: str) -> Any:
        if self.kind == "str":
            return text
        if self.kind == "bool":
            if text.lower() in ("true", "1", "yes"):
                return True
            if text.lower() in ("false", "0", "no"):
                return False
            raise ValueError(f"must be true or false, got {text!r}")
        if self.kind == "int":
            try:
                return int(text)
            except ValueError:
                raise ValueError(f"must be an integer, got {text!r}") from None
        if self.kind == "float":
            return _floats(text, 1)[0]
        if self.kind.startswith("vec"):
            return _floats(text, int(self.kind[3:]))
        raise AssertionError(f"unknown parameter kind {self.kind}")


def _floats(text: str, count: int) -> tuple[float, ...]:
    parts = text.replace(",", " ").split()
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise ValueError(f"must be {_count_words(count)}, got {text!r}") from None
    if len(values) != count:
        raise ValueError(f"must be {_count_words(count)}, got {len(values)} in {text!r}")
    if not all(v == v and abs(v) != float("inf") for v in values):
        raise ValueError(f"must be finite, got {text!r}")
    return values


def _count_words(count: int) -> str:
    return "a number" if count == 1 else f"{count} numbers"


def defaults(params: dict[str, Param]) -> dict[str, Any]:
    return {name: p.default for name, p in params.items()}
