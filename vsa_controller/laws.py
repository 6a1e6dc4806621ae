"""The registry of motion/force laws: one name per law, one call to build it from parameters.

Yao, Chan and Wang, Automatica 30(9), 1994, and the baselines beside it. Every law has the
same surface (:class:`Law`): ``step(state, meas, freeze_adaptation=False) -> StepResult`` on a
``Measurement``, its state an explicit value (``initial_state()``), and the shared model's
wrench conversion (9) and safe hold. Names (controller parameter ``law``):

    'vsa'        the paper's law (11)-(25), VSAController bound to its gains
    'vsc'        the same with the adaptation fixed at beta_hat_0 (Section 4, case 3)
    'hybrid_pi'  Raibert-Craig hybrid position/force control, PI force loop
    'impedance'  task-space admittance (ros2_controllers' admittance_controller structure)
    'arc'        adaptive robust control: smooth robust term, projection
    'robust_vsa' the robust VSA variant of vsa_controller.robust (when that module exists)

``params`` is the flat ``ros__parameters`` mapping of the controller (as
``vsa_tools.fast_run.load_params(...)['vsa_controller']`` gives it): every law reads the
structural parameters and the VSA gain table (the shared model and bounds) and its own
``<law>.*`` gains; keys a law does not use are ignored (node-only parameters and other laws'
gains), a misspelt ``<law>.*`` key is refused.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from .baselines import arc, hybrid_pi, impedance
from .config import STRUCTURAL_DEFAULTS, build
from .controller import ControllerState, Measurement, OnModel, StepResult, VSAController
from .gains import GAIN_NAMES, Dims, Gains

DEFAULT_LAW = 'vsa'


class Law(Protocol):
    """A motion/force law on the shared estimated model.

    dims: n, m, k; T: sample time [s]; effort_limits (n,) [N m]. The state returned by
    ``initial_state()`` and every step carries ``beta_hat`` (k,) [m/N], the compliance
    estimate (NaN for a law without one)."""

    dims: Dims
    T: float
    effort_limits: np.ndarray

    def initial_state(self) -> Any: ...

    def step(self, state: Any, meas: Measurement, freeze_adaptation: bool = False) -> StepResult: ...

    def force_from_wrench(self, q: np.ndarray, force_tool: np.ndarray, t: float) -> np.ndarray: ...

    def hold_torque(self, q: np.ndarray, qd: np.ndarray, damping: float) -> np.ndarray: ...


@dataclass
class VSALaw(OnModel):
    """The paper's law: ``ctrl.step(gains, ...)`` with the gains bound (exactly VSAController)."""

    ctrl: VSAController
    gains: Gains

    def initial_state(self) -> ControllerState:
        return self.ctrl.initial_state(self.gains)

    def step(self, state: ControllerState, meas: Measurement, freeze_adaptation: bool = False) -> StepResult:
        return self.ctrl.step(self.gains, state, meas, freeze_adaptation)

    def force_from_wrench(self, q: np.ndarray, force_tool: np.ndarray, t: float) -> np.ndarray:
        return self.ctrl.force_from_wrench(q, force_tool, t)

    def hold_torque(self, q: np.ndarray, qd: np.ndarray, damping: float) -> np.ndarray:
        return self.ctrl.hold_torque(q, qd, damping)


def _vsa_part(params: Mapping[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in params.items() if k in STRUCTURAL_DEFAULTS or k in GAIN_NAMES}


def build_vsa(params: Mapping[str, Any]) -> VSALaw:
    """'vsa': vsa_controller.config.build of the structural parameters and the gain table."""
    return VSALaw(*build(_vsa_part(params)))


def build_vsc(params: Mapping[str, Any]) -> VSALaw:
    """'vsc': the VSA law with ``adaptation`` fixed at beta_hat_0 (case 3), whatever params say."""
    return VSALaw(*build({**_vsa_part(params), 'adaptation': 'fixed'}))


def build_robust_vsa(params: Mapping[str, Any]) -> Law:
    """'robust_vsa' from vsa_controller.robust (imported here, so the registry works without it)."""
    from .robust import build_robust
    return build_robust(params)


LAWS: dict[str, Callable[[Mapping[str, Any]], Law]] = {
    'vsa': build_vsa,
    'vsc': build_vsc,
    'hybrid_pi': hybrid_pi.build_hybrid_pi,
    'impedance': impedance.build_impedance,
    'arc': arc.build_arc,
    'robust_vsa': build_robust_vsa,
}
LAW_NAMES: tuple[str, ...] = tuple(LAWS)

#: The own gain tables of the laws that have one (ROS parameter names '<law>.<symbol>').
LAW_GAIN_TABLES = {'hybrid_pi': hybrid_pi.GAIN_TABLE, 'impedance': impedance.GAIN_TABLE, 'arc': arc.GAIN_TABLE}


def available(name: str) -> bool:
    """Whether the law ``name`` can be built here ('robust_vsa' needs vsa_controller.robust)."""
    if name not in LAWS:
        return False
    if name == 'robust_vsa':
        import importlib.util
        return importlib.util.find_spec('vsa_controller.robust') is not None
    return True


def build_law(name: str, params: Mapping[str, Any]) -> Law:
    """The law ``name`` from the flat controller parameters ``params`` (module docstring).
    ValueError for an unknown name (listing the names) or a bad parameter (naming it)."""
    if name not in LAWS:
        raise ValueError(f'law: {name!r} is not a law (known: {", ".join(LAW_NAMES)})')
    return LAWS[name](params)


def law_from_params(params: Mapping[str, Any]) -> Law:
    """build_law(params['law'], params), 'vsa' when ``law`` is not given."""
    return build_law(str(params.get('law', DEFAULT_LAW)), params)


def check_own_gains(name: str, params: Mapping[str, Any], dims: Dims) -> None:
    """Validate the own gains of the law ``name`` (its ``<law>.*`` keys of ``params``, the
    flat controller parameters; missing ones take their defaults) without building the law:
    what a live write to a law that is not the active one must pass. Laws without a table
    of their own ('vsa', 'vsc') have nothing to check. ValueError naming the field."""
    if name not in LAWS:
        raise ValueError(f'law: {name!r} is not a law (known: {", ".join(LAW_NAMES)})')
    module = {'hybrid_pi': hybrid_pi, 'impedance': impedance, 'arc': arc}.get(name)
    if module is not None:
        module.make_gains(params, dims)
    elif name == 'robust_vsa' and available(name):
        from .robust_gains import PREFIX, make_robust_gains
        make_robust_gains({k: v for k, v in params.items() if k.startswith(PREFIX)})


def law_of_parameter(key: str) -> str | None:
    """The law whose own gain ``key`` is ('hybrid_pi.K_P_f' -> 'hybrid_pi', 'robust.k_e_min'
    -> 'robust_vsa'), None for any other parameter."""
    head = key.split('.', 1)[0] if '.' in key else ''
    if head in LAW_GAIN_TABLES:
        return head
    return 'robust_vsa' if head == 'robust' else None


def parameter_names(name: str) -> set[str]:
    """The controller parameters the law ``name`` reads ('robust_vsa': as far as known here)."""
    own = {f'{name}.{g.name}' for g in LAW_GAIN_TABLES.get(name, ())}
    if name == 'robust_vsa' and available(name):
        from .robust_gains import ROBUST_NAMES
        own |= set(ROBUST_NAMES)
    return set(STRUCTURAL_DEFAULTS) | set(GAIN_NAMES) | {'law'} | own
