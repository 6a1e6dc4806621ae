"""Validation of node parameters that no live change can get past: names, types, ranges.

Both nodes validate every parameter write in ``add_on_set_parameters_callback`` with this
module, so a value that passes here cannot crash a node later:

- a parameter name must be a valid ROS 2 name (:func:`check_parameter_name`); rclpy's own
  check lets ``''`` through;
- a double accepts an int (YAML ``k: 5``; the parameter must be declared with
  ``dynamic_typing`` for rclpy to hand it over), an int a whole double (``2.0``), neither
  a bool or a string; numbers must be finite and inside their range;
- a time that becomes a timer period (rclpy timers take int nanoseconds, and a period
  above about 9.2e9 s overflows int64 and crashes at the next ``timer.reset()``) is at most
  :data:`TIMER_MAX_S`.

The standard library only: usable by the nodes, the launcher and the docs alike.
"""
from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

TIMER_MAX_S = 1.0e6
"""[s] upper bound for any time a node turns into a timer period or a deadline (11.6 days;
int64 nanoseconds would overflow above 9.2e9 s)."""

_TOKEN = re.compile(r'[A-Za-z_][A-Za-z0-9_]*\Z')
KINDS = ('double', 'int', 'bool', 'string', 'double_array', 'string_array')


def check_parameter_name(name: Any) -> None:
    """ValueError unless ``name`` is a valid ROS 2 parameter name.

    The rules (rcl's parameter names, and the ROS 2 topic/name tokens): a non-empty string
    of tokens separated by single '.', each token of [A-Za-z0-9_] not starting with a
    digit and at most 255 characters, no '__' (reserved by ROS), no leading or trailing '.'.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f'parameter name: {name!r} must be a non-empty string')
    for token in name.split('.'):
        if not token:
            raise ValueError(f'parameter name: {name!r} has an empty token (leading, trailing or double ".")')
        if not _TOKEN.match(token):
            raise ValueError(f'parameter name: {name!r}: token {token!r} must be letters, digits and "_", '
                             'not starting with a digit')
        if len(token) > 255:
            raise ValueError(f'parameter name: {name[:40]!r}...: token longer than 255 characters')
        if '__' in token:
            raise ValueError(f'parameter name: {name!r}: "__" is reserved')


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter: what it is and which values it takes.

    kind: one of :data:`KINDS`. low/high: bounds of a number (or of each array entry);
    low_open/high_open make a bound exclusive. timer: the value is a time [s] that becomes a
    timer period or deadline, so it must be <= TIMER_MAX_S (and > 0 unless low allows 0).
    choices: the allowed strings. size: the required array length (None: any).
    """

    name: str
    kind: str
    default: Any
    meaning: str = ''
    unit: str = '-'
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False
    timer: bool = False
    choices: tuple[str, ...] = ()
    size: int | None = None

    def __post_init__(self) -> None:
        check_parameter_name(self.name)
        if self.kind not in KINDS:
            raise ValueError(f'{self.name}: kind {self.kind!r} must be one of {", ".join(KINDS)}')
        check_value(self, self.default)  # a table row whose default is invalid is a bug

    @property
    def upper(self) -> float:
        """The effective upper bound (TIMER_MAX_S for timer values)."""
        return min(self.high, TIMER_MAX_S) if self.timer else self.high

    def valid_range(self) -> str:
        """The valid range in words (descriptors, README)."""
        if self.kind == 'bool':
            return 'true or false'
        if self.kind in ('string', 'string_array'):
            return ' | '.join(self.choices) if self.choices else 'any text'
        lo = '' if self.low == -math.inf else f'{self.low:g} {"<" if self.low_open else "<="} '
        hi = '' if self.upper == math.inf else f' {"<" if self.high_open else "<="} {self.upper:g}'
        each = ' (each entry)' if self.kind == 'double_array' else ''
        return f'{lo}x{hi}{each}, finite' + (', integer' if self.kind == 'int' else '')


def _number(spec: ParamSpec, value: Any, label: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f'{label}: {value!r} must be a number')
    if spec.kind == 'int' and not isinstance(value, int) and not (math.isfinite(value) and value == int(value)):
        raise ValueError(f'{label}: {value!r} must be an integer')   # 2.0 from a YAML file is a whole number
    x = float(value) if not isinstance(value, int) or abs(value) < 2 ** 1000 else math.inf
    if not math.isfinite(x):
        raise ValueError(f'{label}: {value!r} must be finite')
    below = x <= spec.low if spec.low_open else x < spec.low
    above = x >= spec.upper if spec.high_open else x > spec.upper
    if below or above:
        raise ValueError(f'{label}: {value!r} must be {spec.valid_range()}')
    return x


def check_value(spec: ParamSpec, value: Any) -> Any:
    """The value converted to its kind (int -> float for a double); ValueError naming the
    field and the value otherwise."""
    name = spec.name
    if spec.kind == 'bool':
        if not isinstance(value, bool):
            raise ValueError(f'{name}: {value!r} must be true or false')
        return value
    if spec.kind == 'string':
        if not isinstance(value, str):
            raise ValueError(f'{name}: {value!r} must be a string')
        if spec.choices and value not in spec.choices:
            raise ValueError(f'{name}: {value!r} must be one of {", ".join(spec.choices)}')
        return value
    if spec.kind in ('double_array', 'string_array'):
        if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
            raise ValueError(f'{name}: {value!r} must be a list')
        items = list(value)
        if spec.size is not None and len(items) != spec.size:
            raise ValueError(f'{name}: {items!r} has {len(items)} entries; expected {spec.size}')
        if spec.kind == 'string_array':
            bad = [v for v in items if not isinstance(v, str) or (spec.choices and v not in spec.choices)]
            if bad:
                raise ValueError(f'{name}: {bad[0]!r} must be ' + (' | '.join(spec.choices) or 'a string'))
            return items
        return [_number(spec, v, f'{name}[{i}]') for i, v in enumerate(items)]
    x = _number(spec, value, name)
    return int(x) if spec.kind == 'int' else x


def validate_parameters(specs: Mapping[str, ParamSpec], updates: Mapping[str, Any],
                        others_ok: bool = False) -> dict[str, Any]:
    """Check a batch of parameter writes; return the converted values of the ones in ``specs``.

    Every name is checked with :func:`check_parameter_name` (also names not in ``specs``);
    a name not in ``specs`` is refused unless ``others_ok`` (other tables, e.g. the gains,
    validate those). ValueError naming the first bad field and value.
    """
    out: dict[str, Any] = {}
    for name, value in updates.items():
        check_parameter_name(name)
        if name in specs:
            out[name] = check_value(specs[name], value)
        elif not others_ok:
            raise ValueError(f'{name}: not a parameter of this node (known: {", ".join(sorted(specs))})')
    return out
