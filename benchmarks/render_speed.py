"""Benchmark: video frames rendered per wall second (640x480, EGL). Prints figures; asserts nothing.

    python benchmarks/render_speed.py [N ...]      (default 15 and 100 robots, 10 simulated seconds each)

10 s, so the trails (6 s long) are full for most of the run: their segments are most of the cost.
"""

from __future__ import annotations

import math
import sys
import tempfile
from pathlib import Path

from mjnav.render import VideoOptions, VideoRecorder
from mjnav.scenario.parser import loads
from mjnav.simulation import Simulation


def frames_per_second(n: int, duration: float = 10.0) -> float:
    radius = max(3.0, n * 0.65 / (2 * math.pi))
    sim = Simulation(loads(f'<scenario name="render_{n}" duration="{duration:g}"><controller rate="20"/>'
                           f'<robots><circle count="{n}" radius="{radius:.2f}"/></robots></scenario>'))
    with tempfile.TemporaryDirectory() as tmp, VideoRecorder(sim.scene, Path(tmp) / "v.mp4", VideoOptions()) as video:
        sim.run(observers=[video])
    return video.frames / video.render_s


def main() -> None:
    for n in [int(a) for a in sys.argv[1:]] or [15, 100]:
        print(f"N={n}: {frames_per_second(n):.1f} frames per wall second (640x480, trails on)", flush=True)


if __name__ == "__main__":
    main()
