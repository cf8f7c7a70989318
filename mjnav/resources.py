"""Where the robot models and the shipped scenes are, in every way mjnav can be installed.

- From a wheel, they are package data: ``mjnav/data/models/...`` and ``mjnav/data/scenes/*.xml``
  (the build maps the repository's top-level ``models/`` and ``scenes/`` there).
- From a source checkout or an editable install (``pip install -e .``), the package is the
  repository's ``mjnav/`` folder and they are its siblings ``models/`` and ``scenes/``.

Either way a scene reaches the robot as ``../models/diffdrive/diffdrive.xml``. MuJoCo opens
files by name, so these are plain paths on disk (a zipped install is not supported).

A leaf module: it imports nothing from mjnav.
"""

from __future__ import annotations

from pathlib import Path

__all__ = [
    "data_dir",
    "default_robot_model",
    "is_file",
    "models_dir",
    "resolve_scene",
    "scene_names",
    "scenes_dir",
]

PACKAGE_DIR = Path(__file__).resolve().parent
_PACKAGED = PACKAGE_DIR / "data"  # in a wheel
_SOURCE = PACKAGE_DIR.parent  # the repository root, in a checkout or an editable install

SCENE_SUFFIX = ".xml"


def data_dir() -> Path:
    """The folder holding ``models/`` and ``scenes/``: the wheel's package data, else the checkout.

    Never raises, so importing mjnav works even from a broken install; a missing file is then
    reported by whoever opens it, with this path in the message.
    """
    if (_PACKAGED / "models").is_dir():
        return _PACKAGED
    return _SOURCE


def models_dir() -> Path:
    """The folder of the robot models (``diffdrive/diffdrive.xml``, ...)."""
    return data_dir() / "models"


def scenes_dir() -> Path:
    """The folder of the shipped scenario files."""
    return data_dir() / "scenes"


def default_robot_model() -> Path:
    """The robot MJCF used when a scenario names none."""
    return models_dir() / "diffdrive" / "diffdrive.xml"


def scene_names() -> tuple[str, ...]:
    """Names of the shipped scenes (file stems), sorted."""
    directory = scenes_dir()
    return tuple(sorted(p.stem for p in directory.glob(f"*{SCENE_SUFFIX}") if p.is_file()))


def resolve_scene(name_or_path: str | Path) -> Path:
    """The scenario file meant by ``name_or_path``.

    An existing file wins (relative paths are taken from the working directory); otherwise a
    shipped scene's name, with or without ``.xml`` ("circle_15", "circle_15.xml"). Anything else
    raises FileNotFoundError naming the shipped scenes.
    """
    path = Path(name_or_path).expanduser()
    if is_file(path):
        return path
    text = str(name_or_path)
    name = text[: -len(SCENE_SUFFIX)] if text.endswith(SCENE_SUFFIX) else text
    # Only a bare name can be a shipped scene: "sub/x" or "../x" are paths that do not exist.
    if name and Path(name).name == name and name not in (".", ".."):
        candidate = scenes_dir() / f"{name}{SCENE_SUFFIX}"
        if is_file(candidate):
            return candidate
    names = scene_names()
    listed = ", ".join(names) if names else f"none (no scenario files in {scenes_dir()})"
    raise FileNotFoundError(
        f"scenario not found: {text!r} is neither an existing file nor a shipped scene; "
        f"shipped scenes: {listed}"
    )


def is_file(path: Path) -> bool:
    """Whether `path` is an existing file; False for paths the system cannot look up (too long, ...)."""
    try:
        return path.is_file()
    except OSError:
        return False
