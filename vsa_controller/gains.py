"""Every gain and option of the VSA law, in one table, and their validation.

Yao, Chan and Wang, Automatica 30(9), 1994. Names are the paper's symbols (``K_s``,
``epsilon``, ``D_f``, ``D_p``, ``Gamma``, ``Delta``, ...); the same names are the ROS
parameters of the controller node, the keys of the params YAML and the rows of the
README's parameter list, all generated from ``GAIN_TABLE``. Defaults are Section 4's.

Sizes: n joints = task coordinates, m surfaces (normal directions), k compliance
parameters (15). A matrix gain is given as a flat list: p entries for a diagonal matrix
or p*p entries (row-major) for a full one.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from .adaptation import ComplianceParameterization


@dataclass(frozen=True)
class Dims:
    """n joints/task coordinates, m normal directions, k compliance parameters."""

    n: int
    m: int
    k: int

    def size(self, key: str) -> int:
        return {'n': self.n, 'm': self.m, 'n-m': self.n - self.m, 'k': self.k, '1': 1}[key]


@dataclass(frozen=True)
class GainSpec:
    """One row of the gain table.

    kind: 'spd' (s.p.d. matrix), 'nonneg_matrix' (elementwise >= 0), 'positive' /
    'nonneg' (vector, elementwise > 0 / >= 0), 'vector' (finite), 'compliance' (the k
    entries of beta, finite; which must be > 0 depends on the parameterisation of K_f and is
    checked by make_gains), 'scalar_positive',
    'scalar_nonneg', 'choice', 'bool'. size: the dimension key of Dims ('n', 'm', 'n-m',
    'k', or '1' for scalars).
    """

    name: str
    symbol: str
    meaning: str
    unit: str
    kind: str
    size: str
    default: Any
    choices: tuple[str, ...] = ()

    def valid_range(self) -> str:
        """The valid range in words (README and ParameterDescriptor)."""
        p = self.size if len(self.size) == 1 else f'({self.size})'
        return {
            'spd': f'{self.size} diagonal entries > 0, or {p}x{p} s.p.d. row-major',
            'nonneg_matrix': f'{self.size} diagonal or {p}x{p} entries, all >= 0',
            'positive': f'{self.size} values, each > 0',
            'nonneg': f'{self.size} values, each >= 0',
            'vector': f'{self.size} finite values',
            'compliance': f'{self.size} finite values; a compliance entry > 0 (diagonal K_f: every one; full: '
                          'K_f[i, i]; a full coupling K_f[i, j] may be < 0)',
            'scalar_positive': '> 0',
            'scalar_nonneg': '>= 0',
            'choice': ' | '.join(self.choices),
            'bool': 'true or false',
        }[self.kind]


GAIN_TABLE: tuple[GainSpec, ...] = (
    GainSpec('K_s', 'K_s', 'switching-function feedback gain of (23)', 'N s/m', 'spd', 'n', [100.0, 100.0]),
    GainSpec('epsilon', 'eps', 'switching gain of (23) (reaching speed, Theorem 2)', 'N', 'positive', 'n', [1.0, 1.0]),
    GainSpec('D_f', 'D_f', 'force error feedback of the force design function (16)', 'm/(N s)', 'spd', 'm', [0.02]),
    GainSpec('D_p', 'D_p', 'motion error feedback of z_p = r_pd\' - D_p e_p', '1/s', 'spd', 'n-m', [20.0]),
    GainSpec('Gamma', 'Gamma', 'adaptation gain of (17)', 'm/N^3', 'spd', 'k', [0.01]),
    GainSpec('Delta', 'Delta', "boundary-layer thickness of sat(s/Delta) (Remark 2); used when switching is 'sat'",
             'm/s', 'positive', 'n', [0.01, 0.015]),
    GainSpec('switching', 'sgn / sat', "'sgn': the discontinuous law (23) as written; 'sat': boundary layer (Remark 2) "
             'in both switching terms', '-', 'choice', '1', 'sat', ('sat', 'sgn')),
    GainSpec('adaptation', '(17)', "'adaptive': beta_hat by (17); 'fixed': beta_hat held at beta_hat_0 (case 3)",
             '-', 'choice', '1', 'adaptive', ('adaptive', 'fixed')),
    GainSpec('beta_hat_0', 'beta_hat(0)', 'initial compliance estimate (15); reset_adaptation returns here',
             'm/N', 'compliance', 'k', [0.002]),
    GainSpec('sigma', 'sigma', 'sigma-modification of (17) toward beta_hat_0 (Remark 2); 0 = off', '1/s',
             'scalar_nonneg', '1', 0.0),
    GainSpec('projection', 'Proj', 'project beta_hat onto [beta_min, beta_max]', '-', 'bool', '1', True),
    GainSpec('beta_min', 'beta_min', 'lower projection bound of beta_hat', 'm/N', 'compliance', 'k', [1.0e-5]),
    GainSpec('beta_max', 'beta_max', 'upper projection bound of beta_hat', 'm/N', 'compliance', 'k', [0.01]),
    GainSpec('K_e_hat_mode', '^K_e', "'constant': ^K_e = K_e_hat; 'from_K_f': ^K_e = ^K_f^-1 from the adaptation (21)",
             '-', 'choice', '1', 'constant', ('constant', 'from_K_f')),
    GainSpec('K_e_hat', '^K_e', 'constant stiffness estimate used in z_1\' (21)', 'N/m', 'spd', 'm', [500.0]),
    GainSpec('delta_Ke', 'delta_Ke', 'elementwise bound on |K_e - ^K_e| (10), (22)', 'N/m', 'nonneg_matrix', 'm',
             [5000.0]),
    GainSpec('mu_max', 'delta_Lr', 'friction coefficient bound per surface; gives delta_Lr (10)', '-', 'nonneg', 'm',
             [0.2]),
    GainSpec('joint_viscous_bound', 'delta_F~', 'bound on joint viscous friction coefficients (part of delta_F~)',
             'N m s/rad', 'nonneg', 'n', [0.1, 0.1]),
    GainSpec('joint_coulomb_bound', 'delta_F~', 'bound on joint Coulomb friction (part of delta_F~)', 'N m', 'nonneg',
             'n', [0.2, 0.2]),
    GainSpec('disturbance_bound', 'delta_F~', 'bound on the additive joint disturbance f~(t) (part of delta_F~)', 'N m',
             'nonneg', 'n', [0.3, 0.3]),
    GainSpec('contact_threshold', '-', 'contact counts as lost when |f_n| is below this while f_nd < 0', 'N',
             'scalar_positive', '1', 0.2),
)

GAIN_NAMES = tuple(g.name for g in GAIN_TABLE)
_SPEC = {g.name: g for g in GAIN_TABLE}


@dataclass(frozen=True)
class Gains:
    """A validated gain set (frozen). Matrices are full numpy arrays; see GAIN_TABLE."""

    K_s: np.ndarray
    epsilon: np.ndarray
    D_f: np.ndarray
    D_p: np.ndarray
    Gamma: np.ndarray
    Delta: np.ndarray
    switching: str
    adaptation: str
    beta_hat_0: np.ndarray
    sigma: float
    projection: bool
    beta_min: np.ndarray
    beta_max: np.ndarray
    K_e_hat_mode: str
    K_e_hat: np.ndarray
    delta_Ke: np.ndarray
    mu_max: np.ndarray
    joint_viscous_bound: np.ndarray
    joint_coulomb_bound: np.ndarray
    disturbance_bound: np.ndarray
    contact_threshold: float


def defaults() -> dict[str, Any]:
    """The paper's (Section 4) values of every gain, as parameter values."""
    return {g.name: g.default for g in GAIN_TABLE}


