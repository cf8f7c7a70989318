"""Output paths, checked before a run so that nothing fails (or overwrites an input) after it.

An output may replace an existing file of its own (the CLI says so when it does), but never
one of the run's inputs: the scenario file or a robot model.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from mjnav.spec import Scenario


class OutputError(ValueError):
    """An output path that cannot or must not be written; the message names the option."""


def inputs(scenario: Scenario) -> set[Path]:
    """The files a scenario was read from: itself and its robot models."""
    files = {r.body.model for r in scenario.robots}
    if scenario.path is not None:
        files.add(scenario.path)
    return {_resolved(p, "input") for p in files}


def check_video(path: Path) -> None:
    """A video's name must end in a container the H.264 stream fits (`render.VIDEO_SUFFIXES`)."""
    from mjnav.render import VIDEO_SUFFIXES

    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise OutputError(f"--video {path}: the file name must end in {', '.join(VIDEO_SUFFIXES)}")


def check(path: Path, option: str, protected: Iterable[Path]) -> bool:
    """Raise OutputError unless `path` can be written as a file; True when it replaces an existing one."""
    target = _resolved(path, option)
    if target in set(protected):
        raise OutputError(f"{option} {path}: refusing to overwrite an input of the run")
    if len(target.name.encode()) > _limit(target, "PC_NAME_MAX") or len(str(target).encode()) > _limit(
            target, "PC_PATH_MAX"):
        raise OutputError(f"{option} {path}: the path is too long")
    if target.is_dir():
        raise OutputError(f"{option} {path}: is a directory")
    folder = _existing_ancestor(target)
    if not folder.is_dir():
        raise OutputError(f"{option} {path}: {folder} is not a directory")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {path}: no permission to write in {folder}")
    exists = target.exists()
    if exists and not os.access(target, os.W_OK):
        raise OutputError(f"{option} {path}: the existing file is not writable")
    return exists


def _resolved(path: Path, option: str) -> Path:
    try:
        return path.expanduser().resolve()
    except (OSError, RuntimeError) as err:
        raise OutputError(f"{option} {path}: {err}") from None


def _existing_ancestor(path: Path) -> Path:
    for folder in path.parents:
        if folder.exists():
            return folder
    return Path(path.anchor)


def _limit(path: Path, name: str) -> int:
    return os.pathconf(_existing_ancestor(path), name)
