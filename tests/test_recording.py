"""Recordings say what made them, carry units and descriptions, and load back exactly."""

import hashlib
import json
from dataclasses import replace

import h5py
import mujoco
import numpy as np
import pytest

import mjnav
from mjnav.probes import default_probes
from mjnav.recording import Recording, RecordingError, load_metrics
from mjnav.scenario.parser import loads
from mjnav.spec import MoverSpec


@pytest.fixture(scope="module")
def pedestrians(tmp_path_factory):
    """A short pedestrians run (movers) with an override and a seed, saved and loaded back."""
    result = mjnav.load("pedestrians", overrides={"alpha": 0.4}, duration=0.4).run(seed=5)
    path = result.save(tmp_path_factory.mktemp("rec"))["recording"]
    return result, path, mjnav.load_recording(path)


def test_arrays_load_back_with_their_dtypes_and_values(pedestrians):
    result, _, loaded = pedestrians
    assert set(loaded.arrays) == set(result.recording.arrays)
    for name, array in result.recording.arrays.items():
        assert loaded.arrays[name].dtype == array.dtype, name
        np.testing.assert_array_equal(loaded.arrays[name], array, err_msg=name)
    assert loaded.names == result.recording.names and loaded.mover_names == result.recording.mover_names
    np.testing.assert_array_equal(loaded.goals, result.recording.goals)


def test_the_file_says_what_made_it(pedestrians):
    result, path, loaded = pedestrians
    run = loaded.run
    assert run.seed == 5 and run.overrides == {"alpha": "0.4"} and run.world == "mujoco" and run.duration == 0.4
    assert run.versions["mjnav"] == mjnav.__version__ and run.versions["mujoco"] == mujoco.__version__
    assert run.scenario_path.endswith("pedestrians.xml")
    again = loads(run.scenario_xml, base_dir=mjnav.constants.SCENES_DIR)
    original = mjnav.load_scenario("pedestrians", {"alpha": 0.4})
    assert [replace(r, line=None) for r in again.robots] == [replace(r, line=None) for r in original.robots]
    assert loaded.complete and loaded.reason == ""
    assert load_metrics(path) == result.metrics
    assert loaded.run.started == result.recording.run.started != ""


def test_the_saved_metrics_json_holds_the_provenance(pedestrians):
    """`result.save` writes <scenario>.json next to the recording, with what made the run."""
    result, path, loaded = pedestrians
    provenance = json.loads(path.with_suffix(".json").read_text())["provenance"]
    assert provenance == loaded.run.provenance("pedestrians") == result.metrics["provenance"]
    assert provenance["seed"] == 5 and provenance["overrides"] == {"alpha": "0.4"}
    assert provenance["scenario_sha256"] == hashlib.sha256(loaded.run.scenario_xml.encode()).hexdigest()


def test_every_array_has_a_unit_and_description(pedestrians):
    _, path, loaded = pedestrians
    assert set(loaded.fields) == set(loaded.arrays)
    assert all(info.description for info in loaded.fields.values())
    assert loaded.fields["pose"].unit == "m, m, rad" and loaded.fields["time"].unit == "s"
    with h5py.File(path) as h5:  # readable without mjnav
        assert h5["arrays/reach_time"].attrs["unit"] == "s"
        assert h5["robots/goals"].attrs["unit"] == "m"


def test_every_probe_declares_what_it_returns():
    sim = mjnav.load("pedestrians", duration=0.1)
    sim.reset()
    sim.step()
    for probe in default_probes():
        probe.prepare(sim)
        assert set(probe.finalize(sim)) == set(type(probe).FIELDS), type(probe).__name__


def test_mover_paths_and_positions_are_recorded(pedestrians):
    _, _, loaded = pedestrians
    scenario = mjnav.load_scenario("pedestrians")
    assert [m.path for m in loaded.movers] == [m.path for m in scenario.movers]
    assert [m.speed for m in loaded.movers] == [m.speed for m in scenario.movers]
    assert loaded.mover_position.shape == (len(loaded.time), len(scenario.movers), 2)
    np.testing.assert_allclose(loaded.mover_position[0], [m.path[0] for m in scenario.movers])


def test_old_and_foreign_files_give_a_clear_error(tmp_path):
    old = tmp_path / "swap_2.npz"
    np.savez(old, pose=np.zeros((2, 2, 3)))
    for load in (mjnav.load_recording, load_metrics):
        with pytest.raises(RecordingError, match=r"npz recordings .* cannot be read"):
            load(old)
    foreign = tmp_path / "other.h5"
    with h5py.File(foreign, "w") as h5:
        h5["x"] = 1
    with pytest.raises(RecordingError, match="not an mjnav recording"):
        mjnav.load_recording(foreign)
    with pytest.raises(RecordingError, match="no such recording"):
        mjnav.load_recording(tmp_path / "missing.h5")


@pytest.mark.parametrize("name", ["names", ".", "a/b", "fußgänger"])
def test_any_mover_name_saves_and_loads_back(tmp_path, name):
    """Mover names are text, not HDF5 paths: "names", "." or "a/b" neither collide nor nest."""
    movers = (MoverSpec(name, 0.2, 0.4, ((0.0, 0.0), (1.0, 0.0)), True), MoverSpec("a", 0.3, 0.5, ((2.0, 2.0),), False))
    rec = by_hand(movers)
    loaded = mjnav.load_recording(rec.save(tmp_path / "hand.h5"))
    assert loaded.mover_names == rec.mover_names and loaded.movers == movers


def by_hand(movers=()):
    """A recording assembled without a run: one robot, no steps."""
    return Recording(scenario="hand", names=("r0",), mover_names=tuple(m.name for m in movers), control_period=0.1,
                     goals=np.zeros((1, 2)), safety_radius=np.full(1, 0.3), arrays={"time": np.zeros(0)}, sim_s=0.0,
                     movers=movers)


def test_numpy_metrics_are_saved_as_plain_numbers(tmp_path):
    path = by_hand().save(tmp_path / "hand.h5", {"count": np.int64(3), "gaps": np.array([0.5, np.inf])})
    assert load_metrics(path) == {"count": 3, "gaps": [0.5, np.inf]}


def test_a_failed_save_leaves_the_previous_file_and_no_partial_one(tmp_path):
    path = by_hand().save(tmp_path / "hand.h5", {"count": 1})
    with pytest.raises(TypeError, match="not object"):
        by_hand().save(path, {"count": object()})
    assert load_metrics(path) == {"count": 1} and sorted(p.name for p in tmp_path.iterdir()) == ["hand.h5"]
