"""The robust VSA law's own settings: one table (``ROBUST_TABLE``), one frozen value.

Beyond Yao, Chan and Wang, Automatica 30(9), 1994: these settings shape the measurement
conditioning, the discrete-time margin, the adaptation gating and the contact phase that
``vsa_controller.robust`` adds around the paper's law (23)-(25); the paper's gains
(``gains.GAIN_TABLE``) keep their meaning. Every name is a controller parameter
``robust.<name>``; all are scalars (typed doubles in ROS).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

PREFIX = 'robust.'


@dataclass(frozen=True)
class RobustSpec:
    """One row: name (without ``robust.``), meaning, unit, default, low/high bounds and
    whether each bound is included (the valid range)."""

    name: str
    meaning: str
    unit: str
    default: float
    low: float
    high: float = float('inf')
    low_open: bool = False
    high_open: bool = False

    def valid_range(self) -> str:
        lo = f'{"(" if self.low_open else "["}{self.low:g}'
        hi = 'inf)' if np.isinf(self.high) else f'{self.high:g}{")" if self.high_open else "]"}'
        return f'{lo}, {hi}'

    def check(self, value: Any) -> float:
        """value as a float inside the valid range, else ValueError naming ``robust.<name>``."""
        key = PREFIX + self.name
        if isinstance(value, (bool, str)) or value is None:
            raise ValueError(f'{key}: {value!r} must be a number')
        try:
            x = float(np.asarray(value, dtype=float).reshape(()))
        except (TypeError, ValueError):
            raise ValueError(f'{key}: {value!r} must be a single number') from None
        below = x <= self.low if self.low_open else x < self.low
        above = x >= self.high if self.high_open else x > self.high
        if not np.isfinite(x) or below or above:
            raise ValueError(f'{key}: {value!r} must lie in {self.valid_range()}')
        return x


ROBUST_TABLE: tuple[RobustSpec, ...] = (
    RobustSpec('design_delay', 'command delay d the margins are designed for (periods of T)', 'periods', 2.0, 0.0,
               10.0),
    RobustSpec('gain_fraction', 'fraction of the delayed-loop stability limit 2 sin(pi/(2(2d+1))) used',
               '-', 0.8, 0.0, 1.0, low_open=True, high_open=True),
    RobustSpec('qd_cutoff', "cut-off of the first-order low-pass on q'", 'Hz', 40.0, 0.0, float('inf'), low_open=True),
    RobustSpec('qd_from_q', "weight w of the backward difference (q_k - q_k-1)/T in the law's q': "
               "w (q_k - q_k-1)/T + (1 - w) low-pass(q'); 0 = the filtered q' alone", '-', 1.0, 0.0, 1.0),
    RobustSpec('f_cutoff', 'cut-off of the first-order low-pass on f_n', 'Hz', 80.0, 0.0, float('inf'), low_open=True),
    RobustSpec('observer_cutoff', 'cut-off f_o of the force observer (O) once k_e is identified: the contact '
               'model predicts f_n from r_f, a low-pass at f_o corrects it by the sensor; 0 = off (the '
               'low-pass on f_n alone)', 'Hz', 5.0, 0.0),
    RobustSpec('qdd_max', "bound on abs(q'') for the velocity filter's lag bound (L)", 'rad/s^2', 5.0, 0.0),
    RobustSpec('dead_zone', 'dead zone on e_f of the adaptation (17)', 'N', 0.2, 0.0),
    RobustSpec('adaptation_ratio', "largest adaptation rate Gamma Y_1^2 / D_f of (17), in units of the force "
               'loop rate D_f k_low (R4)', '-', 0.1, 0.0, 1.0, low_open=True),
    RobustSpec('integral_ratio', 'rate of the integral terms (R3) in units of their loop rates: omega_I = this '
               'D_f k_low, omega_p = this lambda_min(D_p); 0 = off', '-', 0.5, 0.0, 1.0),
    RobustSpec('integral_limit', 'limit on abs(e_I), e_I = omega_I int e_f dt (R3) (anti-windup)', 'N', 5.0, 0.0),
    RobustSpec('integral_limit_p', 'limit on abs(e_Ip), e_Ip = omega_p int e_p dt (R3) (anti-windup)', 'm', 0.005, 0.0),
    RobustSpec('touch_force', 'light contact force abs(f_d) asked for in the approach and where a gentle ramp starts',
               'N', 1.0, 0.0, low_open=True),
    RobustSpec('approach_speed', 'normal speed toward the surface before contact', 'm/s', 0.02, 0.0, low_open=True),
    RobustSpec('detect_force', 'contact detected when the filtered abs(f_n) exceeds this ...', 'N', 0.5, 0.0,
               low_open=True),
    RobustSpec('detect_time', '... for this long', 's', 0.005, 0.0),
    RobustSpec('ramp_time', 'time of the smooth ramp from the start force to f_nd(t)', 's', 0.1, 0.0, low_open=True),
    RobustSpec('lost_time', 'abs(f_n) below contact_threshold this long in contact: back to the approach', 's',
               0.05, 0.0, low_open=True),
    RobustSpec('id_force', 'force change from the touch point needed to identify k_e (least squares)', 'N', 1.0, 0.0,
               low_open=True),
    RobustSpec('k_e_min', 'lower end of the prior stiffness interval (10) of every surface', 'N/m', 100.0, 0.0,
               low_open=True),
    RobustSpec('k_e_max', 'upper end of the prior stiffness interval (10): the stiffest surface the start must '
               'survive', 'N/m', 60000.0, 0.0, low_open=True),
    RobustSpec('k_e_rel_error',
               'relative error bound rho_k of the identified stiffness: k_e within k_e,id (1 +- rho_k)',
               '-', 0.3, 0.0, 1.0, low_open=True, high_open=True),
)

ROBUST_NAMES = tuple(PREFIX + s.name for s in ROBUST_TABLE)
_SPEC = {s.name: s for s in ROBUST_TABLE}


@dataclass(frozen=True)
class RobustGains:
    """The validated values of ROBUST_TABLE (see each row); frozen."""

    design_delay: float
    gain_fraction: float
    qd_cutoff: float
    qd_from_q: float
    f_cutoff: float
    observer_cutoff: float
    qdd_max: float
    dead_zone: float
    adaptation_ratio: float
    integral_ratio: float
    integral_limit: float
    integral_limit_p: float
    touch_force: float
    approach_speed: float
    detect_force: float
    detect_time: float
    ramp_time: float
    lost_time: float
    id_force: float
    k_e_min: float
    k_e_max: float
    k_e_rel_error: float



def robust_defaults() -> dict[str, float]:
    """``{'robust.<name>': default}`` for every row."""
    return {PREFIX + s.name: s.default for s in ROBUST_TABLE}


def spec_markdown() -> str:
    """ROBUST_TABLE as a Markdown table (parameter, meaning, unit, valid range, default)."""
    lines = ['| parameter | meaning | unit | valid | default |', '|---|---|---|---|---|']
    lines += [f'| `{PREFIX}{s.name}` | {s.meaning} | {s.unit} | {s.valid_range()} | `{s.default:g}` |'
              for s in ROBUST_TABLE]
    return '\n'.join(lines)


def make_robust_gains(values: Mapping[str, Any]) -> RobustGains:
    """Validate ``robust.*`` values (missing ones take the defaults). Keys without the
    prefix are refused, as are unknown ``robust.*`` names and k_e_min >= k_e_max
    (ValueError naming the key)."""
    checked: dict[str, float] = {}
    for key, value in values.items():
        if not key.startswith(PREFIX) or key[len(PREFIX):] not in _SPEC:
            raise ValueError(f'{key}: not a parameter of the robust VSA law (known: {", ".join(ROBUST_NAMES)})')
        checked[key[len(PREFIX):]] = _SPEC[key[len(PREFIX):]].check(value)
    out = RobustGains(**{s.name: checked.get(s.name, s.default) for s in ROBUST_TABLE})
    if out.k_e_min >= out.k_e_max:
        raise ValueError(f'{PREFIX}k_e_min: {out.k_e_min!r} must be below {PREFIX}k_e_max {out.k_e_max!r}')
    return out
