"""Issue 24, streaming recordings: a run recorded to a file writes it as it goes (memory flat in the run's length),
the file reads the same as the in-memory recording, and a killed run's file reads up to its last flush."""

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time

import h5py
import numpy as np
import pytest

import mjnav
from mjnav import constants, metrics, recording, scenario
from mjnav.cli import main
from mjnav.probes import default_probes
from mjnav.recording import STREAM, FileArrays, load_metrics
from mjnav.simulation import RunStopped, Simulation
from tests.conftest import scenario_xml

SWAP = str(constants.SCENES_DIR / "swap_2.xml")
# robots that touch each other, an obstacle and a mover (go-to-goal), two that avoid each other (ma-clf-qp)
ROBOTS = ('<robot name="a" pos="-2 0" goal="2 0" type="go-to-goal"/>'
          '<robot name="b" pos="2 0" yaw="3.14159" goal="-2 0" type="go-to-goal"/>'
          '<robot name="c" pos="-2 3" goal="2 3" type="go-to-goal"/>'
          '<robot name="d" pos="-2 -3" goal="2 -3"/>'
          '<robot name="e" pos="2 -3" yaw="3.14159" goal="-2 -3"/>'
          '<robot name="f" pos="-2 6" goal="2 6" type="go-to-goal"/>')
CRATE = '<geom name="crate" type="box" size="0.3 0.3 0.2" pos="0 3 0.2"/>'
MOVER = '</robots><movers><mover name="m" radius="0.3" speed="0.6" path="2.5 6; -1 6"/></movers>'
TIMINGS = {"solve_us", "decide_us"}  # wall-clock times: never the same twice
TIMED = {"qp_solve_us_median", "qp_solve_us_p99", "control_us_median", "wall_s", "realtime_factor", "provenance"}
# swap_2 on ideal unicycles at 10 Hz, too slow to arrive: a flush every 50 control steps, the run as long as asked
SLOW = ("--world", "unicycle", "--set", "max_wheel_speed=0.5", "--set", "rate=10", "--set", "timestep=0.02")
FLUSH_STEPS = 40  # a test's flushes: every 0.8 s at 50 Hz (the default, RECORDING_FLUSH_S, is 5 s)


@pytest.fixture(scope="module")
def everything():
    """A scene whose run fills every array: contacts of every kind, close pairs, sensed pairs, a mover."""
    text = scenario_xml(ROBOTS, head='name="everything" duration="4"', world=CRATE, sensor='radius="2"')
    return scenario.loads(text.replace("</robots>", MOVER))


def streamed(scn, path, duration=None, seed=3):
    sim = Simulation(scn, world="unicycle", duration=duration, record_to=path)
    sim.flush_steps = FLUSH_STEPS
    return sim.run(seed=seed)


@pytest.fixture(scope="module")
def pair(everything, tmp_path_factory):
    """The same run in memory and streamed to a file (several flushes)."""
    path = tmp_path_factory.mktemp("stream") / "everything.h5"
    return Simulation(everything, world="unicycle").run(seed=3), streamed(everything, path), path


def untimed(values):
    return {k: v for k, v in values.items() if k not in TIMED}


def test_a_streamed_file_loads_to_the_same_arrays_as_the_run_in_memory(pair):
    memory, _, path = pair
    loaded = mjnav.load_recording(path)
    assert set(loaded.arrays) == set(memory.recording.arrays) and loaded.fields == memory.recording.fields
    for name, array in memory.recording.arrays.items():
        assert loaded.arrays[name].dtype == array.dtype and loaded.arrays[name].shape == array.shape, name
        if name not in TIMINGS:
            np.testing.assert_array_equal(loaded.arrays[name], array, err_msg=name)
    rec = memory.recording
    assert len(rec.time) > 2 * FLUSH_STEPS and len(rec.sensed_pairs) and len(rec.close_pairs)
    assert len(rec.contact_pairs) and len(rec.obstacle_contact_pairs) and len(rec.mover_contact_pairs)
    assert loaded.complete and loaded.reason == "" and loaded.sim_s == rec.sim_s and loaded.run.seed == 3
    with h5py.File(path) as h5:  # finished: no trace of the streaming left, and no space reserved beyond the data
        assert STREAM not in h5 and h5["arrays/pose"].chunks[0] == FLUSH_STEPS
    assert recording._allocated_end(path) == os.path.getsize(path)


