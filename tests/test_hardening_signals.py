"""Issue 26, signals: SIGHUP and SIGQUIT end a run as SIGTERM and Ctrl-C do; a second signal never leaves a
corrupt file; a sweep stops at once, leaves no worker behind and writes its tables for the runs that finished."""

import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest

import mjnav
from mjnav import constants, outputs
from mjnav.cli import main
from mjnav.recording import Recording

SWAP = str(constants.SCENES_DIR / "swap_2.xml")
SLOW = ("--set", "max_wheel_speed=0.5")  # nobody arrives: the run lasts its whole duration


def started(argv, until, **popen):
    """`mjnav argv` started; returns once its stderr (the progress bar) matches `until`."""
    process = subprocess.Popen([sys.executable, "-m", "mjnav", *argv], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, **popen)
    seen = ""
    while not re.search(until, seen):
        char = process.stderr.read(1)
        assert char, f"ended before the signal: {seen}"
        seen += char
    return process


def leftovers(folder):
    return sorted(p.name for p in folder.rglob(f"*{outputs.TEMP_MARK}*"))


@pytest.mark.slow
@pytest.mark.parametrize("first, second", [
    (signal.SIGHUP, None), (signal.SIGQUIT, None), (signal.SIGTERM, signal.SIGTERM), (signal.SIGTERM, signal.SIGINT),
    (signal.SIGHUP, signal.SIGQUIT),
], ids=lambda signum: getattr(signum, "name", "once"))
def test_a_signal_ends_a_run_with_its_partial_results_and_a_second_one_waits(tmp_path, first, second):
    out, report = tmp_path / "out", tmp_path / "m.json"
    process = started(["run", SWAP, "--world", "unicycle", "--no-video", *SLOW, "--duration", "60", "--out", out,
                       "--metrics", report], r"[1-9][0-9.]*/[0-9.]+ sim s")
    process.send_signal(first)
    if second is not None:
        time.sleep(0.05)
        process.send_signal(second)
    _, err = process.communicate(timeout=60)
    name = signal.Signals(first).name
    assert process.returncode == 128 + first and "Traceback" not in err, err
    assert "marked incomplete" in err
    metrics = json.loads(report.read_text())
    recording = mjnav.load_recording(out / "swap_2.h5")
    assert metrics["complete"] is False and name in metrics["reason"]
    assert recording.complete is False and name in recording.reason and 0 < len(recording.time) < 6000
    assert leftovers(tmp_path) == []


def test_a_signal_while_the_outputs_are_written_waits_for_them(tmp_path, monkeypatch, capsys):
    out, report = tmp_path / "out", tmp_path / "m.json"
    save = Recording.save

    def signalled(self, path, metrics=None):
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C as the recording is written
        return save(self, path, metrics)

    monkeypatch.setattr(Recording, "save", signalled)
    before = signal.getsignal(signal.SIGINT)
    code = main(["run", SWAP, "--world", "unicycle", "--no-video", "--quiet", "--duration", "0.3", "--out", str(out),
                 "--metrics", str(report)])
    assert code == 128 + signal.SIGINT
    assert "SIGINT came while the outputs were written; they are whole" in capsys.readouterr().err
    assert mjnav.load_recording(out / "swap_2.h5").complete and json.loads(report.read_text())["complete"]
    assert signal.getsignal(signal.SIGINT) is before  # the handler is given back


def _children(pid):
    """The processes whose parent is `pid`."""
    found = []
    for entry in os.listdir("/proc"):
        try:
            with open(f"/proc/{entry}/stat") as stat:
                fields = stat.read().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if int(fields[1]) == pid:
            found.append(int(entry))
    return found


def _running(pid):
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.parametrize("signum, group", [(signal.SIGINT, False), (signal.SIGINT, True), (signal.SIGTERM, False),
                                           (signal.SIGHUP, True)], ids=["int", "int-group", "term", "hup-group"])
def test_a_signal_stops_a_sweep_at_once_and_keeps_the_finished_runs(tmp_path, signum, group):
    """group: sent to every process of the group, as a terminal does (Ctrl-C, a closed window)."""
    out = tmp_path / "sweep"
    process = started(["sweep", SWAP, "--seeds", "0-3", "--workers", "2", "--world", "unicycle", *SLOW,
                       "--duration", "20", "--out", out], r" 1/4 \[", start_new_session=True)
    workers = _children(process.pid)
    sent = time.monotonic()
    if group:
        os.killpg(process.pid, signum)
    else:
        process.send_signal(signum)
    _, err = process.communicate(timeout=60)
    assert time.monotonic() - sent < 4, "it waited for the runs"  # four runs of 6 s or more on two workers
    assert process.returncode == 128 + signum and "Traceback" not in err, err
    assert f"interrupted by {signal.Signals(signum).name}" in err
    time.sleep(0.5)
    assert workers and not [pid for pid in workers if _running(pid)]
    runs = (out / "runs.csv").read_text().splitlines()[1:]
    assert 1 <= len(runs) < 4 and (out / "summary.csv").exists() and (out / "runs.parquet").exists()
    files = sorted(p.name for p in (out / "runs").iterdir())
    time.sleep(1)
    assert sorted(p.name for p in (out / "runs").iterdir()) == files  # nobody writes on
    assert {line.split(",")[4].rsplit("/", 1)[1] for line in runs} <= set(files) and leftovers(out) == []


def test_a_stopped_sweep_removes_the_temporary_recordings_of_its_runs(tmp_path):
    from mjnav import sweep

    runs_dir = tmp_path / "sweep" / "runs"
    runs_dir.mkdir(parents=True)
    items = sweep.runs(SWAP, [("alpha", "0.3")], [1], out=tmp_path / "sweep")
    mine = runs_dir / ".swap_2__alpha=0.3__seed1.k2j4h1x0.partial.h5"
    others = [runs_dir / ".swap_2__alpha=0.3__seed11.k2j4h1x0.partial.h5", runs_dir / "swap_2__alpha=0.3__seed1.h5"]
    for path in (mine, *others):
        path.write_text("")
    sweep._remove_partial(items)
    assert not mine.exists() and all(path.exists() for path in others)


def test_once_a_signal_has_come_a_default_handler_comes_back_ignored():
    """A second SIGTERM landing between the handlers' restore and the process's exit must not kill it."""
    from mjnav import stops

    previous = signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        with stops.handled() as noted:
            noted.disarm()  # as once the run is over: the signal is only noted
            os.kill(os.getpid(), signal.SIGTERM)
        assert noted.received == signal.SIGTERM and signal.getsignal(signal.SIGTERM) == signal.SIG_IGN
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        with stops.handled():
            pass  # no signal came: the default comes back
        assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL
    finally:
        signal.signal(signal.SIGTERM, previous)
