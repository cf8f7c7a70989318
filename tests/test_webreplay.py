"""`mjnav replay --html`: the page's data, and the page itself in a real browser (Chromium, driven by Playwright)."""

import base64
import os
import shutil

import numpy as np
import pytest

import mjnav
from mjnav import webreplay
from mjnav.cli import main
from mjnav.colors import robot_colors


def _browser() -> str | None:
    return os.environ.get("MJNAV_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    directory = tmp_path_factory.mktemp("rec")
    result = mjnav.load("pillars", world="unicycle", duration=4).run()
    return result.recording, result.recording.save(directory / "pillars.h5")


def test_the_page_holds_every_recorded_step_or_a_sampled_one_within_the_budget(recording):
    rec, _ = recording
    assert np.array_equal(webreplay.frame_steps(rec), np.arange(len(rec.time)))
    steps = webreplay.frame_steps(rec, budget=30 * 40)  # 30 robots: at most about 40 frames
    assert steps[0] == 0 and steps[-1] == len(rec.time) - 1 and len(steps) <= 41
    data = webreplay.page_data(rec, budget=30 * 40)
    xy = np.frombuffer(base64.b64decode(data["xy"]), "<i2").reshape(len(steps), rec.n_robots, 2)
    positions = np.asarray(data["origin"]) + xy * data["positionStep"]
    assert data["positionStep"] < 1e-3  # a 10 m field: better than a millimetre
    assert np.allclose(positions, rec.pose[steps, :, :2], atol=data["positionStep"])
    yaw = np.frombuffer(base64.b64decode(data["yaw"]), "<i2").reshape(len(steps), rec.n_robots) * data["yawStep"]
    assert np.allclose(np.angle(np.exp(1j * (yaw - rec.pose[steps, :, 2]))), 0, atol=1e-3)
    assert data["names"] == list(rec.names) and len(data["obstacles"]) > 0


def test_replay_html_writes_one_self_contained_page(recording, tmp_path, capsys):
    _, path = recording
    page = tmp_path / "page.html"
    assert main(["replay", str(path), "--html", str(page)]) == 0
    text = page.read_text()
    assert "http://" not in text and "https://" not in text and "<script src" not in text
    assert '"name":"pillars"' in text
    assert main(["replay", str(path), "--html", str(page), "--video", str(tmp_path / "v.mp4")]) == 2
    assert "one of --html and --video" in capsys.readouterr().err


@pytest.mark.slow
def test_the_page_in_a_real_browser_draws_the_recorded_positions_and_hover_names_the_robot(recording, tmp_path):
    sync_api = pytest.importorskip("playwright.sync_api", reason="Playwright is not installed (pip install playwright)")
    browser_path = _browser()
    if browser_path is None:
        pytest.skip("no Chromium: apt-get install chromium (or set MJNAV_CHROMIUM to a Chromium binary)")
    rec, _ = recording
    page_path = webreplay.write_page(rec, tmp_path / "page.html")
    colors = robot_colors(rec.n_robots)
    with sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=browser_path, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 900, "height": 700}, device_scale_factor=1)
        errors: list[str] = []
        page.on("console", lambda message: errors.append(message.text) if message.type == "error" else None)
        page.on("pageerror", lambda error: errors.append(str(error)))
        page.goto(page_path.resolve().as_uri())
        page.wait_for_function("window.replay && window.replay.ready")
        assert errors == []
        page.uncheck("#trails")  # robots only, so their pixels are their own colour
        page.uncheck("#goals")
        frame = len(rec.time) // 2
        page.locator("#slider").fill(str(frame))
        assert page.evaluate("replay.state.frame") == frame
        for robot in (0, rec.n_robots - 1):
            x, y = rec.pose[frame, robot, :2]  # from the recording, not from the page
            px, py = page.evaluate(f"replay.toScreen({x}, {y})")
            offset = page.evaluate("[document.getElementById('view').getBoundingClientRect().left, "
                                   "document.getElementById('view').getBoundingClientRect().top]")
            # a pixel a little off the centre (the heading line runs from it), inside the body
            pixel = page.evaluate(f"""Array.from(document.getElementById('view').getContext('2d')
                .getImageData({px} - 2, {py} + 2, 1, 1).data)""")
            assert np.allclose(np.array(pixel[:3]) / 255, colors[robot], atol=0.03), (robot, pixel)
            page.mouse.move(offset[0] + px, offset[1] + py)
            tip = page.locator("#tip")
            assert tip.is_visible() and tip.inner_text().startswith(rec.names[robot])
        page.locator("#slider").fill("0")
        assert page.evaluate("replay.state.frame") == 0
        assert errors == []
        browser.close()
