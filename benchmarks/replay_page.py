"""How smoothly `mjnav replay --html` plays a large run: page size, load time, ms per drawn frame, playing fps.

    python benchmarks/replay_page.py [--robots 1000] [--seconds 60] [--recording REC.h5]

Runs an antipodal circle of --robots ideal unicycles at 20 Hz for --seconds (the scaling benchmark's layout;
or takes --recording), writes its page and drives it in the system's Chromium (Playwright): the page's own
draw time per frame for the default view and with trails and sensing ranges on, and frames per second while
playing.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from scaling import scene  # benchmarks/scaling.py

import mjnav
from mjnav import webreplay
from mjnav.scenario.parser import loads

VIEWS = {"default": {}, "trails": {"trails": True}, "sensing ranges": {"ranges": True}}


def measure(page_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    browser_path = shutil.which("chromium") or shutil.which("chromium-browser")
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=browser_path, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        started = time.perf_counter()
        page.goto(page_path.resolve().as_uri())
        page.wait_for_function("window.replay && window.replay.ready", timeout=300_000)
        print(f"page {page_path.stat().st_size / 1e6:.1f} MB, loaded in {time.perf_counter() - started:.1f} s")
        for label, toggles in VIEWS.items():
            ms = page.evaluate("""toggles => { for (const [id, on] of Object.entries(toggles))
                    document.getElementById(id).checked = on;
                const F = replay.frames, t0 = performance.now(); let n = 0;
                for (let k = 0; k < F; k += Math.max(1, Math.floor(F / 60))) { replay.setFrame(k); n++; }
                for (const id of Object.keys(toggles)) document.getElementById(id).click();
                return (performance.now() - t0) / n; }""", toggles)
            print(f"{label}: {ms:.1f} ms a frame")
        fps = page.evaluate("""new Promise(done => { document.getElementById('play').click(); let n = 0;
            const t0 = performance.now();
            (function f() { n++; if (performance.now() - t0 < 3000) requestAnimationFrame(f); else done(n / 3); })();
            })""")
        print(f"playing (default view): {fps:.0f} frames a second")
        browser.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=1000)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--recording", type=Path)
    args = parser.parse_args()
    if args.recording:
        rec = mjnav.load_recording(args.recording)
    else:
        started = time.perf_counter()
        spec = loads(scene(args.robots, 20.0, args.seconds), base_dir=".", name=f"circle_{args.robots}")
        rec = mjnav.load(spec, world="unicycle").run().recording
        print(f"{args.robots} robots, {args.seconds:g} s simulated in {time.perf_counter() - started:.0f} s")
    with tempfile.TemporaryDirectory() as directory:
        measure(webreplay.write_page(rec, Path(directory) / "page.html"))


if __name__ == "__main__":
    main()
