"""The paper's three cases of Section 4 as the report and the figures name them, and the
parameters a recorded run was made with.

Yao, Chan and Wang, Automatica 30(9), 1994, Section 4: case 1 boundary layer
sat(s/Delta), case 2 pure sgn(s), case 3 non-adaptive (k_f_hat held at 0.002 m/N).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from .params_file import load_params
from .recording import Recording

CASE_NAMES = {1: 'case 1: sat(s/Delta), Delta = [0.01, 0.015]', 2: 'case 2: sgn(s)',
              3: 'case 3: non-adaptive, k_f_hat = 0.002'}

K_F_TRUE_DEFAULT = 1.0 / 5000.0
"""True compliance k_f = 1 / k_e [m/N] of Section 4 (k_e = 5000 N/m), when the recording
does not carry the plant's k_e."""


def scenario_params(rec: Recording) -> dict[str, dict[str, Any]]:
    """Both nodes' flat parameters of a run: ``meta['params']`` (fast runner, vsa_tools.paper),
    else read from ``meta['params_file']`` (recorder), else empty sections."""
    if rec.meta.get('params'):
        return rec.meta['params']
    path = rec.meta.get('params_file')
    if path and Path(path).is_file():
        return load_params(path)
    return {'vsa_plant_sim': {}, 'vsa_controller': {}}
