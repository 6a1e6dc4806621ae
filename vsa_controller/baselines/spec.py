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

from ..gains import Dims, GainSpec, check_gain


def check_value(spec: GainSpec, value: Any, dims: Dims, prefix: str) -> np.ndarray:
    """One gain as an array (a matrix for 'spd'): the VSA table's check
    (:func:`~vsa_controller.gains.check_gain`, magnitude bound included); ValueError naming
    ``prefix.name`` and the value."""
    return check_gain(spec, value, dims, f'{prefix}.{spec.name}')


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
