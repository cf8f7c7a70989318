"""Peak memory of `mjnav run` against the simulated time: the recording streamed to a file (`--out`) or held in memory.

    python benchmarks/streaming_memory.py [--robots 100] [--seconds 60 600] [--world unicycle]

A procession of --robots robots (default controller and sensor, 50 Hz), 1 m apart side by side, driving to goals
1 km ahead, so nobody arrives and every run lasts its whole duration. Each run is its own `mjnav run` process;
its peak resident memory (`wait4`'s ru_maxrss) is printed with the recording's size.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def scene(robots: int) -> str:
    return (f'<scenario name="procession_{robots}" duration="60">\n'
            '  <controller rate="50"/>\n'
            f'  <robots><line count="{robots}" from="0 0" to="0 {robots - 1}" shift="1000 0"/></robots>\n'
            '</scenario>\n')


def peak(argv: list[str]) -> tuple[float, float]:
    """Peak RSS (MB) and wall time (s) of one `mjnav` process."""
    started = time.perf_counter()
    process = subprocess.Popen([sys.executable, "-m", "mjnav", *argv], stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(process.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"mjnav {' '.join(argv)} failed")
    return usage.ru_maxrss / 1024, time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=100)
    parser.add_argument("--seconds", type=float, nargs="+", default=[60.0, 600.0])
    parser.add_argument("--world", default="unicycle")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "procession.xml"
        path.write_text(scene(args.robots))
        print("| simulated | recording | peak RSS | wall | recording file |")
        print("|---|---|---|---|---|")
        for seconds in args.seconds:
            base = ["run", str(path), "--world", args.world, "--no-video", "--quiet", "--duration", f"{seconds:g}"]
            out = Path(folder) / f"out_{seconds:g}"
            for label, extra in (("streamed (--out)", ["--out", str(out)]),
                                 ("in memory (--metrics only)", ["--metrics", str(Path(folder) / "m.json")])):
                rss, wall = peak([*base, *extra])
                size = f"{(out / f'procession_{args.robots}.h5').stat().st_size / 1e6:.1f} MB" if "--out" in extra \
                    else "-"
                print(f"| {seconds:g} s | {label} | {rss:.0f} MB | {wall:.0f} s | {size} |", flush=True)


if __name__ == "__main__":
    main()
