"""The compliant moving surface: the contact law (8), (35) alone, and the world pressing and
sliding on it with both contact models, checked against closed forms. No ROS."""
from __future__ import annotations

import numpy as np
import pybullet as p
import pytest
from numpy.testing import assert_allclose

from plant_models import TWO_LINK, PinocchioArm, cartesian_law
from vsa_plant_sim.config import SurfaceConfig, WorldConfig
from vsa_plant_sim.contact import analytic_contact, friction_force, normal_force
from vsa_plant_sim.surface import RotatingPlane
from vsa_plant_sim.world import World

F_TARGET = -10.0
"""[N] the normal force the hold/slide tests ask for (the paper's f_nd mean)."""
K_V = 300.0
"""[N s/m] Cartesian velocity gain of the test law; damps the contact oscillation."""
SETTLE_STEPS = 800
"""2 s at 2.5 ms: the slowest mode of the test law (m / K_V ~ 0.02 s) is long gone."""
RTOL_BULLET = 0.02
"""Bullet's soft contact is an implicit ERP/CFM spring with a small slop: its deformation
and friction agree with the analytic law to ~0.5 %; 2 % still catches a wrong stiffness,
friction product or sign."""
RTOL_BALANCE = 0.03
"""The sliding arm's task-space Coriolis forces (~0.03 N here) shift the force balance by ~1 %."""
STATIC = {'surface': {'phi_amplitude': 0.0}}


def plane() -> RotatingPlane:
    return RotatingPlane.from_config(SurfaceConfig())


def test_normal_force_is_a_one_sided_spring():
    assert normal_force(-0.0002, 0.0, 5000.0, 0.0008) == pytest.approx(-5.0)
    assert normal_force(0.0008, 0.0, 5000.0, 0.0008) == 0.0
    assert normal_force(0.01, -1.0, 5000.0, 0.0008) == 0.0
    assert normal_force(0.0, -0.01, 5000.0, 0.0008, damping=100.0) == pytest.approx(-4.0 - 1.0)
    assert normal_force(0.0, 1.0, 5000.0, 0.0008, damping=100.0) == 0.0   # damping never pulls


def test_friction_is_mu_fn_along_the_sliding_and_regularised():
    v = np.array([0.3, -0.4, 0.0])
    assert_allclose(friction_force(-10.0, v, 0.2, 0.005), 2.0 * np.tanh(0.5 / 0.005) * v / 0.5)
    assert_allclose(friction_force(-10.0, [0.001, 0, 0], 0.2, 0.005), [2.0 * np.tanh(0.2), 0, 0])
    assert_allclose(friction_force(-10.0, np.zeros(3), 0.2, 0.005), 0.0)
    assert_allclose(friction_force(0.0, v, 0.2, 0.005), 0.0)


def test_task_rates_are_the_time_derivatives_of_34():
    pl, dt = plane(), 1e-6
    x0, xd = np.array([0.05, 0.02, 0.0]), np.array([0.1, -0.3, 0.0])
    for t in (0.0, 0.7, 1.9):
        r0 = np.array(pl.task_coordinates(x0, t))
        r1 = np.array(pl.task_coordinates(x0 + dt * xd, t + dt))
        v = pl.relative_velocity(x0, xd, t)
        phi = pl.phi(t)
        assert_allclose([pl.normal(phi) @ v, pl.tangent(phi) @ v], (r1 - r0) / dt, atol=1e-5)
        assert_allclose(pl.task_coordinates(pl.point(*r0, t), t), r0, atol=1e-15)
    assert pl.phi(0.0) == pytest.approx(np.pi / 4) and pl.phi(2.0) == pytest.approx(np.pi / 2)


def test_analytic_contact_force_on_the_surface_points_into_it():
    pl = plane()
    x = pl.point(-0.0002, 0.1, 0.5)
    c = analytic_contact(pl, x, pl.velocity_at(x, 0.5) + 0.1 * pl.tangent(pl.phi(0.5)), 0.5,
                         k_e=5000.0, mu=0.2, damping=0.0, v_eps=0.005)
    assert c.f_n == pytest.approx(-5.0)
    assert c.f_t == pytest.approx(0.2 * 5.0 * np.tanh(0.1 / 0.005))
    assert_allclose(c.force, c.f_n * pl.normal(pl.phi(0.5)) + c.f_t * pl.tangent(pl.phi(0.5)), atol=1e-12)


def run_cartesian(w, arm, v_target_along_t: float, steps: int = SETTLE_STEPS):
    """Push on the surface with f_n = F_TARGET (force F_TARGET n_hat) while sliding at
    ``v_target_along_t`` along t_hat; returns the observations before each step."""
    obs = []
    for _ in range(steps):
        o = w.observe()
        phi = o.truth.phi
        n_hat, t_hat = w.plane.normal(phi), w.plane.tangent(phi)
        xd = arm.J(o.q) @ o.qd
        w.step(cartesian_law(arm, o.q, xd, F_TARGET * n_hat, v_target_along_t * t_hat, K_V))
        obs.append(o)
    return obs