GAIN_MAX = 1.0e9
"""Largest magnitude of any gain entry: far beyond anything physical for an arm, small enough
that products of gains and states stay far from overflow."""


def _numbers(name: str, value: Any) -> np.ndarray:
    if isinstance(value, (bool, str)) or value is None:
        raise ValueError(f'{name}: {value!r} must be numeric')
    try:
        a = np.atleast_1d(np.asarray(value, dtype=float)).ravel()
    except (TypeError, ValueError):
        raise ValueError(f'{name}: {value!r} must be numeric') from None
    if not np.all(np.isfinite(a)):
        raise ValueError(f'{name}: {value!r} must be finite')
    if np.any(np.abs(a) > GAIN_MAX):
        raise ValueError(f'{name}: {value!r} must be at most {GAIN_MAX:g} in magnitude')
    return a


def _matrix(name: str, a: np.ndarray, p: int) -> np.ndarray:
    if a.size == p:
        return np.diag(a)
    if a.size == p * p:
        return a.reshape(p, p)
    raise ValueError(f'{name}: {a.tolist()!r} has {a.size} entries; expected {p} (diagonal) or {p * p} (full)')


def validate_one(name: str, value: Any, dims: Dims) -> Any:
    """Convert and check one gain; ValueError naming the field and the value."""
    if name not in _SPEC:
        raise ValueError(f'{name}: not a gain of the VSA controller (known: {", ".join(GAIN_NAMES)})')
    return check_gain(_SPEC[name], value, dims, name)


