"""`mjnav compare`: controllers side by side on the same scenes, seeds, robots and world.

Every (scene, controller, seed) is one run of the sweep machinery (`mjnav.sweep`: local processes or Ray,
recordings in `<out>/runs`), the scene's controller type set from outside (its settings of another type
are dropped, the common ones kept: `mjnav.scenario.parser.apply_overrides`). The table has one row per
scene and controller, totals or means over the seeds; it is written as CSV and Markdown beside the
per-run table, and drawn as box plots of each robot's time to goal and each run's closest pair per
controller, and success against the number of robots.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mjnav import outputs
from mjnav.controllers import CONTROLLERS
from mjnav.sweep import Interrupted, SweepRun, run_sweep, runs

if TYPE_CHECKING:
    import pandas as pd

# the default comparison: MA-CLF-QP and every baseline
COMPARED = ("ma-clf-qp", "orca", "hrvo", "social-force", "cbf", "go-to-goal")
KEY = "controller.type"  # the one grid setting of a comparison
FILES = {"runs": "runs.csv", "table": "compare.csv", "markdown": "compare.md"}
PLOTS = {"time_to_goal": "time_to_goal.png", "closest_pair": "closest_pair.png", "success": "success_vs_n.png"}
# the table's columns: (name, per-run metric, how the seeds combine)
COLUMNS = (
    ("success", "success_rate", "mean"),  # arrived without ever touching anything
    ("arrived", "arrived", "mean"),
    ("contacts", "collisions", "sum"),
    ("obstacle_contacts", "obstacle_collisions", "sum"),
    ("mover_contacts", "mover_collisions", "sum"),
    ("pairs_below_r", "safety_violations", "sum"),
    ("closest_pair_m", "min_separation", "min"),
    ("mean_time_to_goal_s", "mean_time_to_goal", "mean"),
    ("makespan_s", "makespan", "mean"),
    ("mean_wait_s", "mean_wait_s", "mean"),
    ("infeasible_steps", "infeasible_steps", "sum"),
    ("decide_us", "control_us_median", "median"),
)


def parse_controllers(text: str) -> list[str]:
    """'ma-clf-qp,orca' -> registered controller names (ValueError naming the unknown ones)."""
    names = [name.strip() for name in text.split(",") if name.strip()]
    if not names:
        raise ValueError("no controller given (e.g. ma-clf-qp,orca)")
    unknown = [name for name in names if name not in CONTROLLERS]
    if unknown:
        raise ValueError(f"unknown controller {', '.join(map(repr, unknown))}; known: {', '.join(CONTROLLERS.names())}")
    if len(set(names)) != len(names):
        raise ValueError(f"a controller given twice in {text!r}")
    return names


def plan(scenes: Sequence[str], controllers: Sequence[str], seeds: Sequence[int], *, world: str = "mujoco",
         duration: float | None = None, out: Path | None = None, plugins: Sequence[str] = ()) -> list[SweepRun]:
    """Every run of the comparison, scene by scene, controller by controller."""
    settings = [(KEY, ",".join(controllers))]
    return [item for scene in scenes
            for item in runs(scene, settings, seeds, world=world, duration=duration, out=out, plugins=plugins)]


def run(items: Sequence[SweepRun], **options: Any) -> pd.DataFrame:
    """Every run (`mjnav.sweep.run_sweep`'s options and its `Interrupted`)."""
    return run_sweep(items, **options)


def summarise(table: pd.DataFrame) -> pd.DataFrame:
    """One row per scene and controller: the runs, failed runs, robots and the `COLUMNS` over the seeds
    (a mean over the runs that have the metric: a makespan exists only where every robot arrived)."""
    import pandas as pd

    data = table.assign(failed=table["error"] != "")
    data = data.assign(arrived=pd.to_numeric(data["n_reached"], errors="coerce")
                       / pd.to_numeric(data["n_robots"], errors="coerce"))
    data = data.assign(**{metric: pd.to_numeric(data[metric], errors="coerce") for _, metric, _ in COLUMNS},
                       n_robots=pd.to_numeric(data["n_robots"], errors="coerce"))
    groups = data.groupby(["scene", KEY], sort=False)
    result = groups.agg(runs=("seed", "size"), failed=("failed", "sum"), robots=("n_robots", "max"),
                        **{name: (metric, how) for name, metric, how in COLUMNS})
    complete = groups["makespan"].apply(lambda column: int(column.notna().sum()))
    result.insert(result.columns.get_loc("makespan_s") + 1, "complete_runs", complete)
    return result.reset_index().rename(columns={KEY: "controller"})


def markdown(summary: pd.DataFrame) -> str:
    from tabulate import tabulate

    text: str = tabulate(summary, headers="keys", tablefmt="github", showindex=False, floatfmt=".4g",
                         missingval="-")
    return text + "\n"


def text_table(summary: pd.DataFrame) -> str:
    from tabulate import tabulate

    text: str = tabulate(summary, headers="keys", tablefmt="simple", showindex=False, floatfmt=".4g",
                         missingval="-")
    return text


def write(table: pd.DataFrame, summary: pd.DataFrame, out: Path, radius: float | None = None) -> dict[str, Path]:
    """The per-run table, the comparison (CSV and Markdown) and its plots, each whole or not at all;
    `radius`: the scenes' shared r, drawn on the closest-pair plot."""
    paths = {kind: out / name for kind, name in FILES.items()}
    with outputs.replacing(paths["runs"]) as temp:
        table.to_csv(temp, index=False)
    with outputs.replacing(paths["table"]) as temp:
        summary.to_csv(temp, index=False)
    outputs.write_text(paths["markdown"], markdown(summary))
    return {**paths, **plots(table, summary, out, radius)}


def _per_scene(table: pd.DataFrame, values: Any) -> dict[str, dict[str, np.ndarray]]:
    """{scene: {controller: the values of its runs}} with `values(rows) -> array`, in the table's order."""
    panels: dict[str, dict[str, np.ndarray]] = {}
    for (scene, controller), rows in table.groupby(["scene", KEY], sort=False):
        panels.setdefault(str(scene), {})[str(controller)] = values(rows)
    return panels


def _reach_times(rows: pd.DataFrame) -> np.ndarray:
    """Every arrived robot's time to goal over the runs."""
    times = np.array([float(t) for text in rows["reach_times"].fillna("") for t in str(text).split()])
    arrived: np.ndarray = times[np.isfinite(times)]
    return arrived


def plots(table: pd.DataFrame, summary: pd.DataFrame, out: Path, radius: float | None = None) -> dict[str, Path]:
    import pandas as pd

    from mjnav.plots import box_plots, lines_plot

    done = table[table["error"] == ""]
    written = {
        "time_to_goal": box_plots(_per_scene(done, _reach_times), out / PLOTS["time_to_goal"],
                                  title="time to goal of every arrived robot", ylabel="time to goal (s)"),
        "closest_pair": box_plots(
            _per_scene(done, lambda rows: pd.to_numeric(rows["min_separation"], errors="coerce").dropna().to_numpy()),
            out / PLOTS["closest_pair"], title="closest pair of each run", ylabel="closest centre distance (m)",
            line=radius),
    }
    series = {}
    for controller in dict.fromkeys(str(c) for c in summary["controller"]):
        rows = summary[summary["controller"].astype(str) == controller].sort_values("robots")
        series[controller] = (rows["robots"].to_numpy(float), rows["success"].to_numpy(float))
    written["success"] = lines_plot(series, out / PLOTS["success"], title="success against the number of robots",
                                    xlabel="robots", ylabel="success (arrived, never touched)")
    return written


def videos(table: pd.DataFrame, out: Path, options: Any = None) -> list[Path]:
    """Per scene and controller, the video of its first failed run (or of its first run if none failed)."""
    from mjnav.recording import load_recording
    from mjnav.replay import replay

    written = []
    done = table[(table["error"] == "") & (table["recording"] != "")]
    for (scene, controller), rows in done.groupby(["scene", KEY], sort=False):
        failing = rows[rows["success_rate"].astype(float) < 1.0]
        row: Any = (failing if len(failing) else rows).iloc[0]
        path = out / "videos" / f"{scene}__{controller}__seed{row['seed']}.mp4"
        replay(load_recording(row["recording"]), path, options)
        written.append(path)
    return written


__all__ = ["COMPARED", "Interrupted", "plan", "run", "summarise", "write"]
