"""What a run leaves behind: the union of its probes' arrays, plus what the run was.

Saved as one self-describing HDF5 file (`Recording.save`, read back by `load_recording`):

    /                attributes: format, format_version, scenario, control_period, sim_s, wall_s,
                     render_s, complete, reason, seed, world, duration, started, versions,
                     overrides, warnings, metrics (the last four as JSON text)
    /scenario_xml    the scenario text after overrides (rebuilds the scene: `mjnav replay`)
    /robots/         names, goals (n, 2) m, safety_radius (n,) m
    /movers/         names; one group per mover, by index (/movers/0, ...; names may hold any text):
                     path (k, 2) m, attributes name, radius, speed, loop
    /arrays/<name>   every probe array, attributes unit and description
"""

from __future__ import annotations

import hashlib
import json
import math
import platform
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mjnav.outputs import replacing
from mjnav.params import identifier
from mjnav.probes import Field
from mjnav.spec import MoverSpec

FORMAT = "mjnav-recording"
FORMAT_VERSION = 1
SUFFIX = ".h5"
ROBOT_FIELDS = {
    "goals": Field("m", "goal centre x, y of each robot [robot, 2]"),
    "safety_radius": Field("m", "safety radius r of each robot's controller [robot]"),
    "path": Field("m", "waypoints x, y of the mover's path; it starts at the first [waypoint, 2]"),
}


class RecordingError(ValueError):
    """A file that is not a recording this mjnav can read."""


@dataclass(frozen=True)
class RunInfo:
    """What made a run: the scenario text, the seed and settings, and the software versions."""

    scenario_xml: str  # after overrides: parsing it again gives the same scene
    scenario_path: str | None  # where it was read from (its relative model paths start there)
    seed: int
    overrides: dict[str, str]
    world: str
    duration: float
    versions: dict[str, str]
    started: str = ""  # when the run started: UTC, ISO 8601 ("" in recordings made before it was stored)

    def provenance(self, scenario: str) -> dict[str, Any]:
        """What made the run, for its metrics; `scenario_sha256` hashes `scenario_xml` (UTF-8)."""
        return {"versions": self.versions, "scenario": scenario,
                "scenario_sha256": hashlib.sha256(self.scenario_xml.encode()).hexdigest(),
                "seed": self.seed, "overrides": self.overrides, "world": self.world, "duration": self.duration,
                "started": self.started}


def versions() -> dict[str, str]:
    """The versions of the software that produces results."""
    import mujoco

    import mjnav

    return {"mjnav": mjnav.__version__, "mujoco": mujoco.__version__, "numpy": np.__version__,
            "python": platform.python_version()}


