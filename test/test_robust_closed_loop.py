"""The robust VSA law in closed loop with the plant world (ROS-free, 2 s runs): contact
kept on soft to stiff surfaces, with friction, offset surfaces, sensor noise and command
delay; the in-layer margin held at every step; noise does not become chattering; the
stiffness identified within its stated bound; a few scenarios with every factor of the
issue's Monte Carlo drawn at once; the paper's law on the same scenarios for contrast."""
from __future__ import annotations

import numpy as np
import pytest

from vsa_controller.robust import build_robust
from vsa_tools.fast_run import CONTROLLER, load_params
from vsa_tools.robust_eval import (
    PAPER_CASE1,
    ROBUST_CASE1,
    SCENARIOS,
    paper_law,
    run_law,
)

DURATION = 2.0
RMS_E_F_LATE_MAX = 0.6      # [N] after contact establishment (t >= 0.5 s); measured <= 0.46
TV_NOISE_RATIO_MAX = 5.0    # torque TV at 0.05 N force noise over its noiseless value (issue 9)
PEAK_F_N_MAX = 30.0         # [N] 2 x max |f_nd|: no overload after the given initial state
RAMP_TIME = load_params(ROBUST_CASE1)[CONTROLLER]['robust.ramp_time']   # [s] the ramp of (R5)
K_E_TRUE = {'k_e 500': 500.0, 'k_e 50000': 50000.0, 'k_e 50000, r_fe -2 mm (impact)': 50000.0}

_runs: dict[tuple[str, str], dict] = {}


def run(name: str, law: str = 'robust') -> dict:
    if (name, law) not in _runs:
        if law == 'robust':
            ctrl = build_robust(load_params(ROBUST_CASE1)[CONTROLLER])
        else:
            ctrl = paper_law(load_params(PAPER_CASE1)[CONTROLLER])
        over, delay = SCENARIOS[name]
        _runs[(name, law)] = run_law(ctrl, ROBUST_CASE1, over, DURATION, delay)
    return _runs[(name, law)]


@pytest.mark.parametrize('name', list(SCENARIOS))
def test_keeps_contact_within_its_margin_without_saturating(name):
    res = run(name)
    diags = res['trace']['diag']
    assert res['contact_kept'], name
    assert res['saturated_steps'] == 0
    assert all(d.loop_gain <= d.loop_gain_max * (1 + 1e-9) for d in diags)
    assert not any(d.fault for d in diags)
    assert res['rms_e_f_late'] <= RMS_E_F_LATE_MAX, res['rms_e_f_late']
    # no overload: after the initial samples never beyond the start's own force or PEAK_F_N_MAX,
    # and once an overloaded start is released along the ramp (t_ramp 0.1 s), within PEAK_F_N_MAX
    t, f_n = np.array(res['trace']['t']), np.abs(np.array(res['trace']['f_n']))
    assert f_n[t >= 0.05].max() <= max(PEAK_F_N_MAX, f_n[0] * (1 + 1e-9))
    assert f_n[t >= 0.05 + RAMP_TIME].max() <= PEAK_F_N_MAX
    assert diags[-1].phase == 'track'
    # the estimate stays within a factor 2 of the truth (k_e 5000 unless the scenario says)
    k_true = K_E_TRUE.get(name, 5000.0)
    beta_end = diags[-1].K_f_hat[0, 0]
    assert 0.5 <= beta_end * k_true <= 2.0, (name, beta_end * k_true)


@pytest.mark.parametrize('name', ['nominal', 'k_e 500', 'k_e 50000', 'r_fe +2 mm'])
def test_identified_stiffness_is_within_its_stated_bound(name):
    k_id = run(name)['trace']['diag'][-1].k_e_id[0]
    assert abs(k_id / K_E_TRUE.get(name, 5000.0) - 1.0) <= 0.3


def test_force_noise_does_not_become_chattering():
    quiet, noisy = run('nominal')['tv_tau'], run('force noise 0.05 N')['tv_tau']
    assert np.all(np.array(noisy) <= TV_NOISE_RATIO_MAX * np.array(quiet)), (noisy, quiet)
    # the paper's law on the same noise, for contrast (issue 9 measured 50-130x)
    assert np.all(np.array(run('force noise 0.05 N', 'paper')['tv_tau']) > TV_NOISE_RATIO_MAX
                  * np.array(run('nominal', 'paper')['tv_tau']))


def test_delay_and_stiff_start_where_the_papers_law_fails():
    for name in ('delay 2', 'k_e 50000'):
        assert not run(name, 'paper')['contact_kept'] and run(name)['contact_kept']
    assert run('delay 2')['rms_e_f'] < 0.1 * run('delay 2', 'paper')['rms_e_f']


def combined(seed: int) -> tuple[dict, int]:
    """One scenario drawn from issue 9's Monte Carlo ranges (all factors at once)."""
    rng = np.random.default_rng(seed)
    over = {'surface.k_e': float(np.exp(rng.uniform(np.log(500.0), np.log(50000.0)))),
            'surface.mu': float(rng.uniform(0.0, 0.6)), 'inertia_scale': [float(rng.uniform(0.7, 1.6))],
            'surface.r_fe': 0.0008 + float(rng.uniform(-0.002, 0.002)),
            'noise.force_std': [float(rng.uniform(0.0, 0.5))], 'noise.qd_std': [float(rng.uniform(0.0, 0.01))],
            'noise.seed': seed}
    return over, int(rng.integers(0, 3))


@pytest.mark.parametrize('seed', [101, 102, 103, 104])
def test_keeps_contact_with_every_factor_drawn_at_once(seed):
    over, delay = combined(seed)
    res = run_law(build_robust(load_params(ROBUST_CASE1)[CONTROLLER]), ROBUST_CASE1, over, DURATION, delay)
    assert res['contact_kept'] and res['saturated_steps'] == 0, (over, delay)
    assert res['rms_e_f_late'] <= RMS_E_F_LATE_MAX, (over, delay, res['rms_e_f_late'])
