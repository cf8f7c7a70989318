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
    /stream/         only while a streamed file is being written (and in one whose run was killed):
                     rows (k + 1,) int64, the rows of each streamed array at the last flush, then the slot (0 or
                     1) that holds the bounded arrays; slot1/<name>, the bounded arrays' second slot (slot 0 is
                     /arrays/<name>); attributes names, per_step and bounded (JSON lists: the arrays, in the
                     order of rows; those indexed by control step; those written over in two slots)

A run recorded to a file (`Simulation(..., record_to=path)`, `mjnav run --out`) streams it (`RecordingStream`):
the file is created when the run starts, under a hidden temporary name, with its head (everything but the arrays'
rows: complete false, reason `UNFINISHED`, a `run_id` of its own) and every array with rows as an empty resizable,
chunked dataset (an array of empty rows, no robots' or movers', as a plain dataset given its rows at the end); it
is switched to HDF5's single-writer/multiple-reader mode (SWMR), its first flush written, then renamed to `path`.
Every `RECORDING_FLUSH_S` simulated seconds (sooner when the rows held pass `RECORDING_FLUSH_BYTES`) the rows
recorded since (per-step arrays, sensed pairs) are appended and the bounded arrays (close pairs, contacts, reach
times) written whole into the slot not in use, the file flushed; then `/stream/rows` (the rows and the slot, one
write) and the file flushed again. So a kill at any point of a flush leaves the previous flush's rows and slot,
whose data are on the disk: a reader (`load_recording`) opens the file while it is written, or after its process
was killed, and reads each array up to the last whole flush (per-step arrays cut to the same control steps; a
count is never taken beyond a dataset's stored rows), with complete false and a reason saying how far it goes.

At the end the SWMR writer is closed (the file reads as of its final flush, everything included), the metrics
are computed from the file read-only, a chunk at a time, and one short session opened for writing ("r+", without
file locking, so a reader holding the file does not stop it) writes what SWMR cannot change: the attributes
(complete, reason, sim_s, wall_s, warnings, metrics), the arrays of probes that do not stream; `/stream` is
deleted last, so a finished file reads as a saved one. A kill during that session leaves the file marked "open
for write" in its superblock, which HDF5 refuses to open: `load_recording` then reads it through a view of the
file with that mark cleared (what `h5clear -s` does on disk), as of its last flush. Disk space is allocated before
every write (`posix_fallocate`), so a full disk is an error before HDF5 writes (HDF5's own driver crashes on a
failed write), and the file holds the run up to its last flush.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import hashlib
import io
import json
import math
import os
import platform
import shutil
import uuid
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mjnav.outputs import deferred_signals, publish, replacing, temporary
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


STREAM = "stream"  # the group of a streamed file's progress, while it is written
SLOT1 = f"{STREAM}/slot1"  # the bounded arrays' second slot (the first is /arrays)
UNFINISHED = "the run has not finished: the file is being written, or its run was killed"
CHUNK_BYTES = 2 << 20  # bytes of the arrays `Recording.chunks` gives at a time
EVENT_CHUNK_BYTES = 256 << 10  # bytes of a chunk of a streamed event array (sensed pairs) or bounded array
RESERVE_BYTES = 1 << 20  # disk space allocated beyond a write's own bytes, for HDF5's metadata and the file's close
# HDF5's cache of (decompressed) chunks, per open dataset: HDF5 2's default, 8 MiB, would hold 8 MiB of each array
# a long recording is read or written through (a streamed chunk is written whole, and read once)
CHUNK_CACHE_BYTES = 1 << 20


class RecordingError(ValueError):
    """A file that is not a recording this mjnav can read."""


class StreamError(OSError):
    """The file a run streams its recording to could not be written (a full disk): it holds the run up to its last
    flush, readable."""

    def __init__(self, path: Path, err: BaseException) -> None:
        code = err.errno if isinstance(err, OSError) else None
        text = (err.strerror if isinstance(err, OSError) else None) or str(err)
        super().__init__(code, text)
        self.filename = str(path)

    def __str__(self) -> str:
        return f"cannot write the recording to {self.filename}: {self.strerror}"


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
    arrays: Mapping[str, np.ndarray]  # a dict, or `FileArrays` (a streamed run's, `load_recording(lazy=True)`)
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

    def rows(self, name: str) -> int:
        """Rows of an array (its first dimension), without reading it."""
        arrays = self.arrays
        if isinstance(arrays, FileArrays):
            return arrays.shape(name)[0]
        return len(arrays[name])

    def chunks(self, names: Sequence[str], rows: int | None = None) -> Iterator[dict[str, np.ndarray]]:
        """The named arrays (of as many rows each) a slice of `rows` rows at a time (default: `CHUNK_BYTES` of
        them): views of an in-memory recording's, read from the file for a file-backed one, so a long run's
        arrays are gone through in bounded memory (`mjnav.metrics`)."""
        arrays = self.arrays
        if isinstance(arrays, FileArrays):
            yield from arrays.chunks(names, rows)
            return
        chosen = {name: np.asarray(arrays[name]) for name in names}
        yield from _slices(chosen, {name: a.shape for name, a in chosen.items()}, rows)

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
        (`outputs.replacing`: a failed or interrupted save leaves the previous file and no partial one).

        A file-backed recording (a streamed run's) saved to its own file only has the metrics written into it;
        to another path, the file is copied (a block at a time), then its metrics written."""
        import h5py

        path = Path(path)
        if isinstance(self.arrays, FileArrays):
            return self.arrays.save(path, metrics)
        # through a Python file: a failed write (a full disk) is a plain OSError, where HDF5's own driver fails
        # in its destructors (and has crashed the interpreter)
        with replacing(path) as temp, open(temp, "w+b") as file, h5py.File(file, "w") as h5:
            self._write(h5, metrics)
        return path

    def _write(self, h5: Any, metrics: Mapping[str, Any] | None) -> None:
        self._write_head(h5, metrics)
        self._write_robots(h5)
        arrays = h5.create_group("arrays")
        for name, array in self.arrays.items():
            _dataset(arrays, name, array, self.fields.get(name, Field("", "")))

    def _write_head(self, h5: Any, metrics: Mapping[str, Any] | None) -> None:
        h5.attrs.update(self._attributes(metrics))
        if self.run is not None:
            h5["scenario_xml"] = self.run.scenario_xml

    def _attributes(self, metrics: Mapping[str, Any] | None) -> dict[str, Any]:
        attrs = {"format": FORMAT, "format_version": FORMAT_VERSION, "scenario": self.scenario,
                 "control_period": self.control_period, "sim_s": self.sim_s,
                 "wall_s": np.nan if self.wall_s is None else self.wall_s, "render_s": self.render_s,
                 "complete": self.complete, "reason": self.reason,
                 "warnings": _json(self.warnings), "metrics": _json(dict(metrics or {}))}
        if self.run is not None:
            run = self.run
            attrs.update({"seed": run.seed, "world": run.world, "duration": run.duration, "started": run.started,
                          "scenario_path": run.scenario_path or "", "versions": _json(run.versions),
                          "overrides": _json(run.overrides)})
        return attrs

    def _write_robots(self, h5: Any) -> None:
        robots = h5.create_group("robots")
        _names(robots, self.names)
        _dataset(robots, "goals", self.goals, ROBOT_FIELDS["goals"])
        _dataset(robots, "safety_radius", self.safety_radius, ROBOT_FIELDS["safety_radius"])
        self._write_movers(h5.create_group("movers"))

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


def load_recording(path: str | Path, *, lazy: bool = False) -> Recording:
    """A recording saved by `Recording.save` or streamed by a run, with every array as stored (dtype and shape).

    A streamed file that is still being written, or whose run was killed, reads up to its last flush: complete
    false, `reason` saying the time it reaches, per-step arrays cut to the same control steps. `lazy`: the arrays
    stay in the file (`FileArrays`), read when asked, whole by name or a slice at a time (`Recording.chunks`)."""
    path = Path(path)
    with _open(path) as h5:
        try:
            shapes = _shapes(h5)
            files = FileArrays(path, shapes, run_id=_run_id(h5))
            arrays: Mapping[str, np.ndarray] = files if lazy else files.read_all(h5)
            recording = _read(h5, arrays)
        except _READ_ERRORS as err:
            raise RecordingError(f"{path}: a damaged or truncated recording ({type(err).__name__}: {err})") from None
    _check_read(path, recording, check_poses=not lazy)
    return recording


# h5py's errors for missing or damaged parts (an index beyond a dataset's stored rows is an IndexError)
_READ_ERRORS = (KeyError, IndexError, OSError, RuntimeError, TypeError, ValueError)


def _check_read(path: Path, rec: Recording, check_poses: bool = True) -> None:
    """What readers rely on: outputs are named after the scenario, times step by the control period."""
    if problem := identifier(rec.scenario):
        raise RecordingError(f"{path}: the recorded scenario name {problem}")
    if not (math.isfinite(rec.control_period) and rec.control_period > 0):
        raise RecordingError(f"{path}: the recorded control_period must be a number > 0, got {rec.control_period}")
    pose = rec.arrays.get("pose") if check_poses else None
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
    with contextlib.ExitStack() as stack:
        h5 = _open_h5(path, stack)
        with h5:
            try:
                _check_format(path, h5.attrs)
            except RecordingError:
                raise
            except _READ_ERRORS as err:
                raise RecordingError(f"{path}: a damaged or truncated recording ({err})") from None
            yield h5


def _open_h5(path: Path, stack: contextlib.ExitStack) -> Any:
    """The HDF5 file at `path` open for reading: as it is; a streamed file still marked open by its SWMR writer
    (running, or killed) through SWMR; a file marked open for write outside SWMR (its writer killed in the end's
    short session) through a view of it with that mark cleared (`_Cleared`)."""
    import h5py

    try:
        return h5py.File(path, "r", rdcc_nbytes=CHUNK_CACHE_BYTES)
    except OSError as err:
        first = err
    try:
        return h5py.File(path, "r", swmr=True, rdcc_nbytes=CHUNK_CACHE_BYTES)
    except OSError:
        pass
    if _marked_open(path):
        try:
            view = stack.enter_context(_Cleared(path))
            return h5py.File(view, "r", rdcc_nbytes=CHUNK_CACHE_BYTES)
        except OSError as err:
            raise RecordingError(f"{path}: its writer was killed while the file was open for write, and it cannot "
                                 f"be read ({err})") from None
    raise RecordingError(f"{path}: a damaged or truncated recording ({first})") from None


_SUPERBLOCK = 48  # bytes of a version 2 or 3 superblock with 8-byte addresses (`libver="latest"`)
_WRITE_ACCESS, _SWMR_WRITE_ACCESS = 0x1, 0x4  # its file consistency flags (byte 11)


def _marked_open(path: Path) -> bool:
    """Whether the file's superblock says a writer has it open outside SWMR (a version 3 superblock)."""
    with open(path, "rb") as file:
        block = file.read(_SUPERBLOCK)
    return (len(block) == _SUPERBLOCK and block[:8] == _SIGNATURE and block[8] == 3 and block[9] == 8
            and bool(block[11] & _WRITE_ACCESS) and not block[11] & _SWMR_WRITE_ACCESS)


class _Cleared(io.RawIOBase):
    """A read-only view of an HDF5 file whose superblock reads with its consistency flags cleared (its checksum
    made again): what `h5clear -s` writes, without writing. The file reads as its last completed write left it."""

    def __init__(self, path: Path) -> None:
        super().__init__()
        self._file = open(path, "rb")  # noqa: SIM115 (closed with the view)
        block = bytearray(self._file.read(_SUPERBLOCK))
        block[11] = 0
        block[44:48] = _lookup3(bytes(block[:44])).to_bytes(4, "little")
        self._head = bytes(block)
        self._file.seek(0)

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def seek(self, offset: int, whence: int = 0) -> int:
        return self._file.seek(offset, whence)

    def tell(self) -> int:
        return self._file.tell()

    def readinto(self, buffer: Any) -> int:
        start = self._file.tell()
        count = self._file.readinto(buffer)
        if start < _SUPERBLOCK and count:
            end = min(_SUPERBLOCK, start + count)
            memoryview(buffer).cast("B")[: end - start] = self._head[start:end]
        return count

    def close(self) -> None:
        self._file.close()
        super().close()


def _lookup3(data: bytes) -> int:
    """Bob Jenkins' lookup3 hash (`hashlittle`, seed 0): HDF5's metadata checksum."""
    mask = 0xFFFFFFFF

    def rot(x: int, k: int) -> int:
        return ((x << k) | (x >> (32 - k))) & mask

    def mix(abc: list[int]) -> list[int]:  # lookup3's mix(a, b, c): six rounds, each on the next of a, b, c
        for k, shift in enumerate((4, 6, 8, 16, 19, 4)):
            x, y, z = k % 3, (k + 2) % 3, (k + 1) % 3  # a-=c, a^=rot(c), c+=b; then b on a; then c on b
            abc[x] = ((abc[x] - abc[y]) & mask) ^ rot(abc[y], shift)
            abc[y] = (abc[y] + abc[z]) & mask
        return abc

    abc = [(0xDEADBEEF + len(data)) & mask] * 3
    blocks, tail = divmod(len(data), 12)
    if tail == 0 and blocks:  # the last full block is the tail
        blocks, tail = blocks - 1, 12
    words = [int.from_bytes(data[i:i + 4].ljust(4, b"\0"), "little") for i in range(0, len(data), 4)]
    for block in range(blocks):
        abc = mix([(v + w) & mask for v, w in zip(abc, words[3 * block:3 * block + 3], strict=True)])
    if not tail:
        return abc[2]
    last = [*words[3 * blocks:], 0, 0, 0][:3]
    abc = [(v + w) & mask for v, w in zip(abc, last, strict=True)]
    for k, shift in enumerate((14, 11, 25, 16, 4, 14, 24)):  # final(a, b, c): c^=b, c-=rot(b); a on c; b on a
        x, y = (2 + k) % 3, (1 + k) % 3
        abc[x] = ((abc[x] ^ abc[y]) - rot(abc[y], shift)) & mask
    return abc[2]


def _check_format(path: Path, attrs: Any) -> None:
    if attrs.get("format") != FORMAT:
        raise RecordingError(f"{path}: an HDF5 file, but not an mjnav recording (no format={FORMAT!r})")
    version = int(attrs["format_version"])
    if version < 1:
        raise RecordingError(f"{path}: recording format {version} does not exist (versions start at 1)")
    if version > FORMAT_VERSION:
        raise RecordingError(f"{path}: recording format {version} is newer than this mjnav reads "
                             f"({FORMAT_VERSION}): upgrade mjnav")


def _read(h5: Any, arrays: Mapping[str, np.ndarray]) -> Recording:
    attrs = h5.attrs
    fields = {name: Field(str(ds.attrs["unit"]), str(ds.attrs["description"])) for name, ds in h5["arrays"].items()}
    wall_s = float(attrs["wall_s"])
    recording = Recording(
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
    if STREAM in h5:  # unfinished: it holds the run up to its last flush
        steps = _streamed_steps(h5)
        reached = float(h5["arrays/time"][steps - 1]) if steps and "time" in h5["arrays"] else 0.0
        recording = dataclasses.replace(
            recording, complete=False, sim_s=reached,
            reason=f"the run stopped before it finished, or is still running (the file holds t <= {reached:g} s)")
    return recording


def _streamed(h5: Any) -> dict[str, int]:
    """Rows of each streamed array at a streamed file's last flush, each at most the rows its dataset stores."""
    group = h5[STREAM]
    names = json.loads(group.attrs["names"])
    counts = [int(r) for r in group["rows"][()]][: len(names)]
    arrays = _Current(h5)
    return {name: min(rows, arrays[name].shape[0]) for name, rows in zip(names, counts, strict=True)}


def _slot(h5: Any) -> int:
    """The slot that holds a streamed file's bounded arrays as of its last flush: 0 (/arrays) or 1 (`SLOT1`)."""
    group = h5[STREAM]
    rows = group["rows"]
    return int(rows[-1]) if rows.shape[0] > len(json.loads(group.attrs["names"])) else 0


def steps_of(rows: Mapping[str, int], per_step: Iterable[str]) -> int:
    """Control steps a streamed file holds whole: the fewest rows of its per-step arrays."""
    return min((rows[name] for name in per_step if name in rows), default=0)


def _streamed_steps(h5: Any) -> int:
    return steps_of(_streamed(h5), json.loads(h5[STREAM].attrs["per_step"]))


def _shapes(h5: Any) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Shape and dtype of every array as it reads: a streamed file's cut at its last flush (per-step arrays to the
    same control steps; an array of empty rows, not streamed, given its rows)."""
    arrays = _Current(h5)
    shapes = {name: (tuple(arrays[name].shape), arrays[name].dtype) for name in h5["arrays"]}
    if STREAM not in h5:
        return shapes
    rows = _streamed(h5)
    steps = steps_of(rows, json.loads(h5[STREAM].attrs["per_step"]))
    for name, count in rows.items():
        shape, dtype = shapes[name]
        shapes[name] = ((count, *shape[1:]), dtype)
    for name in json.loads(h5[STREAM].attrs["per_step"]):
        shape, dtype = shapes[name]
        shapes[name] = ((steps, *shape[1:]), dtype)
    return shapes


class _Current:
    """A file's arrays by name: in a streamed file, each bounded array from the slot its last flush wrote."""

    def __init__(self, h5: Any) -> None:
        self._arrays = h5["arrays"]
        self._slot1 = h5[SLOT1] if STREAM in h5 and SLOT1 in h5 and _slot(h5) == 1 else None

    def __getitem__(self, name: str) -> Any:
        if self._slot1 is not None and name in self._slot1:
            return self._slot1[name]
        return self._arrays[name]


class FileArrays(Mapping[str, np.ndarray]):
    """The arrays of a recording file, read from it when asked: whole by name (`arrays["pose"]`), or a slice of
    rows at a time (`Recording.chunks`). A streamed run's `Result.recording` holds these, so its arrays stay on
    disk; `handle`: an open file to read through (else each read opens the file); `memory`: arrays held in memory
    instead (the end of a streamed run's, before they are written); `run_id`: the file's (`_run_id`) when these
    were read, checked at every read, so a file replaced since (by a later run streamed to the same path) is an
    error, not another run's arrays."""

    def __init__(self, path: Path, shapes: dict[str, tuple[tuple[int, ...], np.dtype]], handle: Any = None,
                 memory: Mapping[str, np.ndarray] | None = None, run_id: str | None = None) -> None:
        self.path = Path(path)
        self._shapes = shapes
        self._handle = handle
        self._memory = dict(memory or {})
        self.run_id = run_id

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._shapes:
            raise KeyError(name)
        if name in self._memory:
            return self._memory[name]
        with self._group() as group:
            return _read_array(group[name], self._shapes[name])

    def __contains__(self, name: object) -> bool:  # without reading the array (Mapping's reads it)
        return name in self._shapes

    def __iter__(self) -> Iterator[str]:
        return iter(self._shapes)

    def __len__(self) -> int:
        return len(self._shapes)

    def shape(self, name: str) -> tuple[int, ...]:
        return self._shapes[name][0]

    def dtype(self, name: str) -> np.dtype:
        return self._shapes[name][1]

    def read_all(self, h5: Any) -> dict[str, np.ndarray]:
        """Every array, read whole through the open file `h5`."""
        arrays = _Current(h5)
        return {name: _read_array(arrays[name], self._shapes[name]) for name in self._shapes}

    def chunks(self, names: Sequence[str], rows: int | None = None) -> Iterator[dict[str, np.ndarray]]:
        with self._group() as group:
            yield from _slices({name: self._memory[name] if name in self._memory else group[name] for name in names},
                               {name: self.shape(name) for name in names}, rows,
                               {name: self._shapes[name][1] for name in names})

    @contextmanager
    def _group(self) -> Iterator[Any]:
        if self._handle is not None:
            yield _Current(self._handle)
            return
        with _open(self.path) as h5:
            self._check_same(h5)
            yield _Current(h5)

    def _check_same(self, h5: Any) -> None:
        if self.run_id is not None and _run_id(h5) != self.run_id:
            raise RecordingError(
                f"{self.path} was replaced since this recording was read (by a later run recorded to the same "
                "path): its arrays are gone; record each run to its own path (record_to), or save (Result.save) or "
                "load (mjnav.load_recording) this one before the next run starts")

    def save(self, path: Path, metrics: Mapping[str, Any] | None) -> Path:
        """`Recording.save` of a file-backed recording: its metrics written into its own file (unless it holds
        them already), or into a copy."""
        with _open(self.path) as h5:
            self._check_same(h5)
        if path.exists() and path.resolve() == self.path.resolve():
            _write_metrics(path, metrics)
            return path
        with replacing(path) as temp:
            shutil.copyfile(self.path, temp)
            _write_metrics(temp, metrics)
        return path


def _run_id(h5: Any) -> str:
    """A streamed file's own id ("" for a saved one)."""
    return str(h5.attrs.get("run_id", ""))


def _read_array(ds: Any, info: tuple[tuple[int, ...], np.dtype]) -> np.ndarray:
    shape, dtype = info
    if not shape:
        return np.asarray(ds[()])
    if _no_values(shape):  # rows of no values (an array of no robots' or movers'), not streamed
        return np.zeros(shape, dtype=dtype)
    return np.asarray(ds[: shape[0]])


def _no_values(shape: tuple[int, ...]) -> bool:
    """Rows of no values (an array of no robots' or movers'): only their count is stored."""
    return len(shape) > 1 and math.prod(shape[1:]) == 0


def _slices(arrays: Mapping[str, Any], shapes: Mapping[str, tuple[int, ...]], rows: int | None = None,
            dtypes: Mapping[str, np.dtype] | None = None) -> Iterator[dict[str, np.ndarray]]:
    """Rows [a, b) of every array at a time; `rows` default: `CHUNK_BYTES` of them."""
    if not arrays:
        return
    total = min(shape[0] for shape in shapes.values())
    if rows is None:
        kinds = dtypes or {name: a.dtype for name, a in arrays.items()}
        row_bytes = sum(math.prod(shapes[name][1:]) * np.dtype(kinds[name]).itemsize for name in arrays)
        rows = max(1, CHUNK_BYTES // max(row_bytes, 1))
    for start in range(0, total, rows):
        stop = min(start + rows, total)
        yield {name: _rows(array, shapes[name], start, stop) for name, array in arrays.items()}


def _rows(array: Any, shape: tuple[int, ...], start: int, stop: int) -> np.ndarray:
    if _no_values(shape):  # empty rows, not stored (`_read_array`)
        return np.zeros((stop - start, *shape[1:]), dtype=array.dtype)
    return np.asarray(array[start:stop])


def _write_metrics(path: Path, metrics: Mapping[str, Any] | None) -> None:
    """The metrics into a closed recording file, unless it holds them already (a streamed run's, written once)."""
    import h5py

    text = _json(dict(metrics or {}))
    if json.loads(text) == load_metrics(path):
        return
    _reserve_file(path, len(text.encode()))
    with deferred_signals(), h5py.File(path, "r+", locking=False, rdcc_nbytes=CHUNK_CACHE_BYTES) as h5:
        h5.attrs["metrics"] = text
    _trim(path)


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


# -- streaming: a run's recording written as the run goes (`Simulation(..., record_to=path)`) --------------------


class RecordingStream:
    """The HDF5 file a run streams its recording to (see the module's docstring): `create` it when the run
    starts, `write` each flush's rows, `finish` it at the end."""

    def __init__(self, path: Path, h5: Any, per_step: frozenset[str], names: list[str],
                 empty: dict[str, tuple[tuple[int, ...], np.dtype]], bounded: list[str], run_id: str) -> None:
        self.path = path
        self._h5: Any = h5
        self._per_step = per_step
        self._names = names  # the streamed arrays, in the order of /stream/rows
        self._empty = empty  # arrays of empty rows (no robots' or movers'): only their rows are counted
        self._bounded = bounded  # the streamed arrays written over at each flush, into the slot not in use
        self.run_id = run_id
        self.slot = 0  # the slot of the bounded arrays at the last flush
        self.rows = dict.fromkeys([*names, *empty], 0)  # of each array at the last flush
        self._pending: dict[str, list[np.ndarray]] = {}  # rows to append, of flushes not yet written
        self._latest: dict[str, np.ndarray] = {}  # the bounded arrays as last given
        self.error: StreamError | None = None  # the write that failed, if one did
        self._end: tuple[Recording, dict[str, Any]] | None = None  # `finish`'s, once the end is written

    @property
    def open(self) -> bool:
        """Whether the SWMR writer is still open (flushes can be written)."""
        return self._h5 is not None

    @property
    def steps(self) -> int:
        """Control steps the file holds whole as of the last flush."""
        return steps_of(self.rows, self._per_step)

    @classmethod
    def create(cls, path: str | Path, head: Recording, appended: Mapping[str, np.ndarray],
               bounded: Mapping[str, np.ndarray], per_step: frozenset[str], step_rows: int) -> RecordingStream:
        """The file, with its head and every array: `appended` (empty: their dtype and row shape; per-step ones
        chunked by `step_rows`, a flush's), `bounded` (as they are now). It is made under a temporary name,
        switched to SWMR and flushed once, then renamed to `path`, so an existing file is replaced only by a
        readable one."""
        import h5py

        path = Path(path)
        try:
            temp = temporary(path)
        except OSError as err:
            raise StreamError(path, err) from None
        try:
            with open(temp, "r+b") as file:  # the disk must hold the head before HDF5 is asked to write it
                _reserve(file.fileno(), 0, _head_bytes(head))
            h5 = h5py.File(temp, "w", libver="latest", rdcc_nbytes=CHUNK_CACHE_BYTES)
        except OSError as err:
            temp.unlink(missing_ok=True)
            raise StreamError(path, err) from None
        try:
            _reserve(h5.id.get_vfd_handle(), h5.id.get_filesize(), _head_bytes(head))
            stream = cls._layout(path, h5, head, appended, bounded, per_step, step_rows)
            h5.swmr_mode = True
            stream.write({}, bounded)
        except BaseException as err:
            with contextlib.suppress(Exception):  # the error to tell is the first one
                h5.close()
            temp.unlink(missing_ok=True)
            if isinstance(err, OSError | RuntimeError):
                raise StreamError(path, err) from None
            raise
        try:
            publish(temp, path)
        except OSError as err:
            stream.close()
            temp.unlink(missing_ok=True)
            raise StreamError(path, err) from None
        return stream

    @classmethod
    def _layout(cls, path: Path, h5: Any, head: Recording, appended: Mapping[str, np.ndarray],
                bounded: Mapping[str, np.ndarray], per_step: frozenset[str], step_rows: int) -> RecordingStream:
        head._write_head(h5, None)
        run_id = uuid.uuid4().hex
        h5.attrs["run_id"] = run_id
        head._write_robots(h5)
        group = h5.create_group("arrays")
        stream = h5.create_group(STREAM)
        slot1 = h5.create_group(SLOT1)
        names, empty, slotted = [], {}, []
        for name, array in {**appended, **bounded}.items():
            info = head.fields.get(name, Field("", ""))
            shape = array.shape[1:]
            if math.prod(shape) == 0:  # rows of no values: a plain dataset, given its rows at the end
                _dataset(group, name, array, info)
                empty[name] = (shape, array.dtype)
                continue
            row_bytes = math.prod(shape) * array.dtype.itemsize
            rows = step_rows if name in per_step else max(1, EVENT_CHUNK_BYTES // row_bytes)
            compress = {"compression": "gzip", "compression_opts": 4} if rows * math.prod(shape) > 1024 else {}
            fill = {"fillvalue": np.nan} if array.dtype.kind == "f" else {}
            for where in (group, slot1) if name in bounded else (group,):
                dataset = where.create_dataset(name, shape=(0, *shape), maxshape=(None, *shape),
                                               chunks=(rows, *shape), dtype=array.dtype, **compress, **fill)
                dataset.attrs["unit"], dataset.attrs["description"] = info.unit, info.description
            names.append(name)
            if name in bounded:
                slotted.append(name)
        stream.attrs["names"] = json.dumps(names)
        stream.attrs["per_step"] = json.dumps(sorted(per_step & {*appended}))
        stream.attrs["bounded"] = json.dumps(slotted)
        stream.create_dataset("rows", data=np.zeros(len(names) + 1, dtype=np.int64))  # the rows, then the slot
        return cls(path, h5, per_step, names, empty, slotted, run_id)

    def write(self, appended: Mapping[str, np.ndarray], bounded: Mapping[str, np.ndarray]) -> None:
        """One flush: `appended` rows added and every bounded array written whole into the slot not in use, the
        file flushed; then `/stream/rows` (the rows and that slot, in one write) and the file flushed again. A kill
        at any point leaves the previous flush readable; a flush that fails (or is interrupted) is done again
        whole by the next one."""
        if self._h5 is None:
            raise StreamError(self.path, OSError(errno.EBADF, "the file is closed"))
        for name, array in appended.items():
            self._pending.setdefault(name, []).append(array)
        self._latest.update(bounded)
        h5 = self._h5
        size = (sum(a.nbytes for parts in self._pending.values() for a in parts)
                + sum(a.nbytes for a in self._latest.values()))
        slot = 1 - self.slot
        try:
            _reserve(h5.id.get_vfd_handle(), h5.id.get_filesize(), 2 * size + RESERVE_BYTES)
            rows = dict(self.rows)
            arrays = h5["arrays"]
            for name, parts in self._pending.items():
                added = np.concatenate(parts) if len(parts) > 1 else parts[0]
                rows[name] = self.rows[name] + len(added)
                if name in self._empty or not len(added):
                    continue
                dataset = arrays[name]
                dataset.resize(rows[name], axis=0)
                dataset[self.rows[name]:rows[name]] = added
            into = h5[SLOT1] if slot == 1 else arrays
            for name, array in self._latest.items():
                rows[name] = len(array)
                if name in self._empty:
                    continue
                dataset = into[name]
                dataset.resize(len(array), axis=0)
                if len(array):
                    dataset[:] = array
            h5.flush()  # the data, and the datasets' extents, before the counts that point into them
            h5[f"{STREAM}/rows"][:] = [*(rows[name] for name in self._names), slot]
            h5.flush()
        except (OSError, RuntimeError) as err:
            self.error = StreamError(self.path, err)
            raise self.error from None
        self.rows, self.slot, self._pending = rows, slot, {}

    def close(self) -> None:
        """Close the file (idempotent); it stays readable, as of the last flush."""
        if self._h5 is not None:
            h5, self._h5 = self._h5, None
            try:
                h5.close()
            except (OSError, RuntimeError) as err:
                self.error = self.error or StreamError(self.path, err)

    def finish(self, head: Recording, extra: Mapping[str, np.ndarray],
               metrics: Callable[[Recording], dict[str, Any]]) -> tuple[Recording, dict[str, Any]]:
        """Close the file and write its end: `head`'s attributes (complete, reason, times, warnings), `extra` (the
        arrays of probes that do not stream) and the `metrics` of the recording, computed from the file (read-only,
        a chunk at a time) before one short session writes them all. Returns the recording (file-backed) and its
        metrics; called again (after an interrupted end), it does what is left. When the end cannot be written (a
        full disk, a flush failed, the file cannot be opened for writing), the file is left as of its last flush,
        and the recording read from it says so."""
        if self._end is not None:
            return self._end
        self.close()
        if self.error is None:
            try:
                _reserve_file(self.path, 2 * sum(a.nbytes for a in extra.values()))
            except OSError as err:
                self.error = StreamError(self.path, err)
        if self.error is not None:
            return self._unfinished(head, metrics)
        shapes = self._final_shapes(extra)
        try:
            with _open(self.path) as h5:  # read-only: a kill while the metrics are computed leaves it as it was
                if _run_id(h5) != self.run_id:
                    raise RecordingError(f"{self.path} was replaced while its run was recorded to it")
                values = metrics(dataclasses.replace(head, arrays=FileArrays(self.path, shapes, handle=h5,
                                                                                memory=extra)))
        except (OSError, RuntimeError, RecordingError) as err:
            self.error = StreamError(self.path, err)
            return self._unfinished(head, metrics)
        try:
            self._write_end(head, extra, values)
        except (OSError, RuntimeError) as err:
            self.error = StreamError(self.path, err)
            return self._unfinished(head, metrics)
        _trim(self.path)
        recording = load_recording(self.path, lazy=True)
        self._end = recording, values
        return self._end

    def _final_shapes(self, extra: Mapping[str, np.ndarray]) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
        """The shape and dtype of every array of the finished file."""
        with _open(self.path) as h5:
            shapes = _shapes(h5)
        for name, (shape, dtype) in self._empty.items():
            shapes[name] = ((self.steps if name in self._per_step else self.rows[name], *shape), dtype)
        shapes.update({name: (array.shape, array.dtype) for name, array in extra.items()})
        return shapes

    def _write_end(self, head: Recording, extra: Mapping[str, np.ndarray], values: dict[str, Any]) -> None:
        """The one session that writes what SWMR cannot: short (every value is ready), signals deferred until it
        is closed, without file locking (a reader holding the file open does not stop it); `/stream` deleted last,
        so the file reads as finished only once all is written. Done again whole if interrupted."""
        import h5py

        with deferred_signals(), h5py.File(self.path, "r+", locking=False, rdcc_nbytes=CHUNK_CACHE_BYTES) as h5:
            if STREAM not in h5:  # written already
                return
            arrays = h5["arrays"]
            if self.slot == 1:
                for name in self._bounded:
                    if f"{SLOT1}/{name}" in h5:
                        del arrays[name]
                        h5.move(f"{SLOT1}/{name}", f"arrays/{name}")
            for name, (shape, dtype) in self._empty.items():
                rows = self.steps if name in self._per_step else self.rows[name]
                info = Field(str(arrays[name].attrs["unit"]), str(arrays[name].attrs["description"]))
                del arrays[name]
                _dataset(arrays, name, np.zeros((rows, *shape), dtype=dtype), info)
            for name, array in extra.items():
                if name in arrays:
                    del arrays[name]
                _dataset(arrays, name, array, head.fields.get(name, Field("", "")))
            h5.attrs.update(head._attributes(values))
            del h5[STREAM]

    def _unfinished(self, head: Recording, metrics: Callable[[Recording], dict[str, Any]],
                    ) -> tuple[Recording, dict[str, Any]]:
        """The recording of a file whose end could not be written: as far as it goes, marked incomplete."""
        assert self.error is not None
        try:
            kept = load_recording(self.path, lazy=True)
        except RecordingError as err:
            raise StreamError(self.path, OSError(errno.EIO, f"{self.error.strerror}; the file cannot be read "
                                                            f"either ({err})")) from None
        why = (head.reason if head.reason == str(self.error) else
               f"{head.reason or 'the run finished'}, but the end of its recording could not be written "
               f"({self.error.strerror})")
        recording = dataclasses.replace(head, arrays=kept.arrays, complete=False, sim_s=kept.sim_s,
                                        reason=f"{why}: the file holds t <= {kept.sim_s:g} s")
        return recording, metrics(recording)


def _head_bytes(head: Recording) -> int:
    """A bound on the bytes of a streamed file's head."""
    text = head.run.scenario_xml if head.run is not None else ""
    return RESERVE_BYTES + 2 * (len(text.encode()) + head.goals.nbytes + head.safety_radius.nbytes
                                + sum(len(name.encode()) for name in (*head.names, *head.mover_names))
                                + sum(16 * len(m.path) for m in head.movers))


def _reserve(fd: int, start: int, length: int) -> None:
    """Disk space for bytes [start, start + length) of the file, allocated now (the file grows to hold them): HDF5's
    writes within it cannot fail for want of space. A full disk (or a file size limit) is an OSError here, before
    HDF5 is asked to write, where HDF5's own driver would crash. A filesystem without the call is not guarded."""
    try:
        os.posix_fallocate(fd, start, max(length, 1))
    except OSError as err:
        if err.errno not in (errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL):
            raise


def _reserve_file(path: Path, length: int) -> None:
    """`_reserve` beyond the end of a closed HDF5 file's data, for `length` bytes and HDF5's own."""
    with open(path, "r+b") as file:
        end = _allocated_end(path) or os.fstat(file.fileno()).st_size
        _reserve(file.fileno(), end, length + RESERVE_BYTES)


_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def _allocated_end(path: Path) -> int | None:
    """Where a closed HDF5 file's data end (its superblock's end-of-file address), if its superblock says (the
    version 2 and 3 superblocks of `libver="latest"`, 8-byte addresses); the file may be longer (`_reserve`)."""
    with open(path, "rb") as file:
        block = file.read(48)
    if len(block) < 48 or block[:8] != _SIGNATURE or block[8] not in (2, 3) or block[9] != 8:
        return None
    return int.from_bytes(block[12:20], "little") + int.from_bytes(block[28:36], "little")


def _trim(path: Path) -> None:
    """Give back the space reserved beyond a closed HDF5 file's data."""
    end = _allocated_end(path)
    if end is not None and os.path.getsize(path) > end:
        os.truncate(path, end)
