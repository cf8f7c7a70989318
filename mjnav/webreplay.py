"""`mjnav replay REC --html page.html`: one self-contained page that plays a recorded run on a canvas.

The page needs no network: its script and the run's data are inline. The data are the recorded states at
most `FRAME_BUDGET` robot-frames (a long or large run is sampled at a coarser rate, every frame still a
recorded control step, drawn interpolated between them), as base64 little-endian int16 arrays (positions
to about a millimetre, speeds to 1 mm/s), and the scene as plain JSON:
obstacle outlines, goals, radii, colours, movers. The page draws robots with heading and goal, trails,
obstacles and movers; toggles sensing ranges and sensed links; a time slider, play/pause, speed, zoom
(wheel) and pan (drag); hovering or clicking a robot shows its name, speed, command, status and closest
neighbour at that time; contacts and the closest approach are marked on the timeline. `window.replay`
exposes the page's state (for tests and the curious).
"""

from __future__ import annotations

import base64
import json
from importlib import resources as importlib_resources
from pathlib import Path
from typing import Any

import numpy as np

from mjnav import outputs
from mjnav.colors import robot_colors
from mjnav.plots import footprint_outline
from mjnav.recording import Recording
from mjnav.replay import obstacles_of, scenario_of

FRAME_BUDGET = 600_000  # robot-frames in a page (1000 robots: 600 frames, 60 s at 10 a second; drawn interpolated)
SPEED_STEP = 1e-3  # m/s (and rad/s) of one unit of the int16 speeds and commands
YAW_STEP = 2 * np.pi / 65536  # rad of one unit of the int16 headings
LINK_BUDGET = 500_000  # sensed (frame, robot, agent) links in a page (4 MB); beyond it the toggle is off
TEMPLATE = "replay_page.html"


def _b64(array: np.ndarray, dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(array, dtype=dtype).tobytes()).decode("ascii")


def frame_steps(rec: Recording, budget: int = FRAME_BUDGET) -> np.ndarray:
    """The control steps the page holds: every one, or every k-th (the last always) within the budget."""
    steps = len(rec.time)
    if steps == 0:
        raise ValueError(f"the recording of {rec.scenario!r} holds no control step: there is nothing to play")
    stride = max(1, -(-steps * max(rec.n_robots, 1) // budget))
    chosen = np.arange(0, steps, stride)
    return chosen if chosen[-1] == steps - 1 else np.append(chosen, steps - 1)


def page_data(rec: Recording, budget: int = FRAME_BUDGET) -> dict[str, Any]:
    """Everything the page draws, as JSON-ready values."""
    scn = scenario_of(rec)
    steps = frame_steps(rec, budget)
    obstacles = obstacles_of(rec)
    movers = rec.arrays.get("mover_position", np.zeros((len(rec.time), 0, 2)))
    robots = scn.robots
    data: dict[str, Any] = {
        "name": rec.scenario,
        "names": list(rec.names),
        "moverNames": list(rec.mover_names),
        "n": rec.n_robots,
        "frames": len(steps),
        "period": rec.control_period,
        "time": _b64(rec.time[steps], "<f4"),
        **_poses(rec.pose[steps]),
        "speedStep": SPEED_STEP,
        "speed": _b64(_quantised(np.linalg.norm(rec.velocity[steps], axis=2), SPEED_STEP), "<i2"),
        "command": _b64(_quantised(rec.command[steps], SPEED_STEP), "<i2"),
        "status": _b64(rec.status[steps], "u1"),
        # each frame's closest gap over the periods it stands for: sampling cannot hide the closest approach
        "minGap": _b64(np.minimum.reduceat(rec.min_gap, steps) if "min_gap" in rec.arrays
                       else np.full(len(steps), np.inf), "<f4"),
        "movers": _b64(movers[steps], "<f4"),
        "moverRadius": [m.radius for m in scn.movers],
        "bodyRadius": [r.body.body_radius for r in robots],
        "safetyRadius": [r.controller.safety_radius for r in robots],
        "sensorRadius": [r.sensor.radius for r in robots],
        "goals": [list(r.goal.center) for r in robots],
        "goalAxes": [list(r.goal.axes) for r in robots],
        "reach": [None if np.isnan(t) else float(t) for t in rec.reach_time],
        "colors": ["#" + "".join(f"{round(255 * c):02x}" for c in rgb) for rgb in robot_colors(rec.n_robots)],
        "obstacles": [np.round(footprint_outline(obstacles, k), 4).tolist() for k in range(len(obstacles))],
        "contacts": sorted(float(t) for t in rec.contact_time) if "contact_time" in rec.arrays else [],
    }
    data.update(_links(rec, steps))
    return data


def _quantised(values: np.ndarray, step: float) -> np.ndarray:
    result: np.ndarray = np.clip(np.round(np.nan_to_num(values) / step), -32767, 32767).astype("<i2")
    return result


def _poses(pose: np.ndarray) -> dict[str, Any]:
    """Positions as int16 steps of `positionStep` m around `origin` (a step of at most a few mm for a floor up to
    200 m across), headings as int16 steps of `yawStep`."""
    xy = pose[..., :2]
    origin = (np.nanmax(xy, axis=(0, 1)) + np.nanmin(xy, axis=(0, 1))) / 2 if xy.size else np.zeros(2)
    reach = float(np.nanmax(np.abs(xy - origin))) if xy.size else 1.0
    step = max(reach, 1e-3) / 32000
    yaw = np.angle(np.exp(1j * pose[..., 2]))  # (-pi, pi]
    return {"origin": [float(origin[0]), float(origin[1])], "positionStep": step, "yawStep": YAW_STEP,
            "xy": _b64(_quantised(xy - origin, step), "<i2"), "yaw": _b64(_quantised(yaw, YAW_STEP), "<i2")}


def _links(rec: Recording, steps: np.ndarray) -> dict[str, Any]:
    """Per page frame, the sensed (robot, agent) pairs: an offsets array into a flat pair list."""
    pairs = rec.sensed_pairs
    index = np.full(len(rec.time), -1)
    index[steps] = np.arange(len(steps))
    kept = pairs[index[pairs[:, 0]] >= 0] if len(pairs) else pairs.reshape(0, 3)
    if len(kept) > LINK_BUDGET:
        return {"links": None, "linkOffsets": None}
    frames = index[kept[:, 0]]
    offsets = np.searchsorted(frames, np.arange(len(steps) + 1))
    return {"links": _b64(kept[:, 1:], "<i4"), "linkOffsets": _b64(offsets, "<i4")}


def write_page(rec: Recording, path: str | Path, budget: int = FRAME_BUDGET) -> Path:
    """The run's page at `path`, written whole or not at all; returns the path."""
    template = importlib_resources.files("mjnav").joinpath(TEMPLATE).read_text(encoding="utf-8")
    # "</" cannot end the inline script: JSON escapes it
    payload = json.dumps(page_data(rec, budget), separators=(",", ":")).replace("</", "<\\/")
    return outputs.write_text(Path(path), template.replace("/*DATA*/null", payload, 1))
