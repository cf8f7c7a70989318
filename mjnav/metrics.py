"""Metrics of a run, computed from its `Recording` alone."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from mjnav.controllers.base import SOLVED
from mjnav.outputs import write_text
from mjnav.recording import Recording

VIOLATION_TOLERANCE = 0.01  # m: a pair violates safety when closer than r - 1 cm
WAITING_SPEED = 0.05  # m/s: a robot slower than this before it has arrived is waiting
PROVENANCE = "provenance"  # the key of what made the run: not a metric, left out of `table`


def compute(rec: Recording) -> dict[str, Any]:
    n = rec.n_robots
    reached = ~np.isnan(rec.reach_time)
    times = rec.reach_time[reached]
    solve = rec.solve_us.ravel()
    decide = rec.decide_us.ravel()
    # a pair's radius: the smaller of the two robots' own safety radii; far pairs are not tracked
    pair_radius, pair_gap = rec.pair_radius(), rec.close_pair_gap
    return {
        "scenario": rec.scenario,
        "n_robots": n,
        "n_reached": int(reached.sum()),
        # success: the robot reached its goal and never touched another robot, an obstacle or a mover
        "success_rate": float((reached & ~touched(rec)).mean()),
        "collisions": len(rec.contact_pairs),
        "safety_violations": int(np.sum(pair_gap < pair_radius - VIOLATION_TOLERANCE)),
        # None when no pair ever came within the tracked range (`probes.Separation`)
        "min_separation": _float(pair_gap.min()) if len(pair_gap) else None,
        "mean_time_to_goal": _float(times.mean()) if len(times) else None,
        "makespan": _float(times.max()) if reached.all() else None,
        "mean_wait_s": _float(waiting_time(rec).mean()) if n else None,
        "qp_solve_us_median": _float(np.median(solve)) if len(solve) else None,
        "qp_solve_us_p99": _float(np.percentile(solve, 99)) if len(solve) else None,
        "control_us_median": _float(np.median(decide)) if len(decide) else None,
        "obstacle_collisions": len(rec.obstacle_contact_pairs),
        "mover_collisions": len(rec.mover_contact_pairs),
        "mover_collisions_blamed": int(np.sum(rec.mover_contact_blamed)),
        "min_obstacle_clearance": (_float(rec.obstacle_clearance.min())
                                   if np.isfinite(rec.obstacle_clearance).any() else None),
        "infeasible_steps": int(np.sum(rec.status != SOLVED)),
        "unknown_readings": int(np.sum(rec.unknown_readings)),
        "control_steps": int(rec.status.size),
        "wall_s": round(rec.wall_s, 3) if rec.wall_s is not None else None,
        "render_s": round(rec.render_s, 3),
        "sim_s": round(rec.sim_s, 6),
        # simulated time over wall time without rendering
        "realtime_factor": (round(rec.sim_s / max(rec.wall_s - rec.render_s, 1e-9), 3)
                            if rec.wall_s is not None else None),
        "mujoco_warnings": dict(rec.warnings),
        "complete": rec.complete,  # False: the run stopped early, for `reason`
        "reason": rec.reason or None,
        # versions, seed, settings, scenario name and text hash, start time (None: a recording assembled by hand)
        PROVENANCE: rec.run.provenance(rec.scenario) if rec.run is not None else None,
    }


def touched(rec: Recording) -> np.ndarray:
    """(n,) robots that touched another robot, an obstacle or a mover at any time of the run."""
    hit = np.zeros(rec.n_robots, dtype=bool)
    hit[np.asarray(rec.contact_pairs, dtype=int).ravel()] = True
    for pairs in (rec.obstacle_contact_pairs, rec.mover_contact_pairs):
        hit[np.asarray(pairs, dtype=int).reshape(-1, 2)[:, 0]] = True
    return hit


def waiting_time(rec: Recording) -> np.ndarray:
    """(n,) seconds each robot spent slower than WAITING_SPEED before it arrived (or until the end)."""
    if len(rec.time) == 0:
        return np.zeros(rec.n_robots)
    arrived = np.where(np.isnan(rec.reach_time), np.inf, rec.reach_time)
    before = rec.time[:, None] < arrived[None, :]
    slow = np.linalg.norm(rec.velocity, axis=2) < WAITING_SPEED
    wait: np.ndarray = np.sum(before & slow, axis=0) * rec.control_period
    return wait


def sensed_fraction(rec: Recording) -> dict[str, dict[str, float]]:
    """Per robot: the fraction of control steps it sensed each other agent (only those ever sensed)."""
    agents = (*rec.names, *rec.mover_names)
    steps = max(len(rec.time), 1)
    pairs, counts = np.unique(rec.sensed_pairs[:, 1:], axis=0, return_counts=True)
    result: dict[str, dict[str, float]] = {name: {} for name in rec.names}
    for (i, j), count in zip(pairs, counts, strict=True):
        result[rec.names[i]][agents[j]] = round(float(count / steps), 4)
    return result


def _float(value: float) -> float:
    return round(float(value), 6)


def write_json(metrics: dict[str, Any], path: str | Path) -> Path:
    """Strict JSON: a non-finite number (no pair ever measured, nothing to wait for) is written as null.
    Written whole or not at all (`outputs.write_text`)."""
    return write_text(path, json.dumps(_finite(metrics), indent=2, allow_nan=False) + "\n")


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def table(metrics: dict[str, Any]) -> str:
    """The metrics as an aligned two-column text table (without the provenance)."""
    shown = {k: v for k, v in metrics.items() if k != PROVENANCE}
    width = max(len(k) for k in shown)
    lines = []
    for key, value in shown.items():
        if isinstance(value, float):
            text = f"{value:.4g}"
        elif isinstance(value, dict):
            text = ", ".join(f"{k}={v}" for k, v in value.items()) or "none"
        else:
            text = "-" if value is None else str(value)
        lines.append(f"{key:<{width}}  {text}")
    return "\n".join(lines)
