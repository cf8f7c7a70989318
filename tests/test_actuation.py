"""The wheels follow the controller on a ramp over each control period, in both worlds (`mjnav.actuation`)."""

from __future__ import annotations

import numpy as np
import pytest

from mjnav import compose, constants, scenario
from mjnav.actuation import WheelProfiles
from mjnav.worlds import make_world

SWAP = constants.SCENES_DIR / "swap_2.xml"


def _drive(world_kind: str, rate: float, targets: list[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Robot a driven straight through `targets` (rim speeds, m/s) one control period each: the ramp's
    end speeds, the measured end speeds and the distance of each period."""
    scn = scenario.load(SWAP, {"controller.rate": str(rate)})
    world = make_world(world_kind, compose.compile_scene(scn))
    ramp = WheelProfiles([r.body for r in scn.robots], scn.control_period, scn.substeps)
    R = scn.robots[0].body.wheel_radius
    ends, measured, distance = [], [], []
    for target in targets:
        start = world.positions()[0].copy()
        end = ramp.begin(np.array([[target / R, target / R], [0.0, 0.0]]))
        for k in range(scn.substeps):
            world.set_wheel_speeds(ramp.at(k), ramp.slope)
            world.step()
        ends.append(end[0, 0] * R)
        measured.append(world.wheel_speeds()[0, 0] * R)
        distance.append(float(np.linalg.norm(world.positions()[0] - start)))
    return np.array(ends), np.array(measured), np.array(distance)


def test_a_ramp_changes_the_wheels_by_at_most_the_torque_cap_a_period():
    scn = scenario.load(SWAP)
    body = scn.robots[0].body
    ramp = WheelProfiles([r.body for r in scn.robots], scn.control_period, scn.substeps)
    step = body.max_acceleration * scn.control_period / body.wheel_radius
    assert ramp.begin(np.full((2, 2), 100.0)) == pytest.approx(np.full((2, 2), step))
    assert ramp.at(0) == pytest.approx(np.full((2, 2), step / (2 * scn.substeps)))
    for _ in range(1000):
        ramp.begin(np.full((2, 2), 100.0))
    assert ramp.end == pytest.approx(np.full((2, 2), body.max_wheel_speed))


@pytest.mark.parametrize("world_kind", ["unicycle", "mujoco"])
@pytest.mark.parametrize("rate", [50, 10])
def test_a_period_covers_the_mean_of_its_end_speeds_in_both_worlds(world_kind, rate):
    """What the filter's rows assume: the wheels end each period where the controller asked (within
    the torque cap) and the robot drives the mean of the two end speeds times the period. The ideal
    world does so exactly; MuJoCo's servo, fed forward the ramp's slope, within 8 mm/s and a 40th of
    the period's top-speed distance (measured 7.2 mm/s, 0.4 mm at 50 Hz and 2.0 mm at 10 Hz; its lag
    without the feed-forward leaves 14 mm/s of each change undone at 50 Hz)."""
    a_dt = 3.0 / rate
    targets = [min(k, 6) * a_dt for k in range(9)] + [max(6 - k, 0) * a_dt for k in range(9)]
    ends, measured, distance = _drive(world_kind, rate, targets)
    model = (np.concatenate([[0.0], ends[:-1]]) + ends) / 2 / rate
    tight = world_kind == "unicycle"
    assert np.abs(measured - ends).max() < (1e-9 if tight else 8e-3)
    assert np.abs(distance - model).max() < (1e-9 if tight else 1.0 / rate / 40)


def test_an_unknown_wheel_profile_is_a_clear_error(monkeypatch):
    from mjnav.controllers.ma_clf_qp.controller import MaClfQp
    from mjnav.simulation import Simulation

    monkeypatch.setattr(MaClfQp, "wheel_profile", property(lambda self: "ramps"))
    sim = Simulation(scenario.load(SWAP, {"controller.type": "ma-clf-qp"}), world="unicycle")
    with pytest.raises(ValueError, match="unknown wheel_profile 'ramps': one of hold, ramp"):
        sim.reset()
