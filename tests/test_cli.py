"""The command line end to end on a short run."""

import hashlib
import json
import platform
from datetime import UTC, datetime, timedelta
from importlib.metadata import version
from pathlib import Path

import h5py
import mujoco
import numpy as np
import pytest

import mjnav
from mjnav import constants
from mjnav.cli import main
from mjnav.recording import load_metrics

SWAP = str(constants.SCENES_DIR / "swap_2.xml")
REQUIRED_KEYS = {
    "n_robots", "n_reached", "success_rate", "collisions", "safety_violations", "min_separation",
    "mean_time_to_goal", "makespan", "qp_solve_us_median", "qp_solve_us_p99", "infeasible_steps",
    "wall_s", "sim_s", "realtime_factor",
}


def test_run_writes_metrics_and_recording(tmp_path, capsys):
    metrics_path = tmp_path / "m.json"
    code = main(["run", SWAP, "--no-video", "--quiet", "--duration", "2", "--out", str(tmp_path),
                 "--metrics", str(metrics_path)])
    assert code == 0
    result = json.loads(metrics_path.read_text())
    assert set(result) >= REQUIRED_KEYS
    assert result["n_robots"] == 2 and result["sim_s"] == 2.0
    assert "min_separation" in capsys.readouterr().out
    rec = mjnav.load_recording(tmp_path / "swap_2.h5")
    steps = 2.0 / 0.02
    assert rec.pose.shape == (steps, 2, 3) and rec.command.shape == (steps, 2, 2)
    assert np.all(np.diff(rec.pose[:, 0, 0]) >= -1e-6)  # robot a drives towards +x
    assert load_metrics(tmp_path / "swap_2.h5")["sensed_fraction"] == result["sensed_fraction"]


def test_validate_and_export(tmp_path, capsys):
    assert main(["validate", SWAP]) == 0
    assert "ok: 2 robots" in capsys.readouterr().out
    out = tmp_path / "swap.xml"
    assert main(["export", SWAP, "-o", str(out)]) == 0
    model = mujoco.MjModel.from_xml_path(str(out))
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "a/base") >= 0


def test_fidelity_writes_table_json_and_plot(tmp_path, capsys):
    out_json, out_png = tmp_path / "f.json", tmp_path / "f.png"
    assert main(["fidelity", "--json", str(out_json), "--plot", str(out_png)]) == 0
    rows = json.loads(out_json.read_text())
    assert {r["manoeuvre"] for r in rows} >= {"straight", "spin", "arc r=0.5", "speed step", "random smooth"}
    for row in rows:
        assert {"v_error_pct", "omega_error_pct", "drift_pct", "rise_time_s", "warnings"} <= set(row)
    assert out_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "straight" in capsys.readouterr().out


def test_fidelity_rejects_wheels_wider_than_the_body(capsys):
    assert main(["fidelity", "--track-width", "0.5"]) == 2
    assert "fit inside" in capsys.readouterr().err


def test_metrics_json_says_what_made_the_run(tmp_path, capsys):
    """Versions, seed, --set overrides, world, scenario and the hash of the text the recording stores."""
    metrics_path = tmp_path / "m.json"
    before = datetime.now(UTC).replace(microsecond=0)
    assert main(["run", SWAP, "--world", "unicycle", "--seed", "7", "--set", "alpha=0.4", "--set",
                 "sensor.radius=2", "--duration", "0.2", "--quiet", "--out", str(tmp_path),
                 "--metrics", str(metrics_path)]) == 0
    after = datetime.now(UTC)
    assert "provenance" not in capsys.readouterr().out  # the printed table holds metrics only
    provenance = json.loads(metrics_path.read_text())["provenance"]
    assert provenance["versions"] == {"mjnav": mjnav.__version__, "mujoco": mujoco.__version__,
                                      "numpy": np.__version__, "python": platform.python_version()}
    assert provenance["seed"] == 7 and provenance["world"] == "unicycle" and provenance["duration"] == 0.2
    assert provenance["overrides"] == {"alpha": "0.4", "sensor.radius": "2"}
    assert provenance["scenario"] == "swap_2"
    with h5py.File(tmp_path / "swap_2.h5") as h5:
        stored = h5["scenario_xml"][()]
        assert h5.attrs["started"] == provenance["started"]
    assert provenance["scenario_sha256"] == hashlib.sha256(stored).hexdigest()
    assert provenance["scenario_sha256"] != hashlib.sha256(Path(SWAP).read_bytes()).hexdigest()  # after --set
    started = datetime.fromisoformat(provenance["started"])
    assert started.utcoffset() == timedelta(0) and before <= started <= after


def test_doctor_reports_versions_and_renders(capsys):
    assert main(["doctor"]) == 0
    out = capsys.readouterr().out
    for label, value in [("mjnav", mjnav.__version__), ("mujoco", mujoco.__version__), ("numpy", np.__version__),
                         ("numba", version("numba")), ("osqp", version("osqp")),
                         ("python", platform.python_version()), ("MUJOCO_GL", "egl")]:
        assert any(line.split() == [label, value] for line in out.splitlines()), (label, value, out)
    assert "\nplatform   Linux" in out and "\nOpenGL " in out
    assert "\nrendering  ok (32x32 frame in " in out


def test_doctor_fails_when_rendering_does(capsys, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("no GL here")

    monkeypatch.setattr(mujoco, "Renderer", broken)
    assert main(["doctor"]) == 1
    assert "rendering  FAILED: RuntimeError: no GL here" in capsys.readouterr().out


def test_stress_refuses_an_unknown_controller_naming_the_registered_ones(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["stress", "--controllers", "ma-clf-qp,orcaa", "--families", "parked"])
    assert exit_info.value.code == 2
    error = capsys.readouterr().err
    assert "unknown controller type(s) orcaa; registered: cbf, go-to-goal, hl, hrvo, ma-clf-qp, orca" in error
