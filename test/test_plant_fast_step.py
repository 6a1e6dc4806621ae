"""The plant's fast stepping path equals the plain formulation, bit for bit.

World.step and World.observe (vsa_plant_sim/world.py) work in plain numbers, read the arm's
state once per physics state and take the time-only terms from TimeTerms. Here each piece,
and a whole pressing, sliding, disturbed run, is held EQUAL (==, not close) to the plain
formulation: one PyBullet reading per use, the scalar formulas of (33), (1), (8), (35) in
numpy, as the plant computed before. Equality is what lets the fast runner and the nodes
in lockstep stay step-for-step equal to recordings made before. No ROS.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pybullet as p
import pytest

from plant_models import TWO_LINK, PinocchioArm
from vsa_plant_sim.config import SurfaceConfig, WorldConfig
from vsa_plant_sim.contact import (analytic_contact, contact_components, contact_constants, friction_force,
                                   normal_force, plane_contact)
from vsa_plant_sim.effects import JointDisturbance, SensorNoise
from vsa_plant_sim.surface import RotatingPlane
from vsa_plant_sim.time_terms import TimeTerms
from vsa_plant_sim.world import World
from vsa_shared.paths import resolve

EFFECTS = {'joint_viscous_friction': [0.05, 0.08], 'joint_coulomb_friction': [0.1, 0.12],
           'disturbance': {'amplitude': [0.2, 0.3], 'frequency': [1.5, 2.5]},
           'surface': {'k_e': 5000.0, 'mu': 0.3, 'damping': 2.0}}
NOISE = {'noise': {'qd_std': [0.005], 'qd_bias': [0.001], 'force_std': [0.3], 'force_bias': [0.1], 'seed': 3}}
PERIODS = 200
"""0.5 s at 2.5 ms: the tool presses, slides and the disturbance turns through a period."""
RTOL_CLOSED_FORM = 1e-12
"""plane_contact against the vector form of (8), (35): the same quantities summed in
another order, round-off only."""


def plane() -> RotatingPlane:
    return RotatingPlane.from_config(SurfaceConfig())


def test_time_terms_equal_the_scalar_formulas_across_blocks() -> None:
    cfg = WorldConfig.from_dict(EFFECTS)
    dist, pl, h = JointDisturbance(cfg, 2), plane(), cfg.physics_step
    terms = TimeTerms(pl, h, dist, block=7)
    for i0 in (0, 3, 5, 6, 13, 12345, 2, 40000):      # inside, across and behind the block
        o = terms.cover(i0, 6)
        for i in range(i0, i0 + 6):
            t = i * h
            assert terms.phi[i - o] == pl.phi(t)
            assert terms.phi_dot[i - o] == pl.phi_dot(t)
            assert terms.periodic[i - o] == (dist.a * np.sin(dist._omega * t)).tolist()


def test_plane_contact_matches_the_vector_form_of_8_and_35() -> None:
    pl, rng = plane(), np.random.default_rng(4)
    k_e, mu, d, v_eps = 5000.0, 0.3, 4.0, 0.005
    k = contact_constants(pl, k_e=k_e, mu=mu, damping=d, v_eps=v_eps)
    touching = 0
    for _ in range(300):
        t = rng.uniform(0.0, 4.0)
        x = pl.point(pl.r_fe + rng.uniform(-0.002, 0.001), rng.uniform(0.0, 0.28), t, rng.uniform(-0.01, 0.01))
        xd = rng.uniform(-0.2, 0.2, 3)
        F_x, F_y, F_z, f_n, f_t = plane_contact(k, pl.phi(t), pl.phi_dot(t), x.tolist(), xd.tolist())
        phi, v_rel = pl.phi(t), pl.relative_velocity(x, xd, t)
        n_hat, t_hat = pl.normal(phi), pl.tangent(phi)
        r_f = n_hat @ (x - pl.c)
        f_n_ref = normal_force(r_f, n_hat @ v_rel, k_e, pl.r_fe, d)
        F_ref = f_n_ref * n_hat + friction_force(f_n_ref, v_rel - (n_hat @ v_rel) * n_hat, mu, v_eps)
        np.testing.assert_allclose([F_x, F_y, F_z], F_ref, rtol=RTOL_CLOSED_FORM, atol=1e-12)
        assert f_n == pytest.approx(f_n_ref, rel=RTOL_CLOSED_FORM, abs=1e-12)
        assert f_t == pytest.approx(t_hat @ F_ref, rel=RTOL_CLOSED_FORM, abs=1e-12)
        assert contact_components(pl, x, xd, t, k_e=k_e, mu=mu, damping=d, v_eps=v_eps) == \
            (F_x, F_y, F_z, f_n, f_t)
        assert analytic_contact(pl, x, xd, t, k_e=k_e, mu=mu, damping=d, v_eps=v_eps).force.tolist() == \
            [F_x, F_y, F_z]
        touching += f_n < 0.0
    assert 50 < touching < 250           # both sides of the surface were tried


def test_disturbance_in_plain_numbers_equals_the_array_form() -> None:
    dist, rng = JointDisturbance(WorldConfig.from_dict(EFFECTS), 2), np.random.default_rng(5)
    for _ in range(500):
        t, qd, tau = rng.uniform(0.0, 100.0), rng.normal(0.0, 0.05, 2), rng.uniform(-50.0, 50.0, 2)
        periodic = dist.periodic(np.array([t]))[0].tolist()
        states = tuple((0.0, v, (0.0,) * 6, 0.0) for v in qd.tolist())       # getJointStates' layout
        assert dist.subtract_from_states(tau.tolist(), states, periodic) == (tau - dist(t, qd)).tolist()


def test_sensor_noise_without_white_noise_is_true_plus_bias_and_with_it_still_draws() -> None:
    quiet = SensorNoise(WorldConfig.from_dict({'noise': {'qd_bias': [0.01], 'force_bias': [0.5]}}).noise, 2)
    assert not quiet.draws
    qd, f = np.array([0.3, -0.0]), np.array([-0.0, 1.0, -2.0])
    assert quiet.qd(qd).tolist() == (qd + 0.01 + 0.0 * np.ones(2)).tolist()
    assert quiet.force(f).tolist() == (f + 0.5).tolist()
    noisy = SensorNoise(WorldConfig.from_dict(NOISE).noise, 2)
    rng = np.random.default_rng(3)
    assert noisy.draws
    assert noisy.qd(qd).tolist() == (qd + 0.001 + 0.005 * rng.standard_normal(2)).tolist()
    assert noisy.force(f).tolist() == (f + 0.1 + 0.3 * rng.standard_normal(3)).tolist()
    minus_zero = SensorNoise(WorldConfig.from_dict({'noise': {'qd_bias': [-0.0]}}).noise, 2)
    assert minus_zero.draws                  # -0 + -0 = -0, but -0 + 0 = 0: draw as before


# --- the whole world against the plain formulation --------------------------------------
class Plain:
    """The stepping and the sensor readings written plainly, from PyBullet and the scalar
    formulas alone (the plant's code before it worked in plain numbers)."""

    def __init__(self, w: World) -> None:
        self.w, c = w, w.client
        infos = [p.getJointInfo(w.body, j, physicsClientId=c) for j in range(p.getNumJoints(w.body, physicsClientId=c))]
        self.idx = [i[0] for i in infos if i[2] != p.JOINT_FIXED]
        dyn = p.getDynamicsInfo(w.body, w.tool, physicsClientId=c)
        R_inertial = np.array(p.getMatrixFromQuaternion(dyn[4])).reshape(3, 3)
        self.R_com_tool, self.p_com_tool = R_inertial.T, -R_inertial.T @ np.asarray(dyn[3])

    def tool(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        w = self.w
        s = p.getLinkState(w.body, w.tool, computeLinkVelocity=1, computeForwardKinematics=1, physicsClientId=w.client)
        com, R_com = np.asarray(s[0]), np.array(p.getMatrixFromQuaternion(s[1])).reshape(3, 3)
        x = com + R_com @ self.p_com_tool
        return x, np.asarray(s[6]) + np.cross(np.asarray(s[7]), x - com), R_com @ self.R_com_tool

    def contact(self, x, xd, t: float) -> tuple[float, ...]:
        s = self.w.config.surface
        return contact_components(self.w.plane, x, xd, t, k_e=s.k_e, mu=s.mu, damping=s.damping,
                                  v_eps=s.friction_velocity_eps)

    def step(self, tau: np.ndarray) -> None:
        w, c, cfg = self.w, self.w.client, self.w.config
        applied = np.clip(tau, -w.effort_limits, w.effort_limits)
        for _ in range(cfg.physics_steps_per_control):
            t = w._steps * cfg.physics_step
            qd = np.array([s[1] for s in p.getJointStates(w.body, self.idx, physicsClientId=c)])
            forces = (applied - w.disturbance(t, qd)).tolist()
            p.setJointMotorControlArray(w.body, self.idx, p.TORQUE_CONTROL, forces=forces, physicsClientId=c)
            x, xd, _ = self.tool()
            F_x, F_y, F_z, _, _ = self.contact(x, xd, t)
            if F_x or F_y or F_z:
                p.applyExternalForce(w.body, w.tool, [-F_x, -F_y, -F_z], x.tolist(), p.WORLD_FRAME,
                                     physicsClientId=c)
            p.stepSimulation(physicsClientId=c)
            w._steps += 1
            w._version += 1                       # the World's own readings are stale now
        if w.surface is not None:
            w.surface.move_to(w.t)

    def observe(self) -> dict[str, list]:
        w, t = self.w, self.w.t
        states = p.getJointStates(w.body, self.idx, physicsClientId=w.client)
        x, xd, R = self.tool()
        F = np.array(self.contact(x, xd, t)[:3])
        phi = w.plane.phi(t)
        d = x - w.plane.c

        def dot(a, b) -> float:            # a . b (3,) summed in index order (the World's order)
            return float(a[0] * b[0] + a[1] * b[1] + a[2] * b[2])

        n_hat, t_hat = w.plane.normal(phi), w.plane.tangent(phi)
        assert abs(dot(n_hat, d) - w.plane.task_coordinates(x, t)[0]) < 1e-15    # the same r_f, to rounding
        return {'q': [s[0] for s in states], 'qd': w.noise.qd(np.array([s[1] for s in states])).tolist(),
                'force': w.noise.force(np.array([dot(R[:, i], F) for i in range(3)])).tolist(), 'x': x.tolist(),
                'truth': [dot(n_hat, d), dot(t_hat, d), dot(n_hat, F), dot(t_hat, F), float(phi)]}


def fields(o) -> dict[str, list]:
    tr = o.truth
    return {'q': o.q.tolist(), 'qd': o.qd.tolist(), 'force': o.force.tolist(), 'x': tr.position.tolist(),
            'truth': [tr.r_f, tr.r_p, tr.f_n, tr.f_t, tr.phi]}


def press_and_slide(arm: PinocchioArm, obs, k: int) -> np.ndarray:
    """A joint-space push into the surface plus a sliding push along it and a PD hold."""
    J = arm.J(obs.q)
    phi = obs.truth.phi
    F = -12.0 * np.array([-np.sin(phi), np.cos(phi), 0.0]) + 4.0 * np.sin(6.0 * k * 0.0025) * \
        np.array([np.cos(phi), np.sin(phi), 0.0])
    return J.T @ F - 2.0 * obs.qd


def tilted_tool_urdf(tmp_path) -> str:
    """The paper's arm with the tool's centre of mass off its axis and its inertial frame
    turned: the World's general path for the tool origin and frame (R_com p_com_tool with
    three non-zero entries, R_com_tool not the identity)."""
    text = resolve(TWO_LINK).read_text()
    old = '<origin xyz="-0.02 0 0" rpy="0 0 0"/>'
    assert text.count(old) == 1
    path = tmp_path / 'tilted_tool.urdf'
    path.write_text(text.replace(old, '<origin xyz="-0.02 0.004 0.003" rpy="0.1 -0.2 0.3"/>'))
    return str(path)


@pytest.mark.parametrize('extra, tilted', [({}, False), (NOISE, False), ({}, True)],
                         ids=['noiseless', 'noisy', 'tilted_tool'])
def test_world_equals_the_plain_formulation_bit_for_bit(extra, tilted, tmp_path) -> None:
    urdf = tilted_tool_urdf(tmp_path) if tilted else TWO_LINK
    cfg = WorldConfig.from_dict({**EFFECTS, **extra, 'robot_description_file': urdf})
    arm = PinocchioArm(TWO_LINK)
    touching = 0
    with World(cfg) as fast, World(cfg) as ref:
        assert (fast._p_axis is None and not fast._tool_is_com_frame) == tilted   # the path under test
        plain = Plain(ref)
        for k in range(PERIODS):
            a = fast.observe()
            assert fields(a) == plain.observe(), k
            assert fast.joint_state()[0].tolist() == a.q.tolist()     # a second reading: the same state
            tau = press_and_slide(arm, a, k)
            fast.step(tau)
            plain.step(tau)
            touching += a.truth.f_n < 0.0
        assert fast.joint_state()[1].tolist() == [s[1] for s in p.getJointStates(
            ref.body, plain.idx, physicsClientId=ref.client)]
    assert touching > PERIODS // 2


def test_a_reset_or_a_stiffness_jump_is_seen_by_the_next_reading() -> None:
    cfg = WorldConfig.from_dict(EFFECTS)
    with World(cfg) as w:
        start = w.observe()
        for _ in range(20):
            w.step(np.array([5.0, -3.0]))
        moved = w.observe()
        assert moved.q.tolist() != start.q.tolist()
        w.reset()
        assert w.observe().q.tolist() == start.q.tolist() and w.observe().t == 0.0
        f_soft = w.observe().truth.f_n
        w.set_surface_stiffness(2.0 * cfg.surface.k_e)
        assert w.observe().truth.f_n == pytest.approx(2.0 * f_soft, rel=1e-12)


def test_the_analytic_arm_moves_the_same_with_and_without_the_surface_body() -> None:
    """surface_body: the body is drawn and stepped, never touched by the arm in the analytic
    model, so the arm's readings are the same to the bit without it (and stepping is cheaper)."""
    cfg = WorldConfig.from_dict({**EFFECTS, **NOISE})
    arm = PinocchioArm(TWO_LINK)
    with World(cfg) as bare, World(dataclasses.replace(cfg, surface_body=True)) as drawn:
        assert bare.surface is None and drawn.surface is not None
        touching = 0
        for k in range(PERIODS):
            a, b = bare.observe(), drawn.observe()
            assert fields(a) == fields(b), k
            tau = press_and_slide(arm, a, k)
            bare.step(tau)
            drawn.step(tau)
            touching += a.truth.f_n < 0.0
    assert touching > PERIODS // 2


@pytest.mark.parametrize('model', ['analytic', 'pybullet'])
def test_a_reused_headless_client_steps_as_a_fresh_one(model, monkeypatch) -> None:
    """World.close keeps its emptied DIRECT client for the process's next World: a World on a
    reused client reads exactly what one on a fresh client reads (Bullet's contact too)."""
    from vsa_plant_sim import world as world_module
    cfg = WorldConfig.from_dict({**EFFECTS, 'contact_model': model})
    arm = PinocchioArm(TWO_LINK)

    def readings() -> tuple[int, list]:
        out = []
        with World(cfg) as w:
            client = w.client
            for k in range(PERIODS):
                o = w.observe()
                out.append(fields(o))
                w.step(press_and_slide(arm, o, k))
        return client, out

    monkeypatch.setattr(world_module, '_idle_clients', [])
    first_client, first = readings()
    again_client, again = readings()
    assert again_client == first_client                     # the same client, reused
    if model == 'analytic':                                 # with the arm still loaded in it
        assert world_module._idle_clients[-1][2] is not None
        kept_client, kept = readings()                      # the kept arm, not loaded again
        assert kept_client == first_client and kept == first
        with World(WorldConfig.from_dict({**EFFECTS, 'inertia_scale': [1.3]})) as other:   # another arm:
            assert other.client == first_client             # the client emptied, the arm loaded
            o = other.observe()
            other.step(press_and_slide(arm, o, 0))
        _, after_other = readings()                         # and back: emptied again
        assert after_other == first
    monkeypatch.setattr(world_module, 'IDLE_CLIENTS_MAX', 0)
    monkeypatch.setattr(world_module, '_idle_clients', [])
    fresh_client, fresh = readings()
    assert fresh_client != first_client
    assert first == again == fresh
    assert any(r['truth'][2] < 0.0 for r in first)          # it pressed on the surface
