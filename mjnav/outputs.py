"""Output paths, checked before a run so that nothing fails (or overwrites an input) after it, and written whole.

An output may replace an existing file of its own (the CLI says so when it does), but never
one of the run's inputs: the scenario file or a robot model. Every output is written to a temporary
file beside it and renamed over it once complete (`replacing`): a partial file never bears its name.
"""

from __future__ import annotations

import contextlib
import os
import signal
import tempfile
import threading
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from mjnav.spec import Scenario


class OutputError(ValueError):
    """An output path that cannot or must not be written; the message names the option."""


def inputs(scenario: Scenario) -> set[Path]:
    """The files a scenario was read from: itself and its robot models."""
    files = {r.body.model for r in scenario.robots}
    if scenario.path is not None:
        files.add(scenario.path)
    return {_resolved(p, "input") for p in files}


VIDEO_SUFFIXES = (".mp4", ".mkv", ".mov")  # containers that take the H.264 stream mediapy writes (`render`)


def check_video(path: Path) -> None:
    """A video's name must end in a container the H.264 stream fits."""
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise OutputError(f"--video {path}: the file name must end in {', '.join(VIDEO_SUFFIXES)}")


def check(path: Path, option: str, protected: Iterable[Path]) -> bool:
    """Raise OutputError unless `path` can be written as a file; True when it replaces an existing one."""
    target = _resolved(path, option)
    if target in set(protected):
        raise OutputError(f"{option} {path}: refusing to overwrite an input of the run")
    if len(target.name.encode()) > _limit(target, "PC_NAME_MAX") or len(str(target).encode()) > _limit(
            target, "PC_PATH_MAX"):
        raise OutputError(f"{option} {path}: the path is too long")
    if target.is_dir():
        raise OutputError(f"{option} {path}: is a directory")
    folder = _existing_ancestor(target)
    if not folder.is_dir():
        raise OutputError(f"{option} {path}: {folder} is not a directory")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {path}: no permission to write in {folder}")
    exists = target.exists()
    if exists and not os.access(target, os.W_OK):
        raise OutputError(f"{option} {path}: the existing file is not writable")
    return exists


def _resolved(path: Path, option: str) -> Path:
    try:
        return path.expanduser().resolve()
    except (OSError, RuntimeError) as err:
        raise OutputError(f"{option} {path}: {err}") from None


def _existing_ancestor(path: Path) -> Path:
    for folder in path.parents:
        if folder.exists():
            return folder
    return Path(path.anchor)


def _limit(path: Path, name: str) -> int:
    return os.pathconf(_existing_ancestor(path), name)


# -- writing: whole files or none ---------------------------------------------------------------

# the signals that stop a command (`mjnav.stops`): SIGINT (Ctrl-C), SIGTERM, SIGHUP and SIGQUIT
SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)


@contextlib.contextmanager
def deferred_signals() -> Iterator[None]:
    """`SIGNALS` held back inside the block and delivered again once it ends, so a handler that raises (Ctrl-C's
    KeyboardInterrupt, `mjnav.stops`' Terminated) cannot stop a write halfway: a flush of a streamed recording,
    the end of its file. Python runs signal handlers in the main thread only, so elsewhere nothing can stop the
    block and nothing is deferred. (Blocking the signals would not do: another thread of the process, one of a
    native library's, may take them, and Python still runs its handler in the main thread.)"""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous: dict[int, Any] = {int(signum): signal.getsignal(signum) for signum in SIGNALS}  # only asks
    came: list[int] = []
    holding = [True]

    def hold(signum: int, frame: Any) -> None:
        if holding[0]:
            came.append(signum)
        else:  # still installed after the block (an interrupt while the handlers were put back): pass it on
            _deliver(signum, previous[signum], frame)

    try:
        for signum in SIGNALS:
            signal.signal(signum, hold)
        yield
    finally:
        holding[0] = False
        for number, handler in previous.items():
            signal.signal(number, signal.SIG_DFL if handler is None else handler)
        for number in dict.fromkeys(came):  # each as it came, to the handler it was meant for
            signal.raise_signal(number)


def _deliver(signum: int, handler: Any, frame: Any) -> None:
    if callable(handler):
        handler(signum, frame)
    elif handler != signal.SIG_IGN:
        signal.signal(signum, signal.SIG_DFL)
        signal.raise_signal(signum)


TEMP_MARK = ".partial"  # in the hidden temporary name of a file being written: .<stem>.<random>.partial<suffix>
_STEM_KEPT = 200  # characters of the target's stem kept in a temporary name (a long target's stays within NAME_MAX)


@contextlib.contextmanager
def replacing(path: str | Path) -> Iterator[Path]:
    """A fresh temporary file beside `path` to write; when the block ends without error it is synced and renamed
    over `path` (`os.replace`), else removed.

    A reader never finds a partial file under the name: until the rename it holds the previous file (or nothing),
    and a failed write (a full disk, a signal) leaves it as it was. The temporary name is unique and created anew
    (`mkstemp`: O_CREAT | O_EXCL, so a symlink planted there is never followed), so two writers of one target never
    share it: the last to finish wins, whole. It keeps the target's suffix, for writers that choose the format by it.
    """
    path = Path(path)
    temp = temporary(path)
    try:
        yield temp
        publish(temp, path)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise


def temporary(path: Path) -> Path:
    """A fresh empty file beside `path` (its folder created if missing), hidden, with a unique name that keeps
    `path`'s suffix and the mode a new file gets (`replacing`'s; a streamed recording starts in one too)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem[:_STEM_KEPT]}.",
                                    suffix=f"{TEMP_MARK}{path.suffix}")
    try:
        os.fchmod(handle, _new_file_mode())
    except BaseException:
        os.close(handle)
        Path(name).unlink(missing_ok=True)
        raise
    os.close(handle)
    return Path(name)


def publish(temp: Path, path: Path) -> None:
    """Sync `temp` and rename it over `path`."""
    _sync(temp)
    os.replace(temp, path)
    with contextlib.suppress(OSError):  # the rename's entry; the file itself is whole already
        _sync(path.parent)


def write_text(path: str | Path, text: str) -> Path:
    """Write `text` (UTF-8) to `path` whole or not at all (`replacing`)."""
    path = Path(path)
    with replacing(path) as temp:
        temp.write_text(text, encoding="utf-8")
    return path


def _new_file_mode() -> int:
    """The mode `open` would give a new file (0o666 less the umask): mkstemp's own is 0o600."""
    umask = os.umask(0o022)
    os.umask(umask)
    return 0o666 & ~umask


def _sync(path: Path) -> None:
    """Flush a file (or a folder's entries) to the disk, so a full disk fails here and not after the rename."""
    handle = os.open(path, os.O_RDONLY)
    try:
        os.fsync(handle)
    finally:
        os.close(handle)
