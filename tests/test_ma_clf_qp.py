"""ma-clf-qp: its guarantee, tested in the ideal world, and its liveness rule on the scenes it is for.

The filter's claim (`mjnav.controllers.ma_clf_qp.filter`): in the ideal unicycle world, with
the sensing assumptions and `Settings.premise` met, braking always satisfies every row, so no step
is infeasible and no pair gets closer than r. The property test also draws bodies and rates
beyond the premise (10 Hz, fast robots with weak brakes), where the same is measured, not proven.
"""

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mjnav
from mjnav import jit, scenario, stress
from mjnav.controllers import controller_params
from mjnav.controllers.ma_clf_qp import filter as safety
from mjnav.controllers.ma_clf_qp.settings import Settings, least_sensing_radius, stopping_radius
from mjnav.spec import ScenarioWarning
from tests.conftest import run, scenario_xml

SAFETY_RADIUS = 0.3


def _apart(q: tuple[float, float], others: list[tuple[float, float]]) -> bool:
    return all(np.hypot(q[0] - o[0], q[1] - o[1]) > SAFETY_RADIUS + 0.02 for o in others)


@st.composite
def fleets(draw: st.DrawFn) -> str:
    """2-12 robots of different speeds, accelerations and sizes in a 3.5 x 3.5 m square at 10-50 Hz;
    goals random or near the antipode of the start (head-on meetings); the sensor exact or with
    noise and latency at the stress suite's declared bounds, its range the default or the least the
    guarantee admits (`least_sensing_radius`), or 1.5 m if that is more."""
    count = draw(st.integers(2, 12))
    rate = draw(st.sampled_from([10, 20, 50]))
    swap = draw(st.booleans())
    coordinate = st.floats(-1.75, 1.75, allow_nan=False)
    starts: list[tuple[float, float]] = []
    goals: list[tuple[float, float]] = []
    robots = []
    for k in range(count):
        start = draw(st.tuples(coordinate, coordinate).filter(lambda q: _apart(q, starts)))
        starts.append(start)
        goal = (-start[0], -start[1]) if swap and _apart((-start[0], -start[1]), goals) else draw(
            st.tuples(coordinate, coordinate).filter(lambda q: _apart(q, goals)))
        goals.append(goal)
        speed = draw(st.floats(8.0, 30.0))  # rad/s at the wheel
        accel = draw(st.floats(1.0, 4.0))  # m/s^2
        body = draw(st.floats(0.1, 0.15))
        robots.append(f'<robot name="r{k}" pos="{start[0]:.4f} {start[1]:.4f}" goal="{goal[0]:.4f} {goal[1]:.4f}" '
                      f'max_wheel_speed="{speed:.3f}" max_acceleration="{accel:.3f}" body_radius="{body:.3f}"/>')
    noise = draw(st.sampled_from(['', 'position_noise="0.02" velocity_noise="0.05" latency="1"']))
    text = (f'<scenario duration="10"><controller type="ma-clf-qp" rate="{rate}" '
            f'safety_radius="{SAFETY_RADIUS}"/><sensor radius="{{radius}}" {noise}/><robots>{"".join(robots)}'
            '</robots></scenario>')
    drafted = scenario.loads(text.format(radius=100))
    least = max(least_sensing_radius(r.body, r.controller.safety_radius, r.controller.obstacle_margin, r.sensor,
                                     drafted.control_period, drafted.fleet) for r in drafted.robots)
    least += 2e-6  # printed to 6 decimals, never below the least (1.5 m too may be below it)
    return text.format(radius=f"{max(least, 1.5) if draw(st.booleans()) else least:.6f}")