@dataclass
class Recording:
    """Per-step arrays are indexed [control step, robot, ...]; state is sampled before each decision.

    `arrays` holds every probe's output by name (see `mjnav.probes`); they read as attributes too
    (`recording.pose`). `fields` gives each array's unit and description.
    """

    scenario: str
    names: tuple[str, ...]
    mover_names: tuple[str, ...]
    control_period: float
    goals: np.ndarray  # (n, 2)
    safety_radius: np.ndarray  # (n,)
    arrays: dict[str, np.ndarray]
    sim_s: float
    wall_s: float | None = None  # None when no stopwatch observed the run
    render_s: float = 0.0
    warnings: dict[str, int] = field(default_factory=dict)
    fields: dict[str, Field] = field(default_factory=dict)
    run: RunInfo | None = None  # None for a recording assembled by hand
    movers: tuple[MoverSpec, ...] = ()
    complete: bool = True  # False: the run stopped before its end (see `reason`)
    reason: str = ""

    def __getattr__(self, name: str) -> np.ndarray:
        arrays = self.__dict__.get("arrays", {})
        if name in arrays:
            array: np.ndarray = arrays[name]
            return array
        raise AttributeError(f"{type(self).__name__} has no {name!r}")

    @property
    def n_robots(self) -> int:
        return len(self.names)

    @property
    def pair_min_gap(self) -> np.ndarray:
        """(n, n) smallest centre distance ever of each pair, inf if never within the tracked range
        (dense view of `close_pairs` / `close_pair_gap`)."""
        dense = np.full((self.n_robots, self.n_robots), np.inf)
        i, j = self.arrays["close_pairs"].T
        dense[i, j] = dense[j, i] = self.arrays["close_pair_gap"]
        return dense

    def pair_radius(self) -> np.ndarray:
        """(k,) the radius each close pair is judged against: the smaller of the two robots' safety radii."""
        i, j = self.arrays["close_pairs"].T
        radius: np.ndarray = np.minimum(self.safety_radius[i], self.safety_radius[j])
        return radius

    @property
    def sensed(self) -> np.ndarray:
        """(T, n, n + m) bool: robot i sensed agent j at control step t (dense view of `sensed_pairs`)."""
        dense = np.zeros((len(self.arrays["time"]), self.n_robots, self.n_robots + len(self.mover_names)), dtype=bool)
        pairs = self.arrays["sensed_pairs"]
        dense[pairs[:, 0], pairs[:, 1], pairs[:, 2]] = True
        return dense

    def save(self, path: str | Path, metrics: Mapping[str, Any] | None = None) -> Path:
        """Write the recording (and the run's `metrics`, when given) to one HDF5 file, whole or not at all
        (`outputs.replacing`: a failed or interrupted save leaves the previous file and no partial one)."""
        import h5py

        path = Path(path)
        # through a Python file: a failed write (a full disk) is a plain OSError, where HDF5's own driver fails
        # in its destructors (and has crashed the interpreter)
        with replacing(path) as temp, open(temp, "w+b") as file, h5py.File(file, "w") as h5:
            self._write(h5, metrics)
        return path

    def _write(self, h5: Any, metrics: Mapping[str, Any] | None) -> None:
        self._write_head(h5, metrics)
        robots = h5.create_group("robots")
        _names(robots, self.names)
        _dataset(robots, "goals", self.goals, ROBOT_FIELDS["goals"])
        _dataset(robots, "safety_radius", self.safety_radius, ROBOT_FIELDS["safety_radius"])
        self._write_movers(h5.create_group("movers"))
        arrays = h5.create_group("arrays")
        for name, array in self.arrays.items():
            _dataset(arrays, name, array, self.fields.get(name, Field("", "")))

    def _write_head(self, h5: Any, metrics: Mapping[str, Any] | None) -> None:
        attrs = h5.attrs
        attrs.update({"format": FORMAT, "format_version": FORMAT_VERSION, "scenario": self.scenario,
                      "control_period": self.control_period, "sim_s": self.sim_s,
                      "wall_s": np.nan if self.wall_s is None else self.wall_s, "render_s": self.render_s,
                      "complete": self.complete, "reason": self.reason,
                      "warnings": _json(self.warnings), "metrics": _json(dict(metrics or {}))})
        if self.run is not None:
            run = self.run
            attrs.update({"seed": run.seed, "world": run.world, "duration": run.duration, "started": run.started,
                          "scenario_path": run.scenario_path or "", "versions": _json(run.versions),
                          "overrides": _json(run.overrides)})
            h5["scenario_xml"] = run.scenario_xml

    def _write_movers(self, group: Any) -> None:
        _names(group, self.mover_names)
        for k, mover in enumerate(self.movers):
            sub = group.create_group(str(k))
            _dataset(sub, "path", np.array(mover.path, dtype=float).reshape(-1, 2), ROBOT_FIELDS["path"])
            sub.attrs.update({"name": mover.name, "radius": mover.radius, "speed": mover.speed, "loop": mover.loop,
                              "radius_unit": "m", "speed_unit": "m/s"})


def _json(value: Mapping[str, Any]) -> str:
    """JSON text of an attribute; numpy numbers and arrays (from a caller's metrics) as plain ones."""
    return json.dumps(value, default=_plain)


def _plain(value: object) -> Any:
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    raise TypeError(f"a recording's metrics hold numbers, text, lists and dicts, not {type(value).__name__}")


def _names(group: Any, names: tuple[str, ...]) -> None:
    import h5py

    group.create_dataset("names", data=np.array(names, dtype=object).reshape(-1), dtype=h5py.string_dtype())


def _dataset(group: Any, name: str, array: np.ndarray, info: Field) -> None:
    array = np.asarray(array)
    compress = {"compression": "gzip", "compression_opts": 4} if array.ndim and array.size > 1024 else {}
    dataset = group.create_dataset(name, data=array, **compress)
    dataset.attrs["unit"], dataset.attrs["description"] = info.unit, info.description


def load_recording(path: str | Path) -> Recording:
    """A recording saved by `Recording.save`, with every array as stored (dtype and shape)."""
    with _open(Path(path)) as h5:
        try:
            recording = _read(h5)
        except (KeyError, OSError, TypeError, ValueError) as err:  # h5py's errors for missing or damaged parts
            raise RecordingError(f"{path}: a damaged or truncated recording ({err})") from None
    _check_read(Path(path), recording)
    return recording


