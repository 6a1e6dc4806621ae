"""The law registry (vsa_controller.laws): names, the shared Law surface, 'vsa' exactly the
paper's VSAController, 'vsc' its case 3, and the runner's ``law`` selection."""
from __future__ import annotations

import numpy as np
import pytest
from core_support import paper_initial_q

from vsa_controller.config import build
from vsa_controller.controller import Measurement
from vsa_controller.laws import LAW_NAMES, available, build_law, law_from_params
from vsa_tools.fast_run import run_scenario

BUILDABLE = [name for name in LAW_NAMES if available(name)]
MEAS = Measurement(0.3, paper_initial_q(-0.0003, 0.01, np.pi / 4 + 0.02), np.array([0.05, -0.1]), np.array([-6.0]))


def test_the_contract_names_are_registered_and_an_unknown_one_is_refused_with_the_list():
    assert set(LAW_NAMES) == {'vsa', 'vsc', 'hybrid_pi', 'impedance', 'arc', 'robust_vsa'}
    with pytest.raises(ValueError, match='law') as err:
        build_law('pid', {})
    assert all(name in str(err.value) for name in LAW_NAMES)


def test_robust_vsa_is_built_lazily_from_its_module():
    import importlib.util
    assert available('robust_vsa') == (importlib.util.find_spec('vsa_controller.robust') is not None)
    if not available('robust_vsa'):
        with pytest.raises(ModuleNotFoundError):
            build_law('robust_vsa', {})


@pytest.mark.parametrize('name', BUILDABLE)
def test_every_law_has_the_shared_surface_and_a_bounded_finite_step(name):
    law = build_law(name, {})
    assert (law.dims.n, law.dims.m, law.dims.k) == (2, 1, 1) and law.T == 0.0025
    np.testing.assert_array_equal(law.effort_limits, [100.0, 60.0])
    state = law.initial_state()
    assert np.shape(state.beta_hat) == (1,)
    res = law.step(state, MEAS)
    assert np.all(np.isfinite(res.tau)) and np.all(np.abs(res.tau) <= law.effort_limits)
    assert res.diagnostics.e_f.shape == (1,) and not res.diagnostics.fault
    np.testing.assert_allclose(res.diagnostics.e_f, MEAS.f_n - (-10 + 5 * np.cos(np.pi * 0.3)))
    # the tool-frame wrench and the hold are the shared model's
    f_n = law.force_from_wrench(MEAS.q, np.array([0.0, -7.0, 0.0]), MEAS.t)
    assert f_n.shape == (1,) and np.isfinite(f_n[0])
    hold = law.hold_torque(MEAS.q, MEAS.qd, 2.0)
    np.testing.assert_allclose(hold, -2.0 * MEAS.qd, atol=1e-9)   # gravity along -z: ^G = 0 in the plane
    bad = law.step(state, Measurement(0.1, np.array([0.67, 0.0]), np.zeros(2), np.array([-5.0])))
    assert bad.diagnostics.fault and np.all(np.isfinite(bad.tau))       # straight elbow: J_q singular


def test_vsa_is_exactly_the_papers_controller_with_its_gains():
    ctrl, gains = build({'Gamma': [0.02]})
    law = build_law('vsa', {'Gamma': [0.02], 'wrench_timeout': 0.05, 'hybrid_pi.K_P_f': [3.0]})
    a = ctrl.step(gains, ctrl.initial_state(gains), MEAS)
    b = law.step(law.initial_state(), MEAS)
    np.testing.assert_array_equal(a.tau, b.tau)
    np.testing.assert_array_equal(a.state.beta_hat, b.state.beta_hat)
    frozen = law.step(law.initial_state(), MEAS, freeze_adaptation=True)
    np.testing.assert_array_equal(frozen.state.beta_hat, gains.beta_hat_0)


def test_vsc_holds_the_estimate_whatever_the_adaptation_parameter_says():
    law = build_law('vsc', {'adaptation': 'adaptive'})
    ctrl, gains = build({'adaptation': 'fixed'})
    res = law.step(law.initial_state(), MEAS)
    np.testing.assert_array_equal(res.state.beta_hat, [0.002])
    np.testing.assert_array_equal(res.tau, ctrl.step(gains, ctrl.initial_state(gains), MEAS).tau)


