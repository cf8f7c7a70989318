"""The README's comparison: every controller on the stress families and the shipped scenes, in both worlds.

    python benchmarks/comparison.py [--seeds 0-1] [--worlds mujoco,unicycle] [--controllers A,B,...]
                                    [--workers 2] [--out comparisons/readme]

Runs the stress suite (`mjnav stress --controllers ...`, sensor noise off) and `mjnav compare` on every shipped
scene (seed 0: the shipped scenes hold no randomness) for each world, then prints Markdown: the machine and
versions, and per world one table of families and one of scenes, a column per controller, each cell
"arrived / contacts / pairs below r - 1 cm / mean time to goal". Every run and table goes to --out as JSON/CSV
(--tables-only rebuilds the tables from them).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from importlib import metadata
from pathlib import Path
from typing import Any

from tqdm import tqdm

from mjnav import compare, resources, stress


def versions() -> str:
    names = ("mjnav", "mujoco", "numpy", "numba", "navground")
    found = []
    for name in names:
        try:
            found.append(f"{name} {metadata.version(name)}")
        except metadata.PackageNotFoundError:
            found.append(f"{name} -")
    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor()) if Path("/proc/cpuinfo").exists() else ""
    return f"{os.cpu_count()} cores ({cpu}), Python {platform.python_version()}, " + ", ".join(found)


def cell(arrived: float | None, contacts: int, below: int, to_goal: float | None) -> str:
    time_text = "-" if to_goal is None or to_goal != to_goal else f"{to_goal:.1f} s"
    arrived_text = "-" if arrived is None else f"{arrived:.2f}"
    return f"{arrived_text} / {contacts} / {below} / {time_text}"


def pivot(rows: list[dict[str, Any]], key: str, controllers: list[str]) -> str:
    """Markdown: a row per `key` value, a column per controller."""
    cells: dict[str, dict[str, str]] = {}
    for row in rows:
        cells.setdefault(str(row[key]), {})[str(row["controller"])] = row["cell"]
    lines = [f"| {key} | " + " | ".join(controllers) + " |", "|---" * (len(controllers) + 1) + "|"]
    lines += [f"| {name} | " + " | ".join(found.get(c, "-") for c in controllers) + " |"
              for name, found in cells.items()]
    return "\n".join(lines)


def families(world: str, controllers: list[str], seeds: list[int], workers: int, out: Path,
             tables_only: bool = False) -> list[dict[str, Any]]:
    path = out / f"stress_{world}.json"
    if tables_only:
        summary = json.loads(path.read_text())["summary"]
    else:
        names = list(stress.FAMILIES)
        with tqdm(total=len(names) * len(controllers) * len(seeds), unit="run", desc=f"stress {world}") as bar:
            rows = stress.run_suite(names, seeds, [False], world=world, workers=workers, controllers=controllers,
                                    progress=lambda row: bar.update())
        summary = stress.summarise(rows)
        stress.write_json(rows, summary, path)
    return [{"family": s["family"], "controller": s["controller"],
             "cell": cell(s["success"], s["contacts"] + s["obstacle_contacts"], s["pairs_below_r_1cm"],
                          s["mean_time_to_goal_s"])} for s in summary]


def scenes(world: str, controllers: list[str], workers: int, out: Path, tables_only: bool = False
           ) -> list[dict[str, Any]]:
    import pandas as pd

    directory = out / f"scenes_{world}"
    if tables_only:
        table = pd.read_csv(directory / compare.FILES["runs"], dtype={"error": str, "recording": str})
        table[["error", "recording"]] = table[["error", "recording"]].fillna("")
    else:
        items = compare.plan(list(resources.scene_names()), controllers, [0], world=world, out=directory)
        with tqdm(total=len(items), unit="run", desc=f"scenes {world}") as bar:
            table = compare.run(items, workers=workers, progress=lambda row: bar.update())
    summary = compare.summarise(table)
    compare.write(table, summary, directory)
    return [{"scene": r["scene"], "controller": r["controller"],
             "cell": cell(r["arrived"], int(r["contacts"] + r["obstacle_contacts"]), int(r["pairs_below_r"]),
                          r["mean_time_to_goal_s"])} for r in summary.to_dict("records")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0-1", type=stress.parse_seeds, help="stress seeds (default 0-1)")
    parser.add_argument("--worlds", default="mujoco,unicycle")
    parser.add_argument("--controllers", default=",".join(compare.COMPARED))
    parser.add_argument("--workers", type=int, default=stress.default_workers())
    parser.add_argument("--out", type=Path, default=Path("comparisons/readme"))
    parser.add_argument("--tables-only", action="store_true",
                        help="rebuild the tables from the runs already in --out, without running them again")
    args = parser.parse_args()
    controllers = compare.parse_controllers(args.controllers)
    args.out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    sections = [f"Machine: {versions()}.", ""]
    for world in args.worlds.split(","):
        sections += [f"**{world}**, stress families (seeds {args.seeds[0]}-{args.seeds[-1]}, noise off):", "",
                     pivot(families(world, controllers, args.seeds, args.workers, args.out, args.tables_only),
                           "family", controllers),
                     "", f"**{world}**, shipped scenes:", "",
                     pivot(scenes(world, controllers, args.workers, args.out, args.tables_only), "scene",
                           controllers), ""]
    took = "" if args.tables_only else f" {(time.perf_counter() - started) / 60:.0f} min on this machine."
    sections.append("Each cell: arrived (the fraction of robots at their goal at the end, touched or not) / contacts "
                    f"(robot and obstacle) / pairs below r - 1 cm / mean time to goal of those arrived.{took}")
    text = "\n".join(sections) + "\n"
    (args.out / "comparison.md").write_text(text)
    (args.out / "arguments.json").write_text(json.dumps({**vars(args), "out": str(args.out)}, indent=2) + "\n")
    print(text)


if __name__ == "__main__":
    main()
