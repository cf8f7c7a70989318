"""Matplotlib figures (PNG, headless) for fidelity reports, sweeps, closed-loop comparisons and
recorded runs (`mjnav plot`)."""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from mjnav.colors import robot_colors
from mjnav.metrics import VIOLATION_TOLERANCE
from mjnav.obstacles import Obstacles
from mjnav.outputs import replacing
from mjnav.recording import Recording


def _save(fig: Figure, path: str | Path) -> Path:
    """Write the figure as PNG whole or not at all (`outputs.replacing`), and close it."""
    path = Path(path)
    try:
        with replacing(path) as temp:
            fig.savefig(temp, dpi=110, format="png")
    finally:
        plt.close(fig)
    return path


def fidelity_report(rows: list[dict[str, Any]], path: str | Path) -> Path:
    """Ideal vs simulated paths, and position error over time, per manoeuvre."""
    fig, (paths, errors) = plt.subplots(1, 2, figsize=(12, 5))
    for k, row in enumerate(rows):
        color = f"C{k % 10}"
        trace = row["trace"]
        paths.plot(trace["ideal"][:, 0], trace["ideal"][:, 1], "--", color=color, lw=1)
        paths.plot(trace["sim"][:, 0], trace["sim"][:, 1], "-", color=color, lw=1.5, label=row["manoeuvre"])
        error = np.linalg.norm(trace["sim"][:, :2] - trace["ideal"][:, :2], axis=1)
        errors.plot(trace["t"], 1000 * error, color=color, label=row["manoeuvre"])
    paths.set(title="paths: MuJoCo (solid) vs ideal unicycle (dashed)", xlabel="x (m)", ylabel="y (m)")
    paths.set_aspect("equal", adjustable="datalim")
    paths.legend(fontsize=7)
    errors.set(title="position error vs ideal", xlabel="time (s)", ylabel="error (mm)")
    errors.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def fidelity_sweep(rows: list[dict[str, Any]], path: str | Path) -> Path:
    """Worst steady-state errors against timestep (per integrator) and robot size."""
    fig, (solver, size) = plt.subplots(1, 2, figsize=(12, 5))
    solver_rows = [r for r in rows if r["group"] == "solver"]
    for k, integrator in enumerate(sorted({r["integrator"] for r in solver_rows})):
        sel = sorted((r for r in solver_rows if r["integrator"] == integrator), key=lambda r: r["timestep"])
        dts = [1000 * r["timestep"] for r in sel]
        solver.plot(dts, [r["v_error_pct"] for r in sel], "o-", color=f"C{k}", label=f"{integrator}: v")
        solver.plot(dts, [r["omega_error_pct"] for r in sel], "s--", color=f"C{k}", label=f"{integrator}: omega")
    solver.set(title="worst steady-state error vs timestep (default robot)", xlabel="timestep (ms)",
               ylabel="error (%)", yscale="log")
    solver.axhline(1.0, color="grey", lw=0.8)
    solver.legend(fontsize=7)
    solver.grid(alpha=0.3, which="both")
    size_rows = [r for r in rows if r["group"] == "size"]
    for k, track in enumerate(sorted({r["track_width"] for r in size_rows})):
        sel = sorted((r for r in size_rows if r["track_width"] == track), key=lambda r: r["wheel_radius"])
        radii = [r["wheel_radius"] for r in sel]
        worst = [max(r["v_error_pct"] or 0, r["omega_error_pct"] or 0) for r in sel]
        size.plot(radii, worst, "o-", color=f"C{k}", label=f"L = {track:g} m")
    size.set(title="worst of v / omega error vs wheel radius (2 ms, implicitfast)",
             xlabel="wheel radius R (m)", ylabel="error (%)")
    size.axhline(1.0, color="grey", lw=0.8)
    size.legend(fontsize=7)
    size.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def closed_loop(result: dict[str, Any], path: str | Path) -> Path:
    """Every robot's path with MA-CLF-QP on MuJoCo (solid) and on ideal unicycles (dashed)."""
    physics, ideal = result["_paths"]
    fig, ax = plt.subplots(figsize=(7, 7))
    for k in range(physics.shape[1]):
        color = f"C{k % 10}"
        ax.plot(ideal[:, k, 0], ideal[:, k, 1], "--", color=color, lw=1)
        ax.plot(physics[:, k, 0], physics[:, k, 1], "-", color=color, lw=1.5)
    ax.set(title=f"{result['scenario']}: MuJoCo (solid) vs ideal unicycle (dashed)",
           xlabel="x (m)", ylabel="y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


# -- a recorded run (`mjnav plot RECORDING`) ---------------------------------------------------

OUTLINE_DIRECTIONS = 48  # samples of a rounded footprint's outline


def recording_plots(rec: Recording, directory: str | Path, obstacles: Obstacles | None = None) -> list[Path]:
    """Every figure of a run, as `<scenario>_<figure>.png` in `directory`."""
    directory = Path(directory)
    figures: dict[str, Callable[[Recording, Path], Path]] = {
        "trajectories": functools.partial(trajectories, obstacles=obstacles),
        "separation": separation, "speeds": speeds, "solve_time": solve_times}
    return [draw(rec, directory / f"{rec.scenario}_{name}.png") for name, draw in figures.items()]


def trajectories(rec: Recording, path: str | Path, obstacles: Obstacles | None = None) -> Path:
    """Every robot's path from its start (circle) to its goal (star), movers' paths dashed, obstacles grey."""
    fig, ax = plt.subplots(figsize=(7, 7))
    if obstacles is not None:
        for k in range(len(obstacles)):
            ax.fill(*footprint_outline(obstacles, k).T, color="0.6", zorder=1)
    for k, (name, color) in enumerate(zip(rec.names, robot_colors(rec.n_robots), strict=True)):
        xy = rec.pose[:, k, :2]
        ax.plot(xy[:, 0], xy[:, 1], "-", color=color, lw=1.4, zorder=2, label=name)
        if len(xy):
            ax.plot(*xy[0], "o", mfc="white", mec=color, mew=1.5, ms=6, zorder=3)
        ax.plot(*rec.goals[k], "*", color=color, mec="black", mew=0.5, ms=11, zorder=4)
    for k in range(len(rec.mover_names)):
        ax.plot(rec.mover_position[:, k, 0], rec.mover_position[:, k, 1], "--", color="0.45", lw=1, zorder=2)
    ax.set(title=f"{rec.scenario}: paths from start (o) to goal (*) over {rec.sim_s:.1f} s",
           xlabel="x (m)", ylabel="y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    if rec.n_robots <= 20:
        ax.legend(fontsize=7, loc="best", ncols=2)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def footprint_outline(obstacles: Obstacles, k: int) -> np.ndarray:
    """(p, 2) outline of footprint k: its core (a point, a segment or a box) grown by its radius."""
    half = obstacles.half[k]
    core = np.array([[sx * half[0], sy * half[1]] for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))])
    angles = np.linspace(0, 2 * np.pi, OUTLINE_DIRECTIONS, endpoint=False)
    directions = np.column_stack([np.cos(angles), np.sin(angles)])
    support = core[np.argmax(core @ directions.T, axis=0)] + obstacles.radius[k] * directions
    outline: np.ndarray = obstacles.center[k] + support @ obstacles.axes[k].T
    return outline


