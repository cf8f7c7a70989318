"""A steppable simulation: reset() then step() one control period at a time (sense -> decide -> actuate -> physics).

    sim = Simulation(scenario)
    sim.reset(seed=3)
    while not sim.done:
        state = sim.step()
    result = sim.result()

Recording is done by probes (`mjnav.probes`); anything else that wants to watch the loop (a
progress bar, a stopwatch, a video) is an `Observer`, never part of the loop itself.

`Simulation(scenario, record_to="run.h5")` streams the recording to that file as the run goes (`mjnav.recording`:
memory flat in the run's length, the file readable even after a kill); without it the recording is held in
memory and `result().recording.save(path)` writes it at the end.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import signal
import time as clock
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from mjnav import config, kinematics, metrics
from mjnav.actuation import PROFILES, WheelProfiles
from mjnav.compose import CompiledScene, compile_scene
from mjnav.constants import MAX_RECORDING_BYTES, RECORDING_FLUSH_BYTES, RECORDING_FLUSH_S
from mjnav.controllers import Controller, make_controller
from mjnav.controllers.base import Decisions, GroupDecider, Observations
from mjnav.outputs import deferred_signals
from mjnav.probes import Arrival, PerStep, Probe, StepState, control_periods, control_steps, default_probes
from mjnav.recording import SUFFIX as RECORDING_SUFFIX
from mjnav.recording import UNFINISHED, Recording, RecordingStream, RunInfo, StreamError, versions
from mjnav.sensing import Sensed, Sensing
from mjnav.sensors import Snapshot
from mjnav.spec import Scenario, ScenarioError, option_source
from mjnav.task import NavigationTask
from mjnav.worlds import NEEDS_ROBOT_MODELS, World, make_world

CONTROLLER_SEED_STRIDE = 100_003  # controller k of a run with seed s is seeded s * stride + k
STAGES = ("sense", "decide", "physics", "record")  # `Simulation.stage_s`: the loop's wall time by stage
# MuJoCo raises these when the state blows up, and then resets the simulation (its clock back to 0)
DIVERGENCE_WARNINGS = frozenset({"mjWARN_BADQACC", "mjWARN_BADQVEL", "mjWARN_BADQPOS"})
GIB = 1 << 30


class Divergence(RuntimeError):
    """The physics blew up: MuJoCo warned and reset its state, or the state is no longer finite."""


class _Partial(BaseException):
    """What a run that ended early leaves: its reason and the result recorded until then."""

    def __init__(self, reason: str, result: Result) -> None:
        super().__init__(reason)
        self.reason = reason
        self.result = result


class RunStopped(_Partial, Exception):
    """The run stopped early (the physics diverged); `result` is marked incomplete."""


class RunInterrupted(_Partial, KeyboardInterrupt):
    """The run was interrupted by `signum` (SIGINT, or SIGTERM when a handler raises `Terminated`)."""

    def __init__(self, reason: str, result: Result, signum: int) -> None:
        super().__init__(reason, result)
        self.signum = signum


class Terminated(KeyboardInterrupt):
    """Raised by a signal handler (see `mjnav.cli`) so that SIGTERM ends a run as Ctrl-C does."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class Observer:
    """Watches a simulation: every hook is optional."""

    def on_reset(self, sim: Simulation) -> None:
        pass

    def on_physics_step(self, sim: Simulation) -> None:
        pass

    def on_step(self, sim: Simulation, state: StepState) -> None:
        pass

    def on_close(self, sim: Simulation) -> None:
        pass


@dataclass
class Result:
    """A finished run: its metrics and its recording."""

    metrics: dict[str, Any]
    recording: Recording

    def save(self, directory: str | Path) -> dict[str, Path]:
        """Write `<scenario>.h5` (recording, with the metrics) and `<scenario>.json` (metrics) into `directory`."""
        directory = Path(directory)
        name = self.recording.scenario
        return {"recording": self.recording.save(directory / f"{name}{RECORDING_SUFFIX}", self.metrics),
                "metrics": metrics.write_json(self.metrics, directory / f"{name}.json")}


