"""The plant world: its arm dynamics against Pinocchio and a closed form, time, limits,
initial state, unmodelled effects, configuration errors. No ROS."""
from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest
from numpy.testing import assert_allclose

from plant_models import THREE_JOINT, TWO_LINK, PinocchioArm, TwoLinkParameters
from vsa_plant_sim.config import WorldConfig
from vsa_plant_sim.ik import TOL_POSITION
from vsa_plant_sim.world import World

RTOL_DYNAMICS = 1e-6
"""Relative agreement of M, tau among PyBullet, Pinocchio and the closed form: all three
compute in double precision from the same URDF numbers, so they differ by round-off
(~1e-12); 1e-6 still catches any wrong inertia, offset or merged link (>= 1e-3)."""
ATOL_DYNAMICS = 1e-9
"""[kg m^2] / [N m] absolute floor for entries that are zero by symmetry."""
ATOL_INTEGRATION = 1e-9
"""[rad], [rad/s] one control period of PyBullet's step against a semi-implicit Euler
integration of Pinocchio's forward dynamics at the same h: same scheme, round-off only."""
IN_PLANE_G = (0.0, -9.81, 0.0)
FREE = {'initial': {'r_f': 0.05}}
"""Start 5 cm off the surface: no contact in the integration tests."""


def random_states(rng, n, count=5):
    for _ in range(count):
        yield rng.uniform(-math.pi, math.pi, n), rng.uniform(-2, 2, n), rng.uniform(-5, 5, n)


@pytest.fixture(scope='module')
def world():
    with World(WorldConfig(gravity=IN_PLANE_G)) as w:
        yield w


def bullet_M(w, q):
    return np.asarray(p.calculateMassMatrix(w.body, list(q), physicsClientId=w.client))


def bullet_tau(w, q, qd, qdd):
    return np.asarray(p.calculateInverseDynamics(w.body, list(q), list(qd), list(qdd),
                                                 physicsClientId=w.client))


def test_mass_matrix_and_inverse_dynamics_agree_with_pinocchio_and_closed_form(world):
    pin_arm = PinocchioArm(TWO_LINK, g=IN_PLANE_G)
    closed = TwoLinkParameters.from_urdf()
    rng = np.random.default_rng(1)
    for q, qd, qdd in random_states(rng, 2):
        assert_allclose(bullet_M(world, q), pin_arm.M(q), rtol=RTOL_DYNAMICS, atol=ATOL_DYNAMICS)
        assert_allclose(bullet_M(world, q), closed.M(q), rtol=RTOL_DYNAMICS, atol=ATOL_DYNAMICS)
        tau = bullet_tau(world, q, qd, qdd)
        assert_allclose(tau, pin_arm.rnea(q, qd, qdd), rtol=RTOL_DYNAMICS, atol=ATOL_DYNAMICS)
        assert_allclose(tau, closed.tau(q, qd, qdd, IN_PLANE_G), rtol=RTOL_DYNAMICS, atol=ATOL_DYNAMICS)


def test_spatial_arm_dynamics_agree_with_pinocchio():
    cfg = WorldConfig.from_dict({'robot_description_file': THREE_JOINT, 'surface': {'center': [0.4, 0.0]},
                                 'initial': {'z': 0.1, 'q_guess': [0.0, 0.5, 1.0]}})
    pin_arm = PinocchioArm(THREE_JOINT, g=cfg.gravity)
    with World(cfg) as w:
        assert w.spatial and w.n == 3
        assert w.observe().truth.names()[-3:] == ['x', 'y', 'z']
        assert_allclose(pin_arm.tool_pose(w.q0)[0], w.x0, atol=TOL_POSITION)
        for q, qd, qdd in random_states(np.random.default_rng(2), 3):
            assert_allclose(bullet_M(w, q), pin_arm.M(q), rtol=RTOL_DYNAMICS, atol=ATOL_DYNAMICS)
            assert_allclose(bullet_tau(w, q, qd, qdd), pin_arm.rnea(q, qd, qdd),
                            rtol=RTOL_DYNAMICS, atol=ATOL_DYNAMICS)


def test_tool_jacobian_and_pose_match_pinocchio(world):
    pin_arm = PinocchioArm(TWO_LINK)
    for q, _, _ in random_states(np.random.default_rng(3), 2):
        assert_allclose(world.tool_jacobian(q), pin_arm.J(q), rtol=RTOL_DYNAMICS, atol=ATOL_DYNAMICS)