def test_a_streamed_run_has_the_same_metrics_as_the_run_in_memory(pair):
    memory, result, path = pair
    assert untimed(result.metrics) == untimed(memory.metrics)
    assert {k: v for k, v in result.metrics["provenance"].items() if k != "started"} == \
        {k: v for k, v in memory.metrics["provenance"].items() if k != "started"}
    assert load_metrics(path) == result.metrics
    # the timing metrics are the same function of the same arrays: the file's, read back whole
    loaded = mjnav.load_recording(path)
    assert metrics.compute(loaded) == result.metrics
    assert result.metrics["qp_solve_us_median"] == round(float(np.median(loaded.solve_us)), 6)
    assert result.metrics["qp_solve_us_p99"] == round(float(np.percentile(loaded.solve_us, 99)), 6)
    assert result.metrics["control_us_median"] == round(float(np.median(loaded.decide_us)), 6)


def test_a_streamed_result_reads_its_arrays_from_the_file(pair, tmp_path, monkeypatch):
    memory, result, _ = pair
    rec = result.recording
    assert isinstance(rec.arrays, FileArrays) and rec.rows("time") == len(memory.recording.time)
    np.testing.assert_array_equal(rec.pose, memory.recording.pose)
    monkeypatch.setattr(recording, "CHUNK_BYTES", 1000)  # many chunks: the same totals
    assert metrics.compute(rec) == result.metrics
    assert metrics.sensed_fraction(rec) == metrics.sensed_fraction(memory.recording) == _sensed_fraction(rec)
    saved = result.save(tmp_path)  # elsewhere: a copy, with the metrics
    assert load_metrics(saved["recording"]) == result.metrics
    assert json.loads(saved["metrics"].read_text())["n_robots"] == 6


def _sensed_fraction(rec):
    """The fraction of steps each robot sensed each agent, all pairs at once (as metrics computed it before)."""
    agents = (*rec.names, *rec.mover_names)
    pairs, counts = np.unique(rec.sensed_pairs[:, 1:], axis=0, return_counts=True)
    result = {name: {} for name in rec.names}
    for (i, j), count in zip(pairs, counts, strict=True):
        result[rec.names[i]][agents[j]] = round(float(count / len(rec.time)), 4)
    return result


def test_every_probe_streams_what_it_declares():
    sim = mjnav.load(SWAP, world="unicycle", duration=0.1)
    sim.reset()
    for probe in default_probes():
        probe.prepare(sim)
        assert set(probe.take(sim)) | set(probe.snapshot(sim)) == set(type(probe).FIELDS), type(probe).__name__


def in_chunks(values, size):
    """A fresh pass over the values, `size` at a time, each call."""
    return lambda: (values[k:k + size] for k in range(0, len(values), size))


