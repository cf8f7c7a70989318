"""Metrics of a run, computed from its `Recording` alone.

The per-step arrays are gone through a chunk of control steps at a time (`Recording.chunks`), each metric a small
running total, so an in-memory recording and a streamed run's file (`Simulation(..., record_to=path)`, whose
arrays stay on disk) go through the same code in bounded memory. The medians and the 99th percentile of the
timings are exact (`percentiles`: a few passes over the chunks, not a streaming estimate).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mjnav.controllers.base import SOLVED
from mjnav.outputs import write_text
from mjnav.recording import Recording

VIOLATION_TOLERANCE = 0.01  # m: a pair violates safety when closer than r - 1 cm
WAITING_SPEED = 0.05  # m/s: a robot slower than this before it has arrived is waiting
PROVENANCE = "provenance"  # the key of what made the run: not a metric, left out of `table`
STEP_ARRAYS = ("time", "velocity", "obstacle_clearance", "status", "unknown_readings")  # `Steps` reads these
GATHERED = 1 << 17  # values `percentiles` gathers at most (1 MB a rank), once it has narrowed a rank down to them
DIGIT_BITS = 16  # bits of a value's sort key `percentiles` fixes each pass


class Steps:
    """The totals the metrics take from the per-step arrays (`STEP_ARRAYS`), added a chunk of steps at a time."""

    def __init__(self, rec: Recording) -> None:
        self.period = rec.control_period
        reach_time = np.asarray(rec.reach_time)
        self.arrived = np.where(np.isnan(reach_time), np.inf, reach_time)
        self.slow = np.zeros(rec.n_robots, dtype=np.int64)  # steps slower than WAITING_SPEED before arriving
        self.clearance = np.inf
        self.clearance_seen = False  # a finite obstacle clearance at any step
        self.infeasible = 0
        self.unknown = 0
        self.decisions = 0

    def add(self, chunk: dict[str, np.ndarray]) -> None:
        before = chunk["time"][:, None] < self.arrived[None, :]
        slow = np.linalg.norm(chunk["velocity"], axis=2) < WAITING_SPEED
        self.slow += np.sum(before & slow, axis=0)
        clearance = chunk["obstacle_clearance"]
        if clearance.size:
            self.clearance = np.minimum(self.clearance, clearance.min())  # NaN sticks, as with one min
            self.clearance_seen |= bool(np.isfinite(clearance).any())
        status = chunk["status"]
        self.infeasible += int(np.sum(status != SOLVED))
        self.decisions += status.size
        self.unknown += int(np.sum(chunk["unknown_readings"]))

    def waiting(self) -> np.ndarray:
        """(n,) seconds each robot spent slower than WAITING_SPEED before it arrived (or until the end)."""
        wait: np.ndarray = self.slow * self.period
        return wait


def steps(rec: Recording) -> Steps:
    """The per-step totals of a recording, read a chunk at a time."""
    totals = Steps(rec)
    for chunk in rec.chunks(STEP_ARRAYS):
        totals.add(chunk)
    return totals


def compute(rec: Recording) -> dict[str, Any]:
    n = rec.n_robots
    reach_time = np.asarray(rec.reach_time)
    reached = ~np.isnan(reach_time)
    times = reach_time[reached]
    totals = steps(rec)
    solve = percentiles(_values(rec, "solve_us"), (None, 99))
    decide = percentiles(_values(rec, "decide_us"), (None,))
    # a pair's radius: the smaller of the two robots' own safety radii; far pairs are not tracked
    pair_radius, pair_gap = rec.pair_radius(), np.asarray(rec.close_pair_gap)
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
        "mean_wait_s": _float(totals.waiting().mean()) if n else None,
        "qp_solve_us_median": _optional(solve[0]),
        "qp_solve_us_p99": _optional(solve[1]),
        "control_us_median": _optional(decide[0]),
        "obstacle_collisions": len(rec.obstacle_contact_pairs),
        "mover_collisions": len(rec.mover_contact_pairs),
        "mover_collisions_blamed": int(np.sum(rec.mover_contact_blamed)),
        "min_obstacle_clearance": _float(totals.clearance) if totals.clearance_seen else None,
        "infeasible_steps": totals.infeasible,
        "unknown_readings": totals.unknown,
        "control_steps": totals.decisions,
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
    return steps(rec).waiting()


def sensed_fraction(rec: Recording) -> dict[str, dict[str, float]]:
    """Per robot: the fraction of control steps it sensed each other agent (only those ever sensed)."""
    agents = (*rec.names, *rec.mover_names)
    count_steps = max(rec.rows("time"), 1)
    width = max(len(agents), 1)
    keys, counts = np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64)  # robot * width + agent, sorted
    for chunk in rec.chunks(["sensed_pairs"]):
        pairs = chunk["sensed_pairs"]
        found, found_counts = np.unique(pairs[:, 1].astype(np.int64) * width + pairs[:, 2], return_counts=True)
        keys, inverse = np.unique(np.concatenate([keys, found]), return_inverse=True)
        counts = np.bincount(inverse, weights=np.concatenate([counts, found_counts]), minlength=len(keys))
        counts = counts.astype(np.int64)
    result: dict[str, dict[str, float]] = {name: {} for name in rec.names}
    for key, count in zip(keys, counts, strict=True):
        i, j = divmod(int(key), width)
        result[rec.names[i]][agents[j]] = round(float(count / count_steps), 4)
    return result


# -- exact percentiles in bounded memory -------------------------------------------------------------------------

_SIGN = np.uint64(1 << 63)


def _values(rec: Recording, name: str) -> Callable[[], Iterable[np.ndarray]]:
    """Every value of an array, raveled a chunk at a time (a fresh pass each call)."""
    return lambda: (chunk[name].ravel() for chunk in rec.chunks([name]))


def _keys(values: np.ndarray) -> np.ndarray:
    """uint64 keys in the order of the float64 values (no NaN; -0.0 as 0.0): a negative value's bits inverted, a
    positive one's sign bit set."""
    keys: np.ndarray = (np.asarray(values, dtype=np.float64) + 0.0).view(np.uint64)  # a fresh array
    negative = keys >= _SIGN
    np.invert(keys, out=keys, where=negative)
    np.bitwise_or(keys, _SIGN, out=keys, where=~negative)
    return keys


