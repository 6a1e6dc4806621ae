"""Beyond the paper: n = 3 joints, m = 2 surfaces. The spatial arm presses into two planes
meeting in an edge (a floor and a wall) and slides along the edge, with the diagonal
(k = 2) and the full symmetric (k = 3) compliance parameterisations (15), on an ideal
truth plant with a coupled environment stiffness K_e."""
import numpy as np
import pytest

from vsa_controller.config import build
from vsa_controller.controller import Measurement

T = 0.0005          # the light spatial arm carries gravity in its plane of motion: with the
SUBSTEPS = 2        # bounds below its boundary-layer loop needs a 2 kHz sample (see README)
DURATION = 2.0
R_FE = np.array([0.0008, 0.0008])
MU = 0.2


def params(kind: str) -> dict:
    p = {
        'robot_description_file': 'package://vsa_control/urdf/three_joint_arm.urdf',
        'joints': ['yaw', 'shoulder', 'elbow'], 'workspace_axes': 'xyz', 'gravity': [0.0, 0.0, -9.81],
        'model_bodies': ['turret', 'upper_arm', 'forearm', 'tool'],
        'inertia_scale': [0.9, 0.9, 0.9, 0.0], 'inertia_uncertainty': [0.2, 0.2, 0.2, 1.0],
        'surface.type': 'static_planes', 'surface.m': 2, 'surface.normals': [0, 0, 1, -1, 0, 0],
        'surface.tangents': [0, 1, 0], 'surface.origin': [0.45, 0.0, 0.05],
        'r_pd.offset': [0.05], 'r_pd.amplitude': [-0.05], 'r_pd.omega': [0.5 * np.pi], 'r_pd.phase': [0.0],
        'f_nd.offset': [-10.0, -8.0], 'f_nd.amplitude': [5.0, 3.0], 'f_nd.omega': [np.pi, 0.5 * np.pi],
        'f_nd.phase': [0.0, 0.0], 'K_f_parameterization': kind, 'sample_time': T,
        'K_s': [100.0] * 3, 'epsilon': [1.0] * 3, 'D_f': [0.02, 0.02], 'D_p': [20.0], 'Delta': [0.01, 0.01, 0.015],
        'joint_viscous_bound': [0.0] * 3, 'joint_coulomb_bound': [0.0] * 3, 'disturbance_bound': [0.0] * 3,
        'mu_max': [MU, MU], 'K_e_hat': [500.0, 500.0], 'delta_Ke': [5000.0, 5000.0],
    }
    if kind == 'diagonal':
        p.update(Gamma=[0.01, 0.01], beta_hat_0=[0.002, 0.002], beta_min=[1e-5, 1e-5], beta_max=[0.01, 0.01])
    else:
        p.update(Gamma=[0.01] * 3, beta_hat_0=[0.002, 0.0, 0.002], beta_min=[1e-5, -0.005, 1e-5],
                 beta_max=[0.01, 0.005, 0.01])
    return p


@pytest.mark.parametrize('kind, K_e', [('diagonal', np.diag([5000.0, 4000.0])),
                                       ('full', np.array([[5000.0, 1000.0], [1000.0, 4000.0]]))])
def test_spatial_arm_tracks_two_normal_forces_and_the_edge(kind, K_e):
    ctrl, gains = build(params(kind))
    model, S = ctrl.model, ctrl.surface
    assert (ctrl.dims.n, ctrl.dims.m, ctrl.dims.k) == (3, 2, 2 if kind == 'diagonal' else 3)
    K_f = np.linalg.inv(K_e)
    ones = np.ones(len(model.body_names))

    def contact(q, qd):
        x, _ = model.tool_pose(q)
        J = model.kinematics(q, qd)[1]
        geo = S.evaluate(x, J @ qd, 0.0)
        f_n = np.minimum(0.0, K_e @ (geo.r[:2] - R_FE))
        f_t = MU * np.abs(f_n).sum() * np.tanh(geo.J_r[2] @ (J @ qd) / 5e-3)
        return f_n, geo.N @ f_n + geo.J_r[2] * f_t, J

    # start still at the point where f_n(0) = f_nd(0), on the edge (r_p = 0)
    x_goal = S.origin + np.linalg.solve(S.J_r, np.r_[K_f @ ctrl.f_nd(0.0)[0] + R_FE, 0.0])
    q = np.array([0.0, 0.6, -1.2])
    for _ in range(50):
        q = q + np.linalg.solve(model.kinematics(q, np.zeros(3))[1], x_goal - model.tool_pose(q)[0])
    qd, t, state, rows = np.zeros(3), 0.0, ctrl.initial_state(gains), []
    for _ in range(int(round(DURATION / T))):
        f_n = contact(q, qd)[0]
        res = ctrl.step(gains, state, Measurement(t, q, qd, f_n))
        d = res.diagnostics
        assert not (d.fault or d.saturated)
        rows.append(np.r_[t, d.e_p, d.e_f, f_n])
        state = res.state
        for _ in range(SUBSTEPS):
            _, F, J = contact(q, qd)
            M, C, G = model.dynamics(q, qd, scale=ones)
            qd = qd + T / SUBSTEPS * np.linalg.solve(M, res.tau - C @ qd - G - J.T @ F)
            q = q + T / SUBSTEPS * qd
            t += T / SUBSTEPS
    L = np.array(rows)
    assert np.all(L[:, 4:6] < 0)                                     # both contacts kept
    assert np.abs(L[:, 1]).max() < gains.Delta[2] / gains.D_p[0, 0]   # |e_p| <= Delta_p / D_p
    late = L[:, 0] > 0.5
    assert np.all(np.abs(L[late, 2:4]).max(axis=0) < gains.Delta[:2] / np.diag(gains.D_f))
    # the diagonal compliances move from 0.002 toward the truth
    P = ctrl.parameterization
    diag_hat = np.diag(P.K_f(state.beta_hat))
    assert np.all(np.abs(diag_hat - np.diag(K_f)) < 0.7 * np.abs(np.diag(P.K_f(gains.beta_hat_0)) - np.diag(K_f)))
