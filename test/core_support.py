"""Helpers for the core's tests: the paper arm's nominal values read straight from the URDF
(independently of Pinocchio), a closed-form inverse kinematics, and an ideal truth plant
(the joint-space model with the true parameters and the contact law (8), (35))."""
from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from vsa_controller.controller import Measurement, VSAController
from vsa_controller.gains import Gains
from vsa_shared.paths import SOURCE_ROOT

PAPER_URDF = SOURCE_ROOT / 'urdf' / 'two_link_arm.urdf'


@dataclass(frozen=True)
class TwoLinkParams:
    """Closed-form two-link parameters: link 2 includes the rigidly attached tool."""

    base: np.ndarray
    l1: float
    l2: float
    m1: float
    lc1: float
    I1: float
    m2: float
    lc2: float
    I2: float


def two_link_params() -> TwoLinkParams:
    """m, COM distance and Izz about the COM of each link, from the URDF text."""
    root = ET.parse(PAPER_URDF).getroot()

    def inertial(link):
        el = root.find(f"link[@name='{link}']/inertial")
        return (float(el.find('mass').get('value')), float(el.find('origin').get('xyz').split()[0]),
                float(el.find('inertia').get('izz')))

    def joint_x(name):
        return np.array([float(v) for v in root.find(f"joint[@name='{name}']/origin").get('xyz').split()])

    m1, lc1, I1 = inertial('link1')
    m2a, lc2a, I2a = inertial('link2')
    mt, lct_local, It = inertial('tool')
    l1, l2 = joint_x('joint2')[0], joint_x('tool_joint')[0]
    lct = l2 + lct_local
    m2 = m2a + mt
    lc2 = (m2a * lc2a + mt * lct) / m2
    I2 = I2a + m2a * (lc2a - lc2) ** 2 + It + mt * (lct - lc2) ** 2
    return TwoLinkParams(joint_x('world_to_base')[:2], l1, l2, m1, lc1, I1, m2, lc2, I2)


def closed_form_dynamics(p: TwoLinkParams, q, qd, g_in_plane: np.ndarray):
    """M, C (Christoffel), G of the planar two-link arm; gravity g (2,) in the plane."""
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    M12 = p.I2 + p.m2 * (p.lc2 ** 2 + p.l1 * p.lc2 * c2)
    M = np.array([[p.I1 + p.m1 * p.lc1 ** 2 + p.I2 + p.m2 * (p.l1 ** 2 + p.lc2 ** 2 + 2 * p.l1 * p.lc2 * c2), M12],
                  [M12, p.I2 + p.m2 * p.lc2 ** 2]])
    h = -p.m2 * p.l1 * p.lc2 * s2
    C = np.array([[h * qd[1], h * (qd[0] + qd[1])], [-h * qd[0], 0.0]])
    # G = dU/dq with U = -m g . p_com
    a1, a12 = q[0], q[0] + q[1]
    d_com1 = np.array([[-np.sin(a1), 0.0], [np.cos(a1), 0.0]]) * p.lc1
    d_com2 = (np.array([[-np.sin(a1), 0.0], [np.cos(a1), 0.0]]) * p.l1
              + np.array([[-np.sin(a12), -np.sin(a12)], [np.cos(a12), np.cos(a12)]]) * p.lc2)
    G = -(p.m1 * d_com1.T @ g_in_plane + p.m2 * d_com2.T @ g_in_plane)
    return M, C, G


def paper_initial_q(r_f: float = -0.0002, r_p: float = 0.0, phi: float = np.pi / 4) -> np.ndarray:
    """Closed-form IK (elbow q2 < 0) of the paper arm to the task point (r_f, r_p) at phi."""
    p = two_link_params()
    x = r_p * np.array([np.cos(phi), np.sin(phi)]) + r_f * np.array([-np.sin(phi), np.cos(phi)])
    dx = x - p.base
    d = np.linalg.norm(dx)
    q2 = -np.arccos((d * d - p.l1 ** 2 - p.l2 ** 2) / (2 * p.l1 * p.l2))
    q1 = np.arctan2(dx[1], dx[0]) - np.arctan2(p.l2 * np.sin(q2), p.l1 + p.l2 * np.cos(q2))
    return np.array([q1, q2])


@dataclass
class IdealPlant:
    """The true arm (per-body scales 1) on the paper's surface: contact (8) with stiffness
    k_e and offset r_fe, Coulomb friction (35) regularised with tanh(v / v_eps), optional
    joint torque disturbance. Semi-implicit Euler with step h."""

    ctrl: VSAController
    k_e: float = 5000.0
    r_fe: float = 0.0008
    mu: float = 0.2
    v_eps: float = 1e-3
    h: float = 0.0005
    disturbance: float = 0.0

    def contact(self, q, qd, t):
        x, _ = self.ctrl.model.tool_pose(q)
        J = self.ctrl.model.kinematics(q, qd)[1]
        geo = self.ctrl.surface.evaluate(x, J @ qd, t)
        r_dot = geo.J_r @ (J @ qd) + geo.v_t
        f_n = min(0.0, self.k_e * (geo.r[0] - self.r_fe))
        f_t = self.mu * abs(f_n) * np.tanh(r_dot[1] / self.v_eps)
        F = geo.N[:, 0] * f_n + geo.J_r[1] * f_t
        return f_n, F, J

    def advance(self, q, qd, t, tau, duration):
        for _ in range(int(round(duration / self.h))):
            _, F, J = self.contact(q, qd, t)
            M, C, G = self.ctrl.model.dynamics(q, qd, scale=np.ones(len(self.ctrl.model.body_names)))
            f_dist = self.disturbance * np.sin(2 * np.pi * 1.5 * t) * np.ones_like(q)
            qdd = np.linalg.solve(M, tau - C @ qd - G - J.T @ F - f_dist)
            qd = qd + self.h * qdd
            q = q + self.h * qd
            t += self.h
        return q, qd, t


def run_closed_loop(ctrl: VSAController, gains: Gains, duration: float, plant: IdealPlant | None = None):
    """The discrete controller (sample ctrl.T, zero-order hold) on the ideal plant; returns
    arrays of t, e_p, e_f, f_n, beta_hat, tau and the list of diagnostics."""
    plant = plant or IdealPlant(ctrl)
    q, qd, t = paper_initial_q(), np.zeros(2), 0.0
    state = ctrl.initial_state(gains)
    rows, diags = [], []
    for _ in range(int(round(duration / ctrl.T))):
        f_n, _, _ = plant.contact(q, qd, t)
        res = ctrl.step(gains, state, Measurement(t, q, qd, np.array([f_n])))
        diags.append(res.diagnostics)
        rows.append((t, res.diagnostics.e_p[0], res.diagnostics.e_f[0], f_n, state.beta_hat[0], *res.tau))
        state = res.state
        q, qd, t = plant.advance(q, qd, t, res.tau, ctrl.T)
    return np.array(rows), diags