def test_inertia_scale_scales_mass_matrix_and_gravity():
    s = 1.7
    with World(WorldConfig(gravity=IN_PLANE_G)) as ref, World(WorldConfig(gravity=IN_PLANE_G,
                                                                         inertia_scale=(s,))) as w:
        q = np.array([0.3, -1.2])
        assert_allclose(bullet_M(w, q), s * bullet_M(ref, q), rtol=RTOL_DYNAMICS)
        assert_allclose(bullet_tau(w, q, [0, 0], [0, 0]), s * bullet_tau(ref, q, [0, 0], [0, 0]),
                        rtol=RTOL_DYNAMICS)
    # one value per link: scaling only the tool is the closed form with a heavier tool
    with World(WorldConfig(inertia_scale=(1.0, 1.0, 1.0, 2.0))) as w:
        assert w.link_names == ['base_link', 'link1', 'link2', 'tool']
        assert_allclose(bullet_M(w, q), TwoLinkParameters.from_urdf(tool_scale=2.0).M(q),
                        rtol=RTOL_DYNAMICS)
        assert not np.allclose(bullet_M(w, q), TwoLinkParameters.from_urdf().M(q), rtol=1e-3)


def semi_implicit_euler(pin_arm, q, qd, tau_of, h, steps, t0=0.0):
    for i in range(steps):
        qdd = pin_arm.aba(q, qd, tau_of(t0 + i * h, qd))
        qd = qd + h * qdd
        q = q + h * qd
    return q, qd


def test_step_holds_effort_over_integer_physics_steps_and_matches_pinocchio():
    cfg = WorldConfig.from_dict({**FREE, 'gravity': IN_PLANE_G})
    pin_arm = PinocchioArm(TWO_LINK, g=IN_PLANE_G)
    tau = np.array([3.0, -1.5])
    with World(cfg) as w:
        q0 = w.observe().q
        assert w.observe().t == 0.0 and w.control_period == cfg.control_period
        info = w.step(tau)
        obs = w.observe()
        assert obs.t == pytest.approx(cfg.control_period, abs=1e-15)
        assert_allclose(info.tau_applied, tau)
        q, qd = semi_implicit_euler(pin_arm, q0, np.zeros(2), lambda t, v: tau, cfg.physics_step,
                                    cfg.physics_steps_per_control)
        assert_allclose(obs.q, q, atol=ATOL_INTEGRATION)
        assert_allclose(obs.qd, qd, atol=ATOL_INTEGRATION)
        for _ in range(399):
            w.step(tau)
        assert w.t == pytest.approx(1.0, abs=1e-12)


def test_joint_friction_and_disturbance_enter_as_f_tilde():
    b, c, eps, a, f = (0.8, 0.5), (0.3, 0.2), 0.01, (2.0, -1.0), (3.0, 5.0)
    cfg = WorldConfig.from_dict({**FREE, 'joint_viscous_friction': b, 'joint_coulomb_friction': c,
                                 'joint_friction_velocity_eps': eps,
                                 'disturbance': {'amplitude': a, 'frequency': f}})
    pin_arm = PinocchioArm(TWO_LINK, g=cfg.gravity)
    tau = np.array([6.0, 2.0])

    def net(t, qd):
        return (tau - np.multiply(b, qd) - np.multiply(c, np.tanh(qd / eps))
                - np.multiply(a, np.sin(2 * np.pi * np.multiply(f, t))))

    with World(cfg) as w:
        q, qd = w.observe().q, np.zeros(2)
        K = cfg.physics_steps_per_control
        for k in range(20):
            w.step(tau)
            q, qd = semi_implicit_euler(pin_arm, q, qd, net, cfg.physics_step, K, t0=k * cfg.control_period)
        obs = w.observe()
        assert_allclose(obs.q, q, atol=1e3 * ATOL_INTEGRATION)
        assert_allclose(obs.qd, qd, atol=1e3 * ATOL_INTEGRATION)
    with World(WorldConfig.from_dict(FREE)) as w:  # and they are really there: without them it differs
        for _ in range(20):
            w.step(tau)
        assert np.max(np.abs(w.observe().qd - qd)) > 1e-3


def test_effort_limits_come_from_the_urdf_and_clip():
    import xml.etree.ElementTree as ET
    from vsa_shared.paths import resolve
    root = ET.parse(resolve(TWO_LINK)).getroot()
    limits = [float(root.find(f"joint[@name='{j}']/limit").get('effort')) for j in ('joint1', 'joint2')]
    with World(WorldConfig.from_dict(FREE)) as w:
        assert w.joint_names == ['joint1', 'joint2']
        assert_allclose(w.effort_limits, limits)
        info = w.step(np.array([1e4, -5.0]))
        assert_allclose(info.tau_applied, [limits[0], -5.0])
        assert info.saturated.tolist() == [True, False]
        with pytest.raises(ValueError, match='tau'):
            w.step(np.array([np.nan, 0.0]))
        with pytest.raises(ValueError, match='tau'):
            w.step(np.zeros(3))


