"""Issue 26, the duration honoured exactly: a run stops at the last whole control period not beyond its duration
and says the time it simulated; a duration shorter than one control period is an error naming the least."""

import pytest
from conftest import scenario_xml

from mjnav import scenario
from mjnav.simulation import Simulation
from mjnav.spec import ScenarioError

TWO = '<robot name="a" pos="-3 0" goal="3 0"/><robot name="b" pos="3 0" goal="-3 0"/>'


@pytest.mark.parametrize("rate, duration, simulated", [(1, 2.5, 2.0), (10, 0.55, 0.5), (10, 0.3, 0.3),
                                                       (4, 1.0, 1.0), (1, 1.0, 1.0)])
@pytest.mark.parametrize("world", ["unicycle", "mujoco"])
def test_a_run_stops_at_the_last_whole_control_period_not_beyond_its_duration(world, rate, duration, simulated):
    scn = scenario.loads(scenario_xml(TWO, controller=f'rate="{rate}" short_range="allow"', physics='timestep="0.01"'))
    sim = Simulation(scn, world=world, duration=duration)
    assert sim.end_time == pytest.approx(simulated)
    result = sim.run()
    assert result.metrics["sim_s"] == pytest.approx(simulated) and result.recording.sim_s <= duration + 1e-9
    assert result.recording.time[-1] <= duration and result.metrics["complete"]


@pytest.mark.parametrize("physics, controller", [('timestep="0.01"', 'rate="1" short_range="allow"'),
                                                          ('timestep="1"', 'rate="1" short_range="allow"')])
def test_a_duration_shorter_than_one_control_period_is_an_error_naming_the_least(physics, controller):
    scn = scenario.loads(scenario_xml(TWO, controller=controller, physics=physics, head='duration="0.5"'))
    with pytest.raises(ScenarioError) as info:
        Simulation(scn)
    assert info.value.attribute == "duration" and info.value.line == 1
    assert "shorter than one control period (1/1 Hz = 1 s): at least 1 s" in info.value.message
    with pytest.raises(ValueError, match=r"duration 0.5 s: shorter than one control period .*at least 1 s"):
        Simulation(scenario.loads(scenario_xml(TWO, controller=controller, physics=physics)), duration=0.5)
