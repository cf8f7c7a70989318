"""Sweeps: one scene over a grid of settings (the cartesian product of `--set KEY=V1,V2,...`) times seeds.

Every run is recorded (`<out>/runs/*.h5`); the result table has one row per run (`runs.csv`,
`runs.parquet`) and the summary one row per grid point with the mean and standard deviation of
each metric over its seeds (`summary.csv`). A run that fails is a row with its error; the others
go on. Runs go to local worker processes or to a Ray cluster (`mjnav.parallel`).
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mjnav import outputs, parallel, resources
from mjnav.recording import SUFFIX as RECORDING_SUFFIX
from mjnav.worlds.mujoco import warnings_to_stderr

if TYPE_CHECKING:
    import pandas as pd

Point = tuple[tuple[str, str], ...]  # one grid point: (key, value) settings
TABLE_FILES = {"runs": "runs.csv", "parquet": "runs.parquet", "summary": "summary.csv"}  # in the sweep's --out
METRICS = ("n_robots", "n_reached", "success_rate", "collisions", "safety_violations", "min_separation",
           "mean_time_to_goal", "makespan", "mean_wait_s", "infeasible_steps", "obstacle_collisions",
           "mover_collisions", "control_us_median", "wall_s")
SUMMARISED = ("success_rate", "min_separation", "mean_time_to_goal", "makespan", "mean_wait_s",
              "collisions", "safety_violations", "infeasible_steps")
SHOWN = ("success_rate", "min_separation", "makespan", "mean_wait_s", "safety_violations")  # printed summary
# differ from run to run; everything else is determined by scene, point and seed
TIMING = ("control_us_median", "wall_s")


@dataclass(frozen=True)
class SweepRun:
    scene: str  # scenario file
    point: Point
    seed: int
    world: str = "mujoco"
    duration: float | None = None
    out: str | None = None  # directory for the recording; None: not recorded
    plugins: tuple[str, ...] = ()  # modules to import first (`--plugin`): a Ray worker has not imported them

    @property
    def label(self) -> str:
        return " ".join([*(f"{k}={v}" for k, v in self.point), f"seed={self.seed}"])


def grid(settings: Sequence[tuple[str, str]]) -> list[Point]:
    """Every combination of the values of `settings` ((key, "v1,v2,...") pairs), first key slowest."""
    keys = [key for key, _ in settings]
    if len(set(keys)) != len(keys):
        raise ValueError(f"--set: a key given twice in {', '.join(keys)}; list its values once, comma-separated")
    if "seed" in keys:  # the table's seed column is the run's seed: a grid of seeds would not show in it
        raise ValueError("--set: seed is not a grid setting; give the seeds with --seeds")
    values = [[v.strip() for v in text.split(",")] for _, text in settings]
    if any(not v for vs in values for v in vs):
        raise ValueError("--set: an empty value in a comma-separated list")
    return [tuple(zip(keys, combo, strict=True)) for combo in itertools.product(*values)]


def runs(scene: str, settings: Sequence[tuple[str, str]], seeds: Sequence[int], *, world: str = "mujoco",
         duration: float | None = None, out: Path | None = None, plugins: Sequence[str] = ()) -> list[SweepRun]:
    if not seeds:
        raise ValueError("--seeds: no seeds (a range is low-high, e.g. 0-9)")
    # absolute paths: a Ray worker need not share this process's working directory
    directory = str((out / "runs").resolve()) if out is not None else None
    path = str(resources.resolve_scene(scene).resolve())
    items = [SweepRun(path, point, seed, world, duration, directory, tuple(plugins))
             for point in grid(settings) for seed in seeds]
    names = [_file_name("", item) for item in items]
    if directory is not None and len(set(names)) < len(names):  # one run's recording would overwrite another's
        raise ValueError("two runs would write the same recording: a seed given twice, or --set values that "
                         "differ only in characters a file name cannot hold (a/b, a_b)")
    return items


def execute(run: SweepRun) -> dict[str, Any]:
    """One run of the sweep as a table row; an error is caught and becomes the row's `error`."""
    import mjnav
    from mjnav.registry import load_plugin

    row: dict[str, Any] = {"scene": Path(run.scene).stem, **dict(run.point), "seed": run.seed, "error": "",
                           "recording": ""}
    try:  # saving too: a full disk fails this run, not the sweep
        for module in run.plugins:
            load_plugin(module)
        sim = mjnav.load(run.scene, overrides=dict(run.point), world=run.world, duration=run.duration)
        with warnings_to_stderr():
            result = sim.run(seed=run.seed)
        if run.out is not None:
            path = Path(run.out) / f"{_file_name(result.recording.scenario, run)}{RECORDING_SUFFIX}"
            row["recording"] = str(result.recording.save(path, result.metrics))
    except Exception as err:  # a failed run is reported, the sweep goes on
        return {**row, "error": f"{type(err).__name__}: {err}"}
    # each robot's time to its goal (nan: not arrived), for the distributions `mjnav compare` draws
    reach = " ".join(f"{t:g}" for t in result.recording.reach_time)
    return {**row, **{key: result.metrics[key] for key in METRICS}, "reach_times": reach}


