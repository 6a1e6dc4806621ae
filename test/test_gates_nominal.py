"""The gates' defaults do not touch a nominal run: every sample of the paper's case 1 (1 s,
the plant world and the controller core in lockstep, as the fast runner runs them) passes
the joint-state, wrench and stamp gates, and the adaptation is allowed on every step (contact
is kept), so wiring the gates in leaves the paper's results unchanged."""
from __future__ import annotations

import numpy as np

from vsa_controller.config import STRUCTURAL_DEFAULTS, build
from vsa_controller.controller import Measurement
from vsa_controller.gains import GAIN_NAMES
from vsa_controller.plausibility import (adaptation_veto, check_joint_state, check_stamp, check_wrench,
                                         make_gate_limits)
from vsa_plant_sim.command_gate import gate_command, state_within_limits, urdf_limits
from vsa_plant_sim.world import World
from vsa_shared.paths import resolve
from vsa_tools.fast_run import joint_order, load_params, stamp_time, world_config


def test_paper_case1_passes_every_gate_and_adapts_on_every_step():
    params = load_params(resolve('config/paper_case1.yaml'))
    cfg, _ = world_config(params['vsa_plant_sim'])
    core = set(STRUCTURAL_DEFAULTS) | set(GAIN_NAMES)
    ctrl, gains = build({k: v for k, v in params['vsa_controller'].items() if k in core})
    joints = list(params['vsa_controller']['joints'])
    limits = make_gate_limits({}, params['vsa_controller']['robot_description_file'], joints)
    plant_limits = urdf_limits(resolve(cfg.robot_description_file), joints)
    world = World(cfg)
    t_last, state, vetoes = None, ctrl.initial_state(gains), []
    try:
        idx = joint_order(world.joint_names, joints)
        tau_world = np.zeros(world.n)
        for _ in range(400):
            obs = world.observe()
            t, q, qd = stamp_time(obs.t), obs.q[idx], obs.qd[idx]
            assert check_stamp(limits, t, t_last, t) is None
            assert check_joint_state(limits, q, qd) is None, (t, q, qd)
            assert check_wrench(limits, obs.force, obs.torque) is None, (t, obs.force, obs.torque)
            assert state_within_limits(q, qd, plant_limits) is None
            f_n = ctrl.force_from_wrench(q, obs.force, t)
            why = adaptation_veto(limits, None, t, t, f_n, gains.contact_threshold)
            if why:
                vetoes.append((t, why))
            res = ctrl.step(gains, state, Measurement(t, q, qd, f_n))
            state, t_last = res.state, t
            verdict = gate_command(res.tau, plant_limits.effort)
            assert verdict.accepted and not verdict.clamped.any()
            tau_world[idx] = verdict.tau
            world.step(tau_world)
    finally:
        world.close()
    assert vetoes == []
