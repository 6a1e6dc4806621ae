"""The gain table and its validation: every kind of bad value is refused, naming the field."""
import math

import numpy as np
import pytest

from vsa_controller.gains import GAIN_NAMES, GAIN_TABLE, Dims, defaults, make_gains

DIMS = Dims(n=2, m=1, k=1)


def test_defaults_are_the_papers_section_4_values():
    g = make_gains({}, DIMS)
    np.testing.assert_array_equal(g.K_s, np.diag([100.0, 100.0]))
    np.testing.assert_array_equal(g.epsilon, [1.0, 1.0])
    assert g.D_f[0, 0] == 0.02 and g.D_p[0, 0] == 20.0 and g.Gamma[0, 0] == 0.01
    np.testing.assert_array_equal(g.Delta, [0.01, 0.015])
    assert g.beta_hat_0[0] == pytest.approx(1 / 500) and g.K_e_hat[0, 0] == 500.0 and g.delta_Ke[0, 0] == 5000.0
    assert g.mu_max[0] == 0.2 and g.switching == 'sat' and g.adaptation == 'adaptive'


def test_table_rows_are_complete_and_unique():
    assert len(set(GAIN_NAMES)) == len(GAIN_NAMES)
    for spec in GAIN_TABLE:
        assert spec.meaning and spec.unit and spec.valid_range()
    assert set(defaults()) == set(GAIN_NAMES)


def test_full_matrices_are_accepted():
    g = make_gains({'K_s': [100.0, 10.0, 10.0, 80.0]}, DIMS)
    np.testing.assert_array_equal(g.K_s, [[100.0, 10.0], [10.0, 80.0]])


@pytest.mark.parametrize('name, value, words', [
    ('K_s', [100.0, math.nan], 'finite'),
    ('K_s', [100.0, math.inf], 'finite'),
    ('K_s', [100.0, -1.0], 'positive definite'),
    ('K_s', [100.0, 0.0], 'positive definite'),
    ('K_s', [100.0, 1.0, 2.0, 100.0], 'symmetric'),
    ('K_s', [1.0, 2.0, 2.0, 1.0], 'positive definite'),
    ('K_s', [100.0, 100.0, 100.0], 'expected 2'),
    ('K_s', 'fast', 'numeric'),
    ('epsilon', [1.0, 0.0], '> 0'),
    ('epsilon', [1.0], 'expected 2'),
    ('D_f', [-0.02], 'positive definite'),
    ('D_p', [20.0, 20.0], 'expected 1'),
    ('Gamma', [0.0], 'positive definite'),
    ('Delta', [0.01, -0.015], '> 0'),
    ('switching', 'smooth', 'sat, sgn'),
    ('adaptation', 'on', 'adaptive, fixed'),
    ('projection', 1.0, 'true or false'),
    ('sigma', -0.1, '>= 0'),
    ('delta_Ke', [-1.0], '>= 0'),
    ('mu_max', [math.nan], 'finite'),
    ('joint_viscous_bound', [0.1, -0.1], '>= 0'),
    ('contact_threshold', 0.0, '> 0'),
    ('contact_threshold', [0.1, 0.2], 'single number'),
    ('beta_hat_0', [0.002, 0.001], 'expected 1'),
])
def test_bad_values_are_refused_naming_field_and_value(name, value, words):
    with pytest.raises(ValueError) as err:
        make_gains({name: value}, DIMS)
    text = str(err.value)
    assert text.startswith(name + ':')
    assert words in text


def test_inconsistent_sets_are_refused():
    with pytest.raises(ValueError, match='beta_min'):
        make_gains({'beta_min': [0.01], 'beta_max': [0.001]}, DIMS)
    with pytest.raises(ValueError, match='beta_hat_0'):
        make_gains({'beta_hat_0': [0.5]}, DIMS)
    with pytest.raises(ValueError, match='not a gain'):
        make_gains({'K_p': [1.0]}, DIMS)


# --- the compliance bounds per parameterisation of K_f = K_e^-1 (15) ---------------------
@pytest.mark.parametrize('name', ['beta_min', 'beta_max', 'beta_hat_0'])
@pytest.mark.parametrize('value', [-1.0, 0.0])
@pytest.mark.parametrize('projection', [True, False])
def test_scalar_compliance_bounds_and_estimate_must_be_positive(name, value, projection):
    # m = 1: beta = k_f itself; the campaign's case: one field set to -1 (or 0), the others as they are
    values = {name: [value], 'projection': projection}
    with pytest.raises(ValueError) as err:
        make_gains(values, DIMS)
    assert str(err.value).startswith(name + ':') and '> 0' in str(err.value), err.value