def _value(key: int) -> float:
    bits = key ^ (1 << 63) if key >> 63 else ~key & ((1 << 64) - 1)
    return float(np.array(bits, dtype=np.uint64).view(np.float64))


def order_statistics(values: Callable[[], Iterable[np.ndarray]], ranks: Sequence[int],
                     gathered: int = GATHERED, count: int | None = None) -> dict[int, float]:
    """The k-th smallest (0-based) of the values (no NaN), for each k of `ranks`, exactly, in bounded memory.

    `values()` gives the values a chunk at a time, afresh each pass. Each pass fixes the next `DIGIT_BITS` bits of
    every rank's sort key (a histogram of them among the values that share its bits fixed so far), until no more
    than `gathered` values share them: the next pass gathers those and partitions them. 64-bit keys take at most
    five passes, typically two or three (`count`, the number of values if known: one when they fit)."""
    found: dict[int, float] = {}
    # per rank: bits of its key fixed, their value, its rank among the values that share them, how many do
    state = {k: (0, 0, k, math.inf if count is None else count) for k in sorted(set(ranks))}
    while state:
        digits = {k: np.zeros(1 << DIGIT_BITS, dtype=np.int64) for k, s in state.items() if s[3] > gathered}
        picked: dict[int, list[np.ndarray]] = {k: [] for k in state if k not in digits}
        for chunk in values():
            keys = _keys(chunk)
            for k, (fixed, prefix, _, _) in state.items():
                matching = keys[keys >> np.uint64(64 - fixed) == prefix] if fixed else keys
                if k in digits:
                    shift = np.uint64(64 - fixed - DIGIT_BITS)
                    digits[k] += np.bincount(((matching >> shift) & np.uint64((1 << DIGIT_BITS) - 1))
                                             .astype(np.int64), minlength=1 << DIGIT_BITS)
                else:
                    picked[k].append(matching)
        for k, (fixed, prefix, rank, _) in list(state.items()):
            if k in picked:
                keys = np.concatenate([np.empty(0, dtype=np.uint64), *picked[k]])
                found[k] = _value(int(np.partition(keys, rank)[rank]))
                del state[k]
                continue
            cumulative = np.cumsum(digits[k])
            digit = int(np.searchsorted(cumulative, rank, side="right"))
            below = int(cumulative[digit - 1]) if digit else 0
            fixed, prefix = fixed + DIGIT_BITS, (prefix << DIGIT_BITS) | digit
            if fixed == 64:  # every value left has this key
                found[k] = _value(prefix)
                del state[k]
            else:
                state[k] = (fixed, prefix, rank - below, int(digits[k][digit]))
    return found


def percentiles(values: Callable[[], Iterable[np.ndarray]], qs: Sequence[float | None],
                gathered: int = GATHERED) -> list[float | None]:
    """`np.percentile(all, q)` for each q of `qs` (None: `np.median(all)`) of the values `values()` gives a chunk
    at a time, exactly as numpy computes it (the same order statistics, combined the same way: NaN if a value
    is NaN, None if there are none), without holding them all (`order_statistics`)."""
    count = nans = 0
    for chunk in values():
        count += chunk.size
        nans += int(np.count_nonzero(np.isnan(chunk)))
    if count == 0:
        return [None for _ in qs]
    if nans:
        return [math.nan for _ in qs]
    wanted = {q: _ranks(count, q) for q in qs}
    stats = order_statistics(lambda: (chunk[~np.isnan(chunk)] for chunk in values()),
                             [k for ranks, _ in wanted.values() for k in ranks], gathered, count)
    results: list[float | None] = []
    for q in qs:
        (low, high), gamma = wanted[q]
        a, b = np.float64(stats[low]), np.float64(stats[high])
        if q is None:  # np.median: the middle value, or the mean of the two middle ones
            results.append(float(np.mean(np.array([a, b]))) if low != high else float(a))
        else:  # numpy's linear interpolation (`_lerp`; inf - inf is NaN there too)
            with np.errstate(invalid="ignore"):
                results.append(float(b - (b - a) * (1 - gamma)) if gamma >= 0.5 else float(a + (b - a) * gamma))
    return results


def _ranks(count: int, q: float | None) -> tuple[tuple[int, int], np.float64]:
    """The two order statistics a percentile (None: the median) of `count` values combines, and their weight."""
    if q is None:
        return ((count - 1) // 2, count // 2), np.float64(0.5)
    quantile = np.true_divide(np.float64(q), 100)
    virtual = (count - 1) * quantile  # numpy's index for method="linear"
    if virtual >= count - 1:
        return (count - 1, count - 1), np.float64(0.0)
    if virtual < 0:
        return (0, 0), np.float64(0.0)
    low = int(np.floor(virtual))
    return (low, low + 1), np.float64(virtual - np.floor(virtual))


def _float(value: float) -> float:
    return round(float(value), 6)


def _optional(value: float | None) -> float | None:
    return None if value is None else _float(value)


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
