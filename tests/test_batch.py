"""The vectorised decision path (solver="exact", one call per group) against the per-robot OSQP reference."""

import numpy as np
import pytest

from mjnav import scenario
from mjnav.controllers import kernels, make_controller, smallqp
from mjnav.controllers.base import FAILED, RELAXED, Observation, Observations
from mjnav.controllers.ma_clf_qp_batch import MaClfQpBatch
from mjnav.controllers.qp import QPWorkspace
from tests.conftest import run, scenario_xml

PERIOD = 0.02
SAMPLES = 10_000
U_TOLERANCE = 1e-5  # rad/s, on the paper's inputs (u1, u2)


def spec(controller: str = ""):
    scn = scenario.loads(scenario_xml('<robot name="a" pos="0 0" goal="1 0"/>', controller=controller))
    return scn.robots[0]


def random_observation(rng: np.random.Generator) -> tuple[Observation, np.ndarray]:
    """A random situation: pose, goal, up to 8 neighbours (some movers, some unknown), a previous command."""
    pose = np.array([*rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi)])
    goal = pose[:2] + rng.uniform(-3, 3, 2)
    k = int(rng.integers(0, 9))
    bearing = rng.uniform(-np.pi, np.pi, k)
    distance = rng.uniform(0.3, 1.8, k)
    positions = pose[:2] + distance[:, None] * np.column_stack([np.cos(bearing), np.sin(bearing)])
    velocities = rng.uniform(-0.6, 0.6, (k, 2))
    velocities[rng.random(k) < 0.05] = np.nan  # a held reading: velocity unknown
    headings = rng.uniform(-np.pi, np.pi, k)
    rates = rng.uniform(-3, 3, k)
    movers = rng.random(k) < 0.2
    headings[movers], rates[movers] = np.nan, np.nan
    wheels = rng.uniform(-20, 20, 2) * rng.uniform(0, 1)  # within max_wheel_speed
    u_prev = np.array([wheels[0] + wheels[1], wheels[0] - wheels[1]])
    heading = np.array([np.cos(pose[2]), np.sin(pose[2])])
    own_speed = 0.033 * u_prev[0] / 2
    obs = Observation(
        time=0.0, pose=pose, velocity=own_speed * heading + rng.normal(0, 0.02, 2), goal=goal,
        neighbor_ids=np.arange(1, k + 1), neighbor_positions=positions, neighbor_velocities=velocities,
        neighbor_cooperative=~movers, neighbor_headings=headings, neighbor_yaw_rates=rates,
        yaw_rate=float(0.033 * u_prev[1] / 0.16 + rng.normal(0, 0.1)), neighbor_age=rng.uniform(0, 0.05, k),
        position_error=0.02 * float(rng.random() < 0.5), velocity_error=0.05 * float(rng.random() < 0.5))
    return obs, u_prev


@pytest.mark.slow
def test_batched_decisions_match_the_osqp_reference_on_10000_random_observations():
    rng = np.random.default_rng(7)
    robot = spec()
    settings = robot.controller.settings()
    reference = make_controller(robot.body, {**settings, "solver": "osqp"}, PERIOD)
    samples = [random_observation(rng) for _ in range(SAMPLES)]
    batch = MaClfQpBatch([make_controller(robot.body, settings, PERIOD) for _ in range(SAMPLES)])
    batch.u_prev = np.array([u for _, u in samples])
    decided, _ = batch.decide(Observations.stack([obs for obs, _ in samples]))
    R, L = robot.body.wheel_radius, robot.body.track_width
    worst, statuses, osqp_gave_up = 0.0, 0, 0
    for k, (obs, u_prev) in enumerate(samples):
        reference.reset()
        reference.u_prev = u_prev.copy()
        expected = reference.decide(obs)
        # the fallback QP is feasible by construction; OSQP sometimes gives up on it (the reference
        # then commands the least-violating input), the exact solver never does
        gave_up = expected.status == FAILED and decided.status[k] == RELAXED
        osqp_gave_up += gave_up
        statuses += expected.status != decided.status[k] and not gave_up
        u_ref = np.array([2 * expected.v / R, L * expected.omega / R])
        u_new = np.array([2 * decided.v[k] / R, L * decided.omega[k] / R])
        worst = max(worst, float(np.abs(u_ref - u_new).max()))
    assert statuses == 0
    assert osqp_gave_up <= SAMPLES // 1000
    assert worst < U_TOLERANCE
    assert 0.05 < np.mean(decided.status == RELAXED) < 0.5  # both the QP and its fallback are exercised