def separation(rec: Recording, path: str | Path) -> Path:
    """The smallest robot centre distance in each control period against the safety radius r."""
    fig, ax = plt.subplots(figsize=(9, 4))
    gap = np.where(np.isfinite(rec.min_gap), rec.min_gap, np.nan)
    ax.plot(rec.time[: len(gap)], gap, color="C0", lw=1.2, label="closest pair")
    radius = float(rec.safety_radius.min()) if rec.n_robots else 0.0
    ax.axhline(radius, color="C3", lw=1, label=f"r = {radius:g} m")
    ax.axhline(radius - VIOLATION_TOLERANCE, color="C3", lw=1, ls="--", label="r - 1 cm")
    ax.set(title=f"{rec.scenario}: minimum separation (pairs within the tracked range)",
           xlabel="time (s)", ylabel="centre distance (m)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def speeds(rec: Recording, path: str | Path) -> Path:
    """Each robot's speed and its measured wheel speeds over time."""
    fig, (speed, wheels) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for k, color in enumerate(robot_colors(rec.n_robots)):
        speed.plot(rec.time, np.linalg.norm(rec.velocity[:, k], axis=1), color=color, lw=0.9)
        wheels.plot(rec.time, rec.wheel_speed[:, k, 0], color=color, lw=0.8)
        wheels.plot(rec.time, rec.wheel_speed[:, k, 1], color=color, lw=0.8, ls="--")
    speed.set(title=f"{rec.scenario}: speed of each robot", ylabel="speed (m/s)")
    wheels.set(title="wheel speeds (right solid, left dashed)", xlabel="time (s)", ylabel="wheel speed (rad/s)")
    for ax in (speed, wheels):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def solve_times(rec: Recording, path: str | Path) -> Path:
    """Histogram of the QP solve time per robot and control step, with median and 99th percentile."""
    fig, ax = plt.subplots(figsize=(8, 4))
    solve = rec.solve_us.ravel()
    solve = solve[np.isfinite(solve)]
    if len(solve):
        ax.hist(solve, bins=60, color="C0", alpha=0.8)
        for q, style in ((50, "-"), (99, "--")):
            value = float(np.percentile(solve, q))
            ax.axvline(value, color="C3", ls=style, lw=1, label=f"p{q} = {value:.3g} us")
        ax.legend(fontsize=8)
    ax.set(title=f"{rec.scenario}: QP solve time per robot and control step ({len(solve)} solves)",
           xlabel="solve time (us)", ylabel="count")
    ax.grid(alpha=0.3)
    return _save(fig, path)


def box_plots(panels: dict[str, dict[str, np.ndarray]], path: str | Path, *, title: str, ylabel: str,
              line: float | None = None) -> Path:
    """One panel per key of `panels` (a scene), one box per group in it (a controller, with how many values it
    holds); `line`: a level drawn across every panel."""
    count = max(1, len(panels))
    width = max((len(groups) for groups in panels.values()), default=1)
    columns = min(count, 3)
    lines = -(-count // columns)
    fig, axes = plt.subplots(lines, columns, figsize=(columns * (0.55 * width + 1.6), 3.6 * lines), squeeze=False)
    for ax in axes.flat[count:]:
        ax.set_visible(False)
    for ax, (panel, groups) in zip(axes.flat, panels.items(), strict=False):
        names = list(groups)
        ax.boxplot([groups[name] if len(groups[name]) else [np.nan] for name in names])
        ax.set_xticks(range(1, len(names) + 1), [f"{name}\n({len(groups[name])})" for name in names], fontsize=7,
                      rotation=30)
        if line is not None:
            ax.axhline(line, color="C3", lw=1, ls="--", label=f"{line:g}")
            ax.legend(fontsize=7)
        ax.set(title=panel, ylabel=ylabel)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def lines_plot(series: dict[str, tuple[np.ndarray, np.ndarray]], path: str | Path, *, title: str, xlabel: str,
               ylabel: str) -> Path:
    """One marked line per series of (x, y)."""
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for k, (name, (x, y)) in enumerate(series.items()):
        ax.plot(x, y, "o-", color=f"C{k % 10}", label=name)
    ax.set(title=title, xlabel=xlabel, ylabel=ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)
