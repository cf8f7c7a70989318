"""The stress suite: families of scenarios nobody tuned, run on default settings over seeds.

Each family builds a scenario from a seed (jittered layouts) with or without declared sensor
noise, runs it, and the suite reports per family: runs, success, contacts, pairs closer than
r - 1 cm, the deepest violation, makespan and infeasible steps. `mjnav stress` runs it in
parallel processes; `--quick` is the short version `make test` runs.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tabulate import tabulate

from mjnav import config, outputs, parallel, resources
from mjnav.scenario.parser import loads
from mjnav.spec import Scenario, ScenarioWarning

NOISE = 'position_noise="0.02" velocity_noise="0.05" latency="1" dropout="0.05"'  # the declared bounds


@dataclass(frozen=True)
class Family:
    name: str
    doc: str
    build: Callable[[np.random.Generator, str], str]  # (rng, sensor attributes) -> scenario XML
    quick: bool = False  # part of the short suite


def _document(name: str, duration: float, robots: str, sensor: str, controller: str = "", world: str = "",
              movers: str = "") -> str:
    return (f'<scenario name="{name}" duration="{duration:g}">'
            f'<controller {controller}/><sensor {sensor}/>'
            + (f"<world>{world}</world>" if world else "")
            + f"<robots>{robots}</robots>"
            + (f"<movers>{movers}</movers>" if movers else "")
            + "</scenario>")


def antipodal(count: int, radius: float, duration: float) -> Callable[[np.random.Generator, str], str]:
    """A circle swap at 20 Hz with r only 2 cm above the contact distance (0.2 m)."""

    def build(rng: np.random.Generator, sensor: str) -> str:
        phase = rng.uniform(0, 2 * math.pi / count)
        robots = f'<circle count="{count}" radius="{radius + rng.uniform(-0.1, 0.1):.3f}" phase="{phase:.4f}"/>'
        return _document(f"antipodal_{count}", duration, robots, sensor, 'rate="20" safety_radius="0.22"')

    return build


def random_field(rng: np.random.Generator, sensor: str) -> str:
    seed = int(rng.integers(0, 2**31))
    robots = f'<random count="40" area="-5 -5 5 5" min_spacing="0.8" seed="{seed}"/>'
    return _document("random_40", 60, robots, sensor)


def parked(rng: np.random.Generator, sensor: str) -> str:
    """Two columns cross through three robots already parked on their goals."""
    x = rng.uniform(-0.2, 0.2)
    parked_robots = "".join(f'<robot name="p{k}" pos="{x:.3f} {y:.3f}" goal="{x:.3f} {y:.3f}"/>'
                            for k, y in enumerate((-0.9, 0.0, 0.9)))
    dy = rng.uniform(-0.3, 0.3)
    columns = (f'<line count="4" from="-3.5 {-1.2 + dy:.3f}" to="-3.5 {1.2 + dy:.3f}" shift="7 0" prefix="e"/>'
               f'<line count="4" from="3.5 {-1.0 - dy:.3f}" to="3.5 {1.4 - dy:.3f}" shift="-7 0" prefix="w"/>')
    return _document("parked", 60, parked_robots + columns, sensor)


def dense_circle(rng: np.random.Generator, sensor: str) -> str:
    phase = rng.uniform(0, 2 * math.pi / 24)
    return _document("dense_24", 60, f'<circle count="24" radius="2.5" phase="{phase:.4f}"/>', sensor)


def heterogeneous(rng: np.random.Generator, sensor: str) -> str:
    """Small fast robots and big slow ones (body 0.15 m, wheels 5 cm, 10 rad/s) swap on one circle."""
    phase = rng.uniform(0, math.pi / 6)
    small = f'<circle count="6" radius="3" phase="{phase:.4f}" prefix="s" safety_radius="0.3"/>'
    big = (f'<circle count="6" radius="3" phase="{phase + math.pi / 6:.4f}" prefix="b" body_radius="0.15" '
           'wheel_radius="0.05" track_width="0.26" max_wheel_speed="10" mass="2" safety_radius="0.35"/>')
    return _document("heterogeneous", 60, small + big, sensor, 'safety_radius="0.3"')


def rate_10(rng: np.random.Generator, sensor: str) -> str:
    """The 15-robot circle swap at a 10 Hz control rate."""
    phase = rng.uniform(0, 2 * math.pi / 15)
    robots = f'<circle count="15" radius="{3.0 + rng.uniform(-0.1, 0.1):.3f}" phase="{phase:.4f}"/>'
    return _document("rate_10", 60, robots, sensor, 'rate="10"')


def corridor_movers(rng: np.random.Generator, sensor: str) -> str:
    """Three robots each way along a 2.4 m corridor while a mover walks up and down it, reversing at its ends."""
    walls = "".join(f'<geom name="wall_{side}" type="box" size="3 0.1 0.25" pos="0 {y} 0.25"/>'
                    for side, y in (("n", 1.3), ("s", -1.3)))
    dy = rng.uniform(-0.1, 0.1)
    robots = (f'<line count="3" from="-4.5 {-0.6 + dy:.3f}" to="-4.5 {0.6 + dy:.3f}" shift="9 0" prefix="e"/>'
              f'<line count="3" from="4.5 {-0.6 - dy:.3f}" to="4.5 {0.6 - dy:.3f}" shift="-9 0" prefix="w"/>')
    y = rng.uniform(-0.6, 0.6)
    movers = (f'<mover name="m0" radius="0.2" speed="{rng.uniform(0.25, 0.4):.2f}" loop="true" '
              f'path="-2.5 {y:.2f}; 2.5 {y:.2f}"/>')
    return _document("corridor_movers", 90, robots, sensor, world=walls, movers=movers)


def pillars_movers(rng: np.random.Generator, sensor: str) -> str:
    seed = int(rng.integers(0, 2**31))
    robots = f'<pillars count="20" pillars="14" seed="{seed}"/>'
    movers = "".join(
        f'<mover name="m{k}" radius="0.2" speed="{rng.uniform(0.25, 0.45):.2f}" path="{x:.2f} -4.6; {x:.2f} 4.6"/>'
        for k, x in enumerate((-2.5, 0.4, 3.1)))
    return _document("pillars_movers", 90, robots, sensor, movers=movers)


FAMILIES: dict[str, Family] = {f.name: f for f in (
    Family("antipodal_15", "15 robots swap across a 3 m circle, 20 Hz, r = 0.22 m", antipodal(15, 3.0, 40), True),
    Family("antipodal_50", "50 robots swap across a 6 m circle, 20 Hz, r = 0.22 m", antipodal(50, 6.0, 60)),
    Family("antipodal_100", "100 robots swap across a 10 m circle, 20 Hz, r = 0.22 m", antipodal(100, 10.0, 90)),
    Family("random_40", "40 robots between random starts and goals in 10 x 10 m", random_field),
    Family("parked", "two columns of 4 cross three robots parked on their goals", parked, True),
    Family("dense_24", "24 robots swap across a 2.5 m circle (0.65 m apart)", dense_circle, True),
    Family("heterogeneous", "6 small fast and 6 big slow robots swap on one circle", heterogeneous),
    Family("pillars_movers", "20 robots among 14 pillars while 3 movers walk through", pillars_movers),
    Family("rate_10", "15 robots swap across a 3 m circle at a 10 Hz control rate", rate_10),
    Family("corridor_movers", "3 robots each way along a 2.4 m corridor, a mover reversing in it",
           corridor_movers),
)}


@dataclass(frozen=True)
class Run:
    family: str
    seed: int
    noise: bool
    world: str
    controller: str | None = None  # a registered controller type for every robot; None: the default


def scenario_of(run: Run) -> Scenario:
    family = FAMILIES[run.family]
    rng = np.random.default_rng([run.seed, sum(map(ord, run.family))])
    text = family.build(rng, NOISE if run.noise else "")
    overrides = {"controller.type": run.controller} if run.controller else None
    with warnings.catch_warnings():  # movers crossing the field (pillars_movers) are what the family tests
        warnings.filterwarnings("ignore", "passes within", ScenarioWarning)
        return loads(text, base_dir=resources.scenes_dir(), name=f"{run.family}[seed={run.seed}]",
                     overrides=overrides)


def execute(run: Run) -> dict[str, Any]:
    """Run one member of the suite and keep what the summary needs."""
    from mjnav.simulation import Simulation

    scn = scenario_of(run)
    result = Simulation(scn, world=run.world).run(seed=run.seed)
    m, rec = result.metrics, result.recording
    # each pair against its own r (the smaller of the two robots' safety radii), as the metrics judge it;
    # None when no pair ever came within the tracked range
    margins = rec.close_pair_gap - rec.pair_radius()
    deepest = float(margins.min()) if len(margins) else None
    return {**asdict(run), **{k: m[k] for k in (
        "n_robots", "n_reached", "collisions", "obstacle_collisions", "mover_collisions_blamed",
        "safety_violations", "min_separation", "makespan", "mean_time_to_goal", "mean_wait_s", "infeasible_steps",
        "wall_s")},
            "deepest_violation": None if deepest is None else round(deepest, 4)}


def summarise(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One line per (family, noise, controller): totals over seeds."""
    groups: dict[tuple[str, bool, str], list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["family"], row["noise"], row.get("controller") or "default"), []).append(row)
    summary = []
    for (family, noise, controller), members in sorted(groups.items()):
        makespans = [m["makespan"] for m in members if m["makespan"] is not None]
        to_goal = [m["mean_time_to_goal"] for m in members if m["mean_time_to_goal"] is not None]
        deepest = [m["deepest_violation"] for m in members if m["deepest_violation"] is not None]
        summary.append({
            "family": family, "noise": "on" if noise else "off", "controller": controller, "runs": len(members),
            "success": round(sum(m["n_reached"] for m in members) / sum(m["n_robots"] for m in members), 4),
            "contacts": sum(m["collisions"] for m in members),
            "obstacle_contacts": sum(m["obstacle_collisions"] for m in members),
            "blamed_mover_contacts": sum(m["mover_collisions_blamed"] for m in members),
            "pairs_below_r_1cm": sum(m["safety_violations"] for m in members),
            "deepest_violation_m": min(deepest) if deepest else None,
            "makespan_max_s": max(makespans) if len(makespans) == len(members) else None,
            "mean_time_to_goal_s": round(float(np.mean(to_goal)), 2) if len(to_goal) == len(members) else None,
            "mean_wait_s": round(float(np.mean([m["mean_wait_s"] for m in members])), 2),
            "infeasible_steps": sum(m["infeasible_steps"] for m in members),
        })
    return summary