class Simulation:
    """A scenario running in a world ("mujoco" physics or "unicycle" ideal robots).

    `duration` (default: the scenario's) is honoured exactly: the run stops at the last whole control period not
    beyond it (`end_time`; 0.55 s at 10 Hz runs 0.5 s), and its recording and metrics say the time simulated
    (`sim_s`). A duration shorter than one control period is an error that names the least.

    `record_to`: an HDF5 file the recording is streamed to as the run goes (created at every `reset`, flushed
    every `RECORDING_FLUSH_S` simulated seconds, finished by `result`), so memory does not grow with the run's
    length and a killed run leaves a readable file; `result().recording` then reads its arrays from the file.
    Without it the recording is held in memory, at most `MAX_RECORDING_BYTES`.
    """

    def __init__(self, scenario: Scenario, *, world: str = "mujoco", duration: float | None = None,
                 observers: Sequence[Observer] = (), scene: CompiledScene | None = None,
                 probes: Callable[[], list[Probe]] = default_probes, record_to: str | Path | None = None) -> None:
        self.scenario = scenario
        self.record_to = None if record_to is None else Path(record_to)
        self._stream: RecordingStream | None = None
        self._streamed: Result | None = None  # the finished stream's result
        self._scene = scene
        self.world_kind = world
        self.duration = scenario.duration if duration is None else duration
        self.observers = list(observers)
        self.n_robots = len(scenario.robots)
        self.n_agents = self.n_robots + len(scenario.movers)
        self.make_probes = probes  # a factory: every reset starts fresh probes
        # what a run's result holds as its metrics (and its streamed file stores, once): `metrics.compute`, or
        # more (the CLI adds `sensed_fraction`)
        self.measure: Callable[[Recording], dict[str, Any]] = metrics.compute
        # control steps between two flushes of a streamed recording: RECORDING_FLUSH_S, or fewer for a large fleet;
        # a flush comes sooner still when the rows held (events such as sensed pairs too) pass RECORDING_FLUSH_BYTES
        self.step_bytes = sum(p.step_bytes(self) for p in probes() if isinstance(p, PerStep))  # a control step's rows
        self.flush_steps = max(1, min(round(RECORDING_FLUSH_S / scenario.control_period),
                                      RECORDING_FLUSH_BYTES // max(self.step_bytes, 1)))
        self._check_recording(own_duration=duration is None)
        self._wheel_radius = np.array([r.body.wheel_radius for r in scenario.robots])
        self._track_width = np.array([r.body.track_width for r in scenario.robots])
        self._started = False
        self._closed = False

    @property
    def buffer_steps(self) -> int:
        """Control steps a per-step probe holds: the whole run's in memory, a flush's when streamed to a file."""
        whole = control_steps(self.duration, self.scenario.control_period)
        return whole if self.record_to is None else min(self.flush_steps, whole)

    def recording_bytes(self) -> int:
        """Bytes the per-step probes preallocate for the whole run, when it is recorded in memory."""
        return control_steps(self.duration, self.scenario.control_period) * self.step_bytes

    def _check_recording(self, own_duration: bool) -> None:
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration must be a finite number of seconds > 0, got {self.duration}")
        period = self.scenario.control_period
        needed = self.recording_bytes()
        if control_periods(self.duration, period) < 1:
            message = (f"shorter than one control period (1/{self.scenario.control_rate:g} Hz = {period:g} s): "
                       f"at least {period:g} s")
        elif self.record_to is None and needed > MAX_RECORDING_BYTES:
            message = (f"the recording of {self.n_robots} robots over {self.duration:g} s at "
                       f"{self.scenario.control_rate:g} Hz would need {needed / GIB:.3g} GiB, more than "
                       f"{MAX_RECORDING_BYTES / GIB:g} GiB (mjnav.constants.MAX_RECORDING_BYTES: held in memory, it "
                       "is allocated before the run starts); stream it to a file instead, which takes any length "
                       "(mjnav run --out DIR, or Simulation(..., record_to=path)), or shorten the run or lower the "
                       "control rate")
        else:
            return
        scn = self.scenario
        if own_duration and scn.duration_option is not None:
            raise ScenarioError(message, path=option_source(scn.path, scn.duration_option), element="scenario",
                                attribute="duration")
        if own_duration:
            raise ScenarioError(message, path=scn.path, line=scn.line, element="scenario", attribute="duration")
        raise ValueError(f"duration {self.duration:g} s: {message}")

    @property
    def scene(self) -> CompiledScene:
        """The scenario compiled to one MuJoCo model (robots included), built on first use."""
        if self._scene is None:
            self._scene = compile_scene(self.scenario)
        return self._scene

    # -- the loop ----------------------------------------------------------------------------

    def reset(self, seed: int | None = None) -> None:
        """Start afresh: a new world at the start poses, fresh controllers and probes.

        `seed` (default: the scenario's) seeds the run's randomness (controllers, sensor noise);
        the layout itself is fixed by the scenario file.
        """
        self.seed = self.scenario.seed if seed is None else seed
        if problem := config.seed_range(self.seed):
            raise ValueError(f"seed: {problem}")
        self.started_at = datetime.now(UTC).isoformat(timespec="seconds")  # the run's provenance (`run_info`)
        needs_models = self.world_kind in NEEDS_ROBOT_MODELS or self._scene is not None
        self.world: World = make_world(self.world_kind, self.scene if needs_models else self.scenario)
        self.sensing = Sensing(self.scenario, self.seed)
        missing = [need for need in self.sensing.needs() if not hasattr(self.world, need)]
        if missing:
            raise ValueError(f"the {self.world_kind} world cannot serve the sensors: no {', '.join(missing)}")
        period = self.scenario.control_period
        self.controllers: list[Controller] = [
            make_controller(r.body, r.controller.settings(), period,
                            seed=self.seed * CONTROLLER_SEED_STRIDE + k)
            for k, r in enumerate(self.scenario.robots)]
        unknown = sorted({c.wheel_profile for c in self.controllers} - set(PROFILES))
        if unknown:
            raise ValueError(f"unknown wheel_profile {', '.join(map(repr, unknown))}: one of {', '.join(PROFILES)}")
        self.wheels = WheelProfiles([r.body for r in self.scenario.robots], period, self.scenario.substeps,
                                [c.wheel_profile == "ramp" for c in self.controllers])
        self.groups = self._groups()
        self.task = NavigationTask(self.scenario)
        self.probes: list[Probe] = self.make_probes()
        # only the probes that do something every physics step (10-50 calls a control step)
        self._physics_probes = [p for p in self.probes if _overrides(p, Probe, "physics")]
        self.arrival = Arrival()
        for probe in (*self.probes, self.arrival):
            probe.prepare(self)
        self.reached = self.task.reached(self.world.poses())
        self.arrival.update(self.world.time, self.reached)
        self._open_stream()
        self.last_state: StepState | None = None
        self._sensed: tuple[Snapshot, Sensed, Observations] | None = None  # `observe`'s, for the state now
        # wall seconds spent so far in each stage of the loop (observers excluded)
        self.stage_s: dict[str, float] = dict.fromkeys(STAGES, 0.0)
        self._started, self._closed = True, False
        for observer in self.observers:
            observer.on_reset(self)

    @property
    def time(self) -> float:
        return self.world.time if self._started else 0.0

    @property
    def end_time(self) -> float:
        """When the run ends unless every robot arrives first: the last whole control period not beyond
        `duration`."""
        period = self.scenario.control_period
        return control_periods(self.duration, period) * period

    @property
    def done(self) -> bool:
        """Every robot has arrived, or the time is up (`end_time`: no period goes beyond the duration)."""
        if not self._started:
            return False
        return bool(self.reached.all()) or self.world.time >= self.end_time - self.scenario.control_period / 2

    def observe(self) -> Observations:
        """Every robot's own observation of the state now: what its sensor reports (computed once a state:
        the next `step` decides on these)."""
        if not self._started:
            self.reset()
        if self._sensed is None or self._sensed[0].time != self.world.time:
            snap = self._snapshot()
            sensed = self.sensing.sense(self.world, snap)
            self._sensed = (snap, sensed, self.sensing.observations(self.world, snap, sensed))
        return self._sensed[2]

    def step(self, decide: Callable[[Observations], Decisions] | None = None) -> StepState:
        """One control period: sense, decide, actuate, then the physics steps of the period.

        `decide` (default: the robots' controllers, `decide`) turns every robot's observation into its
        command, e.g. a learned policy's (`mjnav.env`)."""
        if not self._started:
            self.reset()
        if self.done:
            raise RuntimeError("the simulation is done: reset() to run it again")
        if self._streamed is not None:
            raise RuntimeError(f"the recording streamed to {self.record_to} was finished by result(): reset() to run "
                               "again")
        world, stages, tick = self.world, self.stage_s, clock.perf_counter
        started = tick()
        observations = self.observe()
        assert self._sensed is not None
        snap, sensed, _ = self._sensed
        sensed_at = tick()
        if decide is None:
            decisions, decide_us = self._decide(observations)
        else:
            decisions = decide(observations)
            decide_us = np.full(self.n_robots, (tick() - sensed_at) * 1e6 / max(self.n_robots, 1))
        decided_at = tick()
        stages["sense"] += sensed_at - started
        stages["decide"] += decided_at - sensed_at
        commands = np.column_stack([decisions.v, decisions.omega])
        wheels = np.column_stack(kinematics.unicycle_to_wheels(commands[:, 0], commands[:, 1],
                                                               self._wheel_radius, self._track_width))
        applied = self.wheels.begin(wheels)
        slope = self.wheels.slope
        state = StepState(snap.time, snap.poses, snap.velocities, sensed.agents, commands, applied,
                          decisions, decide_us, self.reached)
        for probe in self.probes:
            probe.control(self, state)
        recorded_at = tick()
        stages["record"] += recorded_at - decided_at
        physics_observers = [o for o in self.observers if _overrides(o, Observer, "on_physics_step")]
        ramps = self.wheels.ramps
        if not ramps:
            world.set_wheel_speeds(self.wheels.end, slope)  # held: once for the period
        for k in range(self.scenario.substeps):
            before = tick()
            if ramps:
                world.set_wheel_speeds(self.wheels.at(k), slope)
            world.step()
            contacts = world.contacts()
            stepped = tick()
            for probe in self._physics_probes:
                probe.physics(self, contacts)
            recorded = tick()
            stages["physics"] += stepped - before
            stages["record"] += recorded - stepped
            for observer in physics_observers:
                observer.on_physics_step(self)
        poses = world.poses()
        self._check_divergence(snap.time, poses)
        self.reached = self.task.reached(poses)
        self.arrival.update(world.time, self.reached)
        if self._stream is not None:
            self._unflushed += 1
            if self._unflushed >= self.flush_steps or self._held_bytes() >= RECORDING_FLUSH_BYTES:
                before = tick()
                self._flush()
                stages["record"] += tick() - before
        state = dataclasses.replace(state, reached=self.reached)
        self.last_state = state
        for observer in self.observers:
            observer.on_step(self, state)
        return state

    def _check_divergence(self, started: float, poses: np.ndarray) -> None:
        world = self.world
        warned = sorted(DIVERGENCE_WARNINGS & set(world.warnings()))
        if warned or world.time < started or not np.isfinite(poses).all():
            what = f"MuJoCo warned {', '.join(warned)} and reset" if warned else "the state is no longer finite"
            raise Divergence(f"the simulation diverged in the control period from t = {started:.3f} s ({what}): "
                             "the scenario's physics is unstable (sizes, masses, speeds or positions)")

    def _snapshot(self) -> Snapshot:
        world = self.world
        poses, velocities = world.poses(), world.velocities()
        mover_pos, mover_vel = world.mover_states()
        unknown = np.full(len(mover_pos), np.nan)
        return Snapshot(world.time, poses, velocities, np.vstack([poses[:, :2], mover_pos]),
                        np.vstack([velocities, mover_vel]), np.concatenate([poses[:, 2], unknown]),
                        np.concatenate([world.yaw_rates(), unknown]))

    def _groups(self) -> list[tuple[np.ndarray, GroupDecider]]:
        """Robots grouped by controller type, each group decided in one call."""
        kinds: dict[type[Controller], list[int]] = {}
        for k, controller in enumerate(self.controllers):
            kinds.setdefault(type(controller), []).append(k)
        return [(np.array(rows), kind.group([self.controllers[k] for k in rows])) for kind, rows in kinds.items()]

    def decide(self, observations: Observations) -> Decisions:
        """The robots' controllers' decisions on `observations` (what `step` does by default)."""
        return self._decide(observations)[0]

    def _decide(self, observations: Observations) -> tuple[Decisions, np.ndarray]:
        decide_us = np.zeros(self.n_robots)
        parts = []
        whole = len(self.groups) == 1
        for rows, decider in self.groups:
            t0 = clock.perf_counter()
            decisions, times = decider.decide(observations if whole else observations.select(rows))
            elapsed = (clock.perf_counter() - t0) * 1e6
            decide_us[rows] = times if times is not None else elapsed / len(rows)
            parts.append((rows, decisions))
        return Decisions.concatenate(parts, self.n_robots), decide_us

    # -- results -----------------------------------------------------------------------------

    def close(self) -> None:
        """Tell the observers the run is over (idempotent)."""
        if self._started and not self._closed:
            self._closed = True
            for observer in self.observers:
                observer.on_close(self)

    def recording(self) -> Recording:
        """The recording held in memory so far (a streamed run's is its file: `result()` finishes it)."""
        if self.record_to is not None:
            raise RuntimeError(f"this run's recording is streamed to {self.record_to}: result() finishes it "
                               "(mjnav.load_recording reads it meanwhile)")
        arrays: dict[str, np.ndarray] = {}
        for probe in (*self.probes, self.arrival):
            arrays.update(probe.finalize(self))
        return dataclasses.replace(self._head(), arrays=arrays)

    def _head(self) -> Recording:
        """The recording without its arrays: what the run is, and how far it went."""
        fields = {name: info for probe in (*self.probes, self.arrival) for name, info in type(probe).FIELDS.items()}
        robots = self.scenario.robots
        timing = [o for o in self.observers if isinstance(o, Stopwatch)]
        return Recording(
            scenario=self.scenario.name,
            names=self.scenario.names,
            mover_names=tuple(m.name for m in self.scenario.movers),
            control_period=self.scenario.control_period,
            goals=np.array([r.goal.center for r in robots], dtype=float),
            safety_radius=np.array([r.controller.safety_radius for r in robots]),
            arrays={},
            sim_s=self.world.time,
            wall_s=timing[0].wall_s if timing else None,
            render_s=sum(getattr(o, "render_s", 0.0) for o in self.observers),
            warnings=self.world.warnings(),
            fields=fields,
            run=self.run_info(),
            movers=self.scenario.movers,
        )

    # -- a recording streamed to a file (`record_to`) -----------------------------------------------------------

    def _streaming(self) -> list[Probe]:
        """The probes that stream (`Probe.take`, `Probe.snapshot`); the others' arrays are written at the end."""
        return [p for p in (*self.probes, self.arrival) if _overrides(p, Probe, "take") or _overrides(p, Probe,
                                                                                                       "snapshot")]

    def _open_stream(self) -> None:
        """A fresh file for the run that starts (the previous run's, if any, is closed as it stands)."""
        if self._stream is not None:
            self._stream.close()
        self._stream, self._streamed, self._unflushed = None, None, 0
        self._holding = [p for p in self._streaming() if _overrides(p, Probe, "held_bytes")]
        if self.record_to is None:
            return
        appended: dict[str, np.ndarray] = {}
        bounded: dict[str, np.ndarray] = {}
        per_step: set[str] = set()
        for probe in self._streaming():
            taken, now = probe.take(self), probe.snapshot(self)
            missing = set(type(probe).FIELDS) - set(taken) - set(now)
            if missing:
                raise TypeError(f"{type(probe).__name__} streams, but neither take() nor snapshot() returns "
                                f"{', '.join(sorted(missing))}")
            appended.update(taken)
            bounded.update(now)
            per_step |= type(probe).STEP_ARRAYS
        head = dataclasses.replace(self._head(), sim_s=0.0, wall_s=None, render_s=0.0, warnings={}, complete=False,
                                   reason=UNFINISHED)
        self._stream = RecordingStream.create(self.record_to, head, appended, bounded, frozenset(per_step),
                                              self.flush_steps)

    def _held_bytes(self) -> int:
        """Bytes of the events the probes hold for the next flush (sensed pairs: they vary with the crowd)."""
        return sum(p.held_bytes() for p in self._holding)

    def _flush(self) -> None:
        """The rows recorded since the last flush, and the bounded arrays as they are, into the file (between two
        control periods). Signals are deferred until it is over: every probe's rows are taken and handed to the
        file, or none (a Ctrl-C halfway would lose the rows of the probes taken)."""
        assert self._stream is not None
        with deferred_signals():
            appended: dict[str, np.ndarray] = {}
            bounded: dict[str, np.ndarray] = {}
            for probe in self._streaming():
                appended.update(probe.take(self))
                bounded.update(probe.snapshot(self))
            self._unflushed = 0
            self._stream.write(appended, bounded)

    def _finish_stream(self, reason: str | None) -> Result:
        assert self._stream is not None
        stream = self._stream
        if stream.error is None and stream.open:
            with contextlib.suppress(StreamError):  # noted in `stream.error`: the file ends at its last flush
                self._flush()
        streaming = self._streaming()
        extra: dict[str, np.ndarray] = {}
        for probe in (*self.probes, self.arrival):
            if probe not in streaming:
                extra.update(probe.finalize(self))
        head = dataclasses.replace(self._head(), complete=reason is None, reason=reason or "")
        recording, values = stream.finish(head, extra, self.measure)
        return Result(values, recording)

    def run_info(self) -> RunInfo:
        """What made this run (for its recording)."""
        scn = self.scenario
        return RunInfo(scenario_xml=scn.source, scenario_path=str(scn.path.resolve()) if scn.path else None,
                       seed=self.seed, overrides=dict(scn.overrides), world=self.world_kind,
                       duration=self.duration, versions=versions(), started=self.started_at)

    def result(self, reason: str | None = None) -> Result:
        """Metrics and recording of the run so far (the run need not be done); `reason`: why it stopped early.

        A streamed run's file is finished here: its result is the same on every further call, and the run cannot
        go on (reset() starts a new one, whose file replaces this one: this result's arrays, read from the file,
        are then an error, `RecordingError`; its metrics stay). An end that cannot be written leaves the file as of
        its last flush, and the result says so (`stream_error`); StreamError only when not even that can be read."""
        self.close()
        if self._stream is not None:
            if self._streamed is None:
                self._streamed = self._finish_stream(reason)
            return self._streamed
        recording = dataclasses.replace(self.recording(), complete=reason is None, reason=reason or "")
        return Result(self.measure(recording), recording)

    @property
    def stream_error(self) -> StreamError | None:
        """The write of the streamed recording that failed, if one did (its file holds the run up to its last
        flush)."""
        return None if self._stream is None else self._stream.error

    def run(self, *, seed: int | None = None, observers: Iterable[Observer] = ()) -> Result:
        """Reset, step until done, and return the result. A stopwatch times the run."""
        added = [Stopwatch(), *observers]
        self.observers.extend(added)
        try:
            self.reset(seed)
            try:
                while not self.done:
                    self.step()
            except (Divergence, StreamError) as err:
                raise RunStopped(str(err), self.result(str(err))) from err
            except KeyboardInterrupt as err:
                signum = getattr(err, "signum", signal.SIGINT)
                reason = f"interrupted by {signal.Signals(signum).name} at t = {self.time:.3f} s"
                raise RunInterrupted(reason, self.result(reason), signum) from err
            result = self.result()
            if self.stream_error is not None:  # the end could not be written: the result says how far the file goes
                raise RunStopped(str(self.stream_error), result)
            return result
        finally:
            self.close()
            for observer in added:
                self.observers.remove(observer)


def _overrides(obj: object, base: type, method: str) -> bool:
    """Whether `obj`'s class defines `method` itself instead of `base`'s no-op."""
    return getattr(type(obj), method, None) is not getattr(base, method)


class Stopwatch(Observer):
    """Wall time of a run from reset to close."""

    def __init__(self) -> None:
        self.started = clock.perf_counter()
        self.wall_s = 0.0

    def on_reset(self, sim: Simulation) -> None:
        self.started = clock.perf_counter()

    def on_step(self, sim: Simulation, state: StepState) -> None:
        self.wall_s = clock.perf_counter() - self.started

    def on_close(self, sim: Simulation) -> None:
        self.wall_s = clock.perf_counter() - self.started
