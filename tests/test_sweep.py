"""Sweeps: a grid times seeds in parallel gives the sequential results, a table, a summary; failures are rows."""

import pandas as pd
import pytest

import mjnav
from mjnav import sweep
from mjnav.cli import main
from mjnav.recording import load_metrics

SETTINGS = [("alpha", "0.3,0.8"), ("safety_radius", "0.3,0.05")]  # r = 0.05 m is rejected: a failed run
SEEDS = [0, 1]
DETERMINED = ["scene", "alpha", "safety_radius", "seed", "error",
              *(m for m in sweep.METRICS if m not in sweep.TIMING)]


def test_grid_is_the_cartesian_product_first_key_slowest():
    assert sweep.grid([("a", "1,2"), ("b", "x, y,z")]) == [
        (("a", "1"), ("b", "x")), (("a", "1"), ("b", "y")), (("a", "1"), ("b", "z")),
        (("a", "2"), ("b", "x")), (("a", "2"), ("b", "y")), (("a", "2"), ("b", "z"))]
    assert sweep.grid([]) == [()]
    with pytest.raises(ValueError, match="given twice"):
        sweep.grid([("a", "1"), ("a", "2")])
    with pytest.raises(ValueError, match="empty value"):
        sweep.grid([("a", "1,")])
    with pytest.raises(ValueError, match="--seeds"):
        sweep.grid([("seed", "1,2")])


def test_sweep_on_two_workers_equals_sequential_runs_and_reports_failures(tmp_path, capsys):
    code = main(["sweep", "swap_2", "--set", "alpha=0.3,0.8", "--set", "safety_radius=0.3,0.05", "--seeds", "0-1",
                 "--duration", "0.6", "--workers", "2", "--out", str(tmp_path)])
    assert code == 1  # some runs failed; the rest went on
    captured = capsys.readouterr()
    assert captured.err.count("failed run") == 4 and "smaller than two body radii" in captured.err
    table = pd.read_parquet(tmp_path / "runs.parquet")
    csv = pd.read_csv(tmp_path / "runs.csv").fillna({"error": "", "recording": ""})
    pd.testing.assert_frame_equal(table, csv, check_dtype=False)
    assert len(table) == 8 and list(table["seed"]) == SEEDS * 4
    failed = table["error"] != ""
    assert list(failed) == [False, False, True, True] * 2
    sequential = sweep.run_sweep(sweep.runs("swap_2", SETTINGS, SEEDS, duration=0.6), workers=1)
    pd.testing.assert_frame_equal(table[DETERMINED], sequential[DETERMINED], check_dtype=False)
    recorded = mjnav.load_recording(table["recording"][0])
    assert recorded.run.overrides == {"alpha": "0.3", "safety_radius": "0.3"} and recorded.run.seed == 0
    assert load_metrics(table["recording"][0])["provenance"]["overrides"] == recorded.run.overrides
    summary = pd.read_csv(tmp_path / "summary.csv")
    assert list(summary["runs"]) == [2] * 4 and list(summary["failed"]) == [0, 2, 0, 2]
    ok = summary[summary["failed"] == 0]
    assert (ok["success_rate_mean"] == table[~failed].groupby("alpha")["success_rate"].mean().values).all()
    assert "success_rate" in captured.out and "± " in captured.out


def test_sweep_on_a_local_ray_equals_sequential_runs():
    ray = pytest.importorskip("ray")
    items = sweep.runs("swap_2", [("alpha", "0.3,0.8")], [0], duration=0.4)
    on_ray = sweep.run_sweep(items, workers=2, backend="ray")
    assert not ray.is_initialized()  # the local Ray it started is stopped again
    columns = [c for c in DETERMINED if c != "safety_radius"]
    pd.testing.assert_frame_equal(on_ray[columns], sweep.run_sweep(items, workers=1)[columns])


def test_a_recording_that_cannot_be_saved_fails_its_run_not_the_sweep(tmp_path):
    blocker = tmp_path / "runs"
    blocker.write_text("a file where the recordings' directory should be")
    [item] = sweep.runs("swap_2", [], [0], duration=0.1, out=tmp_path)
    row = sweep.execute(item)
    assert row["error"] and row["recording"] == ""


def test_no_seeds_and_runs_that_would_share_a_recording_file_are_refused(tmp_path):
    with pytest.raises(ValueError, match="file name"):
        sweep.runs("swap_2", [("robot_defaults.model", "a/b.xml,a_b.xml")], [0], out=tmp_path)
    with pytest.raises(ValueError, match="no seeds"):
        sweep.runs("swap_2", [], [], out=tmp_path)
    with pytest.raises(ValueError, match="seed given twice"):
        sweep.runs("swap_2", [], [0, 0], out=tmp_path)
    assert len(sweep.runs("swap_2", [("robot_defaults.model", "a/b.xml,a_b.xml")], [0])) == 2  # not recorded