@pytest.mark.parametrize("size", [1, 2, 3, 10, 101, 1000, 4097])
def test_percentiles_are_numpys_exactly(size):
    rng = np.random.default_rng(size)
    samples = [rng.lognormal(3, 1, size), rng.integers(0, 4, size).astype(float),  # many equal values
               rng.normal(0, 1, size) * 10.0 ** rng.integers(-300, 300, size), np.full(size, -0.0)]
    for values in samples:
        values[:: max(1, size // 7)] *= -1
        for gathered in (1, 5, metrics.GATHERED):  # the smallest: every pass a histogram, down to the last bit
            median, p99, p0 = metrics.percentiles(in_chunks(values, max(7, size // 9)), (None, 99, 0), gathered)
            assert median == float(np.median(values)) and p99 == float(np.percentile(values, 99))
            assert p0 == float(values.min())
    with_inf = np.array([1.0, np.inf, 3.0, -np.inf])
    with np.errstate(invalid="ignore"):  # inf - inf
        np.testing.assert_equal(metrics.percentiles(lambda: [with_inf], (None, 99), 1),
                                [float(np.median(with_inf)), float(np.percentile(with_inf, 99))])
    assert all(np.isnan(metrics.percentiles(lambda: [np.array([1.0, np.nan])], (None, 99))))
    assert metrics.percentiles(lambda: [np.empty(0)], (None, 99)) == [None, None]


def test_a_long_run_to_a_file_is_not_refused_for_its_length(tmp_path):
    scn = scenario.loads(scenario_xml('<robot name="a" pos="0 0" goal="1 0"/>', head='name="long" duration="1e8"'))
    with pytest.raises(scenario.ScenarioError, match=r"stream it to a file instead.*record_to"):
        Simulation(scn)
    Simulation(scn, record_to=tmp_path / "long.h5")  # no error: it needs a flush's memory, not the run's


def test_a_streamed_file_is_readable_while_it_is_written(everything, tmp_path):
    path = tmp_path / "live.h5"
    sim = Simulation(everything, world="unicycle", record_to=path)
    sim.flush_steps = FLUSH_STEPS
    sim.reset(seed=3)
    for _ in range(FLUSH_STEPS + 5):
        sim.step()
    live = mjnav.load_recording(path)
    assert not live.complete and "stopped before it finished, or is still running" in live.reason
    assert len(live.time) == len(live.min_gap) == FLUSH_STEPS and live.reach_time.shape == (6,)
    assert (live.sensed_pairs[:, 0] < FLUSH_STEPS).all() and live.mover_position.shape == (FLUSH_STEPS, 1, 2)
    with pytest.raises(RuntimeError, match="streamed"):
        sim.recording()
    result = sim.result()
    assert result.recording.complete and len(result.recording.time) == FLUSH_STEPS + 5
    assert sim.result() is result  # finished once
    with pytest.raises(RuntimeError, match="finished by result"):
        sim.step()


def _rows(path):
    """Control steps a streamed file held at its last flush (None before it exists)."""
    try:
        with h5py.File(path, "r", swmr=True) as h5:
            return int(h5[f"{STREAM}/rows"][json.loads(h5[STREAM].attrs["names"]).index("time")])
    except (OSError, KeyError):
        return None


def test_a_killed_run_leaves_a_file_that_reads_up_to_its_last_flush(tmp_path, capsys):
    out = tmp_path / "out"
    path, flush = out / "swap_2.h5", round(constants.RECORDING_FLUSH_S * 10)
    process = subprocess.Popen([sys.executable, "-m", "mjnav", "run", SWAP, "--no-video", "--quiet", *SLOW,
                                "--duration", "600", "--out", str(out)], stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while (_rows(path) or 0) < 2 * flush and time.monotonic() < deadline and process.poll() is None:
            time.sleep(0.02)
    finally:
        process.kill()  # SIGKILL: nothing of the process runs after it
        process.wait()
    assert process.returncode == -signal.SIGKILL
    rec = mjnav.load_recording(path)
    steps = len(rec.time)
    assert steps >= 2 * flush and steps % flush == 0  # cut at a flush
    assert not rec.complete and f"the file holds t <= {rec.time[-1]:g} s" in rec.reason
    assert rec.pose.shape == (steps, 2, 3) and len(rec.min_gap) == len(rec.status) == steps
    assert np.isfinite(rec.pose).all() and np.all(np.diff(rec.time) > 0)
    assert rec.reach_time.shape == (2,) and rec.mover_position.shape == (steps, 0, 2)
    for argv in (["plot", str(path), "-o", str(tmp_path / "plots")],
                 ["replay", str(path), "--html", str(tmp_path / "page.html")]):
        assert main(argv) == 0
        assert f"{path} is incomplete: the run stopped before it finished" in capsys.readouterr().err
    assert len(list((tmp_path / "plots").glob("swap_2_*.png"))) == 4 and (tmp_path / "page.html").stat().st_size


def test_a_full_disk_stops_the_run_and_keeps_what_was_flushed(tmp_path):
    """A file size limit (a full disk) that the head fits in but not the run: the run stops cleanly, the file
    keeps every flushed step, the metrics are written."""
    code = textwrap.dedent(f"""
        import resource, signal, sys
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        from mjnav.cli import main
        resource.setrlimit(resource.RLIMIT_FSIZE, ({recording.RESERVE_BYTES} + 60_000,) * 2)
        sys.exit(main(["run", {SWAP!r}, "--no-video", "--quiet", *{SLOW!r}, "--duration", "600", "--out", "out",
                       "--metrics", "m.json"]))
        """)
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")  # numba's cache files would not fit either
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert f"cannot write the recording to {os.path.join('out', 'swap_2.h5')}: File too large" in done.stderr
    rec = mjnav.load_recording(tmp_path / "out" / "swap_2.h5")
    report = json.loads((tmp_path / "m.json").read_text())
    assert not rec.complete and len(rec.time) >= 50 and len(rec.time) % 50 == 0 and report["complete"] is False
    assert "File too large" in report["reason"] and report["control_steps"] == 2 * len(rec.time)


def test_a_file_that_cannot_be_created_is_an_error_before_the_run(tmp_path, monkeypatch):
    def full(fd, offset, length):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "posix_fallocate", full)
    with pytest.raises(OSError, match=r"cannot write the recording to .*: No space left on device"):
        streamed(scenario.loads(scenario_xml('<robot name="a" pos="0 0" goal="1 0"/>')), tmp_path / "r.h5")
    assert list(tmp_path.iterdir()) == []  # nothing left behind


def test_a_flush_that_fails_stops_the_run_with_what_was_flushed(everything, tmp_path, monkeypatch):
    path = tmp_path / "r.h5"
    reserve, calls = recording._reserve, []

    def full_disk(fd, start, length):  # space for the head (two calls), its arrays and the first flush only
        calls.append(1)
        if len(calls) > 4:
            raise OSError(28, "No space left on device")
        reserve(fd, start, length)

    monkeypatch.setattr(recording, "_reserve", full_disk)
    with pytest.raises(RunStopped) as stop:
        streamed(everything, path)
    rec = stop.value.result.recording
    assert not rec.complete and len(rec.time) == FLUSH_STEPS and rec.reason.startswith(
        f"cannot write the recording to {path}: No space left on device: the file holds t <= ")
    assert stop.value.result.metrics["control_steps"] == 6 * FLUSH_STEPS
    assert mjnav.load_recording(path).reason.startswith("the run stopped before it finished")


MEMORY = textwrap.dedent("""
    import resource, sys
    from mjnav import scenario
    from mjnav.simulation import Simulation
    from tests.conftest import scenario_xml

    robots = '<line count="50" from="0 0" to="0 245" shift="1000 0"/>'  # 5 m apart, goals far away
    text = scenario_xml(robots, head=f'name="flat" duration="{sys.argv[1]}"', physics='timestep="0.05"',
                        sensor='radius="1000"',
                        controller='rate="10"').replace('type="ma-clf-qp"', 'type="go-to-goal"')
    result = Simulation(scenario.loads(text), world="unicycle", record_to=sys.argv[2]).run()
    print(result.metrics["control_steps"], resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)
    """)


def test_memory_is_flat_in_the_length_of_a_streamed_run(tmp_path):
    """50 robots each sensing the 49 others: about 36 kB a control step in memory. Ten times the run (2 and 20
    flushes of 50 steps at 10 Hz), the same peak memory when it is streamed to a file."""
    peaks, held = [], []
    for seconds in (10, 100):
        path = tmp_path / f"run_{seconds}.h5"
        done = subprocess.run([sys.executable, "-c", MEMORY, str(seconds), str(path)], capture_output=True,
                              text=True, timeout=300, cwd=constants.REPO_DIR)
        assert done.returncode == 0, done.stderr
        steps, peak = map(int, done.stdout.split())
        assert steps == 50 * seconds * 10  # robots times control periods: nobody arrives
        peaks.append(peak)
        arrays = mjnav.load_recording(path, lazy=True).arrays  # what the in-memory recording would hold
        held.append(sum(math.prod(arrays.shape(name)) * arrays.dtype(name).itemsize for name in arrays))
    grown, would_grow = peaks[1] - peaks[0], held[1] - held[0]
    assert would_grow > 30e6 and grown < 8e6, (grown, would_grow)


# -- review fixes: a kill or a signal at any moment, a reader holding the file, a second run to the same path -----

KILLED = textwrap.dedent("""
    import os, sys
    import h5py
    from mjnav import scenario
    from mjnav.simulation import Simulation
    from tests.conftest import scenario_xml
    from tests.test_streaming import MOVER, ROBOTS, CRATE

    where, count = sys.argv[2], int(sys.argv[3])
    calls = [0]

    def killing(real, match=lambda *args: True, after=False):
        def call(*args):
            if match(*args):
                calls[0] += 1
                if calls[0] == count and not after:
                    os._exit(9)  # as a SIGKILL: nothing more of the process runs
            value = real(*args)
            if after and match(*args) and calls[0] == count:
                os._exit(9)
            return value
        return call

    if where == "flush":  # the k-th flush of the file by HDF5, not done
        h5py.File.flush = killing(h5py.File.flush)
    elif where == "metrics":  # while the end's metrics are computed
        Simulation.measure = property(lambda self: killing(lambda rec: {}), lambda self, value: None)
    elif where == "end":  # the end's session, once /stream is deleted, before the file is closed
        h5py.Group.__delitem__ = killing(h5py.Group.__delitem__, lambda self, name: name == "stream", after=True)
    elif where == "attrs":  # the end's session, once the attributes are written
        h5py.AttributeManager.update = killing(h5py.AttributeManager.update,
                                               lambda self, values: values.get("metrics", "{}") != "{}", after=True)
    text = scenario_xml(ROBOTS, head='name="everything" duration="3"', world=CRATE, sensor='radius="2"')
    sim = Simulation(scenario.loads(text.replace("</robots>", MOVER)), world="unicycle", record_to=sys.argv[1])
    sim.flush_steps = 20
    sim.run(seed=3)
    """)


def _killed(tmp_path, where, count):
    path = tmp_path / f"{where}_{count}.h5"
    done = subprocess.run([sys.executable, "-c", KILLED, str(path), where, str(count)], capture_output=True,
                          text=True, timeout=300, cwd=constants.REPO_DIR)
    assert done.returncode == 9, done.stderr
    return path


def _consistent(rec, step=20):
    """A killed run's recording as of one flush: per-step arrays of the same steps, the bounded arrays of the same
    flush (the smallest gap of any close pair is the smallest of the per-step gaps)."""
    steps = len(rec.time)
    assert steps % step == 0 and not rec.complete
    assert np.allclose(np.diff(rec.time), 0.02) and np.isfinite(rec.pose).all()
    assert len(rec.pose) == len(rec.status) == len(rec.min_gap) == len(rec.mover_position) == steps
    assert len(rec.close_pairs) == len(rec.close_pair_gap) and len(rec.contact_pairs) == len(rec.contact_time)
    assert (rec.sensed_pairs[:, 0] < steps).all()
    if steps:
        gaps = rec.min_gap[np.isfinite(rec.min_gap)]
        assert (len(gaps) == 0 and len(rec.close_pair_gap) == 0) or rec.close_pair_gap.min() == gaps.min()
    return steps


def test_a_kill_at_any_point_of_a_flush_leaves_the_previous_flush_readable(tmp_path):
    """Each flush is two of HDF5's: the data (the rows, the bounded arrays into the slot not in use), then the
    counts and the slot. Killed before either, the file reads as of the previous flush, whole."""
    steps = [_consistent(mjnav.load_recording(_killed(tmp_path, "flush", count))) for count in (3, 4, 5, 6, 7)]
    assert steps == [0, 20, 20, 40, 40]


def test_a_kill_at_any_point_of_the_end_leaves_a_readable_file(tmp_path):
    """While the metrics are computed the file is closed; killed inside the end's short session, it is marked open
    for write, which HDF5 refuses: mjnav reads it as of its last flush all the same."""
    for where in ("metrics", "attrs", "end"):
        path = _killed(tmp_path, where, 1)
        rec = mjnav.load_recording(path)
        assert _consistent(rec, step=1) == 150 and "stopped before it finished" in rec.reason, where
        lazy = mjnav.load_recording(path, lazy=True)
        np.testing.assert_array_equal(lazy.pose, rec.pose)
        assert load_metrics(path) == {}
    with pytest.raises(OSError, match="already open for write"):
        h5py.File(path, "r")


def test_a_damaged_streamed_file_is_a_recording_error(tmp_path):
    path = tmp_path / "r.h5"
    sim = Simulation(scenario.loads(scenario_xml('<robot name="a" pos="0 0" goal="9 0"/>', head='name="one"')),
                     world="unicycle", record_to=path)
    sim.flush_steps = 5
    sim.reset()
    for _ in range(12):
        sim.step()
    sim._stream.close()
    with h5py.File(path, "r+") as h5:  # counts beyond the rows stored: capped, never read past a dataset's end
        h5[f"{STREAM}/rows"][:-1] = 1000
    rec = mjnav.load_recording(path)
    assert len(rec.time) == len(rec.pose) == 10
    with h5py.File(path, "r+") as h5:
        del h5["arrays/time"]
    with pytest.raises(recording.RecordingError, match=f"{path}: a damaged or truncated recording"):
        mjnav.load_recording(path)


READER = "import h5py, sys, time; f = h5py.File(sys.argv[1], 'r', swmr=True); print('open', flush=True); time.sleep(60)"


def test_a_reader_holding_the_file_open_does_not_stop_its_end(tmp_path):
    path = tmp_path / "r.h5"
    sim = mjnav.load("swap_2", world="unicycle", duration=2.0, record_to=path)
    sim.flush_steps = 20
    sim.reset()
    for _ in range(30):
        sim.step()
    reader = subprocess.Popen([sys.executable, "-c", READER, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        assert reader.stdout.readline().strip() == "open"
        while not sim.done:
            sim.step()
        result = sim.result()
    finally:
        reader.kill()
        reader.wait()
    assert result.recording.complete and result.metrics["control_steps"] == 200
    assert mjnav.load_recording(path).complete


def test_an_end_that_cannot_be_written_stops_the_run_with_what_was_flushed(tmp_path, monkeypatch, capsys):
    def refused(self, *args):
        raise OSError(11, "unable to lock file")

    monkeypatch.setattr(recording.RecordingStream, "_write_end", refused)
    path = tmp_path / "swap_2.h5"
    with pytest.raises(RunStopped) as stop:
        mjnav.load("swap_2", world="unicycle", duration=2.0, record_to=path).run()
    rec = stop.value.result.recording
    assert stop.value.reason == f"cannot write the recording to {path}: unable to lock file"
    assert not rec.complete and "could not be written (unable to lock file): the file holds t <= 1.98 s" in rec.reason
    assert len(rec.time) == 100 and stop.value.result.metrics["complete"] is False
    assert main(["run", SWAP, "--no-video", "--quiet", "--world", "unicycle", "--duration", "1",
                 "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "unable to lock file" in err and "nothing was simulated" not in err and "is kept" in err


def test_a_signal_during_a_flush_waits_for_its_end(tmp_path, monkeypatch):
    """SIGINT right after one probe handed its rows over: the flush ends first, so every probe's rows reach the
    file (none is lost), and the run is then interrupted."""
    from mjnav import probes

    monkeypatch.setattr(signal, "SIGINT", signal.SIGINT)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    take, calls = probes.PerStep.take, []

    def interrupted(self, sim):
        rows = take(self, sim)
        if type(self) is probes.Trajectory:
            calls.append(1)
            if len(calls) == 3:  # the second flush after the file's first
                os.kill(os.getpid(), signal.SIGINT)
        return rows

    monkeypatch.setattr(probes.PerStep, "take", interrupted)
    sim = mjnav.load("swap_2", world="unicycle", duration=6.0, record_to=tmp_path / "r.h5")
    sim.flush_steps = FLUSH_STEPS
    try:
        with pytest.raises(mjnav.simulation.RunInterrupted) as stop:
            sim.run()
    finally:
        signal.signal(signal.SIGINT, previous)
    result = stop.value.result
    rec = mjnav.load_recording(tmp_path / "r.h5")
    steps = len(rec.time)
    assert steps == 2 * FLUSH_STEPS and result.metrics["control_steps"] == 2 * steps  # two robots
    assert len(rec.status) == len(rec.min_gap) == len(rec.pose) == steps and np.allclose(np.diff(rec.time), 0.02)


def test_a_second_run_to_the_same_file_makes_the_first_results_arrays_an_error(tmp_path):
    path = tmp_path / "r.h5"
    sim = mjnav.load("swap_2", world="unicycle", duration=1.0, record_to=path)
    first = sim.run(seed=1)
    pose = first.recording.pose
    assert first.recording.rows("time") == 50
    second = sim.run(seed=2)
    with pytest.raises(recording.RecordingError, match="was replaced since this recording was read"):
        first.recording.pose  # noqa: B018
    with pytest.raises(recording.RecordingError, match="was replaced"):
        first.save(tmp_path / "copy")
    assert first.metrics["control_steps"] == 100  # held in memory
    np.testing.assert_array_equal(second.recording.pose[0], pose[0])


def test_a_result_after_an_interrupted_end_finishes_the_file(tmp_path):
    sim = mjnav.load("swap_2", world="unicycle", duration=1.0, record_to=tmp_path / "r.h5")
    sim.reset()
    while not sim.done:
        sim.step()
    compute, calls = sim.measure, []

    def interrupted(rec):
        calls.append(1)
        if len(calls) == 1:
            raise KeyboardInterrupt
        return compute(rec)

    sim.measure = interrupted
    with pytest.raises(KeyboardInterrupt):
        sim.result()
    result = sim.result()
    assert result.recording.complete and result.metrics["control_steps"] == 100
    assert mjnav.load_recording(tmp_path / "r.h5").complete


def test_sensed_pairs_bring_a_flush_sooner(tmp_path, monkeypatch):
    monkeypatch.setattr(mjnav.simulation, "RECORDING_FLUSH_BYTES", 240)  # ten steps of two robots' pairs
    path = tmp_path / "r.h5"
    pairs = '<robot name="a" pos="0 0" goal="9 0"/><robot name="b" pos="0 1" goal="9 1"/>'  # each senses the other
    sim = Simulation(scenario.loads(scenario_xml(pairs, head='name="pairs"', sensor='radius="2"')),
                     world="unicycle", record_to=path)
    sim.flush_steps = 1000
    sim.reset()
    for _ in range(25):
        sim.step()
    assert _rows(path) == 20


def test_a_run_writes_its_streamed_files_metrics_once(tmp_path, monkeypatch):
    opened, real = [], h5py.File

    def counting(name, mode="r", *args, **kwargs):
        opened.append(mode)
        return real(name, mode, *args, **kwargs)

    monkeypatch.setattr(h5py, "File", counting)
    assert main(["run", SWAP, "--no-video", "--quiet", "--world", "unicycle", "--duration", "1",
                 "--out", str(tmp_path), "--metrics", str(tmp_path / "m.json")]) == 0
    assert opened.count("r+") == 1
    assert load_metrics(tmp_path / "swap_2.h5") == json.loads((tmp_path / "m.json").read_text())


def test_the_checksum_written_into_a_killed_files_header_is_lookup3():
    """The header checksum HDF5 checks (`recording._lookup3`), against lookup3.c's published values."""
    from mjnav.recording import _lookup3

    assert _lookup3(b"") == 0xDEADBEEF
    assert _lookup3(b"Four score and seven years ago") == 0x17770551