@settings(max_examples=30, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(fleets())
def test_ideal_robots_never_closer_than_r_and_no_step_infeasible(text):
    metrics = run(scenario.loads(text), world="unicycle").metrics
    closest = metrics["min_separation"]
    assert closest is None or closest >= SAFETY_RADIUS - 1e-6, metrics
    assert metrics["infeasible_steps"] == 0, metrics


@st.composite
def with_movers(draw: st.DrawFn) -> str:
    """A fleet of `fleets` crossed by 1-3 movers within the bounds the filter covers: straight paths at a
    constant speed (0.1-0.6 m/s, radius 0.1-0.3 m) from outside the square through it, stopping beyond."""
    text = draw(fleets())
    movers = []
    for k in range(draw(st.integers(1, 3))):
        angle, offset = draw(st.floats(0, 2 * np.pi)), draw(st.floats(-1.5, 1.5))
        direction, across = np.array([np.cos(angle), np.sin(angle)]), np.array([-np.sin(angle), np.cos(angle)])
        start, end = offset * across - 3.0 * direction, offset * across + 3.0 * direction
        movers.append(f'<mover name="m{k}" radius="{draw(st.floats(0.1, 0.3)):.3f}" '
                      f'speed="{draw(st.floats(0.1, 0.6)):.3f}" '
                      f'path="{start[0]:.4f} {start[1]:.4f}; {end[0]:.4f} {end[1]:.4f}"/>')
    drafted = text.replace("</robots>", f"</robots><movers>{''.join(movers)}</movers>")
    # the fleet's range, raised where the movers need more (`least_sensing_radius` counts them)
    radius = drafted.split('<sensor radius="')[1].split('"')[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        probe = scenario.loads(drafted.replace(f'radius="{radius}"', 'radius="100"', 1))
    least = max(least_sensing_radius(r.body, r.controller.safety_radius, r.controller.obstacle_margin, r.sensor,
                                     probe.control_period, probe.fleet) for r in probe.robots) + 2e-6
    return drafted.replace(f'radius="{radius}"', f'radius="{max(least, float(radius)):.6f}"', 1)


@settings(max_examples=20, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(with_movers())
def test_ideal_robots_keep_apart_and_never_drive_into_a_mover_within_its_bounds(text):
    """Movers get passive safety: a robot never drives into one (a mover may still walk into a robot
    that has stopped, a row braking cannot keep: counted as infeasible, not asserted)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)  # a mover's path across a start is the point
        scn = scenario.loads(text)
    metrics = run(scn, world="unicycle").metrics
    closest = metrics["min_separation"]
    assert closest is None or closest >= SAFETY_RADIUS - 1e-6, metrics
    assert metrics["mover_collisions_blamed"] == 0, metrics


def test_braking_discs_nest_with_room_for_the_linearisation():
    """b(v - a dt) + (v - a dt) dt = b(v) - a dt^2 / 2: the room `filter.rows` charges its bounds to (the
    point half a period ahead moves v' dt a period, on the wheels' ramp)."""
    a, dt = 3.0, 0.02
    v = np.linspace(a * dt, 1.0, 50)
    braked = stopping_radius(v - a * dt, a) + (v - a * dt) * dt
    np.testing.assert_allclose(braked, stopping_radius(v, a) - a * dt**2 / 2, atol=1e-15)


def test_the_rows_never_charge_turning():
    """Turning in place is free: a robot whose braking disc touches a wall or a robot can still turn."""
    robot = scenario.loads(CIRCLE.format(count=2, radius=1.0)).robots[0]
    config = dict(robot.controller.params, safety_radius=0.3, obstacle_margin=0.05)
    s = Settings.of([robot.body], [config], 0.02)
    still = np.zeros((1, 2))
    m = safety.Motion(position=still, rho=s.disc(np.zeros(1)), lo=np.full((1, 2), -1.0), hi=np.full((1, 2), 1.0),
                      brake=still, omega_b=np.zeros(1), drive=np.array([[0.02, 0.0]]), drift=still, speed=np.zeros(1),
                      v_lo=np.array([-0.03]), v_hi=np.array([0.03]))
    G, H = safety.rows(s, m, np.array([[[-1.0, 0.0]]]), np.zeros((1, 1)), np.zeros((1, 1)), s.disc(np.zeros((1, 1))),
                       np.ones((1, 1), dtype=bool))
    assert np.all(G[..., 1] == 0) and np.all(H == 0)


CIRCLE = ('<scenario duration="40"><controller type="ma-clf-qp"/><robots>'
          '<circle count="{count}" radius="{radius}" prefix="c"/></robots></scenario>')


@pytest.mark.slow
@pytest.mark.parametrize(("count", "radius"), [(2, 1.0), (15, 3.0)])
def test_antipodal_circles_arrive_in_the_ideal_world(count, radius):
    metrics = run(scenario.loads(CIRCLE.format(count=count, radius=radius)), world="unicycle").metrics
    assert metrics["success_rate"] == 1.0 and metrics["infeasible_steps"] == 0, metrics
    assert metrics["safety_violations"] == 0, metrics


def test_at_most_twelve_declared_parameters():
    assert len(controller_params("ma-clf-qp")) <= 12


SWAP = ('<scenario duration="10"><controller type="ma-clf-qp" {extra}/><sensor radius="{radius}"/><robots>'
        '<robot name="a" pos="-1 0" goal="1 0"/><robot name="b" pos="1 0" goal="-1 0"/></robots></scenario>')


def test_a_sensor_radius_too_short_for_the_guarantee_is_an_error_naming_the_least():
    ok = scenario.loads(SWAP.format(extra="", radius=1.5))
    robot = ok.robots[0]
    least = least_sensing_radius(robot.body, robot.controller.safety_radius, robot.controller.obstacle_margin,
                                 robot.sensor, ok.control_period, ok.fleet)
    assert robot.controller.safety_radius < least < 1.5
    with pytest.raises(scenario.ScenarioError, match=f"below the {least:.3f} m the safety guarantee needs for robots"):
        scenario.loads(SWAP.format(extra="", radius=round(least - 0.01, 3)))
    allowed = scenario.loads(SWAP.format(extra='short_range="allow"', radius=round(least - 0.01, 3)))
    assert allowed.robots[0].sensor.radius < least


def test_a_thin_feasible_slab_is_solved_not_braked():
    """Found by the property test: a spinning robot whose rows leave u1 in [-7.5e-6, 3.2e-3] with
    coefficients of 1e-7; both solvers missed it until the rows were scaled to unit norm."""
    robots = (('r0', '0.4 0', '-0.4 0', 8.0, 3.897, 0.142), ('r1', '0 0.9119', '0 -0.9119', 8.0, 1.156, 0.125),
              ('r2', '0 0', '0 0', 20.0, 2.215, 0.106), ('r3', '0 1.5', '0 -1.5', 8.0, 2.0, 0.125))
    text = ('<scenario duration="1"><controller type="ma-clf-qp" rate="50" safety_radius="0.3"/><robots>'
            + "".join(f'<robot name="{n}" pos="{p}" goal="{g}" max_wheel_speed="{w}" max_acceleration="{a}" '
                      f'body_radius="{b}"/>' for n, p, g, w, a, b in robots) + "</robots></scenario>")
    assert run(scenario.loads(text), world="unicycle").metrics["infeasible_steps"] == 0


PAPER = ('<scenario duration="1"><controller type="ma-clf-qp" preset="paper" rate="50"/><robots>'
         '<robot name="a" pos="0 0" yaw="0.3" goal="4 1"/><robot name="b" pos="0.6 0.2" yaw="3" goal="-4 0"/>'
         '</robots></scenario>')


def _paper_decider():
    from mjnav.controllers.ma_clf_qp.paper import PaperDecider

    s = scenario.loads(PAPER)
    settings = _settings(s)
    return s, settings, PaperDecider(settings)


def _settings(s):
    """The `Settings` of a scenario's robots, as the controller builds them."""
    return Settings.of([r.body for r in s.robots], [r.controller.settings() for r in s.robots], s.control_period)


def _observations(s, velocities):
    from mjnav.controllers.base import Observation, Observations

    poses = [(*r.start, r.yaw) for r in s.robots]
    rows = []
    for i, r in enumerate(s.robots):
        j = 1 - i
        rows.append(Observation(
            time=0.0, pose=np.array(poses[i]), velocity=np.array(velocities[i]), goal=np.array(r.goal.center),
            goal_axes=r.goal.axes, neighbor_ids=np.array([j]),
            neighbor_positions=np.array([poses[j][:2]]), neighbor_velocities=np.array([velocities[j]]),
            neighbor_clearance=np.array([0.3]), neighbor_cooperative=np.array([True]), robot_id=i))
    return Observations.stack(rows)


def test_paper_preset_first_step_is_the_minimum_norm_hard_clf_solution():
    """Algorithm 1, line 3: no (5c) on the first step; min |u|^2 s.t. c . u <= b has u = b c (b < 0)."""
    from mjnav.controllers.ma_clf_qp.decider import clf_row

    s, settings, decider = _paper_decider()
    obs = _observations(s, [(0.0, 0.0), (0.0, 0.0)])
    decisions, _ = decider.decide(obs)
    c, b = clf_row(settings, obs, obs.goal, obs.goal_axes, np.zeros(2))
    expected = b[:, None] * c
    np.testing.assert_allclose(decisions.v, settings.wheel_radius * expected[:, 0] / 2, rtol=1e-6)
    np.testing.assert_allclose(decisions.omega, settings.wheel_radius * expected[:, 1] / settings.track, rtol=1e-6,
                               atol=1e-9)


def test_paper_rows_are_the_first_order_expansion_of_the_propagated_distance():
    """(4): |x~_i(u) - x~_j| = |x~_i(u_prev) - x~_j| + grad . (u - u_prev) + O(|u - u_prev|^2)."""
    from mjnav.controllers.ma_clf_qp.paper import propagated_rows

    s, settings, _ = _paper_decider()
    velocities = [(0.1, 0.0), (-0.2, 0.05)]
    obs = _observations(s, velocities)
    u_prev = np.array([[10.0, 1.0], [5.0, -2.0]])
    G, H = propagated_rows(settings, obs, u_prev)
    dt, yaw = settings.period, obs.pose[:, 2]

    def distance(i, u):
        mine = obs.pose[i, :2] + dt * settings.wheel_radius[i] / 2 * u[0] * np.array([np.cos(yaw[i]), np.sin(yaw[i])])
        return np.linalg.norm(mine - (obs.neighbor_positions[i, 0] + obs.neighbor_velocities[i, 0] * dt))

    for i in range(2):
        step = np.array([1e-3, 0.0])
        slope = (distance(i, u_prev[i] + step) - distance(i, u_prev[i] - step)) / 2e-3
        assert -G[i, 0, 0] == pytest.approx(slope, rel=1e-6)
        # the row's bound: G u <= H at u_prev is |delta| - r >= 0 measured exactly
        assert H[i, 0] - G[i, 0] @ u_prev[i] == pytest.approx(distance(i, u_prev[i]) - 0.3, rel=1e-9)


@pytest.mark.parametrize("offset", [0.0, 0.15])
def test_a_parked_robot_steps_off_a_movers_line_before_it_arrives(offset):
    """Movers have the way: a robot on its goal, on (or near) the line a mover walks along, is not hit;
    the rows alone only stop it (passive safety), so this fails without the give-way rule's mover part.
    (Robot b only keeps the run going until the mover has passed.)"""
    text = ('<scenario duration="14"><controller type="ma-clf-qp"/><robots>'
            f'<robot name="a" pos="0 {offset}" goal="0 {offset}"/>'
            '<robot name="b" pos="-4 3" goal="4 3"/></robots><movers>'  # keeps the run going
            '<mover name="m" radius="0.2" speed="0.4" path="-3 0; 3 0"/></movers></scenario>')
    metrics = run(scenario.loads(text), world="unicycle").metrics
    assert metrics["mover_collisions"] == 0, metrics
    assert metrics["success_rate"] == 1.0, metrics  # back on its goal once the mover has passed


def test_the_least_radius_counts_only_the_agents_the_scenario_has():
    """A robot alone needs range only for obstacles; a robot running another rule (here the paper preset) is passive
    for the filter (it does not share the rows) and so needs more range than one of the same kind."""
    alone = ('<scenario duration="1"><controller type="ma-clf-qp" rate="20"/><sensor radius="0.45"/><robots>'
             '<robot name="a" pos="0 0" goal="1 0"/></robots></scenario>')
    assert scenario.loads(alone).robots[0].sensor.radius == 0.45
    mixed = SWAP.replace('<robot name="b"', '<robot name="b" preset="paper"')
    same, other = (scenario.loads(text.format(extra="", radius=1.5)) for text in (SWAP, mixed))
    robot = same.robots[0]
    needs = [least_sensing_radius(robot.body, robot.controller.safety_radius, robot.controller.obstacle_margin,
                                  robot.sensor, s.control_period, s.fleet) for s in (same, other)]
    assert needs[1] > needs[0]


@pytest.mark.parametrize(("rate", "holds"), [(50, True), (20, True), (12.5, False), (10, False)])
def test_the_default_robot_meets_the_filters_premise_from_20_hz(rate, holds):
    """The README's statement: braking satisfies every row by construction while `Settings.premise` <= 1/2."""
    s = scenario.loads(f'<scenario><controller type="ma-clf-qp" rate="{rate}"/><robots>'
                       '<robot name="a" pos="0 0" goal="1 0"/></robots></scenario>')
    assert (_settings(s).premise()[0] <= 0.5) == holds


def _pair(gap, yaws, speeds=(0.0, 0.0), goals=((3.0, 0.0), (-3.0, 0.0)), lateral=0.0):
    """Two robots on the x axis `gap` apart (b `lateral` to the side), headings `yaws`, moving at
    `speeds` along them: the decider's observations, as the sensing would give them."""
    from mjnav.controllers.base import Observation, Observations

    poses = [np.array([0.0, 0.0, yaws[0]]), np.array([gap, lateral, yaws[1]])]
    velocity = [speeds[k] * np.array([np.cos(yaws[k]), np.sin(yaws[k])]) for k in range(2)]
    return Observations.stack([Observation(
        time=0.0, pose=poses[i], velocity=velocity[i], goal=np.array(goals[i]), neighbor_ids=np.array([1 - i]),
        neighbor_positions=np.array([poses[1 - i][:2]]), neighbor_velocities=np.array([velocity[1 - i]]),
        neighbor_clearance=np.array([SAFETY_RADIUS]), neighbor_cooperative=np.array([True]),
        neighbor_headings=np.array([yaws[1 - i]]), robot_id=i) for i in range(2)])


def _decider():
    from mjnav.controllers.ma_clf_qp.decider import Decider
    from mjnav.controllers.ma_clf_qp.settings import own_bounds

    s = scenario.loads(SWAP.format(extra="", radius=1.5))
    return Decider(_settings(s), own_bounds(s.robots[0].body))


def test_face_to_face_the_higher_id_gives_way_and_both_swing_right_once_they_can_pass():
    """Touching face to face at rest no turn of the aim passes: robot 1 (the higher id) gives way and
    robot 0 does not. A touch apart again, each finds a turn that clears the other and both take it
    to their right (the same passing side for both); robot 1 remembers it gave way (the band)."""
    from mjnav.controllers.ma_clf_qp.aim import GIVE_WAY

    decider = _decider()
    reach = float(decider.settings.swing_slack(decider.bounds)[0])
    decider.decide(_pair(SAFETY_RADIUS, (0.0, np.pi)))
    assert list(decider.memory.yielding_to) == [-1, 0]
    observations = _pair(SAFETY_RADIUS + reach / 2, (0.0, np.pi))
    decisions, _ = decider.decide(observations)
    assert list(decider.memory.yielding_to) == [-1, 0]
    assert list(decisions.aim_rule) == [GIVE_WAY, GIVE_WAY]
    decisions, _ = _decider().decide(observations)  # from rest: both turn right
    assert decisions.omega[0] < 0 and decisions.omega[1] < 0


def test_a_robot_alongside_is_not_in_the_way_one_ahead_is():
    """The swing is for agents the straight path would meet: a neighbour 0.6 m to the side leaves both
    aims on their goals (the half-plane test alone swung it); a neighbour stopped ahead swings the aim
    of the robot coming at it."""
    from mjnav.controllers.ma_clf_qp.aim import GIVE_WAY, GOAL

    decisions, _ = _decider().decide(_pair(0.6, (np.pi / 2, np.pi / 2), (0.6, 0.6), goals=((0.3, 5.0), (0.9, 5.0))))
    assert list(decisions.aim_rule) == [GOAL, GOAL]
    decisions, _ = _decider().decide(_pair(0.7, (0.0, np.pi / 2), (0.6, 0.0), goals=((5.0, 0.0), (0.7, 0.0))))
    assert decisions.aim_rule[0] == GIVE_WAY


def test_a_lone_mujoco_robot_at_10_hz_reaches_its_goal():
    """The MuJoCo wheels ramp to a new command over the period (the torque cap), so at 10 Hz a command
    acts about half a period late; posed at the robot's pose now, the CLF turned it back and forth
    in a limit cycle and it never arrived (about 12 periods per swing)."""
    text = ('<scenario duration="15"><controller type="ma-clf-qp" rate="10"/><robots>'
            '<robot name="a" pos="0.24 0.02" yaw="1.04" goal="-1.79 2.31"/></robots></scenario>')
    metrics = run(scenario.loads(text), world="mujoco").metrics
    assert metrics["success_rate"] == 1.0, metrics


@pytest.mark.skipif(not jit.AVAILABLE, reason="compares the compiled loops with their Python source")
def test_the_compiled_loops_command_exactly_what_their_python_source_does(monkeypatch):
    """The filter's and the decider's loops (`mjnav.jit`) are their only implementation: compiled, they
    command exactly what their Python source does, step by step (movers, walls, sensor noise)."""
    from mjnav.controllers.ma_clf_qp import aim, decider
    from mjnav.controllers.ma_clf_qp import settings as settings_module

    def commands():
        run = stress.Run("corridor_movers", 0, True, "unicycle", "ma-clf-qp")
        sim = mjnav.load(stress.scenario_of(run), world="unicycle")
        sim.reset(seed=0)
        return np.array([sim.step().commands for _ in range(80)])

    compiled = commands()
    for module, names in ((safety, ("maximum", "minimum", "sign", "_motion", "_piece", "_pieces", "_rows", "_agents")),
                          (settings_module, ("disc_radius_compiled",)),
                          (decider, ("maximum", "minimum", "_clf_row", "_ease_and_scale", "_within_box")),
                          (aim, ("maximum", "minimum", "_relations", "_swing_margins"))):
        for name in names:
            monkeypatch.setattr(module, name, getattr(module, name).py_func)
    assert np.array_equal(commands(), compiled)


DOOR = ('<scenario duration="20"><controller type="ma-clf-qp"/><sensor radius="1.5"/><world>'
        '<geom name="south" type="box" size="0.1 2 0.25" pos="0 -2.35 0.25"/>'
        '<geom name="north" type="box" size="0.1 2 0.25" pos="0 2.35 0.25"/></world><robots>'
        '<robot name="near" pos="-0.9 0" goal="3 0"/><robot name="far" pos="1.6 0.1" goal="-3 0"/></robots></scenario>')


@pytest.mark.parametrize("rule", [True, False])
def test_the_robot_farther_from_a_narrow_gap_lets_the_nearer_through_first(rule, monkeypatch):
    """A gap too narrow for two to pass abreast at top speed is decided before either enters it: while
    the robot nearer its middle goes through, the farther one keeps off its line, 0.6 m or more back
    from the wall (0.64 m measured); without the passage priority it comes to 0.48 m (the test fails)."""
    from mjnav.controllers.ma_clf_qp import aim

    if not rule:
        monkeypatch.setattr(aim, "passage_contenders", lambda ctx, theirs: (
            np.zeros(ctx.agents.valid.shape, dtype=bool), np.zeros((len(ctx.obs), 2))))
    result = run(scenario.loads(DOOR), world="unicycle")
    pose = result.recording.pose
    near_inside = np.abs(pose[:, 0, 0]) < 0.1  # between the wall's faces
    assert near_inside.any()
    assert (pose[near_inside, 1, 0].min() - 0.1 >= 0.6) == rule
    assert result.metrics["success_rate"] == 1.0 and result.metrics["collisions"] == 0, result.metrics


def test_a_robot_on_its_goal_backs_away_from_a_robot_of_its_kind_touching_it():
    """The pillars_movers stress case (seed 1): a robot parked on its goal in a gap beside a pillar held
    another, whose aim swung from side to side of it, for 70 s; neither faced the other, so the parked
    one never gave way. And pillars in MuJoCo: one held still by the rows beside a parked robot for 30 s
    (makespan 47.2 s), the parked one waiting for it to move. Touched by a robot of its kind, moving or
    at rest, a robot on its goal now backs away; one that has not arrived does not."""
    from mjnav.controllers.ma_clf_qp.aim import GIVE_WAY

    decider = _decider()
    touching = SAFETY_RADIUS + 0.005
    parked = mjnav.kinematics.lookahead_point(np.array([touching, 0.0, np.pi / 2]), 0.1)
    away = -np.pi / 2 - 0.3  # robot 0 heads past robot 1, not at it
    pressed = _pair(touching, (away, np.pi / 2), (0.2, 0.0), goals=((3.0, -3.0), tuple(parked)))
    decisions, _ = decider.decide(pressed)
    assert decisions.aim_rule[1] == GIVE_WAY and decider.memory.yielding_to[1] == 0
    at_rest = SAFETY_RADIUS + 0.001  # the braking discs at rest are a floor of 0.4 mm: touching within 1.9 mm
    parked = mjnav.kinematics.lookahead_point(np.array([at_rest, 0.0, np.pi / 2]), 0.1)
    still = _pair(at_rest, (away, np.pi / 2), (0.0, 0.0), goals=((3.0, -3.0), tuple(parked)))
    decider = _decider()
    decisions, _ = decider.decide(still)
    assert decisions.aim_rule[1] == GIVE_WAY and decider.memory.yielding_to[1] == 0
    elsewhere = _pair(at_rest, (away, np.pi / 2), (0.0, 0.0), goals=((3.0, -3.0), (at_rest, 3.0)))
    decider = _decider()
    decider.decide(elsewhere)
    assert decider.memory.yielding_to[1] == -1


@pytest.mark.parametrize("solver", ["exact", "osqp"])
def test_two_pairs_pass_a_door_both_ways(solver):
    """The robot in a 0.7 m door has the way; the one facing it gets off its line, and a side whose way
    closes on the disc it touches does not count (the rows would hold it still): it backs out of the door
    along the line instead. Before, it aimed at that side, the robot behind it gave way too, and 1 of 4
    arrived in 40 s."""
    from tests.test_passages import DOOR as WALLS

    robots = ''.join(f'<robot name="{n}" pos="{x} {y}" yaw="{yaw}" goal="{-x} {y}"/>' for n, x, y, yaw in (
        ("e0", -2.0, -0.4, 0.0), ("e1", -2.0, 0.4, 0.0), ("w0", 2.0, -0.4, np.pi), ("w1", 2.0, 0.4, np.pi)))
    text = scenario_xml(robots, world=WALLS, controller=f'safety_radius="0.3" solver="{solver}"', head='duration="40"')
    result = run(scenario.loads(text), world="unicycle")
    m = result.metrics
    assert m["n_reached"] == 4 and m["collisions"] == 0 and m["obstacle_collisions"] == 0, m
    assert np.abs(result.recording.pose[:, :, 1]).max() < 2.0  # all four through the door, none round the wall


def test_an_agent_at_an_unknown_place_brakes_the_robot_and_is_counted():
    """A reading with no position (NaN) could be anywhere: the robot takes the braking input, which
    every row admits, the step counts as relaxed and the reading as unknown."""
    from mjnav.controllers import make_controller
    from mjnav.controllers.base import Observation, Status

    robot = scenario.loads(SWAP.format(extra="", radius=1.5)).robots[0]
    controller = make_controller(robot.body, robot.controller.settings(), 0.02)
    step = robot.body.max_acceleration * 0.02

    def observe(position):
        return Observation(time=0.0, pose=np.array([0.0, 0.0, 0.0]), velocity=np.array([0.3, 0.0]),
                           goal=np.array([3.0, 0.0]), neighbor_ids=np.array([1]),
                           neighbor_positions=np.array([position]), neighbor_velocities=np.array([[0.0, 0.0]]),
                           neighbor_clearance=np.array([SAFETY_RADIUS]), neighbor_cooperative=np.array([True]),
                           neighbor_headings=np.array([np.pi]), robot_id=0)

    for _ in range(10):  # up to speed with the neighbour far away
        free = controller.decide(observe([5.0, 3.0]))
    assert free.status == Status.SOLVED and free.v > 5 * step
    blind = controller.decide(observe([np.nan, np.nan]))
    assert blind.status == Status.RELAXED and blind.unknown_readings == 1
    assert blind.v == pytest.approx(free.v - step) and blind.omega == pytest.approx(free.omega)
