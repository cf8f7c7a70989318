"""The docs build without a warning, and every code block in them and in the README works as written.

Included files (`--8<--`) are read in. Python blocks run (in a scratch directory, every simulation capped
at 2 s so the suite stays short); XML blocks validate; `mjnav ...` command lines parse with the CLI's own
parser (runs are the CLI tests' job); JSON and TOML blocks parse.
"""

import argparse
import json
import re
import shlex
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import mjnav
from mjnav import cli, resources
from mjnav.controllers import CONTROLLERS
from mjnav.scenario.generators import GENERATORS
from mjnav.scenario.parser import loads
from mjnav.sensors import SENSORS

ROOT = Path(__file__).resolve().parents[1]
PAGES = [*sorted((ROOT / "docs").glob("*.md")), ROOT / "README.md"]
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)
SYNOPSIS = re.compile(r"\[|\b[A-Z]{2,}\b")  # "mjnav run SCENE [--video PATH]": a synopsis, not a command
CAP_S = 2.0


INCLUDE = re.compile(r'^--8<-- "([^"]+)"$', re.M)  # pymdownx.snippets: a file of the repository, inline


def blocks(language: str) -> list[tuple[str, str]]:
    found = []
    for page in PAGES:
        for k, (lang, code) in enumerate(FENCE.findall(page.read_text())):
            if lang == language:
                found.append((f"{page.name}#{k}", INCLUDE.sub(lambda m: (ROOT / m.group(1)).read_text(), code)))
    return found


def test_the_docs_build_strict(tmp_path):
    pytest.importorskip("mkdocs")
    pytest.importorskip("material")
    out = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path)],
                         cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-3000:]
    assert (tmp_path / "scenarios" / "index.html").read_text().count("effective_center") >= 1  # generated


@pytest.mark.parametrize(("where", "code"), blocks("python"), ids=[w for w, _ in blocks("python")])
def test_python_blocks_run(where, code, tmp_path, monkeypatch):
    if "mjnav.env" in code:
        pytest.importorskip("pettingzoo")
    monkeypatch.chdir(tmp_path)
    original = mjnav.simulation.Simulation.__init__

    def capped(self, scenario, *args, duration=None, **kwargs):
        original(self, scenario, *args, duration=min(duration or scenario.duration, CAP_S), **kwargs)

    monkeypatch.setattr(mjnav.simulation.Simulation, "__init__", capped)
    # a block may register a type (the worked plugin does): each starts from the built-in types alone
    for registry in (CONTROLLERS, SENSORS, GENERATORS):
        monkeypatch.setattr(registry, "_types", {name: cls for name, cls in registry._types.items()
                                                 if cls.__module__.startswith("mjnav.")})
    exec(compile(code, where, "exec"), {"__name__": "__docs__"})


@pytest.mark.parametrize(("where", "code"), blocks("xml"), ids=[w for w, _ in blocks("xml")])
def test_xml_blocks_validate(where, code):
    loads(code, base_dir=resources.scenes_dir(), name=where)


def _commands() -> list[tuple[str, str]]:
    return [(where, line.split("#")[0].strip()) for where, code in blocks("sh") for line in code.splitlines()
            if line.startswith("mjnav ") and not SYNOPSIS.search(line.split("#")[0])]


@pytest.mark.parametrize(("where", "line"), _commands(), ids=[f"{w}:{line[:40]}" for w, line in _commands()])
def test_command_lines_parse(where, line):
    parser = cli._parser()
    try:
        args = parser.parse_args(shlex.split(line)[1:])
    except SystemExit as err:
        raise AssertionError(f"{where}: {line!r} does not parse") from err
    assert isinstance(args, argparse.Namespace) and callable(args.handler)


@pytest.mark.parametrize(("where", "code"), blocks("toml"), ids=[w for w, _ in blocks("toml")])
def test_toml_blocks_parse(where, code):
    assert tomllib.loads(code)


@pytest.mark.parametrize(("where", "code"), blocks("json"), ids=[w for w, _ in blocks("json")])
def test_json_blocks_parse(where, code):
    text = code.strip()
    json.loads(text if text.startswith("{") else "{" + text.rstrip(",") + "}")
