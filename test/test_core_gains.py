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
