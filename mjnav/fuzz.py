"""A seeded mutator over the shipped scenes, and a harness that runs its cases like a new user would.

Each case is a mutated scenario file and sometimes mutated command-line options; it goes through
`mjnav validate` and, when that accepts it, a short `mjnav run` (in the ideal world when validate did
not build the fleet: above VALIDATE_BUILDS_UP_TO robots MuJoCo's model takes minutes to build, by
design). Mutations change attribute values, XML structure (elements removed, duplicated, moved or
copied into others: a <mover> inside a <robot>), names (MJCF and path payloads, duplicates), the
MJCF of <world> and of included files (flexcomp, replicate, huge counts, unbounded geoms), counts
near the limits (thousands of robots, crowded pillar fields), robot models (broken, scene files,
not MJCF) and bytes. Cases run in worker processes with an address-space limit
(`resource.setrlimit(RLIMIT_AS)`) and a per-case time limit, and each ends in one outcome:

    clean      exit status 2 with "mjnav: error:" (or an argparse usage error)
    accepted   exit status 0
    traceback  any other exception (the message is kept)
    hang       the case ran out of time (the worker is killed and replaced)
    memory     MemoryError, or the worker died
    escape     a file was written outside the paths the case gave (seen within the case's folder)

    python -m mjnav.fuzz --cases 300 --seed 0      # prints the counts; exit 1 on any failure
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import queue
import random
import resource
import select
import subprocess
import sys
import tempfile
import threading
import traceback
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lxml import etree

from mjnav import resources

OUTCOMES = ("clean", "accepted", "traceback", "hang", "memory", "escape")
FAILURES = ("traceback", "hang", "memory", "escape")
MEMORY_LIMIT = 2 << 30  # bytes of address space per worker (an idle worker with MuJoCo needs about 0.7 GiB)
CASE_TIMEOUT = 20.0  # s per case: validate plus a short run
RUN_DURATION = "0.2"  # simulated seconds of the short run

NASTY = (
    "0", "-1", "1e-320", "5e-324", "1e308", "-1e308", "1e300", "1e15", "1e9", "1e6", "100000", "1e8",
    "nan", "inf", "-inf", "1_0", "\u0661\u0662", "\uff11", "", " ", "abc", "1 2", "1 2 3", "1 2 3 4", "0x10",
    "true", "2", "0.5", "10", "3.5", "../../escape/x", "/abs/path", "a" * 300, "-0", "1e-9", "7",
)
ATTRIBUTES = (
    "name", "duration", "seed", "timestep", "integrator", "model", "wheel_radius", "track_width",
    "body_radius", "mass", "max_wheel_speed", "max_acceleration", "goal_axes", "type", "rate",
    "safety_radius", "lookahead", "radius", "rays", "pos", "goal", "yaw", "count", "center", "from", "to",
    "shift", "area", "pillars", "speed", "path", "loop", "latency", "dropout", "max_neighbors", "alpha",
    "bogus",
)
CHILDREN = (
    '<robot name="extra" pos="9 9" goal="9 8"/>', '<robot pos="1 1" goal="2 2"><robot pos="3 3" goal="4 4"/></robot>',
    "<sensor radius='2'/>", "<bogus/>", '<circle count="1e8" radius="3"/>', '<circle count="100000" radius="1e4"/>',
    '<replicate count="1000" offset="0.1 0 0"><replicate count="1000" offset="0 0.1 0">'
    '<geom type="sphere" size="0.01"/></replicate></replicate>',
    '<include file="missing_include.xml"/>', '<mover path="0 0; 1 1" speed="1e308"/>',
    '<geom type="box" size="0.1 0.1 0.1" pos="1e15 0 0"/>', "text<b/>",
)
# --duration values: refused, or accepted but short; a legitimately long run would only be slow
DURATIONS = ("0", "-1", "nan", "inf", "1e300", "1e-320", "5e-324", "1_0", "abc", "", "1e9", "1e15", "0.05", "0.3")
SETTINGS = ("max_neighbors", "name", "wheel_radius", "duration", "timestep", "rate", "radius", "alpha",
            "sensor.radius", "bogus", "safety_radius", "goal_axes")


@dataclass
class Case:
    """One mutated scenario file and the options of its short run."""

    number: int
    mutation: str
    text: bytes
    options: list[str] = field(default_factory=list)


# -- the mutator -------------------------------------------------------------------------------


def base_documents() -> list[tuple[str, Any]]:
    """The shipped scenes as trees, their relative paths made absolute (cases live elsewhere)."""
    documents = []
    for name in resources.scene_names():
        path = resources.scenes_dir() / f"{name}{resources.SCENE_SUFFIX}"
        root = etree.parse(str(path), etree.XMLParser(remove_comments=True)).getroot()
        for el in root.iter("robot_defaults", "robot"):
            if "model" in el.attrib:
                el.set("model", str((path.parent / el.get("model")).resolve()))
        documents.append((name, root))
    return documents


def mutate(root: Any, rng: random.Random, workdir: Path) -> tuple[str, bytes, list[str]]:
    """A mutated copy of `root`: (what was done, the file's bytes, extra run options)."""
    root = etree.fromstring(etree.tostring(root))
    elements = [el for el in root.iter() if isinstance(el.tag, str)]
    kind = rng.choice(tuple(MUTATIONS))
    done = MUTATIONS[kind](root, elements, rng, workdir)
    text = etree.tostring(root)
    if kind == "bytes":
        text = _raw(text, rng)
    options = _options(rng) if rng.random() < 0.3 else []
    return f"{kind}: {done}", text, options


def _set_attribute(root: Any, elements: list[Any], rng: random.Random, workdir: Path) -> str:
    el = rng.choice(elements)
    keys = list(el.attrib)
    key = rng.choice(keys) if keys and rng.random() < 0.7 else rng.choice(ATTRIBUTES)
    value = rng.choice(NASTY)
    el.set(key, value)
    return f"<{el.tag} {key}={value[:20]!r}>"


def _drop_attribute(root: Any, elements: list[Any], rng: random.Random, workdir: Path) -> str:
    candidates = [el for el in elements if el.attrib]
    if not candidates:
        return "nothing"
    el = rng.choice(candidates)
    key = rng.choice(list(el.attrib))
    del el.attrib[key]
    return f"<{el.tag}> without {key}"


def _add_child(root: Any, elements: list[Any], rng: random.Random, workdir: Path) -> str:
    el = rng.choice(elements)
    snippet = rng.choice(CHILDREN)
    el.append(etree.fromstring(f"<wrap>{snippet}</wrap>")[0])
    return f"<{el.tag}> + {snippet[:30]}"


def _remove_element(root: Any, elements: list[Any], rng: random.Random, workdir: Path) -> str:
    el = rng.choice(elements[1:])
    el.getparent().remove(el)
    return f"without <{el.tag}>"


def _duplicate_element(root: Any, elements: list[Any], rng: random.Random, workdir: Path) -> str:
    el = rng.choice(elements[1:])
    el.addnext(etree.fromstring(etree.tostring(el)))
    return f"<{el.tag}> twice"


def _broken_model(root: Any, elements: list[Any], rng: random.Random, workdir: Path) -> str:
    """A robot model without what the loader needs, or with it renamed."""
    model = etree.parse(str(resources.default_robot_model())).getroot()
    breaks: dict[str, Callable[[Any], None]] = {
        "no lookahead site": lambda m: _remove(m, ".//site[@name='lookahead']"),
        "unnamed free joint": lambda m: m.find(".//freejoint").attrib.pop("name"),
        "renamed wheel joint": lambda m: m.find(".//joint[@name='wheel_left']").set("name", "wl"),
        "no chassis": lambda m: _remove(m, ".//geom[@name='chassis']"),
        "no actuator": lambda m: _remove(m, ".//actuator/*"),
        "a scene file": lambda m: m.find("worldbody").extend(
            etree.fromstring('<wrap><geom name="floor" type="plane" size="0 0 1"/><light/></wrap>')),
        "a second free body": lambda m: m.find("worldbody").append(
            etree.fromstring('<body name="stowaway"><freejoint/><geom size="0.1"/></body>')),
    }
    what = rng.choice((*breaks, "not MJCF"))
    if what == "not MJCF":
        path = workdir / f"model_{rng.randrange(1 << 30)}.{rng.choice(('txt', 'xml', 'obj'))}"
        path.write_text("root:x:0:0:root:/root:/bin/bash\n")
    else:
        breaks[what](model)
        path = workdir / f"model_{rng.randrange(1 << 30)}.xml"
        path.write_bytes(etree.tostring(model))
    defaults = root.find("robot_defaults")
    if defaults is None:
        defaults = etree.SubElement(root, "robot_defaults")
    defaults.set("model", str(path))
    return what


ESCAPES = ("../../escape/x", "../../../x", "a/b", "..", "sub/../../../x")  # all land within the case folder


def _path_name(root: Any, elements: list[Any], rng: random.Random, workdir: Path) -> str:
    """A scenario name that is a path: outputs named after it would land outside the output folder."""
    name = rng.choice(ESCAPES)
    root.set("name", name)
    return f"name={name!r}"


def _move_element(root: Any, elements: list[Any], rng: random.Random, workdir: Path) -> str:
    """An element moved (or copied) into another: a <mover> inside a <robot>, a <robots> inside <world>."""
    el = rng.choice(elements[1:])
    hosts = [h for h in elements if h is not el and el not in h.iterancestors() and h not in el.iter()]
    if not hosts:
        return "nothing"
    host = rng.choice(hosts)
    copy = rng.random() < 0.5
    host.append(etree.fromstring(etree.tostring(el)) if copy else el)
    return f"<{el.tag}> {'copied' if copy else 'moved'} into <{host.tag}>"


INJECTED = 'x" type="sphere" size="0.1"/><body name="evil"><freejoint/><geom size="0.1"/></body><geom name="'
NAMES = (
    INJECTED, 'a"', "a/b", "../x", "a b", "-a", "é", "a" * 101, "", "x'/><geom size='1", "&amp;", "a..b",
    "floor", "world", "r0", "m0", "a\tb", "\u202e", "name/chassis",
)
NAMED = ("robot", "mover", "circle", "line", "random", "pillars")


def _names(root: Any, elements: list[Any], rng: random.Random, workdir: Path) -> str:
    """A robot, mover or generator name (a prefix) holding MJCF or path text, or every robot of one name."""
    named = [el for el in elements if el.tag in NAMED]
    if not named:
        return "nothing"
    if rng.random() < 0.2:
        for el in named:
            if el.tag in ("robot", "mover"):
                el.set("name", "twin")
        return "every robot and mover named 'twin'"
    el = rng.choice(named)
    key = "name" if el.tag in ("robot", "mover") else "prefix"
    value = rng.choice(NAMES)
    el.set(key, value)
    return f"<{el.tag} {key}={value[:20]!r}>"


MJCF = (
    '<flexcomp name="fx" type="grid" count="200 200 200" spacing="0.01 0.01 0.01" pos="5 5 1" dim="3"/>',
    '<replicate count="20"><flexcomp type="grid" count="30 30 1" dim="2" pos="9 9 1"/></replicate>',
    '<replicate count="+1000000"><geom type="sphere" size="0.01" pos="0 9 0"/></replicate>',
    '<replicate count="100" offset="0.1 0 0"><replicate count="101" offset="0 0.1 0">'
    '<geom type="sphere" size="0.01" pos="9 9 0"/></replicate></replicate>',
    '<composite type="particle" count="100 100 100" spacing="0.01"><geom size="0.001"/></composite>',
    '<geom type="box" size="0.1 0.1 0.1" pos="inf 0 0"/>', '<geom type="box" size="1e300 1 1" pos="0 9 0"/>',
    '<body name="loose" pos="9 9 1"><freejoint/><geom size="0.1"/></body>',
    '<geom name="floor" type="plane" size="0 0 1"/>', '<include file="inc_other.xml"/>', "<light/><camera/>",
)


def _included_mjcf(root: Any, elements: list[Any], rng: random.Random, workdir: Path) -> str:
    """MJCF in <world> that MuJoCo would blow up on (flexcomp, replicate, huge counts), directly or included."""
    snippet = rng.choice(MJCF)
    world = root.find("world")
    if world is None:
        world = etree.Element("world")
        root.insert(0, world)
    if rng.random() < 0.5:
        path = workdir / f"inc_{rng.randrange(1 << 30)}.xml"
        head = '<!DOCTYPE mujoco [<!ENTITY x "y">]>' if rng.random() < 0.1 else ""
        path.write_text(f"{head}<mujoco>{snippet}</mujoco>")
        world.append(etree.Element("include", file=str(path)))
        return f"included {snippet[:40]}"
    world.append(etree.fromstring(f"<wrap>{snippet}</wrap>")[0])
    return f"<world> + {snippet[:40]}"


def _crowd(root: Any, elements: list[Any], rng: random.Random, workdir: Path) -> str:
    """Counts near and past the limits: thousands of robots, explicit or generated, a crowded pillar field."""
    robots = root.find("robots")
    if robots is None:
        robots = etree.SubElement(root, "robots")
    choice = rng.randrange(4)
    if choice == 0:
        count = rng.choice((600, 10_001))  # past VALIDATE_BUILDS_UP_TO, past MAX_ROBOTS
        etree.SubElement(robots, "circle", count=str(count), radius=str(count * 0.15), center="0 200")
        return f"<circle count={count}>"
    if choice == 1:
        count = rng.choice((600, 5000, 10_001))
        name = rng.choice(("dup", None))
        for k in range(count):
            etree.SubElement(robots, "robot", name=name or f"x{k}", pos=f"{k * 0.5} 300", goal=f"{k * 0.5} 302")
        return f"{count} explicit robots" + (" of one name" if name else "")
    if choice == 2:
        pillars, half = rng.choice(((500, "15.2"), (500, "5"), (2000, "30"), (10_000, "60")))
        etree.SubElement(robots, "pillars", count="10", pillars=str(pillars), half_size=half, center="0 -200")
        return f"<pillars pillars={pillars} half_size={half}>"
    count = rng.choice((600, 10_001))
    etree.SubElement(robots, "random", count=str(count), area="-300 400 300 700")
    return f"<random count={count}>"


def _remove(model: Any, xpath: str) -> None:
    for el in model.findall(xpath):
        el.getparent().remove(el)


MUTATIONS: dict[str, Callable[[Any, list[Any], random.Random, Path], str]] = {
    "set": _set_attribute, "set2": _set_attribute, "drop": _drop_attribute, "child": _add_child,
    "remove": _remove_element, "duplicate": _duplicate_element, "model": _broken_model, "name": _path_name,
    "bytes": lambda *_: "raw bytes", "move": _move_element, "names": _names, "mjcf": _included_mjcf,
    "crowd": _crowd,
}

ATTACKS = (
    b'<!DOCTYPE s [<!ENTITY x SYSTEM "file:///etc/passwd">]><scenario name="&x;"><robots/></scenario>',
    b'<!DOCTYPE s [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">'
    b'<!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;"><!ENTITY d "&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;">'
    b'<!ENTITY e "&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;"><!ENTITY f "&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;">'
    b'<!ENTITY g "&f;&f;&f;&f;&f;&f;&f;&f;&f;&f;">]><scenario name="&g;"><robots/></scenario>',
    b'<scenario xmlns:xi="http://www.w3.org/2001/XInclude"><xi:include href="/etc/passwd" parse="text"/>'
    b"<robots/></scenario>",
)


def _raw(text: bytes, rng: random.Random) -> bytes:
    choice = rng.randrange(5)
    at = rng.randrange(len(text))
    if choice == 0:
        return text[:at] + b"\xff\xfe" + text[at:]
    if choice == 1:
        return text[:at]
    if choice == 2:
        return rng.choice(ATTACKS)
    if choice == 3:
        return text.replace(b'name="', b'name="\xff', 1)
    return text[:at] + b"&undefined;" + text[at:]


def _options(rng: random.Random) -> list[str]:
    choice = rng.randrange(4)
    if choice == 0:
        return ["--set", f"{rng.choice(SETTINGS)}={rng.choice(NASTY)}"]
    if choice == 1:
        return ["--duration", rng.choice(DURATIONS)]
    if choice == 2:
        return ["--follow", rng.choice(("nosuchrobot", "a", ""))]
    return ["--seed", rng.choice(NASTY)]


def cases(count: int, seed: int, workdir: Path) -> Iterable[Case]:
    rng = random.Random(seed)
    documents = base_documents()
    for number in range(count):
        _, root = rng.choice(documents)
        mutation, text, options = mutate(root, rng, workdir)
        yield Case(number, mutation, text, options)


# -- the harness -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Outcome:
    case: Case
    kind: str
    detail: str = ""


class Worker:
    """A child process that runs cases through `mjnav.cli.main`, one JSON line per case."""

    def __init__(self, memory_limit: int) -> None:
        self.memory_limit = memory_limit
        self.process = self._start()

    def _start(self) -> subprocess.Popen[str]:
        return subprocess.Popen([sys.executable, "-m", "mjnav.fuzz", "--worker", str(self.memory_limit)],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                text=True)

    def run(self, request: dict[str, Any], timeout: float) -> dict[str, Any]:
        process = self.process
        assert process.stdin is not None and process.stdout is not None
        try:
            process.stdin.write(json.dumps(request) + "\n")
            process.stdin.flush()
        except BrokenPipeError:
            return self._restart({"kind": "memory", "detail": "the worker died"})
        ready, _, _ = select.select([process.stdout], [], [], timeout)
        if not ready:
            return self._restart({"kind": "hang", "detail": f"no answer within {timeout:g} s"})
        line = process.stdout.readline()
        if not line:
            return self._restart({"kind": "memory", "detail": f"the worker died ({process.wait()})"})
        answer: dict[str, Any] = json.loads(line)
        return answer

    def _restart(self, answer: dict[str, Any]) -> dict[str, Any]:
        self.close()
        self.process = self._start()
        return answer

    def close(self) -> None:
        self.process.kill()
        self.process.wait()


def run_cases(count: int, seed: int, workers: int = 2, timeout: float = CASE_TIMEOUT,
              memory_limit: int = MEMORY_LIMIT, progress: Callable[[Outcome], None] | None = None) -> list[Outcome]:
    """Generate `count` cases from `seed` and run them on `workers` processes."""
    outcomes: list[Outcome] = []
    with tempfile.TemporaryDirectory(prefix="mjnav-fuzz-") as tmp:
        root = Path(tmp)
        todo: queue.Queue[Case] = queue.Queue()
        for case in cases(count, seed, root):
            todo.put(case)
        lock = threading.Lock()

        def drain() -> None:
            worker = Worker(memory_limit)
            try:
                while True:
                    try:
                        case = todo.get_nowait()
                    except queue.Empty:
                        return
                    outcome = run_case(worker, case, root, timeout)
                    with lock:
                        outcomes.append(outcome)
                        if progress is not None:
                            progress(outcome)
            finally:
                worker.close()

        threads = [threading.Thread(target=drain) for _ in range(workers)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    return sorted(outcomes, key=lambda o: o.case.number)


def run_case(worker: Worker, case: Case, root: Path, timeout: float) -> Outcome:
    home = root / f"case_{case.number}"
    out = home / "a" / "b" / "out"  # deep enough that a name with "../.." still lands in `home`, where it is seen
    home.mkdir()
    scene = home / "scene.xml"
    scene.write_bytes(case.text)
    run = ["run", str(scene), "--no-video", "--quiet", "--duration", RUN_DURATION, "--out", str(out),
           "--metrics", str(out / "metrics.json"), *case.options]
    answer = worker.run({"cwd": str(home), "commands": [["validate", str(scene)], run]}, timeout)
    kind = answer["kind"]
    if kind in ("clean", "accepted"):
        stray = [p for p in home.rglob("*") if p.is_file() and out not in p.parents and p != scene]
        if stray:
            return Outcome(case, "escape", f"wrote {stray[0]}")
    return Outcome(case, kind, answer.get("detail", ""))


def counts(outcomes: Iterable[Outcome]) -> dict[str, int]:
    tally = Counter(o.kind for o in outcomes)
    return {kind: tally.get(kind, 0) for kind in OUTCOMES}


# -- inside a worker ---------------------------------------------------------------------------


def serve(memory_limit: int) -> None:
    """The worker loop: one request per stdin line, one JSON answer per stdout line."""
    resource.setrlimit(resource.RLIMIT_AS, (memory_limit, memory_limit))
    answers = sys.stdout
    for line in sys.stdin:
        request = json.loads(line)
        os.chdir(request["cwd"])
        answer: dict[str, Any] = {"kind": "accepted"}
        for command in request["commands"]:
            if answer.get("unbuilt") and command[0] == "run":  # its MuJoCo model takes minutes to build, by design
                command = [*command, "--world", "unicycle"]
            answer = _command(command)
            if answer["kind"] != "accepted":
                break
        answers.write(json.dumps(answer) + "\n")
        answers.flush()


def _command(argv: list[str]) -> dict[str, Any]:
    from mjnav.cli import main

    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(argv)
    except SystemExit as exit_:
        code = exit_.code if isinstance(exit_.code, int) else 1
    except MemoryError:
        return {"kind": "memory", "detail": "MemoryError"}
    except Exception:
        return {"kind": "traceback", "detail": traceback.format_exc(limit=-3)}
    message = err.getvalue()
    if code == 0:
        return {"kind": "accepted", "unbuilt": "building it takes about" in out.getvalue()}
    if code == 2 and ("mjnav: error:" in message or "usage:" in message):
        return {"kind": "clean", "detail": message.strip().splitlines()[-1][:300]}
    return {"kind": "traceback", "detail": f"exit status {code}: {message[-300:]}"}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m mjnav.fuzz", description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--timeout", type=float, default=CASE_TIMEOUT, help="seconds per case")
    parser.add_argument("--verbose", action="store_true", help="print every failure")
    parser.add_argument("--worker", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker is not None:
        serve(args.worker)
        return 0
    outcomes = run_cases(args.cases, args.seed, args.workers, args.timeout)
    for outcome in outcomes:
        if outcome.kind in FAILURES and args.verbose:
            print(f"[{outcome.case.number}] {outcome.kind}: {outcome.case.mutation} "
                  f"{' '.join(outcome.case.options)}\n    {outcome.detail.strip()[-400:]}")
    tally = counts(outcomes)
    print(" ".join(f"{kind}={n}" for kind, n in tally.items()))
    return 1 if any(tally[k] for k in FAILURES) else 0


if __name__ == "__main__":
    sys.exit(main())