def check_gain(spec: GainSpec, value: Any, dims: Dims, name: str) -> Any:
    """One value of the row ``spec`` converted (a float, a bool, a choice, an array, a
    matrix for 'spd' / 'nonneg_matrix') and checked; ValueError naming ``name`` (the
    parameter, e.g. ``hybrid_pi.K_I_f`` for a baseline's row) and the value."""
    p = dims.size(spec.size)
    if spec.kind == 'choice':
        if value not in spec.choices:
            raise ValueError(f'{name}: {value!r} must be one of {", ".join(spec.choices)}')
        return value
    if spec.kind == 'bool':
        if not isinstance(value, (bool, np.bool_)):
            raise ValueError(f'{name}: {value!r} must be true or false')
        return bool(value)
    a = _numbers(name, value)
    if spec.kind in ('scalar_positive', 'scalar_nonneg'):
        if a.size != 1:
            raise ValueError(f'{name}: {value!r} must be a single number')
        if (spec.kind == 'scalar_positive' and a[0] <= 0) or a[0] < 0:
            raise ValueError(f'{name}: {value!r} must be {spec.valid_range()}')
        return float(a[0])
    if spec.kind in ('spd', 'nonneg_matrix'):
        A = _matrix(name, a, p)
        if spec.kind == 'nonneg_matrix':
            if np.any(A < 0):
                raise ValueError(f'{name}: {value!r} must have all entries >= 0')
            return A
        if not np.allclose(A, A.T, rtol=0, atol=1e-12 * max(1.0, np.abs(A).max())):
            raise ValueError(f'{name}: {value!r} must be symmetric')
        if p and np.linalg.eigvalsh(A).min() <= 0:
            raise ValueError(f'{name}: {value!r} must be positive definite')
        return A
    if a.size != p:
        raise ValueError(f'{name}: {value!r} has {a.size} entries; expected {p}')
    if spec.kind == 'positive' and np.any(a <= 0):
        raise ValueError(f'{name}: {value!r} must have every entry > 0')
    if spec.kind == 'nonneg' and np.any(a < 0):
        raise ValueError(f'{name}: {value!r} must have every entry >= 0')
    return a


def make_gains(values: Mapping[str, Any], dims: Dims,
               parameterization: ComplianceParameterization | None = None) -> Gains:
    """Validate a complete set of gains (missing ones take the paper's defaults).

    parameterization: K_f(beta) of (15) the gains are for (None: the named one that has
    dims.k parameters, ComplianceParameterization.for_size). The compliance bounds and the
    initial estimate are checked per parameterisation: K_f = K_e^-1 is s.p.d., so an entry
    of beta that is a compliance (every entry of 'diagonal', the diagonal entries K_f[i, i]
    of 'full'; ComplianceParameterization.compliance_entries) must be > 0 in beta_min,
    beta_max and beta_hat_0 [m/N], while an off-diagonal entry of 'full' (a coupling) may
    be negative; K_f(beta_hat_0) must be s.p.d. as a whole; beta_min < beta_max entrywise;
    and beta_min <= beta_hat_0 <= beta_max when projecting.

    Raises ValueError naming the first bad field and its value, or the inconsistency.
    """
    unknown = [k for k in values if k not in _SPEC]
    if unknown:
        raise ValueError(f'{unknown[0]}: not a gain of the VSA controller (known: {", ".join(GAIN_NAMES)})')
    merged = {**defaults(), **values}
    checked = {name: validate_one(name, merged[name], dims) for name in GAIN_NAMES}
    P = parameterization if parameterization is not None else ComplianceParameterization.for_size(dims.m, dims.k)
    compliance = P.compliance_entries()
    for name in ('beta_min', 'beta_max', 'beta_hat_0'):
        bad = np.flatnonzero(compliance & ~(checked[name] > 0))
        if bad.size:
            raise ValueError(f'{name}: {checked[name].tolist()!r} must be > 0 in entry {int(bad[0])} '
                             '(a compliance, a diagonal entry of K_f = K_e^-1)')
    if np.any(checked['beta_min'] >= checked['beta_max']):
        raise ValueError(f"beta_min: {checked['beta_min'].tolist()!r} must be below beta_max "
                         f"{checked['beta_max'].tolist()!r}")
    if checked['projection'] and np.any((checked['beta_hat_0'] < checked['beta_min'])
                                        | (checked['beta_hat_0'] > checked['beta_max'])):
        raise ValueError(f"beta_hat_0: {checked['beta_hat_0'].tolist()!r} must lie in [beta_min, beta_max] "
                         'when projection is on')
    K_f0 = P.K_f(checked['beta_hat_0'])
    if np.linalg.eigvalsh(0.5 * (K_f0 + K_f0.T)).min() <= 0:
        raise ValueError(f"beta_hat_0: {checked['beta_hat_0'].tolist()!r} gives K_f = {K_f0.tolist()!r}, "
                         'which must be positive definite (a compliance)')
    return Gains(**checked)
