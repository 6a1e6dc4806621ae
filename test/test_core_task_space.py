"""Task space (4)-(7) on the paper's rotating surface: r' = J_q q' + v_t, the total
derivatives J_q' and v_t', Property 2 (H' - 2 C_r skew), and (6) against (1)."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from core_support import PAPER_URDF
from vsa_controller.robot_model import RobotModel
from vsa_controller.surfaces import RotatingPlane, StaticPlanes
from vsa_controller.task_space import ModelErrorBounds, jacobians, task_space, transform

H_FD = 1e-6
#: Central differences of smooth functions with step H_FD: truncation O(H_FD^2), round-off
#: O(eps / H_FD) ~ 1e-10 relative; 1e-6 absolute is far above both, far below the terms.
ATOL_FD = 1e-6
ATOL_EXACT = 1e-10

RM = RobotModel(str(PAPER_URDF), ['joint1', 'joint2'], 'tool', gravity=(0.0, -9.81, 0.0))
S = RotatingPlane()
NO_BOUNDS = ModelErrorBounds(np.zeros(2), np.zeros(2), np.zeros(2), np.array([0.2]))


def q_of_t(t):
    """A smooth joint trajectory through the task region, and its derivatives."""
    w = np.array([1.3, 2.1])
    q = np.array([0.67, -2.1]) + np.array([0.2, 0.3]) * np.sin(w * t)
    qd = np.array([0.2, 0.3]) * w * np.cos(w * t)
    qdd = -np.array([0.2, 0.3]) * w ** 2 * np.sin(w * t)
    return q, qd, qdd


def terms(t):
    q, qd, _ = q_of_t(t)
    js = RM.evaluate(q, qd)
    geo = S.evaluate(js.x, js.J @ qd, t)
    return q, qd, js, geo


@pytest.mark.parametrize('t', [0.0, 0.37, 1.1, 2.5, 3.3])
def test_r_dot_equals_J_q_q_dot_plus_v_t(t):
    q, qd, js, geo = terms(t)
    J_q, _ = jacobians(js, geo)

    def r(tt):
        return S.evaluate(RM.tool_pose(q_of_t(tt)[0])[0], np.zeros(2), tt).r

    assert_allclose((r(t + H_FD) - r(t - H_FD)) / (2 * H_FD), J_q @ qd + geo.v_t, atol=ATOL_FD)
    assert np.linalg.norm(geo.v_t) > 1e-4 or t == 0.0  # the moving surface contributes


@pytest.mark.parametrize('t', [0.37, 1.1, 2.5])
def test_total_derivatives_of_J_q_and_v_t(t):
    _, _, js, geo = terms(t)
    J_q_dot = jacobians(js, geo)[1]

    def Jq(tt):
        return jacobians(*terms(tt)[2:])[0]

    def vt(tt):
        return terms(tt)[3].v_t

    assert_allclose((Jq(t + H_FD) - Jq(t - H_FD)) / (2 * H_FD), J_q_dot, atol=ATOL_FD)
    assert_allclose((vt(t + H_FD) - vt(t - H_FD)) / (2 * H_FD), geo.v_t_dot, atol=ATOL_FD)


@pytest.mark.parametrize('t', [0.37, 1.1, 2.5])
def test_property_2_H_dot_minus_2C_r_is_skew(t):
    def H_of(tt):
        _, qd, js, geo = terms(tt)
        return task_space(js, geo, qd, NO_BOUNDS).H
    ts = task_space(*terms(t)[2:], terms(t)[1], NO_BOUNDS)
    N = (H_of(t + H_FD) - H_of(t - H_FD)) / (2 * H_FD) - 2 * ts.C_r
    assert_allclose(N + N.T, 0.0, atol=ATOL_FD)
    assert np.abs(N).max() > 1e-3


@pytest.mark.parametrize('t', [0.2, 1.7, 3.1])
def test_task_space_dynamics_6_equal_joint_space_dynamics_1(t):
    """For any tau and contact force F, q'' from (1) gives r'' satisfying (6) with
    T_r = J_q^-T tau, and tau = J_q^T T_r."""
    q, qd, _ = q_of_t(t)
    js = RM.evaluate(q, qd)
    geo = S.evaluate(js.x, js.J @ qd, t)
    ts = task_space(js, geo, qd, NO_BOUNDS)
    tau = np.array([3.0, -1.5])
    F = np.array([-4.0, 2.5])
    qdd = np.linalg.solve(js.M, tau - js.C @ qd - js.G - js.J.T @ F)
    r_ddot = ts.J_q @ qdd + ts.J_q_dot @ qd + geo.v_t_dot
    T_r = np.linalg.solve(ts.J_q.T, tau)
    F_r = np.linalg.solve(geo.J_r.T, F)
    assert_allclose(ts.H @ r_ddot + ts.C_r @ ts.r_dot + ts.G_r + ts.F_t + F_r, T_r, atol=ATOL_EXACT)
    assert_allclose(ts.J_q.T @ T_r, tau, atol=ATOL_EXACT)


def test_paper_L_r_and_delta_Lr_on_the_rotating_plane():
    q, qd, js, geo = terms(0.8)
    ts = task_space(js, geo, qd, NO_BOUNDS)
    assert_allclose(ts.L_r, [[1.0], [0.0]], atol=ATOL_EXACT)
    assert_allclose(ts.delta_Lr, [[0.0], [0.2]], atol=ATOL_EXACT)


def test_true_task_space_errors_lie_inside_the_bounds_along_a_trajectory():
    rm = RobotModel(str(PAPER_URDF), ['joint1', 'joint2'], 'tool', gravity=(0.0, -9.81, 0.0),
                    inertia_scale={'link1': 0.8, 'link2': 0.8, 'tool': 0.0},
                    inertia_uncertainty={'link1': 0.3, 'link2': 0.3, 'tool': 1.0})
    for t in np.linspace(0.0, 4.0, 41):
        q, qd, _ = q_of_t(t)
        js = rm.evaluate(q, qd)
        geo = S.evaluate(js.x, js.J @ qd, t)
        ts = task_space(js, geo, qd, NO_BOUNDS)
        H, C_r, G_r, F_t = transform(*rm.dynamics(q, qd, scale=np.ones(3)), ts.J_q, ts.J_q_dot, ts.J_q_inv,
                                     geo.v_t, geo.v_t_dot)
        assert np.all(np.abs(H - ts.H) <= ts.delta_H + ATOL_EXACT)
        assert np.all(np.abs(C_r - ts.C_r) <= ts.delta_C + ATOL_EXACT)
        assert np.all(np.abs(G_r - ts.G_r) <= ts.delta_G + ATOL_EXACT)
        assert np.all(np.abs(F_t - ts.F_t) <= ts.delta_Ft + ATOL_EXACT)


def test_two_planes_meeting_in_an_edge_for_a_spatial_arm():
    from vsa_shared.paths import SOURCE_ROOT
    rm = RobotModel(str(SOURCE_ROOT / 'urdf' / 'three_joint_arm.urdf'), ['yaw', 'shoulder', 'elbow'], 'tool',
                    gravity=(0, 0, -9.81), workspace_axes='xyz')
    s2 = np.sqrt(0.5)
    planes = StaticPlanes(normals=[[0.0, 0.0, 1.0], [-s2, s2, 0.0]], tangents=[[s2, s2, 0.0]],
                          origin=[0.3, 0.1, 0.2])
    q, qd = np.array([0.3, 0.4, -0.9]), np.array([0.2, -0.1, 0.3])
    js = rm.evaluate(q, qd)
    geo = planes.evaluate(js.x, js.J @ qd, 0.0)
    ts = task_space(js, geo, qd, ModelErrorBounds(np.zeros(3), np.zeros(3), np.zeros(3), np.array([0.3, 0.3])))
    assert ts.L_r.shape == (3, 2) and ts.delta_Lr.shape == (3, 2)
    assert_allclose(ts.L_r, [[1, 0], [0, 1], [0, 0]], atol=ATOL_EXACT)
    # friction of either plane lies along its tangent plane: bounded only in the other directions
    assert_allclose(ts.delta_Lr[0, 0], 0.0, atol=ATOL_EXACT)
    assert_allclose(ts.delta_Lr[1, 1], 0.0, atol=ATOL_EXACT)
    assert_allclose(ts.delta_Lr[2], [0.3, 0.3], atol=ATOL_EXACT)
    with pytest.raises(ValueError, match='unit'):
        StaticPlanes([[0.0, 0.0, 2.0]], [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], [0, 0, 0])