def _dims(kind: str) -> tuple[Dims, object]:
    from vsa_controller.adaptation import ComplianceParameterization
    P = ComplianceParameterization.named(kind, 2)
    return Dims(n=3, m=2, k=P.k), P


def test_compliance_entries_are_the_diagonal_of_K_f():
    from vsa_controller.adaptation import ComplianceParameterization
    np.testing.assert_array_equal(ComplianceParameterization.diagonal(3).compliance_entries(), [True] * 3)
    # full, m = 3: beta = K_f[0,0], K_f[0,1], K_f[0,2], K_f[1,1], K_f[1,2], K_f[2,2]
    np.testing.assert_array_equal(ComplianceParameterization.full_symmetric(3).compliance_entries(),
                                  [True, False, False, True, False, True])
    assert ComplianceParameterization.for_size(2, 2).k == 2 and ComplianceParameterization.for_size(2, 3).k == 3
    with pytest.raises(ValueError, match='K_f_parameterization'):
        ComplianceParameterization.for_size(2, 4)


def test_diagonal_parameterisation_refuses_a_negative_entry():
    dims, P = _dims('diagonal')
    base = {'Delta': [0.01] * 3, 'epsilon': [1.0] * 3, 'K_s': [100.0] * 3, 'D_f': [0.02] * 2, 'K_e_hat': [500.0] * 2,
            'delta_Ke': [5000.0] * 2, 'mu_max': [0.2] * 2, 'joint_viscous_bound': [0.1] * 3,
            'joint_coulomb_bound': [0.2] * 3, 'disturbance_bound': [0.3] * 3, 'Gamma': [0.01] * 2,
            'beta_hat_0': [0.002, 0.002], 'beta_min': [1e-5, 1e-5], 'beta_max': [0.01, 0.01]}
    make_gains(base, dims, P)
    for name, value in (('beta_min', [1e-5, -0.005]), ('beta_hat_0', [0.002, -0.001])):
        with pytest.raises(ValueError, match=f'^{name}: .*entry 1'):
            make_gains({**base, name: value, 'projection': False}, dims, P)


def test_full_parameterisation_lets_the_coupling_be_negative_not_the_diagonal():
    dims, P = _dims('full')        # beta = K_f[0,0], K_f[0,1], K_f[1,1]
    base = {'Delta': [0.01] * 3, 'epsilon': [1.0] * 3, 'K_s': [100.0] * 3, 'D_f': [0.02] * 2, 'K_e_hat': [500.0] * 2,
            'delta_Ke': [5000.0] * 2, 'mu_max': [0.2] * 2, 'joint_viscous_bound': [0.1] * 3,
            'joint_coulomb_bound': [0.2] * 3, 'disturbance_bound': [0.3] * 3, 'Gamma': [0.01] * 3,
            'beta_hat_0': [0.002, -0.0005, 0.002], 'beta_min': [1e-5, -0.005, 1e-5], 'beta_max': [0.01, 0.005, 0.01]}
    g = make_gains(base, dims, P)                   # a negative coupling, bound and estimate: accepted
    assert g.beta_min[1] == -0.005 and g.beta_hat_0[1] == -0.0005
    assert make_gains(base, dims).beta_min[1] == -0.005     # the parameterisation from k = 3 (m = 2)
    for name, value in (('beta_min', [-1.0, -0.005, 1e-5]), ('beta_max', [0.01, 0.005, -1.0]),
                        ('beta_hat_0', [0.002, 0.0, -0.002])):
        bad = {**base, name: value, 'projection': False}
        with pytest.raises(ValueError, match=f'^{name}: .*> 0 in entry'):
            make_gains(bad, dims, P)
    # positive diagonal but K_f(beta_hat_0) = [[0.002, 0.003], [0.003, 0.002]] indefinite
    with pytest.raises(ValueError, match='^beta_hat_0: .*positive definite'):
        make_gains({**base, 'beta_hat_0': [0.002, 0.003, 0.002], 'projection': False}, dims, P)