@pytest.mark.skipif(not kernels.AVAILABLE, reason="the compiled rows need numba")
@pytest.mark.parametrize("reciprocity", ["share", "split"])
def test_the_compiled_loops_match_their_numpy_versions(reciprocity):
    rng = np.random.default_rng(11)
    robot = spec()
    settings = {**robot.controller.settings(), "reciprocity": reciprocity}
    samples = [random_observation(rng) for _ in range(3000)]
    for obs, _ in samples[::50]:  # a neighbour at an unknown place: the robot is blind
        if len(obs.neighbor_positions):
            obs.neighbor_positions[0] = np.nan
    batch = MaClfQpBatch([make_controller(robot.body, settings, PERIOD) for _ in samples])
    batch.u_prev = np.array([u for _, u in samples])
    obs = Observations.stack([o for o, _ in samples])
    heading = np.column_stack([np.cos(obs.pose[:, 2]), np.sin(obs.pose[:, 2])])
    p0 = obs.pose[:, :2] + batch.l_a[:, None] * heading
    jac = PERIOD * batch.jacobian(obs.pose[:, 2], batch.l_a)
    compiled = batch.reciprocal_rows(obs, p0, jac)
    numpy_rows = batch.reciprocal_rows_numpy(obs, p0, jac)
    for got, expected in zip(compiled, numpy_rows, strict=True):
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)
    _, rhs, valid, _, blind = numpy_rows
    guarded = valid & (rhs > -np.inf)
    assert blind.sum() >= 20 and guarded.mean() > 0.3  # unknown positions and every kind of row are exercised
    blockers = obs.neighbor_positions + rng.normal(0, 0.3, obs.neighbor_positions.shape)
    targets = obs.goal + rng.normal(0, 0.5, obs.goal.shape)
    r_eff = batch.safety + batch.l_aim
    np.testing.assert_allclose(kernels.blocking_weight(obs.pose[:, :2], targets, blockers, obs.valid, batch.tie_range,
                                                       r_eff),
                               batch.blocking_weight_numpy(obs.pose[:, :2], targets, blockers, obs.valid, r_eff),
                               rtol=1e-12, atol=1e-12)
    decided, _ = batch.decide(obs)
    batch.reset()
    batch.u_prev = np.array([u for _, u in samples])
    batch.use_kernel = False
    again, _ = batch.decide(obs)
    np.testing.assert_allclose(decided.v, again.v, atol=1e-9)
    np.testing.assert_allclose(decided.omega, again.omega, atol=1e-9)
    assert np.array_equal(decided.status, again.status)


def test_the_exact_solver_matches_osqp_on_random_polygons():
    rng = np.random.default_rng(3)
    n, m = 2000, 12
    angle = rng.uniform(0, 2 * np.pi, (n, m))
    G = np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    H = rng.uniform(-2, 10, (n, m))
    c_angle = rng.uniform(0, 2 * np.pi, n)
    c, b = np.column_stack([np.cos(c_angle), np.sin(c_angle)]), rng.uniform(-15, 5, n)
    u, slack, ok = smallqp.solve(G, H, c, b, 100.0)
    u_np, _, ok_np = smallqp.solve(G, H, c, b, 100.0, use_numba=False)
    assert np.array_equal(ok, ok_np) and np.allclose(u[ok], u_np[ok], atol=1e-12)
    pattern = np.ones((m + 2, 3), dtype=bool)
    pattern[:m, 2] = pattern[m + 1, :2] = False
    qp = QPWorkspace(np.diag([2.0, 2.0, 0.0]), pattern, eps_abs=1e-7, eps_rel=1e-7)
    assert 0.2 < ok.mean() < 0.9  # both kinds are exercised
    for k in range(n):
        A = np.zeros((m + 2, 3))
        A[:m, :2], A[m, :2], A[m, 2], A[m + 1, 2] = G[k], c[k], -1.0, 1.0
        lower = np.concatenate([np.full(m + 1, -np.inf), [0.0]])
        upper = np.concatenate([H[k], [b[k], np.inf]])
        result = qp.solve(A, lower, upper, np.array([0.0, 0.0, 100.0]))
        margin = np.max(G[k] @ result.x[:2] - H[k]) if result.solved else None
        if margin is not None and abs(margin) < 1e-6 and not ok[k]:
            continue  # OSQP's tolerance accepts a point the exact test rejects: on the boundary of feasibility
        assert result.solved == ok[k]
        if ok[k]:
            assert np.allclose(result.x[:2], u[k], atol=1e-6)
            assert slack[k] == pytest.approx(max(result.x[2], 0.0), abs=1e-5)


@pytest.mark.slow
@pytest.mark.parametrize(("scene", "world"), [("swap_2", "mujoco"), ("crossing", "unicycle")])
def test_batched_and_reference_paths_agree_on_whole_scenes(scene, world):
    """Same arrivals and contacts (timings drift apart: 1e-6 rad/s differences grow in a crowd)."""
    from mjnav import load_scenario

    results = {solver: run(load_scenario(scene, {"solver": solver}), world=world).metrics
               for solver in ("exact", "osqp")}
    keys = ("n_reached", "collisions", "safety_violations", "obstacle_collisions")
    assert {k: results["exact"][k] for k in keys} == {k: results["osqp"][k] for k in keys}
    assert results["exact"]["n_reached"] == results["exact"]["n_robots"]


def test_a_group_mixing_batched_and_reference_robots_decides_each_its_own_way():
    """Robots of one controller type split into the vectorised group and the per-robot reference."""
    from mjnav.controllers.base import EachAlone, Split
    from mjnav.simulation import Simulation

    text = scenario_xml('<robot name="a" pos="-1 0" goal="1 0"/>'
                        '<robot name="b" pos="1 0.05" goal="-1 0" solver="osqp"/>'
                        '<robot name="c" pos="0 -1" goal="0 1" preset="paper"/>', head='duration="12"')
    sim = Simulation(scenario.loads(text), world="unicycle")
    result = sim.run()
    ((_, decider),) = sim.groups
    assert isinstance(decider, Split)
    kinds = {type(part).__name__: list(part_rows) for part_rows, part in decider.parts}
    assert kinds == {"MaClfQpBatch": [0], "EachAlone": [1, 2]} and isinstance(decider.parts[1][1], EachAlone)
    assert result.metrics["n_reached"] == 3 and result.metrics["collisions"] == 0
    assert np.all(result.recording.decide_us > 0)
