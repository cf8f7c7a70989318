"""The package as a user gets it: data lookup, and a wheel installed into a fresh venv.

The wheel check builds a wheel from a copy of the repository's sources, installs it into a new
venv and runs mjnav from an empty directory. The new venv sees this environment's dependencies
through a .pth line (nothing is downloaded again), but not this environment's editable mjnav:
paths named in a .pth file are added to sys.path without their own .pth files being run, so the
editable install's import hook stays off, and every test checks that mjnav comes from the wheel.
"""

from __future__ import annotations

import os
import platform
import re
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, metadata, version
from pathlib import Path
from typing import Any

import pytest
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet

from mjnav import resources

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = ROOT / "pyproject.toml"
# What a build needs from the repository; anything else missing from the wheel is a bug here.
SOURCES = ("pyproject.toml", "README.md", "LICENSE", "mjnav", "models", "scenes")

REPO_SCENES = sorted(p.stem for p in (ROOT / "scenes").glob("*.xml"))
REPO_MODELS = sorted(p.relative_to(ROOT / "models").as_posix() for p in (ROOT / "models").rglob("*.xml"))


def _version() -> str:
    text = (ROOT / "mjnav" / "__init__.py").read_text()
    match = re.search(r'^__version__\s*=\s*"([^"]+)"', text, re.MULTILINE)
    assert match, "mjnav/__init__.py must assign __version__ a plain string (pyproject reads it)"
    return match.group(1)


def _pyproject() -> dict[str, Any]:
    with PYPROJECT.open("rb") as f:
        return tomllib.load(f)


def _pythons_outside(ours: SpecifierSet, theirs: SpecifierSet) -> list[str]:
    """The Python versions 3.0-3.39 that `ours` admits and `theirs` does not."""
    return [v for v in (f"3.{minor}" for minor in range(40)) if ours.contains(v) and not theirs.contains(v)]


# ---- data lookup in this install (a checkout or an editable install) -------------------------


def test_checkout_finds_top_level_data() -> None:
    assert resources.data_dir() == ROOT
    assert resources.models_dir() == ROOT / "models"
    assert resources.scenes_dir() == ROOT / "scenes"
    assert resources.default_robot_model().is_file()


def test_scene_names_are_the_shipped_scenes() -> None:
    names = resources.scene_names()
    assert list(names) == REPO_SCENES
    assert "circle_15" in names
    assert "generate_pillars" not in names


def test_resolve_scene_by_name_path_and_missing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    expected = resources.scenes_dir() / "circle_15.xml"
    assert resources.resolve_scene("circle_15") == expected
    assert resources.resolve_scene("circle_15.xml") == expected
    assert resources.resolve_scene(expected) == expected
    # An existing file wins over a packaged name, relative to the working directory.
    monkeypatch.chdir(tmp_path)
    (tmp_path / "circle_15.xml").write_text("<scenario/>")
    assert resources.resolve_scene("circle_15.xml") == Path("circle_15.xml")
    assert resources.resolve_scene("circle_15") == expected  # no such file: the packaged scene
    with pytest.raises(FileNotFoundError, match=r"no_such_scene.*circle_15.*swap_2"):
        resources.resolve_scene("no_such_scene")
    with pytest.raises(FileNotFoundError):
        resources.resolve_scene("sub/circle_15")  # a path, not a name


def test_every_subpackage_is_in_pyproject() -> None:
    """pyproject lists packages explicitly (the data packages are renamed): a new one must be added."""
    config = _pyproject()
    listed = set(config["tool"]["setuptools"]["packages"])
    code = {".".join(p.relative_to(ROOT).parts[:-1]) for p in (ROOT / "mjnav").rglob("__init__.py")}
    data = {"mjnav.data.models", "mjnav.data.scenes"} | {
        "mjnav.data.models." + ".".join(p.relative_to(ROOT / "models").parts)
        for p in (ROOT / "models").rglob("*") if p.is_dir() and p.name != "__pycache__"
    }
    assert code | data == listed


def test_requires_python_admits_no_python_mujoco_does_not() -> None:
    """requires-python may not start below the Requires-Python of the MuJoCo installed (4.x: 3.11)."""
    ours = SpecifierSet(_pyproject()["project"]["requires-python"])
    theirs = SpecifierSet(metadata("mujoco")["Requires-Python"])
    assert _pythons_outside(ours, theirs) == [], f"requires-python {ours}, but mujoco {version('mujoco')}: {theirs}"
    assert _pythons_outside(SpecifierSet(">=3.0"), theirs)  # the check can fail: mujoco has a floor
    assert ours.contains(platform.python_version())  # and the floor is not above the Python that runs this


# ---- the wheel in a fresh venv ---------------------------------------------------------------


@dataclass(frozen=True)
class FreshInstall:
    wheel: Path
    venv: Path
    workdir: Path  # empty directory to run from
    env: dict[str, str]

    @property
    def bin(self) -> Path:
        return self.venv / "bin"

    def run(self, *args: str | Path, timeout: float = 300) -> subprocess.CompletedProcess[str]:
        return subprocess.run([str(a) for a in args], cwd=self.workdir, env=self.env, text=True,
                              capture_output=True, timeout=timeout, check=False)


def _floor_met() -> bool:
    """Whether this environment's setuptools satisfies the build floor (then no isolation needed)."""
    try:
        installed = version("setuptools")
    except PackageNotFoundError:
        return False
    reqs = [Requirement(r) for r in _pyproject()["build-system"]["requires"]]
    return all(r.name != "setuptools" or r.specifier.contains(installed, prereleases=True) for r in reqs)


def _check(proc: subprocess.CompletedProcess[str]) -> subprocess.CompletedProcess[str]:
    assert proc.returncode == 0, f"{proc.args} exited {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    return proc


