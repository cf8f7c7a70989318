"""Matplotlib figures (PNG, headless) for fidelity reports, sweeps and closed-loop comparisons."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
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