def test_initial_state_by_ik_on_the_elbow_down_branch_and_reset():
    cfg = WorldConfig()
    pin_arm = PinocchioArm(TWO_LINK)
    with World(cfg) as w:
        obs = w.observe()
        phi0 = cfg.surface.phi_mean + cfg.surface.phi_amplitude
        x_expected = np.array([cfg.initial.r_p * np.cos(phi0) - cfg.initial.r_f * np.sin(phi0),
                               cfg.initial.r_p * np.sin(phi0) + cfg.initial.r_f * np.cos(phi0), 0.0])
        assert obs.q[1] < 0
        assert_allclose(pin_arm.tool_pose(obs.q)[0], x_expected, atol=TOL_POSITION)
        assert obs.truth.r_f == pytest.approx(cfg.initial.r_f, abs=TOL_POSITION)
        assert obs.truth.r_p == pytest.approx(cfg.initial.r_p, abs=TOL_POSITION)
        assert_allclose(obs.qd, 0.0)
        for _ in range(40):
            w.step(np.array([5.0, 5.0]))
        assert np.max(np.abs(w.observe().q - obs.q)) > 1e-3
        w.reset()
        again = w.observe()
        assert again.t == 0.0
        assert_allclose(again.q, obs.q)
        assert_allclose(again.qd, 0.0)
        assert_allclose(again.force, obs.force)


def test_ik_reports_unreachable_target():
    with pytest.raises(ValueError, match='initial.q_guess'):
        World(WorldConfig.from_dict({'initial': {'r_p': 2.0}}))


def test_sensor_noise_is_seeded_biased_and_repeatable():
    noise = {'qd_std': 0.01, 'qd_bias': [0.1, -0.2], 'force_std': 0.5, 'force_bias': [1.0, 0.0, 0.0], 'seed': 7}
    cfg = WorldConfig.from_dict({'noise': noise})
    with World(cfg) as a, World(cfg) as b, World(WorldConfig()) as clean:
        ra = np.array([a.observe().qd for _ in range(400)])
        rb = np.array([b.observe().qd for _ in range(400)])
        assert_allclose(ra, rb)                                  # same seed, same sequence
        assert_allclose(ra.mean(axis=0), [0.1, -0.2], atol=4 * 0.01 / np.sqrt(400))
        assert ra.std(axis=0) == pytest.approx([0.01, 0.01], rel=0.15)
        fa = np.array([a.observe().force for _ in range(400)])
        bias = fa.mean(axis=0) - clean.observe().force
        assert_allclose(bias, [1.0, 0.0, 0.0], atol=4 * 0.5 / np.sqrt(400))
        a.reset()
        assert_allclose(a.observe().qd, ra[0])                   # reset re-seeds


@pytest.mark.parametrize('changes, field', [
    ({'physics_steps_per_control': 2.5}, 'physics_steps_per_control'),
    ({'physics_steps_per_control': 0}, 'physics_steps_per_control'),
    ({'control_period': -1.0}, 'control_period'),
    ({'surface': {'k_e': 0.0}}, 'surface.k_e'),
    ({'surface.mu': -0.1}, 'surface.mu'),
    ({'surface': {'center': [0.0]}}, 'surface.center'),
    ({'contact_model': 'magic'}, 'contact_model'),
    ({'gravity': [0.0, float('nan'), 0.0]}, 'gravity'),
    ({'noise': {'seed': -1}}, 'noise.seed'),
    ({'noise': {'force_bias': [1.0, 2.0]}}, 'noise.force_bias'),
    ({'inertia_scale': [0.0]}, 'inertia_scale'),
    ({'surfac': {'k_e': 1.0}}, 'surfac.k_e'),
])
def test_bad_config_names_field_and_value(changes, field):
    with pytest.raises(ValueError, match=field.replace('.', r'\.')):
        WorldConfig.from_dict(changes)


@pytest.mark.parametrize('changes, field', [
    ({'initial': {'q_guess': [1.0, -2.0, 0.0]}}, 'initial.q_guess'),
    ({'joint_viscous_friction': [1.0, 2.0, 3.0]}, 'joint_viscous_friction'),
    ({'inertia_scale': [1.0, 1.0]}, 'inertia_scale'),
    ({'tool_frame': 'wrist'}, 'tool_frame'),
])
def test_bad_per_joint_lengths_are_reported_by_the_world(changes, field):
    with pytest.raises(ValueError, match=field):
        World(WorldConfig.from_dict(changes))


def test_config_round_trips_through_dotted_dict():
    cfg = WorldConfig.from_dict({'surface': {'k_e': 1234.0}, 'noise.seed': 3, 'gravity': [0, -9.81, 0]})
    assert cfg.surface.k_e == 1234.0 and cfg.noise.seed == 3 and cfg.gravity == (0.0, -9.81, 0.0)
    assert WorldConfig.from_dict(cfg.to_dict()) == cfg
    assert cfg.physics_step == pytest.approx(0.0005)