@pytest.fixture(scope="module")
def fresh(tmp_path_factory: pytest.TempPathFactory) -> FreshInstall:
    base = tmp_path_factory.mktemp("fresh_wheel")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"

    # 1. A wheel from a clean copy of the sources (an in-tree build would reuse a stale build/).
    src = base / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=ignore)
        else:
            shutil.copy2(path, src / name)
    dist = base / "dist"
    # This environment's setuptools if it meets the floor (fast, offline); else pip fetches one.
    isolation = ["--no-build-isolation"] if _floor_met() else []
    _check(subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", *isolation, "-q", "-w", str(dist),
                           str(src)], env=env, text=True, capture_output=True, timeout=600, check=False))
    (wheel,) = dist.glob("mjnav-*.whl")

    # 2. A fresh venv that borrows this environment's dependencies through a .pth file.
    venv = base / "venv"
    _check(subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], env=env, text=True,
                          capture_output=True, timeout=300, check=False))
    fresh_python = venv / "bin" / "python"
    site = subprocess.run([str(fresh_python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          text=True, capture_output=True, check=True, env=env).stdout.strip()
    ours = dict.fromkeys(sysconfig.get_paths()[k] for k in ("purelib", "platlib"))
    (Path(site) / "_mjnav_test_borrowed_deps.pth").write_text("".join(f"{p}\n" for p in ours))

    # 3. Install the wheel only, offline, with this environment's pip.
    _check(subprocess.run([sys.executable, "-m", "pip", "--python", str(fresh_python), "install", "-q",
                           "--no-deps", "--no-index", str(wheel)], env=env, text=True, capture_output=True,
                          timeout=300, check=False))
    workdir = base / "empty"
    workdir.mkdir()
    return FreshInstall(wheel=wheel, venv=venv, workdir=workdir, env=env)


@pytest.mark.slow
@pytest.mark.xdist_group("fresh_wheel")
def test_wheel_contents(fresh: FreshInstall) -> None:
    with zipfile.ZipFile(fresh.wheel) as wheel:
        names = set(wheel.namelist())
        dist_info = f"mjnav-{_version()}.dist-info"
        metadata = wheel.read(f"{dist_info}/METADATA").decode()
    assert f"{dist_info}/licenses/LICENSE" in names
    assert "mjnav/py.typed" in names
    assert "mjnav/schema/mjnav.xsd" in names
    assert "mjnav/__main__.py" in names
    assert "mjnav/resources.py" in names
    assert {f"mjnav/data/scenes/{s}.xml" for s in REPO_SCENES} <= names
    assert {f"mjnav/data/models/{m}" for m in REPO_MODELS} <= names
    code = {p.relative_to(ROOT).as_posix() for p in (ROOT / "mjnav").rglob("*.py") if "__pycache__" not in p.parts}
    assert code <= names, f"modules missing from the wheel: {sorted(code - names)}"
    assert not any(n.startswith(("models/", "scenes/", "tests/", "benchmarks/")) for n in names)
    assert f"Version: {_version()}" in metadata.splitlines()
    assert "License-Expression: Apache-2.0" in metadata.splitlines()


@pytest.mark.slow
@pytest.mark.xdist_group("fresh_wheel")
def test_wheel_data_found_inside_fresh_venv(fresh: FreshInstall) -> None:
    code = ("import mjnav, mjnav.constants as c; from mjnav import resources as r; "
            "print(mjnav.__file__); print(r.scenes_dir()); print(r.default_robot_model()); "
            "print(c.DEFAULT_ROBOT_MODEL); print(','.join(r.scene_names()))")
    out = _check(fresh.run(fresh.bin / "python", "-c", code)).stdout.splitlines()
    venv = fresh.venv.resolve()
    module, scenes, model, constant_model, names = out
    for path in (module, scenes, model, constant_model):
        assert Path(path).resolve().is_relative_to(venv), f"{path} is not inside the fresh venv {venv}"
    assert Path(model).is_file()
    assert Path(constant_model) == Path(model)
    assert names.split(",") == REPO_SCENES
    # The scenes' relative reference to the robot still holds inside the wheel.
    assert (Path(scenes) / "../models/diffdrive/diffdrive.xml").resolve() == Path(model).resolve()


@pytest.mark.slow
@pytest.mark.xdist_group("fresh_wheel")
def test_python_dash_m_mjnav(fresh: FreshInstall) -> None:
    proc = _check(fresh.run(fresh.bin / "python", "-m", "mjnav", "--help"))
    assert "run" in proc.stdout


@pytest.mark.slow
@pytest.mark.xdist_group("fresh_wheel")
def test_run_packaged_scene_by_path(fresh: FreshInstall) -> None:
    """Works today: the wheel's own scene file, which reaches the robot through ../models."""
    scene = _check(fresh.run(fresh.bin / "python", "-c", "from mjnav import resources; "
                             "print(resources.resolve_scene('circle_15'))")).stdout.strip()
    proc = _check(fresh.run(fresh.bin / "mjnav", "run", scene, "--no-video", "--duration", "2", "--quiet"))
    assert "min_separation" in proc.stdout


@pytest.mark.slow
@pytest.mark.xdist_group("fresh_wheel")
def test_version(fresh: FreshInstall) -> None:
    proc = _check(fresh.run(fresh.bin / "mjnav", "--version"))
    assert _version() in proc.stdout


@pytest.mark.slow
@pytest.mark.xdist_group("fresh_wheel")
def test_run_packaged_scene_by_name(fresh: FreshInstall) -> None:
    proc = _check(fresh.run(fresh.bin / "mjnav", "run", "circle_15", "--no-video", "--duration", "2", "--quiet"))
    assert "min_separation" in proc.stdout