@pytest.mark.parametrize('params, field', [
    ({'hybrid_pi.K_PF': [1.0]}, 'hybrid_pi.K_PF'),
    ({'hybrid_pi.K_P_f': [-1.0]}, 'hybrid_pi.K_P_f'),
    ({'hybrid_pi.K_I_f': [500.0]}, 'hybrid_pi.K_I_f'),     # Routh: K_I < K_v (1 + K_P) = 120
    ({'hybrid_pi.integral_limit': [1.0, 2.0]}, 'hybrid_pi.integral_limit'),
    ({'K_s': [1.0]}, 'K_s'),
])
def test_bad_hybrid_pi_parameters_are_refused_naming_the_field(params, field):
    with pytest.raises(ValueError, match=field.replace('.', r'\.')):
        build_law('hybrid_pi', params)


@pytest.mark.parametrize('name, params, field', [
    ('impedance', {'impedance.M_a': [0.0]}, 'impedance.M_a'),
    ('impedance', {'impedance.K_a': [-5.0]}, 'impedance.K_a'),
    ('impedance', {'impedance.K_p': [100.0]}, 'impedance.K_p'),
    ('arc', {'arc.epsilon_h': [0.0, 1.0]}, 'arc.epsilon_h'),
    ('arc', {'arc.gain_max': 'high'}, 'arc.gain_max'),
    ('arc', {'beta_min': [0.0]}, 'beta_min'),
])
def test_bad_baseline_parameters_are_refused_naming_the_field(name, params, field):
    with pytest.raises(ValueError, match=field.replace('.', r'\.')):
        build_law(name, params)


@pytest.mark.parametrize('name, params, message', [
    ('impedance', {'impedance.K_a': [2e9]}, r'^impedance\.K_a: .* at most 1e\+09 in magnitude'),   # GAIN_MAX
    ('impedance', {'impedance.D_a': [float('inf')]}, r'^impedance\.D_a: .* must be finite'),
    ('hybrid_pi', {'hybrid_pi.K_P_f': True}, r'^hybrid_pi\.K_P_f: True must be numeric'),
])
def test_baseline_gains_get_the_vsa_tables_checks_under_their_own_names(name, params, message):
    with pytest.raises(ValueError, match=message):
        build_law(name, params)


def test_law_from_params_reads_the_law_key():
    assert type(law_from_params({})).__name__ == 'VSALaw'
    assert type(law_from_params({'law': 'impedance'})).__name__ == 'ImpedanceLaw'


DURATION = 0.25


def test_the_runner_default_is_the_vsa_law_and_law_vsc_is_case_3():
    default = run_scenario('config/paper_case1.yaml', DURATION)
    vsa = run_scenario('config/paper_case1.yaml', DURATION, {'vsa_controller': {'law': 'vsa'}})
    for key in ('tau', 'e_f', 'beta_hat', 'truth_f_n'):
        np.testing.assert_array_equal(default[key], vsa[key])
    assert default.meta['law'] == 'vsa' and 'law' not in default.meta['controller_params_not_in_core']
    vsc = run_scenario('config/paper_case1.yaml', DURATION, {'vsa_controller': {'law': 'vsc'}})
    case3 = run_scenario('config/paper_case3.yaml', DURATION)
    np.testing.assert_array_equal(vsc['tau'], case3['tau'])
    assert not np.array_equal(vsc['tau'], default['tau'])


@pytest.mark.parametrize('name', ['hybrid_pi', 'impedance', 'arc'])
def test_the_runner_runs_each_baseline_on_the_paper_scenario(name):
    rec = run_scenario('config/paper_case1.yaml', DURATION, {'vsa_controller': {'law': name}})
    assert rec.meta['law'] == name and len(rec) == round(DURATION / 0.0025)
    assert np.all(rec['truth_f_n'] < 0) and not rec['saturated'].any()


def test_own_gains_of_any_law_are_checked_without_building_it():
    from vsa_controller.gains import Dims
    from vsa_controller.laws import check_own_gains, law_of_parameter
    dims = Dims(2, 1, 1)
    for law, key, bad in (('hybrid_pi', 'hybrid_pi.K_P_f', [-1.0]), ('impedance', 'impedance.K_a', [-5.0]),
                          ('robust_vsa', 'robust.k_e_min', 1.0e6)):
        assert law_of_parameter(key) == law
        check_own_gains(law, {}, dims)                       # the defaults are valid
        with pytest.raises(ValueError, match=f'^{key}'):
            check_own_gains(law, {key: bad}, dims)
    check_own_gains('vsa', {'hybrid_pi.K_P_f': [-1.0]}, dims)    # not vsa's: nothing of its own to check
    assert law_of_parameter('K_s') is None and law_of_parameter('gate.force_range') is None