def _file_name(scenario: str, run: SweepRun) -> str:
    parts = [scenario, *(f"{k}={v}" for k, v in run.point), f"seed{run.seed}"]
    return re.sub(r"[^\w.=+-]", "_", "__".join(parts))


def run_sweep(items: Sequence[SweepRun], *, workers: int = 2, backend: str = "process",
              progress: Callable[[dict[str, Any]], None] | None = None,
              ray_address: str | None = None) -> pd.DataFrame:
    """Every run, in parallel; the result table in the order of `items`. Interrupted (Ctrl-C, `mjnav.stops`), it
    stops every run at once and raises `Interrupted` with the table of those that finished."""
    try:
        import pandas  # noqa: F401
    except ImportError:
        raise ValueError("sweeps need pandas and pyarrow: pip install 'mjnav[sweep]'") from None

    try:
        rows = parallel.run_all(execute, items, workers=workers, backend=backend, progress=progress,
                                ray_address=ray_address)
    except parallel.Interrupted as stop:
        _remove_partial(items)
        raise Interrupted(_table(items, stop.rows), len(items), stop.signum) from None
    return _table(items, rows)


def _remove_partial(items: Sequence[SweepRun]) -> None:
    """The temporary recordings of runs whose workers were stopped as they saved (`outputs.replacing`)."""
    for item in items:
        if item.out is not None:
            pattern = f".*{_file_name('', item)}.*{outputs.TEMP_MARK}{RECORDING_SUFFIX}"
            for path in Path(item.out).glob(pattern):
                path.unlink(missing_ok=True)


class Interrupted(KeyboardInterrupt):
    """A sweep interrupted by `signum`: `table` holds the runs that finished, of `total`."""

    def __init__(self, table: pd.DataFrame, total: int, signum: int) -> None:
        super().__init__(f"{len(table)} of {total} runs finished")
        self.table, self.total, self.signum = table, total, signum


def _table(items: Sequence[SweepRun], rows: list[dict[str, Any]]) -> pd.DataFrame:
    import pandas as pd

    # the row's own columns first (an interrupted sweep may have finished none)
    point = [key for key, _ in items[0].point] if items else []
    head = ["scene", *point, "seed", "error", "recording"]
    table = pd.DataFrame(rows, columns=list(dict.fromkeys([*head, *(key for row in rows for key in row)])))
    for key in point:
        table[key] = _numbers(table[key])
    return table.reindex(columns=[*table.columns, *(m for m in METRICS if m not in table)])


def _numbers(column: pd.Series) -> pd.Series:
    """The grid values as numbers when they all are ("0.3"), else as given ("exact")."""
    import pandas as pd

    try:
        return pd.to_numeric(column)
    except (ValueError, TypeError):
        return column


def summarise(table: pd.DataFrame, keys: Sequence[str]) -> pd.DataFrame:
    """Per grid point: runs, failures, and the mean and standard deviation over seeds of each metric
    (failed runs have no metrics and count only as failures)."""
    import pandas as pd

    data = table.assign(failed=table["error"] != "",
                        **{metric: pd.to_numeric(table[metric], errors="coerce") for metric in SUMMARISED})
    groups = data.groupby(["scene", *keys], sort=False)
    counts = groups.agg(runs=("seed", "size"), failed=("failed", "sum"))
    stats = groups[list(SUMMARISED)].agg(["mean", "std"])
    stats.columns = [f"{metric}_{stat}" for metric, stat in stats.columns]
    return counts.join(stats).reset_index()


def write(table: pd.DataFrame, summary: pd.DataFrame, out: Path) -> dict[str, Path]:
    """runs.csv, runs.parquet and summary.csv in `out`, each whole or not at all (`outputs.replacing`)."""
    paths = {kind: out / name for kind, name in TABLE_FILES.items()}
    with outputs.replacing(paths["runs"]) as temp:
        table.to_csv(temp, index=False)
    with outputs.replacing(paths["parquet"]) as temp:
        table.to_parquet(temp, index=False)
    with outputs.replacing(paths["summary"]) as temp:
        summary.to_csv(temp, index=False)
    return paths


def text_table(summary: pd.DataFrame, keys: Sequence[str]) -> str:
    """The summary as an aligned text table: per grid point, "mean ± std" of the main metrics."""
    from tabulate import tabulate

    shown = summary[["scene", *keys, "runs", "failed"]].copy()
    for metric in SHOWN:
        shown[metric] = [_mean_std(m, s) for m, s in zip(summary[f"{metric}_mean"], summary[f"{metric}_std"],
                                                          strict=True)]
    text: str = tabulate(shown, headers="keys", tablefmt="simple", showindex=False)
    return text


def _mean_std(mean: float, std: float) -> str:
    if mean != mean:  # NaN: no run of the point gave this metric
        return "-"
    return f"{mean:.4g}" if std != std else f"{mean:.4g} ± {std:.2g}"
