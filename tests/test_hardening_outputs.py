"""Issue 26, outputs: every file is written whole or not at all, so a reader never takes a partial one for a whole
one (a unique temporary file beside it, synced, renamed over it)."""

import json
import os
import resource
import signal
import subprocess
import sys

import h5py
import mediapy
import numpy as np
import pytest

import mjnav
from mjnav import constants, metrics, outputs
from mjnav.cli import main
from mjnav.recording import Recording

SWAP = str(constants.SCENES_DIR / "swap_2.xml")
SMALL_VIDEO = ("--width", "64", "--height", "48")


def by_hand(scenario: str = "hand") -> Recording:
    """A recording assembled without a run: one robot, no steps."""
    return Recording(scenario=scenario, names=("r0",), mover_names=(), control_period=0.1, goals=np.zeros((1, 2)),
                     safety_radius=np.full(1, 0.3), arrays={"time": np.zeros(0)}, sim_s=0.0)


def leftovers(folder):
    """Temporary files a write left behind."""
    return sorted(p.name for p in folder.rglob(f"*{outputs.TEMP_MARK}*"))


def test_a_symlink_planted_at_the_temporary_name_is_not_followed(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    os.symlink(victim, tmp_path / "hand.h5.partial")  # the fixed temporary name of before
    path = by_hand().save(tmp_path / "hand.h5")
    assert victim.read_text() == "keep me" and mjnav.load_recording(path).scenario == "hand"


def test_two_saves_of_one_file_never_share_a_temporary_file(tmp_path, monkeypatch):
    """A second run saving to the same --out while the first is still writing: the last to finish wins, whole."""
    path = tmp_path / "same.h5"
    write = Recording._write

    def interleaved(self, h5, report):
        write(self, h5, report)
        if self.scenario == "first":  # the other run's save runs to its end while this one is open
            by_hand("second").save(path)

    monkeypatch.setattr(Recording, "_write", interleaved)
    by_hand("first").save(path)
    assert mjnav.load_recording(path).scenario == "first" and leftovers(tmp_path) == []


def test_a_new_output_gets_the_usual_file_mode(tmp_path):
    umask = os.umask(0o027)
    try:
        path = metrics.write_json({"a": 1}, tmp_path / "m.json")
    finally:
        os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o640


def test_the_recording_is_written_before_the_metrics(tmp_path, monkeypatch):
    """A kill between the two leaves a whole recording (which holds the metrics), never a metrics file saying
    `complete` beside no recording."""
    out, report = tmp_path / "out", tmp_path / "m.json"
    write_json, seen = metrics.write_json, []

    def after_the_recording(data, path):
        seen.append((out / "swap_2.h5").exists())
        return write_json(data, path)

    monkeypatch.setattr(metrics, "write_json", after_the_recording)
    assert main(["run", SWAP, "--no-video", "--quiet", "--duration", "0.2", "--world", "unicycle", "--out", str(out),
                 "--metrics", str(report)]) == 0
    assert seen == [True]


def test_a_video_that_cannot_be_written_keeps_the_metrics_and_the_recording(tmp_path, monkeypatch, capsys):
    video, out, report = tmp_path / "v.mp4", tmp_path / "out", tmp_path / "m.json"
    video.write_bytes(b"the previous video")
    frames = []

    def full_disk(self, image):
        frames.append(1)
        if len(frames) > 3:
            raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(mediapy.VideoWriter, "add_image", full_disk)
    code = main(["run", SWAP, "--quiet", "--duration", "0.5", "--video", str(video), "--out", str(out),
                 "--metrics", str(report), *SMALL_VIDEO])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err and f"cannot write the video to {video}" in err
    assert video.read_bytes() == b"the previous video" and leftovers(tmp_path) == []
    assert mjnav.load_recording(out / "swap_2.h5").complete and json.loads(report.read_text())["complete"]


def test_a_failed_replay_leaves_the_existing_video_as_it_was(tmp_path, capsys):
    rec = mjnav.load(SWAP, world="unicycle", duration=0.3).run().recording.save(tmp_path / "bad.h5")
    with h5py.File(rec, "a") as h5:  # a scene that no longer builds: the replay fails once the video is open
        del h5["scenario_xml"]
        h5["scenario_xml"] = '<scenario><robots><robot name="a" pos="0 0" goal="1 0" model="gone.xml"/></robots>' \
                             '</scenario>'
    good = tmp_path / "good.mp4"
    good.write_bytes(b"a good video")
    assert main(["replay", str(rec), "--video", str(good), *SMALL_VIDEO]) == 2
    assert "robot model file not found" in capsys.readouterr().err
    assert good.read_bytes() == b"a good video" and leftovers(tmp_path) == []


def _full_disk() -> None:
    """In the child: no file may grow past 500 bytes (a full disk: writes fail with EFBIG, not a signal)."""
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (500, 500))


@pytest.mark.slow
@pytest.mark.parametrize("command", ["run", "plot", "export"])
def test_a_full_disk_leaves_every_output_as_it_was(tmp_path, command):
    recording = mjnav.load(SWAP, world="unicycle", duration=0.3).run().recording.save(tmp_path / "rec.h5")
    previous = {
        "run": ["m.json", "v.mp4", "out/swap_2.h5"],
        "plot": [f"plots/swap_2_{kind}.png" for kind in ("trajectories", "speeds")],
        "export": ["swap_2.xml"],
    }[command]
    for name in previous:
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).write_text("previous")
    argv = {
        "run": ["run", SWAP, "--quiet", "--duration", "0.3", "--metrics", "m.json", "--video", "v.mp4",
                "--out", "out"],
        "plot": ["plot", str(recording), "-o", "plots"],
        "export": ["export", SWAP, "-o", "swap_2.xml"],
    }[command]
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")  # numba's cache files would not fit either
    done = subprocess.run([sys.executable, "-m", "mjnav", *argv], cwd=tmp_path, preexec_fn=_full_disk, env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert "File too large" in done.stderr
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before  # nothing new, nothing left
    for name in previous:
        assert (tmp_path / name).read_text() == "previous"
