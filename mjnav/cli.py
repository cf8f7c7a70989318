"""Command line: `mjnav run | replay | plot | sweep | validate | export | schema | fidelity | list | scenes |
stress | doctor`."""

from __future__ import annotations

import argparse
import functools
import signal
import sys
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

import mjnav
from mjnav import compose, config, constants, metrics, outputs, parallel, resources, stops
from mjnav.compare import COMPARED
from mjnav.recording import SUFFIX as RECORDING_SUFFIX
from mjnav.registry import load_plugin
from mjnav.spec import ScenarioError
from mjnav.worlds.mujoco import warnings_to_stderr

if TYPE_CHECKING:
    from mjnav.render import VideoOptions, VideoRecorder
    from mjnav.simulation import Result, Simulation

EXIT_BAD_INPUT = 2
EXIT_SIGNAL = 128  # + the signal's number, as a shell reports a process a signal ended


def entry() -> NoReturn:
    """The `mjnav` command as a process: `main`'s status is the process's, whatever comes after it."""
    status = main()
    stops.ignored()
    raise SystemExit(status)


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    args.plugin = [*args.plugin, *args.plugin_after]
    with warnings.catch_warnings(), warnings_to_stderr():  # no MUJOCO_LOG.TXT in the working directory
        warnings.showwarning = _show_warning
        try:
            for module in args.plugin:
                load_plugin(module)
            return int(args.handler(args))
        except (ScenarioError, ValueError) as err:  # ValueError: bad option values found after parsing
            _error(err)
            return EXIT_BAD_INPUT
        except KeyboardInterrupt as err:  # outside a run's loop: nothing to keep
            print("mjnav: interrupted", file=sys.stderr)
            return EXIT_SIGNAL + getattr(err, "signum", signal.SIGINT)