@pytest.mark.parametrize('model', ['analytic', 'pybullet'])
def test_held_in_contact_the_force_settles_at_target_and_deformation_is_fn_over_ke(model):
    cfg = WorldConfig.from_dict({**STATIC, 'contact_model': model})
    arm = PinocchioArm(TWO_LINK, g=cfg.gravity)
    with World(cfg) as w:
        run_cartesian(w, arm, 0.0)
        o = w.observe()
        rtol = 1e-6 if model == 'analytic' else RTOL_BULLET
        assert o.truth.f_n == pytest.approx(F_TARGET, rel=rtol)
        deformation = cfg.surface.r_fe - o.truth.r_f
        assert deformation == pytest.approx(-o.truth.f_n / cfg.surface.k_e, rel=rtol)
        # the wrench: F the tool exerts on the surface, in the tool frame
        x, R = arm.tool_pose(o.q)
        F_world = R @ o.force
        n_hat = w.plane.normal(o.truth.phi)
        assert n_hat @ F_world == pytest.approx(o.truth.f_n, rel=1e-9)
        assert n_hat @ F_world < 0
        assert np.linalg.norm(F_world) == pytest.approx(
            cfg.surface.k_e * (cfg.surface.r_fe - w.plane.task_coordinates(x, o.t)[0]), rel=rtol)
        assert abs(o.force[2]) < 1e-9 and not np.allclose(R, np.eye(3))  # a real rotation happened


@pytest.mark.parametrize('model', ['analytic', 'pybullet'])
def test_sliding_along_rp_meets_friction_mu_fn_against_the_motion(model):
    v_target = 0.05
    cfg = WorldConfig.from_dict({**STATIC, 'contact_model': model})
    arm = PinocchioArm(TWO_LINK, g=cfg.gravity)
    with World(cfg) as w:
        obs = run_cartesian(w, arm, v_target, steps=600)
        last = obs[-1].truth
        r_p_dot = (obs[-1].truth.r_p - obs[-2].truth.r_p) / cfg.control_period
        mu, eps = cfg.surface.mu, cfg.surface.friction_velocity_eps
        rtol = 1e-3 if model == 'analytic' else RTOL_BULLET
        # the end effector drags the surface along: f_t > 0 with r_p' > 0 as in (35)
        assert r_p_dot > 0 and last.f_t > 0
        assert last.f_t == pytest.approx(mu * abs(last.f_n) * np.tanh(r_p_dot / eps), rel=rtol)
        # and the surface holds the arm back: K_V (v - r_p') balances the friction (up to the
        # task-space Coriolis forces of the moving arm, which the test law leaves alone)
        assert K_V * (v_target - r_p_dot) == pytest.approx(mu * abs(F_TARGET), rel=RTOL_BALANCE)


def test_surface_follows_phi_of_t_and_the_contact_sees_it():
    cfg = WorldConfig(surface_body=True)
    arm = PinocchioArm(TWO_LINK, g=cfg.gravity)
    pl = plane()
    with World(cfg) as w:
        q_hold = w.observe().q
        for k in range(1, 401):
            o = w.observe()
            w.step(arm.G(o.q) + 400.0 * (q_hold - o.q) - 40.0 * o.qd)  # joint PD: stay put
            if k % 100 == 0:
                o = w.observe()
                t = k * cfg.control_period
                state = p.getLinkState(w.surface.body, w.surface.link, computeForwardKinematics=1,
                                       physicsClientId=w.client)
                assert p.getEulerFromQuaternion(state[1])[2] == pytest.approx(pl.phi(t), abs=1e-12)
                assert p.getEulerFromQuaternion(state[5])[2] == pytest.approx(pl.phi(t), abs=1e-7)
                assert o.truth.phi == pytest.approx(pl.phi(t), abs=1e-12)
                x, _ = arm.tool_pose(o.q)
                r_f = -x[0] * np.sin(pl.phi(t)) + x[1] * np.cos(pl.phi(t))       # (34)
                assert o.truth.r_f == pytest.approx(r_f, abs=1e-9)
                assert o.truth.f_n == pytest.approx(min(0.0, cfg.surface.k_e * (r_f - cfg.surface.r_fe)),
                                                    abs=1e-6)


@pytest.mark.parametrize('model', ['analytic', 'pybullet'])
def test_no_contact_gives_zero_force(model):
    cfg = WorldConfig.from_dict({'contact_model': model, 'initial': {'r_f': 0.02}})
    arm = PinocchioArm(TWO_LINK, g=cfg.gravity)
    with World(cfg) as w:
        for _ in range(20):
            o = w.observe()
            w.step(arm.G(o.q))
        o = w.observe()
        assert o.truth.r_f > cfg.surface.r_fe
        assert o.truth.f_n == 0.0 and o.truth.f_t == 0.0
        assert_allclose(o.force, 0.0)
        assert_allclose(o.torque, 0.0)
