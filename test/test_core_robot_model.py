"""Robot model (1) from the URDF: Pinocchio against the closed-form two-link dynamics,
skew-symmetry of M' - 2C, kinematics against finite differences, and the bounds (10)."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from core_support import PAPER_URDF, closed_form_dynamics, two_link_params
from vsa_controller.robot_model import RobotModel

#: Pinocchio and the closed form are both exact: only floating-point round-off separates them.
ATOL_EXACT = 1e-10
#: Central differences with step H_FD have an O(H_FD^2) truncation error.
H_FD = 1e-6
ATOL_FD = 1e-6

rng = np.random.default_rng(1994)
STATES = [(rng.uniform(-np.pi, np.pi, 2), rng.uniform(-3, 3, 2)) for _ in range(20)]


def model(**kw) -> RobotModel:
    return RobotModel(str(PAPER_URDF), ['joint1', 'joint2'], 'tool', **kw)


@pytest.mark.parametrize('q, qd', STATES)
def test_pinocchio_equals_closed_form_two_link(q, qd):
    g = np.array([0.0, -9.81])  # in-plane gravity, so that G is not trivially zero
    rm = model(gravity=(0.0, -9.81, 0.0))
    M, C, G = rm.dynamics(q, qd, scale=np.ones(3))
    Mc, Cc, Gc = closed_form_dynamics(two_link_params(), q, qd, g)
    assert_allclose(M, Mc, atol=ATOL_EXACT)
    assert_allclose(C, Cc, atol=ATOL_EXACT)
    assert_allclose(G, Gc, atol=ATOL_EXACT)


def test_horizontal_arm_has_no_gravity_torque():
    q, qd = STATES[0]
    _, _, G = model(gravity=(0.0, 0.0, -9.81)).dynamics(q, qd, scale=np.ones(3))
    assert_allclose(G, 0.0, atol=ATOL_EXACT)


@pytest.mark.parametrize('q, qd', STATES[:8])
def test_M_dot_minus_2C_is_skew_symmetric(q, qd):
    rm = model()
    M_dot = (rm.dynamics(q + H_FD * qd, qd)[0] - rm.dynamics(q - H_FD * qd, qd)[0]) / (2 * H_FD)
    N = M_dot - 2 * rm.dynamics(q, qd)[1]
    assert_allclose(N + N.T, 0.0, atol=ATOL_FD)
    assert np.abs(N).max() > 1e-3  # not trivially zero: the test can fail


@pytest.mark.parametrize('q, qd', STATES[:8])
def test_jacobian_and_its_derivative_match_finite_differences(q, qd):
    rm = model()
    x, J, J_dot, _ = rm.kinematics(q, qd)
    for i in range(2):
        e = np.eye(2)[i] * H_FD
        assert_allclose((rm.tool_pose(q + e)[0] - rm.tool_pose(q - e)[0]) / (2 * H_FD), J[:, i], atol=ATOL_FD)
    J_plus = rm.kinematics(q + H_FD * qd, qd)[1]
    J_minus = rm.kinematics(q - H_FD * qd, qd)[1]
    assert_allclose((J_plus - J_minus) / (2 * H_FD), J_dot, atol=ATOL_FD)
    p = two_link_params()
    tip = p.base + p.l1 * np.array([np.cos(q[0]), np.sin(q[0])]) + p.l2 * np.array([np.cos(q.sum()), np.sin(q.sum())])
    assert_allclose(x, tip, atol=ATOL_EXACT)


def test_joint_order_follows_the_joints_parameter():
    q, qd = STATES[3]
    a = model().dynamics(q, qd)
    b = RobotModel(str(PAPER_URDF), ['joint2', 'joint1'], 'tool').dynamics(q[::-1], qd[::-1])
    P = np.array([[0, 1], [1, 0]])
    assert_allclose(b[0], P @ a[0] @ P, atol=ATOL_EXACT)
    assert_allclose(b[1], P @ a[1] @ P, atol=ATOL_EXACT)


def test_estimate_is_the_scaled_sum_of_bodies():
    q, qd = STATES[5]
    rm = model(inertia_scale={'link1': 0.8, 'link2': 0.8, 'tool': 0.0})
    M_true = rm.dynamics(q, qd, scale=np.ones(3))[0]
    terms = rm.body_terms(q, qd)
    assert_allclose(rm.evaluate(q, qd).M, 0.8 * terms[0][0] + 0.8 * terms[1][0], atol=ATOL_EXACT)
    assert_allclose(sum(t[0] for t in terms), M_true, atol=ATOL_EXACT)
    assert rm.body_names == ('link1', 'link2', 'tool')


@pytest.mark.parametrize('q, qd', STATES)
def test_true_errors_lie_inside_joint_space_bounds(q, qd):
    rm = model(gravity=(0.0, -9.81, 0.0), inertia_scale={'link1': 0.8, 'link2': 0.8, 'tool': 0.0},
               inertia_uncertainty={'link1': 0.3, 'link2': 0.3, 'tool': 1.0})
    est = rm.evaluate(q, qd)
    M, C, G = rm.dynamics(q, qd, scale=np.ones(3))
    assert np.all(np.abs(M - est.M) <= est.delta_M + ATOL_EXACT)
    assert np.all(np.abs(C - est.C) <= est.delta_C + ATOL_EXACT)
    assert np.all(np.abs(G - est.G) <= est.delta_G + ATOL_EXACT)
    # and the bounds are not vacuous: an error outside them (scale 1.5) is caught
    M_bad = rm.dynamics(q, qd, scale=[1.5, 1.5, 1.0])[0]
    assert np.any(np.abs(M_bad - est.M) > est.delta_M)


@pytest.mark.parametrize('kwargs, field', [
    (dict(joints=['joint1']), 'joints'),
    (dict(joints=['joint1', 'nope']), 'joints'),
    (dict(tool_frame='hand'), 'tool_frame'),
    (dict(workspace_axes='xyz'), 'workspace_axes'),
    (dict(gravity=(0.0, float('nan'), 0.0)), 'gravity'),
    (dict(inertia_scale={'link9': 1.0}), 'inertia_scale'),
    (dict(inertia_uncertainty={'link1': -0.1}), 'inertia_uncertainty'),
])
def test_bad_model_configuration_is_refused_with_the_field_named(kwargs, field):
    args = dict(joints=['joint1', 'joint2'], tool_frame='tool')
    args.update(kwargs)
    with pytest.raises(ValueError, match=field):
        RobotModel(str(PAPER_URDF), **args)