def _error(err: Exception | str) -> None:
    """One `mjnav: error:` line per problem (a scenario's errors come together)."""
    for line in str(err).splitlines() or [""]:
        print(f"mjnav: error: {line}", file=sys.stderr)


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                  file: Any = None, line: str | None = None) -> None:
    print(f"mjnav: warning: {message}", file=sys.stderr)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mjnav", description="Decentralized safe navigation of differential-drive robots in MuJoCo."
    )
    parser.add_argument("--version", action="version", version=f"mjnav {mjnav.__version__}")
    parser.add_argument("--plugin", metavar="MODULE", action="append", default=[],
                        help="import MODULE first, so the controllers and sensors it registers can be used "
                             "(repeatable; installed packages can use the mjnav.controllers / mjnav.sensors "
                             "entry points instead)")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="simulate a scenario; write video, recording and metrics")
    run.add_argument("scene", help="scenario XML file, or the name of a shipped scene (mjnav scenes)")
    out = run.add_mutually_exclusive_group()
    out.add_argument("--video", type=Path, help="video path (default videos/<scenario>.mp4)")
    out.add_argument("--no-video", action="store_true", help="do not render a video")
    run.add_argument("--out", type=Path, help="directory for the recording (<scenario>.h5, with the metrics), "
                                              "streamed to it as the run goes: readable even if the run is killed")
    run.add_argument("--metrics", type=Path, help="write the metrics as JSON to this file")
    run.add_argument("--duration", type=_as_scenario("duration"),
                     help="simulated seconds (overrides the scenario); the run stops at the last whole control "
                          "period not beyond it")
    run.add_argument("--world", choices=("mujoco", "unicycle"), default="mujoco",
                     help="MuJoCo physics (default) or ideal unicycles (no video)")
    run.add_argument("--seed", type=_as_scenario("seed"), help="seed of the run's randomness (default: the scenario's)")
    _video_arguments(run)
    run.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], type=_setting,
                     help="override a scenario-wide setting, e.g. --set alpha=2 or --set sensor.radius=2 "
                          "(repeatable)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(handler=_run)

    rep = sub.add_parser("replay", help="render a recorded run again, without simulating")
    rep.add_argument("recording", type=Path, help="a recording (.h5) written by run --out or sweep")
    rep.add_argument("--video", type=Path, help="video path (default videos/<scenario>.mp4)")
    rep.add_argument("--html", type=Path, metavar="PAGE",
                     help="write an interactive page instead of a video: one self-contained HTML file that plays "
                          "the run (slider, zoom, hover a robot for its state)")
    _video_arguments(rep)
    rep.set_defaults(handler=_replay)

    plot = sub.add_parser("plot", help="figures of a recorded run: paths, separation, speeds, solve times")
    plot.add_argument("recording", type=Path, help="a recording (.h5) written by run --out or sweep")
    plot.add_argument("-o", "--output", type=Path, help="directory for the PNGs (default: the recording's)")
    plot.set_defaults(handler=_plot)

    validate = sub.add_parser("validate", help="parse and compile scenarios, report problems")
    validate.add_argument("scenes", nargs="+", help="scenario XML files or shipped scene names")
    validate.set_defaults(handler=_validate)

    fid = sub.add_parser("fidelity", help="how closely the MuJoCo robot follows the ideal unicycle")
    mode = fid.add_mutually_exclusive_group()
    mode.add_argument("--sweep", action="store_true", help="sweep timestep, integrator and robot size")
    mode.add_argument("--closed-loop", metavar="SCENE",
                      help="run SCENE on MuJoCo and on ideal unicycles, compare")
    from mjnav import fidelity

    base = fidelity.Setup()
    fid.add_argument("--wheel-radius", type=_positive_float, default=base.wheel_radius, help="R (m)")
    fid.add_argument("--track-width", type=_positive_float, default=base.track_width, help="L (m)")
    fid.add_argument("--body-radius", type=_positive_float, default=base.body_radius, help="chassis radius (m)")
    fid.add_argument("--mass", type=_positive_float, default=base.mass, help="robot mass (kg)")
    fid.add_argument("--timestep", type=_positive_float, default=base.timestep, help="physics step (s)")
    fid.add_argument("--integrator", default=base.integrator, choices=fidelity.INTEGRATORS)
    fid.add_argument("--duration", type=_positive_float, help="closed loop: simulated seconds")
    fid.add_argument("--json", type=Path, help="write the figures as JSON")
    fid.add_argument("--plot", type=Path, help="write a PNG plot")
    fid.set_defaults(handler=_fidelity)

    export = sub.add_parser("export", help="write the composed MJCF (loads in plain MuJoCo)")
    export.add_argument("scene", help="scenario XML file or shipped scene name")
    export.add_argument("-o", "--output", type=Path, required=True, help="MJCF file to write")
    export.set_defaults(handler=_export)

    listing = sub.add_parser("list", help="every controller, sensor and generator with its parameters")
    listing.set_defaults(handler=_list)

    schema = sub.add_parser("schema", help="print the XML Schema of scenario files (for editors)")
    schema.set_defaults(handler=_schema)

    scenes = sub.add_parser("scenes", help="the shipped scenes (usable by name)")
    scenes.set_defaults(handler=_scenes)

    from mjnav import stress

    st = sub.add_parser("stress", help="the stress suite: scenario families on default settings, over seeds")
    st.add_argument("--families", nargs="+", choices=sorted(stress.FAMILIES), metavar="FAMILY",
                    help=f"families to run (default all: {', '.join(stress.FAMILIES)})")
    st.add_argument("--seeds", default="0-4", type=_seeds, help="seeds, e.g. 0-4 or 0,3,7 (default 0-4)")
    st.add_argument("--noise", choices=("off", "on", "both"), default="both",
                    help="declared sensor noise (position, velocity, latency, dropout): off, on or both")
    st.add_argument("--world", choices=("mujoco", "unicycle"), default="mujoco")
    st.add_argument("--controllers", "--controller", type=_controller_list, default=[None], metavar="TYPE[,TYPE...]",
                    help="run every family with each of these controller types, side by side (default: each "
                         "family's own, the default controller)")
    st.add_argument("--workers", type=_positive_int, default=parallel.default_workers(), help="parallel processes")
    st.add_argument("--quick", action="store_true",
                    help="the short suite of `make test`: the quick families, one seed, noise off and on")
    st.add_argument("--json", type=Path, help="write every run and the summary as JSON")
    st.add_argument("--markdown", action="store_true", help="print the summary as a Markdown table")
    st.set_defaults(handler=_stress)

    sw = sub.add_parser("sweep", help="a scene over a grid of settings times seeds, in parallel; a result table")
    sw.add_argument("scene", help="scenario XML file or shipped scene name")
    sw.add_argument("--set", metavar="KEY=V1,V2,...", action="append", default=[], type=_setting,
                    help="a setting and its values, comma-separated (numbers of a vector value separated by "
                         "spaces); several --set make a grid of every combination")
    sw.add_argument("--seeds", default="0", type=_seeds, help="seeds per grid point, e.g. 0-9 or 0,3,7")
    sw.add_argument("--workers", type=_positive_int, default=parallel.default_workers(),
                    help="parallel processes (with --backend ray: the CPUs of the local Ray)")
    sw.add_argument("--backend", choices=parallel.BACKENDS, default="process",
                    help="local worker processes, or Ray (pip install 'mjnav[ray]')")
    sw.add_argument("--ray-address", metavar="ADDRESS",
                    help="a running Ray cluster (e.g. ray://host:10001); default: start a local one")
    sw.add_argument("--out", type=Path, help="directory for recordings and tables (default sweeps/<scenario>)")
    sw.add_argument("--world", choices=("mujoco", "unicycle"), default="mujoco")
    sw.add_argument("--duration", type=_positive_float, help="simulated seconds (overrides the scenario)")
    sw.set_defaults(handler=_sweep)

    cmp = sub.add_parser("compare", help="controllers side by side on the same scenes and seeds: one table, "
                                         "CSV, Markdown and plots")
    cmp.add_argument("scenes", nargs="+", help="scenario XML files or shipped scene names")
    cmp.add_argument("--controllers", metavar="TYPE[,TYPE...]",
                     help="registered controllers (mjnav list), comma-separated (default: "
                          f"{','.join(COMPARED)}; navground's need pip install 'mjnav[baselines]')")
    cmp.add_argument("--seeds", default="0-4", type=_seeds, help="seeds of every pair, e.g. 0-4 or 0,3,7 "
                                                                  "(default 0-4)")
    cmp.add_argument("--world", choices=("mujoco", "unicycle"), default="mujoco")
    cmp.add_argument("--duration", type=_positive_float, help="simulated seconds (overrides every scene's)")
    cmp.add_argument("--workers", type=_positive_int, default=parallel.default_workers(),
                     help="parallel processes (with --backend ray: the CPUs of the local Ray)")
    cmp.add_argument("--backend", choices=parallel.BACKENDS, default="process",
                     help="local worker processes, or Ray (pip install 'mjnav[ray]')")
    cmp.add_argument("--ray-address", metavar="ADDRESS", help="a running Ray cluster; default: start a local one")
    cmp.add_argument("--out", type=Path, default=Path("comparisons"),
                     help="directory for recordings, tables and plots (default comparisons/)")
    cmp.add_argument("--video", action="store_true",
                     help="a video per scene and controller: its first failed run, else its first run")
    cmp.set_defaults(handler=_compare)

    doctor = sub.add_parser("doctor", help="versions, platform and GL renderer; render a test frame "
                                           "(exit status 1 if that fails)")
    doctor.set_defaults(handler=_doctor)
    for command in sub.choices.values():  # --plugin before or after the command, the same
        command.add_argument("--plugin", metavar="MODULE", action="append", default=[], dest="plugin_after",
                             help="import MODULE first (as mjnav --plugin MODULE; repeatable)")
    return parser


