"""Both nodes over DDS in lockstep, 4 s of the paper's case 1 (launched as processes with
the launcher's run(), recorded by the recorder node): contact and tracking within stated
bounds, and the same run step for step as the ROS-free fast runner."""
from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.ros

DURATION = 4.0
STEPS = 1600                     # 4 s / 2.5 ms
DELTA = np.array([0.01, 0.015])  # case 1 boundary layer [s_f, s_p] [m/s]
D_P = 20.0                       # [1/s]
E_P_MAX = DELTA[1] / D_P
"""0.75 mm. Inside the boundary layer (|s_p| <= Delta_p, checked below) the motion error obeys
e_p' + D_p e_p = s_p with e_p(0) = 0 (method.md: s = r' - z, z_p = r_pd' - D_p e_p), so
|e_p| <= Delta_p / D_p for all t. A ROS-free prototype of this scenario gave 0.3-0.37 mm."""
E_F_MAX, E_F_RMS = 1.0, 0.15
"""[N] The force analogue, K_f e_f' + D_f e_f = (beta_hat - k_f) f_nd' + s_f, bounds |e_f| by
(0.0018 * 5 pi + Delta_f) / D_f ~ 1.9 N in the worst case; the prototype gave max 0.33-0.35 N and
rms 0.05 N. We demand max < 1.0 N and rms < 0.15 N: about 3x the prototype, well below a
lost adaptation (case 3, beta_hat fixed, has rms ~1 N)."""
AGREE_ATOL, AGREE_RTOL = 1e-9, 1e-9
"""DDS carries float64 exactly, the stamp rounding is reproduced by fast_run.stamp_time and both
sides run the same deterministic code: the runs must agree to rounding (observed: bit for bit)."""


@pytest.fixture(scope='module')
def ros_run(tmp_path_factory):
    from vsa_tools.launch import run
    from vsa_tools.recording import Recording
    out = tmp_path_factory.mktemp('lockstep')
    res = run('paper_case1', mode='lockstep', duration=DURATION, record=out / 'case1.npz',
              output_dir=out / 'logs', timeout=120.0)
    logs = {p.name: p.read_text()[-2000:] for p in (out / 'logs').glob('*.log')}
    assert res.returncode == 0, f'{res.message}\n{logs}'
    assert res.recording is not None, logs
    return Recording.load(res.recording), logs


def test_case1_keeps_contact_and_tracks_within_bounds(ros_run):
    rec, logs = ros_run
    assert abs(len(rec) - STEPS) <= 1, len(rec)
    assert np.all(rec['truth_f_n'] < 0) and np.all(rec['f_n'] < 0), 'contact kept (f_n < 0 throughout)'
    assert not rec['contact_lost'].any() and not rec['saturated'].any()
    assert np.all(np.abs(rec['s']) <= DELTA), 'inside the boundary layer'
    e_p, e_f = np.abs(rec['e_p']), rec['e_f']
    assert e_p.max() <= E_P_MAX, f'max|e_p| = {1e3 * e_p.max():.3f} mm'
    assert np.abs(e_f).max() < E_F_MAX and np.sqrt(np.mean(e_f ** 2)) < E_F_RMS, \
        f'max|e_f| = {np.abs(e_f).max():.3f} N, rms {np.sqrt(np.mean(e_f ** 2)):.3f} N'
    assert np.all(np.isfinite(rec['tau'])) and np.all(np.abs(rec['tau']) <= [100.0, 60.0])
    k_f = rec['beta_hat'][:, 0]
    assert k_f[0] == 0.002 and k_f[-1] < 0.001, 'k_f_hat moves toward the true 0.0002 (Fig. 5)'


def test_every_state_answered_once_with_the_recorded_command(ros_run):
    rec, logs = ros_run
    m = rec.meta
    assert m['unanswered_joint_states'] == 0 and m['rows_without_truth'] == 0
    assert m['commands'] == m['state_messages'] == m['errors_messages'] == m['joint_states']
    assert m['commands_differing_from_state_tau'] == 0
    assert 'lockstep_misses 0' in logs['vsa_plant_sim.log'] and 'rejected_commands 0' in logs['vsa_plant_sim.log']
    assert 'compute time per step' in logs['vsa_controller.log']


def test_ros_run_equals_the_ros_free_run_step_for_step(ros_run):
    from vsa_tools.fast_run import run_scenario
    rec, _ = ros_run
    fast = run_scenario('package://vsa_control/config/paper_case1.yaml', DURATION)
    n = min(len(rec), len(fast))
    assert n >= STEPS - 1
    k0 = int(np.searchsorted(fast['t'], rec['t'][0]))
    np.testing.assert_array_equal(rec['t'][:n - k0], fast['t'][k0:n])
    for name in ('q', 'qd', 'f_n', 'tau', 'e_p', 'e_f', 's', 'delta_r', 'beta_hat', 'truth_f_n', 'truth_r_p'):
        np.testing.assert_allclose(rec[name][:n - k0], fast[name][k0:n], rtol=AGREE_RTOL, atol=AGREE_ATOL,
                                   err_msg=name)
