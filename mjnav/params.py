"""Typed parameter declarations: what an XML attribute may hold, its default, and its checks.

A `Param` turns an attribute string into a value or raises `ValueError` with a message that
reads well after "attribute 'x': ". Robot, physics and controller settings are all declared
this way, so the scenario parser validates every one of them with the same code.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

Check = Callable[[Any], str | None]  # returns an error message, or None when the value is fine

# Every real number an attribute holds is 0 or within these magnitudes: beyond them squares and
# products in the geometry overflow or vanish (1e300 ** 2, 1 / 5e-324) and MuJoCo loses precision.
# Integers are exact (seeds use the whole range); what they count is bounded where declared.
MAX_MAGNITUDE = 1e9
MIN_MAGNITUDE = 1e-9
MAX_INT_DIGITS = 20
# Plain ASCII decimal notation only: Python's float() and int() also take "1_0", Unicode digits, "inf".
_FLOAT = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?")
_INT = re.compile(r"[+-]?[0-9]+")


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


def in_range(low: float, high: float, why: str = "") -> Check:
    """`why` says where a limit comes from, for the error message."""
    reason = f" ({why})" if why else ""

    def check(value: Any) -> str | None:
        return None if low <= value <= high else f"must be in [{low:g}, {high:g}]{reason}, got {_fmt(value)}"

    return check


# Names that reach MJCF (robots, movers, generated geoms) or file names (the scenario's): plain ASCII
# words, never a quote, '<', '/' or '..'. Each is a named pattern the schema declares as well (mjnav.xsd).
NAME_LENGTH = 100
PREFIX_LENGTH = 90  # a generator's prefix: room for its robots' indices within NAME_LENGTH
PATTERNS = {
    "plain_name": r"[A-Za-z0-9](\.?[A-Za-z0-9_\-])*\.?",
    "name_prefix": r"([A-Za-z0-9](\.?[A-Za-z0-9_\-])*\.?)?",
}
PATTERN_LENGTHS = {"plain_name": NAME_LENGTH, "name_prefix": PREFIX_LENGTH}
_PLAIN = "letters, digits, '_', '.' and '-', never two dots in a row; starting with a letter or digit"
PATTERN_WORDS = {
    "plain_name": f"a plain name ({_PLAIN}; at most {NAME_LENGTH})",
    "name_prefix": f"a plain name prefix ({_PLAIN}; at most {PREFIX_LENGTH}; or empty)",
}


def identifier(value: Any) -> str | None:
    """A plain name: safe in MJCF and as a file name (outputs are named after it, in the directory given)."""
    return _matches("plain_name", value)


def _matches(pattern: str, value: str) -> str | None:
    if len(value) <= PATTERN_LENGTHS[pattern] and re.fullmatch(PATTERNS[pattern], value):
        return None
    return f"must be {PATTERN_WORDS[pattern]}, got {_shown(value)}"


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
    pattern: str = ""  # a key of PATTERNS a "str" value must match (the schema declares the same)

    def parse(self, text: str) -> Any:
        value = self._convert(text.strip())
        if self.pattern and (problem := _matches(self.pattern, value)):
            raise ValueError(problem)
        if self.choices and value not in self.choices:
            raise ValueError(f"must be one of {', '.join(self.choices)}; got {_shown(text)}")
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
            raise ValueError(f"must be true or false, got {_shown(text)}")
        if self.kind == "int":
            if not _INT.fullmatch(text) or len(text) > MAX_INT_DIGITS:
                raise ValueError(f"must be an integer of at most {MAX_INT_DIGITS} digits, got {_shown(text)}")
            return int(text)
        if self.kind == "float":
            return _floats(text, 1)[0]
        if self.kind.startswith("vec"):
            return _floats(text, int(self.kind[3:]))
        raise AssertionError(f"unknown parameter kind {self.kind}")


def _floats(text: str, count: int) -> tuple[float, ...]:
    parts = text.replace(",", " ").split()
    if not all(_FLOAT.fullmatch(p) for p in parts):
        raise ValueError(f"must be {_count_words(count)} in decimal notation, got {_shown(text)}")
    if len(parts) != count:
        raise ValueError(f"must be {_count_words(count)}, got {len(parts)} in {_shown(text)}")
    return tuple(_bounded(float(p), text) for p in parts)


def _bounded(value: Any, text: str) -> Any:
    if value != 0 and not MIN_MAGNITUDE <= abs(value) <= MAX_MAGNITUDE:
        raise ValueError(f"must be 0 or between {MIN_MAGNITUDE:g} and {MAX_MAGNITUDE:g} in magnitude "
                         f"(larger or smaller numbers overflow or vanish in the geometry), got {_shown(text)}")
    return value


def _shown(text: str, limit: int = 40) -> str:
    """`text` quoted for a message, cut short when long."""
    return repr(text if len(text) <= limit else text[:limit] + "...")


def _count_words(count: int) -> str:
    return "a number" if count == 1 else f"{count} numbers"


def plain_name(doc: str) -> Param:
    """An optional name that reaches MJCF or a file name."""
    return Param("str", None, doc, pattern="plain_name")


def defaults(params: dict[str, Param]) -> dict[str, Any]:
    return {name: p.default for name, p in params.items()}