def _video_arguments(parser: argparse.ArgumentParser) -> None:
    """The camera and overlay options, the same for a live video and a replay."""
    from mjnav.render import VideoOptions

    parser.add_argument("--width", type=_positive_int, default=VideoOptions.width, help="video width (px)")
    parser.add_argument("--height", type=_positive_int, default=VideoOptions.height, help="video height (px)")
    parser.add_argument("--fps", type=_positive_int, default=VideoOptions.fps, help="video frame rate")
    parser.add_argument("--follow", metavar="ROBOT", help="camera follows this robot")
    parser.add_argument("--sensing-circles", action="store_true", help="draw each robot's sensing range")
    parser.add_argument("--no-trails", action="store_true", help="do not draw trails")
    parser.add_argument("--sensed-links", action="store_true",
                        help="draw a line from each robot to every agent it senses")
    parser.add_argument("--labels", action="store_true", help="write each robot's name next to it")


def _video_options(args: argparse.Namespace) -> VideoOptions:
    from mjnav.render import VideoOptions

    return VideoOptions(args.width, args.height, args.fps, not args.no_trails, args.sensing_circles, args.follow,
                        args.sensed_links, args.labels)


def _positive_float(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def _as_scenario(name: str) -> Callable[[str], Any]:
    """An option's type that judges it as the scenario's own attribute `name` is (--duration, --seed)."""
    def parse(text: str) -> Any:
        try:
            return config.SCENARIO_PARAMS[name].parse(text)
        except ValueError as err:
            raise argparse.ArgumentTypeError(str(err)) from None

    return parse


def _seeds(text: str) -> list[int]:
    from mjnav import stress

    try:
        return stress.parse_seeds(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _positive_int(text: str) -> int:
    value = int(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def _controller_list(text: str) -> list[str | None]:
    from mjnav.controllers import CONTROLLERS

    names = list(dict.fromkeys(name.strip() for name in text.split(",") if name.strip()))
    unknown = [name for name in names if name not in CONTROLLERS.names()]
    if not names or unknown:
        raise argparse.ArgumentTypeError(f"unknown controller type(s) {', '.join(unknown) or repr(text)}; "
                                         f"registered: {', '.join(CONTROLLERS.names())}")
    return list(names)


def _setting(text: str) -> tuple[str, str]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    return key.strip(), value.strip()


@dataclass(frozen=True)
class _Outputs:
    """Where a run writes, each path checked before the run; `replaces`: those that exist already."""

    video: Path | None
    recording: Path | None
    metrics: Path | None
    replaces: frozenset[Path]


def _run(args: argparse.Namespace) -> int:
    from mjnav.recording import StreamError
    from mjnav.simulation import RunInterrupted, RunStopped

    scn = mjnav.load_scenario(args.scene, overrides=dict(args.set))
    options = _video_options(args)
    options.check_follow(scn.names)
    recording = args.out / f"{scn.name}{RECORDING_SUFFIX}" if args.out is not None else None
    # the recording is streamed to its file as the run goes (memory flat in the run's length, kept if killed)
    sim = mjnav.Simulation(scn, world=args.world, duration=args.duration, record_to=recording)
    sim.measure = _report  # the metrics with sensed_fraction: stored once, at the end of the streamed file
    plan = _plan_outputs(args, sim)
    status, stopped = 0, None
    video = _video_recorder(sim, plan, options)
    with stops.handled() as signals, warnings_to_stderr():
        try:
            result = _simulate(sim, args, video, signals)
        except StreamError as err:  # the file could not be created (nothing was simulated), or not even read
            _error(err)
            return EXIT_BAD_INPUT
        except RunStopped as stop:
            result, status, stopped = stop.result, EXIT_BAD_INPUT, stop.reason
        except RunInterrupted as stop:
            result, status, stopped = stop.result, EXIT_SIGNAL + stop.signum, stop.reason
        signals.disarm()  # a signal from here on waits for the outputs
        written, lines = _write_outputs(result, plan)
    print(metrics.table({k: v for k, v in result.metrics.items() if k != "sensed_fraction"}))
    print("\n".join(lines))
    if video is not None:
        written = _report_video(video, plan) and written
    if stopped is not None:
        _error(f"{stopped}; what was recorded until then is kept, marked incomplete")
    return status or _late_signal(signals) or (0 if written else EXIT_BAD_INPUT)


def _report(recording: Any) -> dict[str, Any]:
    """A run's metrics as `run` writes them: with the fraction of steps each robot sensed each agent."""
    return dict(metrics.compute(recording), sensed_fraction=metrics.sensed_fraction(recording))


def _late_signal(signals: stops.Stops) -> int:
    """128 + a signal that came once the run was over (it waited for the outputs), else 0."""
    if signals.received is None:
        return 0
    print(f"mjnav: {signal.Signals(signals.received).name} came while the outputs were written; they are whole",
          file=sys.stderr)
    return EXIT_SIGNAL + signals.received


def _plan_outputs(args: argparse.Namespace, sim: Simulation) -> _Outputs:
    """Every output path of `run`, checked now: a bad one would otherwise fail after the simulation."""
    name = sim.scenario.name
    video = None
    if not args.no_video and args.world == "mujoco":
        video = args.video or Path("videos") / f"{name}.mp4"
        outputs.check_video(video)
    recording = args.out / f"{name}{RECORDING_SUFFIX}" if args.out is not None else None
    protected = outputs.inputs(sim.scenario)
    paths = {"--video": video, "--out": recording, "--metrics": args.metrics}
    replaces = frozenset(p for option, p in paths.items()
                         if p is not None and outputs.check(p, option, protected))
    chosen = [p.resolve() for p in paths.values() if p is not None]
    if len(set(chosen)) < len(chosen):
        raise outputs.OutputError("--video, --out and --metrics must name different files")
    return _Outputs(video, recording, args.metrics, replaces)


def _video_recorder(sim: Simulation, plan: _Outputs, options: VideoOptions) -> VideoRecorder | None:
    from mjnav.render import VideoRecorder

    return None if plan.video is None else VideoRecorder(sim.scene, plan.video, options)


def _simulate(sim: Simulation, args: argparse.Namespace, video: VideoRecorder | None,
              signals: stops.Stops) -> Result:
    from mjnav.observers import ProgressBar
    from mjnav.simulation import Observer

    observers: list[Observer] = [signals] if args.quiet else [signals, ProgressBar()]  # signals: closed first
    if video is None:
        return sim.run(seed=args.seed, observers=observers)
    with video:  # closed cleanly however the run ends; a video that cannot be written stops nothing else
        return sim.run(seed=args.seed, observers=[*observers, video])


def _report_video(video: VideoRecorder, plan: _Outputs) -> bool:
    if video.error is None:
        print(f"video: {_replaced(video.path, plan)}")
        return True
    _error(f"cannot write the video to {video.path}: {video.error}; the file is left as it was")
    return False


def _write_outputs(result: Result, plan: _Outputs) -> tuple[bool, list[str]]:
    """Write the recording, then the metrics, each on its own (one failing keeps the other); True if all went,
    and the lines that say where they went (printed once they have).

    The recording comes first: it holds the metrics too, so a kill between the two leaves a whole recording
    and no metrics file, never a metrics file that says `complete` beside no recording."""
    report = (result.metrics if "sensed_fraction" in result.metrics else
              dict(result.metrics, sensed_fraction=metrics.sensed_fraction(result.recording)))
    writers: list[tuple[str, Path | None, Callable[[Path], Path]]] = [
        ("recording", plan.recording, functools.partial(result.recording.save, metrics=report)),
        ("metrics", plan.metrics, functools.partial(metrics.write_json, report)),
    ]
    ok, lines = True, []
    for label, path, write in writers:
        if path is None:
            continue
        try:
            lines.append(f"{label}: {_replaced(write(path), plan)}")
        except OSError as err:
            _error(f"cannot write the {label} to {path}: {err.strerror or err}")
            ok = False
    return ok, lines


def _replaced(path: Path, plan: _Outputs) -> str:
    return f"{path} (replaced the existing file)" if path in plan.replaces else str(path)


def _incomplete(recording: Any, path: Path) -> None:
    """A note that a recording is not of a whole run (a killed run's streamed file reads up to its last flush)."""
    if not recording.complete:
        print(f"mjnav: note: {path} is incomplete: {recording.reason}", file=sys.stderr)


def _replay(args: argparse.Namespace) -> int:
    from mjnav import replay
    recording = mjnav.load_recording(args.recording)
    _incomplete(recording, args.recording)
    if args.html is not None:
        from mjnav import webreplay

        if args.video is not None:
            raise ValueError("--html writes a page instead of a video: give one of --html and --video")
        outputs.check(args.html, "--html", {Path(args.recording).resolve()})
        print(f"page: {webreplay.write_page(recording, args.html)}")
        return 0
    path = args.video or Path("videos") / f"{recording.scenario}.mp4"
    options = _video_options(args)
    options.check_follow(recording.names)
    outputs.check_video(path)
    outputs.check(path, "--video", {Path(args.recording).resolve()})
    frames = replay.replay(recording, path, options)
    print(f"video: {path} ({frames} frames)")
    return 0


def _plot(args: argparse.Namespace) -> int:
    from mjnav import plots, replay

    recording = mjnav.load_recording(args.recording)
    _incomplete(recording, args.recording)
    obstacles = replay.obstacles_of(recording) if recording.run is not None else None
    folder = args.output or args.recording.parent
    try:
        paths = plots.recording_plots(recording, folder, obstacles)
    except OSError as err:
        raise outputs.OutputError(f"-o {folder}: cannot write the plots: {err.strerror or err}") from None
    for path in paths:
        print(f"plot: {path}")
    return 0


def _validate(args: argparse.Namespace) -> int:
    """Every file is checked, whatever the ones before it gave."""
    failed = 0
    for path in args.scenes:
        try:
            scn = mjnav.load_scenario(path)
            size = compose.check_scene(scn)
            mjnav.Simulation(scn)  # checks what the run would allocate
        except (ScenarioError, ValueError) as err:
            _error(err)
            failed += 1
            continue
        built = "" if size.build_s is None else f"; building it takes about {size.build_s:.0f} s (one robot of " \
            "each kind built)"
        print(f"{path}: ok: {len(scn.robots)} robots, {size.bodies} bodies, {size.geoms} geoms, "
              f"{size.actuators} actuators, control {scn.control_rate:g} Hz / physics {1 / scn.timestep:g} Hz{built}")
    return EXIT_BAD_INPUT if failed else 0


def _fidelity(args: argparse.Namespace) -> int:
    import json

    from tqdm import tqdm

    from mjnav import fidelity, plots

    payload: dict[str, Any] | list[dict[str, Any]]
    plot: Callable[[str | Path], Path]  # writes the figure of what was computed to a path
    if args.closed_loop is not None:
        result = fidelity.closed_loop(mjnav.load_scenario(args.closed_loop), duration=args.duration)
        print(fidelity.table(result["robots"], fidelity.CLOSED_LOOP_COLUMNS))
        summary = {k: v for k, v in result.items() if k not in ("robots", "_paths")}
        print(metrics.table(summary))
        payload, plot = {k: v for k, v in result.items() if k != "_paths"}, functools.partial(plots.closed_loop, result)
    else:
        setup = fidelity.Setup(args.wheel_radius, args.track_width, args.body_radius, args.mass,
                               timestep=args.timestep, integrator=args.integrator)
        if setup.track_width / 2 + constants.WHEEL_HALF_WIDTH > setup.body_radius:
            raise ValueError("the wheels (track width) must fit inside the body radius")
        if args.sweep:
            bar = tqdm(total=28, unit="config", leave=False)

            def progress(label: str) -> None:
                bar.set_description(label)
                bar.update()

            rows = fidelity.sweep(base=setup, progress=progress)
            bar.close()
            print(fidelity.table(rows, fidelity.SWEEP_COLUMNS))
            payload, plot = rows, functools.partial(plots.fidelity_sweep, rows)
        else:
            rows = fidelity.report(setup)
            print(fidelity.table(rows))
            payload, plot = fidelity.without_traces(rows), functools.partial(plots.fidelity_report, rows)
    if args.json is not None:
        outputs.write_text(args.json, json.dumps(payload, indent=2) + "\n")
        print(f"json: {args.json}")
    if args.plot is not None:
        print(f"plot: {plot(args.plot)}")
    return 0


def _export(args: argparse.Namespace) -> int:
    scn = mjnav.load_scenario(args.scene)
    replaces = outputs.check(args.output, "-o", outputs.inputs(scn))
    scene = compose.compile_scene(scn)
    try:
        outputs.write_text(args.output, scene.to_xml())
    except OSError as err:
        raise outputs.OutputError(f"-o {args.output}: cannot write: {err.strerror or err}") from None
    print(f"wrote {args.output}" + (" (replaced the existing file)" if replaces else ""))
    return 0


def _list(args: argparse.Namespace) -> int:
    from mjnav import catalog

    print(catalog.table(), end="")
    return 0


def _stress(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from mjnav import stress

    families = args.families or [f.name for f in stress.FAMILIES.values() if f.quick or not args.quick]
    seeds = [0] if args.quick else args.seeds
    noise = {"off": [False], "on": [True], "both": [False, True]}[args.noise]
    total = len(families) * len(seeds) * len(noise) * len(args.controllers)
    # a signal stops every run and its workers at once (nothing is written: exit 128 + its number)
    with stops.handled(), tqdm(total=total, unit="run", leave=False) as bar:
        def advance(row: dict[str, Any]) -> None:
            bar.set_description(f"{row['family']} seed {row['seed']}")
            bar.update()

        rows = stress.run_suite(families, seeds, noise, world=args.world, workers=args.workers, progress=advance,
                                controllers=args.controllers)
    summary = stress.summarise(rows)
    print(stress.table(summary, "github" if args.markdown else "simple"))
    if args.json is not None:
        print(f"json: {stress.write_json(rows, summary, args.json)}")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from mjnav import sweep

    scn = mjnav.load_scenario(args.scene)  # fails early on a bad file (a bad grid value fails its runs only)
    out = args.out or Path("sweeps") / scn.name
    for table_file in sweep.TABLE_FILES.values():
        outputs.check(out / table_file, "--out", outputs.inputs(scn))
    items = sweep.runs(args.scene, args.set, args.seeds, world=args.world, duration=args.duration, out=out,
                       plugins=args.plugin)
    keys = [key for key, _ in args.set]
    interrupted: sweep.Interrupted | None = None
    with stops.handled() as signals:
        with tqdm(total=len(items), unit="run", leave=False) as bar:
            def advance(row: dict[str, Any]) -> None:
                bar.set_description(" ".join(f"{k}={row[k]}" for k in (*keys, "seed")))
                bar.update()

            try:
                table = sweep.run_sweep(items, workers=args.workers, backend=args.backend, progress=advance,
                                        ray_address=args.ray_address)
            except sweep.Interrupted as stop:  # the workers are stopped: the tables hold the finished runs
                table, interrupted = stop.table, stop
        signals.disarm()  # a signal from here on waits for the tables
        summary = sweep.summarise(table, keys)
        written = sweep.write(table, summary, out)
    print(sweep.text_table(summary, keys))
    for _, row in table[table["error"] != ""].iterrows():
        print(f"mjnav: failed run ({', '.join(f'{k}={row[k]}' for k in (*keys, 'seed'))}): {row['error']}",
              file=sys.stderr)
    return _tables_written(written, interrupted, signals, bool((table["error"] != "").any()))


def _tables_written(written: dict[str, Path], interrupted: BaseException | None, signals: stops.Stops,
                    failed: bool) -> int:
    """The end of a sweep or a comparison: where its tables went, and its exit status (a signal's, 1 if a run
    failed, else 0)."""
    for kind, path in written.items():
        print(f"{kind}: {path}")
    if interrupted is not None:
        signum = getattr(interrupted, "signum", signal.SIGINT)
        _error(f"interrupted by {signal.Signals(signum).name}: {interrupted}; the tables hold those")
        return EXIT_SIGNAL + signum
    return _late_signal(signals) or (1 if failed else 0)


def _compare(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from mjnav import compare

    # parsed here, not by argparse: a --plugin's controllers are registered by now
    controllers = compare.parse_controllers(args.controllers) if args.controllers else list(COMPARED)
    stems = [Path(scene).stem for scene in args.scenes]
    if len(set(stems)) < len(stems):  # rows and recordings are named after the scene
        raise ValueError(f"compare: two scenes of one name in {' '.join(args.scenes)}; give each once, named apart")
    radii, protected = set(), set()
    for scene in args.scenes:  # every pair fails early on a bad file or a missing extra
        for controller in controllers:
            scn = mjnav.load_scenario(scene, {compare.KEY: controller})
            radii |= {robot.controller.safety_radius for robot in scn.robots}
            protected |= outputs.inputs(scn)
    for name in (*compare.FILES.values(), *compare.PLOTS.values()):
        outputs.check(args.out / name, "--out", protected)
    items = compare.plan(args.scenes, controllers, args.seeds, world=args.world, duration=args.duration,
                         out=args.out, plugins=args.plugin)
    interrupted = None
    with stops.handled() as signals:
        with tqdm(total=len(items), unit="run", leave=False) as bar:
            def advance(row: dict[str, Any]) -> None:
                bar.set_description(f"{row['scene']} {row[compare.KEY]} seed {row['seed']}")
                bar.update()

            try:
                table = compare.run(items, workers=args.workers, backend=args.backend, progress=advance,
                                    ray_address=args.ray_address)
            except compare.Interrupted as stop:
                table, interrupted = stop.table, stop
        signals.disarm()
        summary = compare.summarise(table)
        written = compare.write(table, summary, args.out, radii.pop() if len(radii) == 1 else None)
    print(compare.text_table(summary))
    for _, row in table[table["error"] != ""].iterrows():
        print(f"mjnav: failed run ({row['scene']} {row[compare.KEY]} seed {row['seed']}): {row['error']}",
              file=sys.stderr)
    if args.video and interrupted is None:
        written.update({f"video {k}": path for k, path in enumerate(compare.videos(table, args.out))})
    return _tables_written(written, interrupted, signals, bool((table["error"] != "").any()))


def _schema(args: argparse.Namespace) -> int:
    from mjnav import xsd

    print(xsd.generate(), end="")
    return 0


def _doctor(args: argparse.Namespace) -> int:
    from mjnav import doctor

    lines, ok = doctor.report()
    width = max(len(label) for label, _ in lines)
    for label, value in lines:
        print(f"{label:<{width}}  {value}")
    return 0 if ok else 1


def _scenes(args: argparse.Namespace) -> int:
    for name in resources.scene_names():
        print(name)
    print(f"({resources.scenes_dir()})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
