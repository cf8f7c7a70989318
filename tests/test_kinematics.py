import numpy as np
import pytest

from mjnav import kinematics


def test_wheel_map_round_trip():
    rng = np.random.default_rng(1)
    v, omega = rng.uniform(-1, 1, 100), rng.uniform(-3, 3, 100)
    w_r, w_l = kinematics.unicycle_to_wheels(v, omega, 0.033, 0.16)
    v2, omega2 = kinematics.wheels_to_unicycle(w_r, w_l, 0.033, 0.16)
    np.testing.assert_allclose(v2, v, atol=1e-12)
    np.testing.assert_allclose(omega2, omega, atol=1e-12)


def test_wheel_map_known_values():
    # straight: equal wheels; spin: opposite wheels; v = R (w_r + w_l) / 2, omega = R (w_r - w_l) / L
    assert kinematics.unicycle_to_wheels(0.33, 0.0, 0.033, 0.16) == pytest.approx((10.0, 10.0))
    w_r, w_l = kinematics.unicycle_to_wheels(0.0, 1.0, 0.033, 0.16)
    assert w_r == pytest.approx(0.08 / 0.033) and w_l == pytest.approx(-0.08 / 0.033)


def test_paper_inputs_are_the_same_map():
    w_r, w_l = 7.0, 3.0
    v, omega = kinematics.wheels_to_unicycle(w_r, w_l, 0.05, 0.3)
    assert kinematics.paper_inputs_to_unicycle(w_r + w_l, w_r - w_l, 0.05, 0.3) == pytest.approx((v, omega))
    g = kinematics.input_matrix(0.7, 0.05, 0.3)
    rates = g @ np.array([w_r + w_l, w_r - w_l])
    assert rates == pytest.approx([v * np.cos(0.7), v * np.sin(0.7), omega])


@pytest.mark.parametrize("v,omega", [(0.5, 0.0), (0.4, 1.3), (0.0, 2.0), (-0.3, -0.7)])
def test_integrate_arc_matches_fine_euler(v, omega):
    pose = np.array([0.3, -0.2, 0.4])
    exact = kinematics.integrate_arc(pose, v, omega, 2.0)
    fine = pose.copy()
    for _ in range(200_000):
        fine = fine + 1e-5 * np.array([v * np.cos(fine[2]), v * np.sin(fine[2]), omega])
    np.testing.assert_allclose(exact, fine, atol=1e-5)


def test_point_jacobian_matches_finite_differences():
    pose, d, eps = np.array([0.2, 0.1, 1.1]), 0.1, 1e-6
    jac = kinematics.point_jacobian(pose[2], d)
    for k in range(3):
        step = np.zeros(3)
        step[k] = eps
        fd = (kinematics.lookahead_point(pose + step, d) - kinematics.lookahead_point(pose - step, d)) / (2 * eps)
        np.testing.assert_allclose(jac[:, k], fd, atol=1e-8)