def _check_read(path: Path, rec: Recording) -> None:
    """What readers rely on: outputs are named after the scenario, times step by the control period."""
    if problem := identifier(rec.scenario):
        raise RecordingError(f"{path}: the recorded scenario name {problem}")
    if not (math.isfinite(rec.control_period) and rec.control_period > 0):
        raise RecordingError(f"{path}: the recorded control_period must be a number > 0, got {rec.control_period}")
    pose = rec.arrays.get("pose")
    if rec.complete and pose is not None and not np.isfinite(pose).all():
        raise RecordingError(f"{path}: a complete recording whose poses are not all finite: it is damaged")


def load_metrics(path: str | Path) -> dict[str, Any]:
    """The metrics saved with a recording ({} when none were)."""
    with _open(Path(path)) as h5:
        metrics: dict[str, Any] = json.loads(h5.attrs["metrics"])
        return metrics


@contextmanager
def _open(path: Path) -> Iterator[Any]:
    """The recording at `path` open for reading; a clear error for anything else."""
    import h5py

    if not path.is_file():
        raise RecordingError(f"{path}: no such recording")
    if not h5py.is_hdf5(path):
        raise RecordingError(f"{path}: not an mjnav recording (expected HDF5; .npz recordings of mjnav "
                             f"before the self-describing format cannot be read: run the scene again)")
    try:
        h5 = h5py.File(path, "r")
    except OSError as err:
        raise RecordingError(f"{path}: a damaged or truncated recording ({err})") from None
    with h5:
        _check_format(path, h5.attrs)
        yield h5


def _check_format(path: Path, attrs: Any) -> None:
    if attrs.get("format") != FORMAT:
        raise RecordingError(f"{path}: an HDF5 file, but not an mjnav recording (no format={FORMAT!r})")
    version = int(attrs["format_version"])
    if version < 1:
        raise RecordingError(f"{path}: recording format {version} does not exist (versions start at 1)")
    if version > FORMAT_VERSION:
        raise RecordingError(f"{path}: recording format {version} is newer than this mjnav reads "
                             f"({FORMAT_VERSION}): upgrade mjnav")


def _read(h5: Any) -> Recording:
    attrs = h5.attrs
    arrays = {name: ds[()] for name, ds in h5["arrays"].items()}
    fields = {name: Field(str(ds.attrs["unit"]), str(ds.attrs["description"])) for name, ds in h5["arrays"].items()}
    wall_s = float(attrs["wall_s"])
    return Recording(
        scenario=str(attrs["scenario"]),
        names=_strings(h5["robots/names"]),
        mover_names=_strings(h5["movers/names"]),
        control_period=float(attrs["control_period"]),
        goals=h5["robots/goals"][()],
        safety_radius=h5["robots/safety_radius"][()],
        arrays=arrays,
        sim_s=float(attrs["sim_s"]),
        wall_s=None if np.isnan(wall_s) else wall_s,
        render_s=float(attrs["render_s"]),
        warnings=json.loads(attrs["warnings"]),
        fields=fields,
        run=_run_info(h5),
        movers=_movers(h5["movers"]),
        complete=bool(attrs["complete"]),
        reason=str(attrs["reason"]),
    )


def _run_info(h5: Any) -> RunInfo | None:
    if "scenario_xml" not in h5:
        return None
    attrs = h5.attrs
    return RunInfo(scenario_xml=h5["scenario_xml"][()].decode(), scenario_path=str(attrs["scenario_path"]) or None,
                   seed=int(attrs["seed"]), overrides=json.loads(attrs["overrides"]), world=str(attrs["world"]),
                   duration=float(attrs["duration"]), versions=json.loads(attrs["versions"]),
                   started=str(attrs.get("started", "")))


def _movers(group: Any) -> tuple[MoverSpec, ...]:
    # a recording assembled by hand may name movers without their paths: groups 0 .. count - 1 only
    return tuple(_mover(group[str(k)]) for k in range(len(group) - 1))  # - 1: the names dataset


def _mover(group: Any) -> MoverSpec:
    attrs = group.attrs
    path = tuple((float(x), float(y)) for x, y in group["path"][()])
    return MoverSpec(str(attrs["name"]), float(attrs["radius"]), float(attrs["speed"]), path, bool(attrs["loop"]))


def _strings(dataset: Any) -> tuple[str, ...]:
    return tuple(str(s) for s in dataset.asstr()[()])
