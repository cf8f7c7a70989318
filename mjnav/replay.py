"""Re-render a run from its recording, without simulating: `mjnav replay RECORDING --video out.mp4`.

The scene is rebuilt from the scenario text the recording holds, and the recorded states go through
the same `render.Playback` as the live video, so the same options give the same frames.
"""

from __future__ import annotations

from collections.abc import Generator, Iterator
from contextlib import closing
from pathlib import Path

import numpy as np

from mjnav import obstacles, resources
from mjnav.compose import CompiledScene, compile_scene, compile_world
from mjnav.obstacles import Obstacles
from mjnav.recording import Recording, RecordingError
from mjnav.render import Playback, Sample, VideoOptions, video_file
from mjnav.scenario.parser import loads
from mjnav.spec import Scenario


def scene_of(recording: Recording) -> CompiledScene:
    """The compiled scene of a recorded run, from the scenario text it holds."""
    return compile_scene(scenario_of(recording))


def obstacles_of(recording: Recording) -> Obstacles:
    """The static obstacles' footprints of a recorded run (the world alone is compiled)."""
    return obstacles.of_model(compile_world(scenario_of(recording)))


def scenario_of(recording: Recording) -> Scenario:
    """The scenario of a recorded run, parsed from the text it holds."""
    run = recording.run
    if run is None:
        raise RecordingError(f"the recording of {recording.scenario!r} holds no scenario text: it cannot be replayed")
    origin = Path(run.scenario_path) if run.scenario_path else None
    # relative model paths start at the scenario's directory; a shipped scene's still work when it is gone
    base_dir = origin.parent if origin is not None and origin.parent.is_dir() else resources.scenes_dir()
    name = str(origin) if origin is not None else f"{recording.scenario}.xml"
    return loads(run.scenario_xml, base_dir=base_dir, name=name)


def samples(recording: Recording) -> Iterator[Sample]:
    """The recorded state of every control step, as the live video saw it."""
    pairs = recording.sensed_pairs
    time = recording.time
    bounds = np.searchsorted(pairs[:, 0], np.arange(len(time) + 1))
    for k in range(len(time)):
        yield Sample(float(time[k]), recording.pose[k], pairs[bounds[k]:bounds[k + 1], 1:])


def frames(recording: Recording, options: VideoOptions) -> Generator[np.ndarray, None, None]:
    """Every frame of the run's video for these options."""
    with Playback(scene_of(recording), options) as playback:
        for sample in samples(recording):
            yield from playback.add(sample)
        yield from playback.finish()


def replay(recording: Recording, path: str | Path, options: VideoOptions | None = None) -> int:
    """Write the run's video to `path`; returns the number of frames."""
    options = options or VideoOptions()
    count = 0
    # closing the frames too: a failed write closes the renderer now, not when collected
    # a failed replay leaves an existing video at `path` as it was (`render.video_file`)
    with video_file(Path(path), options) as writer, closing(frames(recording, options)) as stream:
        for frame in stream:
            writer.add_image(frame)
            count += 1
    return count