def run_suite(families: Iterable[str], seeds: Iterable[int], noise: Iterable[bool], world: str = "mujoco",
              workers: int = 2, progress: Callable[[dict[str, Any]], None] | None = None,
              controllers: Sequence[str | None] = (None,)) -> list[dict[str, Any]]:
    """Every (family, seed, noise, controller) run, in parallel processes; rows in a fixed order."""
    runs = [Run(f, s, n, world, c) for f in families for c in controllers for n in noise for s in seeds]
    return parallel.run_all(execute, runs, workers=workers, progress=progress)


def table(summary: Sequence[dict[str, Any]], fmt: str = "simple") -> str:
    """The summary as a text table (`fmt="github"` for the README)."""
    text: str = tabulate(summary, headers="keys", tablefmt=fmt, missingval="-", floatfmt=".4g")
    return text


def write_json(rows: Sequence[dict[str, Any]], summary: Sequence[dict[str, Any]], path: Path) -> Path:
    """Every run and the summary as JSON, written whole or not at all (`outputs.write_text`)."""
    return outputs.write_text(path, json.dumps({"summary": list(summary), "runs": list(rows)}, indent=2) + "\n")


MAX_SEEDS = 100_000  # seeds of one suite or sweep: each is at least one run


def parse_seeds(text: str) -> list[int]:
    """'0-4' or '0,3,7' -> seeds; ValueError for anything else, for a seed a recording cannot hold (as a
    scenario's seed) and for more than MAX_SEEDS of them."""
    seeds: list[int] = []
    for part in text.split(","):
        low_text, sep, high_text = part.partition("-")
        low = _seed(low_text)
        high = _seed(high_text) if sep else low
        if high < low:
            raise ValueError(f"the range {part.strip()!r} holds no seed")
        if len(seeds) + high - low + 1 > MAX_SEEDS:
            raise ValueError(f"more than {MAX_SEEDS} seeds (mjnav.stress.MAX_SEEDS)")
        seeds.extend(range(low, high + 1))
    return seeds


def _seed(text: str) -> int:
    try:
        seed: int = config.SCENARIO_PARAMS["seed"].parse(text)
    except ValueError as err:
        raise ValueError(f"seed {text.strip()!r}: {err}") from None
    return seed


def default_workers() -> int:
    return parallel.default_workers()
