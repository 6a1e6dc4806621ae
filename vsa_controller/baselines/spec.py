"""Gain tables of the baseline laws: one row per gain, validated once into a frozen value.

A baseline's gains are ROS parameters named ``<law>.<symbol>`` (``hybrid_pi.K_I_f``), so they
sit beside the VSA gains (vsa_controller.gains) in one flat parameter section without
clashing. The row type is the VSA table's :class:`~vsa_controller.gains.GainSpec`; the kinds
used here: 'spd' (p diagonal entries > 0, or p*p s.p.d. row-major), 'positive' / 'nonneg'
(p values > 0 / >= 0). Sizes are Dims keys ('n', 'm', 'n-m').
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..gains import Dims, GainSpec


def check_value(spec: GainSpec, value: Any, dims: Dims, prefix: str) -> np.ndarray:
    """One gain as an array (a matrix for 'spd'); ValueError naming ``prefix.name`` and the value."""
    name = f'{prefix}.{spec.name}'
    p = dims.size(spec.size)
    if isinstance(value, (bool, str)) or value is None:
        raise ValueError(f'{name}: {value!r} must be numeric')
    try:
        a = np.atleast_1d(np.asarray(value, dtype=float)).ravel()
    except (TypeError, ValueError):
        raise ValueError(f'{name}: {value!r} must be numeric') from None
    if not np.all(np.isfinite(a)):
        raise ValueError(f'{name}: {value!r} must be finite')
    if spec.kind == 'spd':
        if a.size not in (p, p * p):
            raise ValueError(f'{name}: {value!r} has {a.size} entries; expected {p} (diagonal) or {p * p} (full)')
        A = np.diag(a) if a.size == p else a.reshape(p, p)
        if not np.allclose(A, A.T, rtol=0, atol=1e-12 * max(1.0, np.abs(A).max())):
            raise ValueError(f'{name}: {value!r} must be symmetric')
        if np.linalg.eigvalsh(A).min() <= 0:
            raise ValueError(f'{name}: {value!r} must be positive definite')
        return A
    if a.size != p:
        raise ValueError(f'{name}: {value!r} has {a.size} entries; expected {p}')
    if spec.kind == 'positive' and np.any(a <= 0):
        raise ValueError(f'{name}: {value!r} must have every entry > 0')
    if spec.kind == 'nonneg' and np.any(a < 0):
        raise ValueError(f'{name}: {value!r} must have every entry >= 0')
    return a


def check_table(table: tuple[GainSpec, ...], prefix: str, params: Mapping[str, Any], dims: Dims
                ) -> dict[str, np.ndarray]:
    """Every row of ``table`` from ``params`` (keys ``prefix.name``; missing: the default).

    ValueError for a bad value and for a key ``prefix.*`` that is not in the table (a typo
    must not fall back silently to a default)."""
    names = {s.name for s in table}
    unknown = sorted(k for k in params if k.startswith(prefix + '.') and k[len(prefix) + 1:] not in names)
    if unknown:
        raise ValueError(f'{unknown[0]}: not a gain of {prefix} (known: {", ".join(sorted(names))})')
    return {s.name: check_value(s, params.get(f'{prefix}.{s.name}', s.default), dims, prefix) for s in table}


def parameter_names(table: tuple[GainSpec, ...], prefix: str) -> tuple[str, ...]:
    """The ROS parameter names of a table."""
    return tuple(f'{prefix}.{s.name}' for s in table)
