"""Configuration of the simulated plant: the arm, the moving surface, unmodelled effects.

One frozen value, :class:`WorldConfig`, validated once at construction; every bad field
raises ``ValueError`` naming the field and the value. Field names are the ROS parameter
names of the plant node (``surface.k_e`` is ``WorldConfig.surface.k_e``), so
:meth:`WorldConfig.from_dict` takes either a nested dict (as in a params YAML) or dotted
keys (as ROS parameters arrive). Defaults are the values of the paper's Section 4
(Yao, Chan, Wang, Automatica 30(9), 1994; see docs/method.md): k_e = 5000 N/m, mu = 0.2,
r_fe = 0.0008 m, r_f(0) = -0.0002 m, phi(t) = 3 pi/8 - (pi/8) cos(pi t / 2).

Per-joint fields (``inertia_scale`` per link, frictions, disturbance, velocity noise) hold
either one value, used for every joint (link), or one value per joint (link); the
:class:`~vsa_plant_sim.world.World` checks the length against the URDF it loads.
Unmodelled effects are off by default here; the scenario configs switch them on.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

CONTACT_MODELS = ('analytic', 'pybullet')
DEFAULT_URDF = 'package://vsa_control/urdf/two_link_arm.urdf'


def _finite(name: str, value: Any) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a number, got {value!r}') from None
    if isinstance(value, bool) or not math.isfinite(x):
        raise ValueError(f'{name} must be a finite number, got {value!r}')
    return x


def _check(name: str, value: Any, *, low: float | None = None, strict: bool = False) -> float:
    """Finite float ``value``, ``>= low`` (``> low`` when ``strict``), or ValueError naming ``name``."""
    x = _finite(name, value)
    if low is not None and (x <= low if strict else x < low):
        relation = '>' if strict else '>='
        raise ValueError(f'{name} must be {relation} {low}, got {value!r}')
    return x


def _vector(name: str, value: Any, *, length: int | None = None, low: float | None = None,
            strict: bool = False) -> tuple[float, ...]:
    """Tuple of checked floats; a scalar becomes a 1-tuple (broadcast) unless ``length`` > 1."""
    items = list(value) if isinstance(value, Sequence) and not isinstance(value, str) else [value]
    if length is not None and len(items) != length:
        raise ValueError(f'{name} must have {length} values, got {value!r}')
    if not items:
        raise ValueError(f'{name} must not be empty, got {value!r}')
    return tuple(_check(f'{name}[{i}]', v, low=low, strict=strict) for i, v in enumerate(items))


def _set(obj: Any, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)


@dataclass(frozen=True)
class SurfaceConfig:
    """The rotating compliant plane of (33) and its contact law (8), (35).

    phi(t) = phi_mean + phi_amplitude cos(phi_omega t) [rad]; ``center`` (2,) [m] is where
    the rotation axis (parallel to world z) crosses the x-y plane; ``r_fe`` [m] the
    undeformed surface offset; ``k_e`` [N/m] stiffness; ``damping`` [N s/m] normal
    damping (0 = the paper's pure spring); ``mu`` Coulomb friction coefficient;
    ``friction_velocity_eps`` [m/s] the sliding speed at which tanh(v / v_eps) reaches 76 %
    of mu |f_n|; ``size`` (3,) [m] the box drawn (and, for the PyBullet contact model,
    collided with): length along the surface, thickness, depth along z.
    """

    phi_mean: float = 3.0 * math.pi / 8.0
    phi_amplitude: float = -math.pi / 8.0
    phi_omega: float = math.pi / 2.0
    center: tuple[float, ...] = (0.0, 0.0)
    k_e: float = 5000.0
    mu: float = 0.2
    r_fe: float = 0.0008
    damping: float = 0.0
    friction_velocity_eps: float = 0.005
    size: tuple[float, ...] = (1.2, 0.1, 0.2)

    def __post_init__(self) -> None:
        p = 'surface.'
        for n in ('phi_mean', 'phi_amplitude', 'phi_omega', 'r_fe'):
            _set(self, n, _check(p + n, getattr(self, n)))
        _set(self, 'center', _vector(p + 'center', self.center, length=2))
        _set(self, 'k_e', _check(p + 'k_e', self.k_e, low=0.0, strict=True))
        _set(self, 'mu', _check(p + 'mu', self.mu, low=0.0))
        _set(self, 'damping', _check(p + 'damping', self.damping, low=0.0))
        _set(self, 'friction_velocity_eps',
             _check(p + 'friction_velocity_eps', self.friction_velocity_eps, low=0.0, strict=True))
        _set(self, 'size', _vector(p + 'size', self.size, length=3, low=0.0, strict=True))


@dataclass(frozen=True)
class InitialConfig:
    """Initial task point: r_f(0), r_p(0) [m] of (34), tool height ``z`` [m] (spatial arms),
    and ``q_guess`` (n,) [rad], the seed of the numerical inverse kinematics (it picks the
    elbow: (1.0, -2.0) gives the paper's arm its q2 < 0 branch)."""

    r_f: float = -0.0002
    r_p: float = 0.0
    z: float = 0.0
    q_guess: tuple[float, ...] = (1.0, -2.0)

    def __post_init__(self) -> None:
        for n in ('r_f', 'r_p', 'z'):
            _set(self, n, _check('initial.' + n, getattr(self, n)))
        _set(self, 'q_guess', _vector('initial.q_guess', self.q_guess))


@dataclass(frozen=True)
class DisturbanceConfig:
    """Additive joint disturbance of (1): f~_i(t) = amplitude_i sin(2 pi frequency_i t)
    [N m], frequency [Hz]; one value or one per joint."""

    amplitude: tuple[float, ...] = (0.0,)
    frequency: tuple[float, ...] = (1.0,)

    def __post_init__(self) -> None:
        _set(self, 'amplitude', _vector('disturbance.amplitude', self.amplitude))
        _set(self, 'frequency', _vector('disturbance.frequency', self.frequency, low=0.0))


@dataclass(frozen=True)
class NoiseConfig:
    """Sensor errors: measured = true + bias + std * N(0, 1), drawn from a generator seeded
    with ``seed`` at every reset. ``qd_*`` [rad/s] per joint (or one value), ``force_*`` [N]
    per tool-frame axis (3 values, or one)."""

    qd_std: tuple[float, ...] = (0.0,)
    qd_bias: tuple[float, ...] = (0.0,)
    force_std: tuple[float, ...] = (0.0,)
    force_bias: tuple[float, ...] = (0.0,)
    seed: int = 0

    def __post_init__(self) -> None:
        _set(self, 'qd_std', _vector('noise.qd_std', self.qd_std, low=0.0))
        _set(self, 'qd_bias', _vector('noise.qd_bias', self.qd_bias))
        for n in ('force_std', 'force_bias'):
            v = _vector('noise.' + n, getattr(self, n), low=0.0 if n == 'force_std' else None)
            if len(v) not in (1, 3):
                raise ValueError(f'noise.{n} must have 1 or 3 values, got {getattr(self, n)!r}')
            _set(self, n, v)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f'noise.seed must be an integer >= 0, got {self.seed!r}')


@dataclass(frozen=True)
class WorldConfig:
    """Everything the :class:`~vsa_plant_sim.world.World` needs.

    ``control_period`` T [s] = ``physics_steps_per_control`` * h (h the physics step);
    ``gravity`` (3,) [m/s^2] (default -z: the paper's arm moves in the horizontal x-y plane,
    see the URDF header; (0, -9.81, 0) is its vertical-plane variant); ``inertia_scale`` per
    link of ``World.link_names`` (mass and rotational inertia multiplied, centre of mass
    kept); ``joint_viscous_friction``
    [N m s/rad], ``joint_coulomb_friction`` [N m] with tanh(qd / joint_friction_velocity_eps)
    regularisation [rad/s]; ``contact_model`` 'analytic' (the law (8), (35)) or
    'pybullet' (Bullet's soft contact on a box). The surface is a PyBullet body (turned to
    phi(t) before every physics step) when the pybullet contact or the GUI needs it, or when
    ``surface_body`` asks for it; otherwise the analytic model has no body to step (the arm's
    motion is the same to the bit: the surface body never touches the arm there).
    """

    robot_description_file: str = DEFAULT_URDF
    tool_frame: str = 'tool'
    control_period: float = 0.0025
    physics_steps_per_control: int = 5
    gravity: tuple[float, ...] = (0.0, 0.0, -9.81)
    gui: bool = False
    contact_model: str = 'analytic'
    surface_body: bool = False
    inertia_scale: tuple[float, ...] = (1.0,)
    joint_viscous_friction: tuple[float, ...] = (0.0,)
    joint_coulomb_friction: tuple[float, ...] = (0.0,)
    joint_friction_velocity_eps: float = 0.01
    surface: SurfaceConfig = field(default_factory=SurfaceConfig)
    initial: InitialConfig = field(default_factory=InitialConfig)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)

    def __post_init__(self) -> None:
        for n in ('robot_description_file', 'tool_frame'):
            if not isinstance(getattr(self, n), str) or not getattr(self, n):
                raise ValueError(f'{n} must be a non-empty string, got {getattr(self, n)!r}')
        _set(self, 'control_period', _check('control_period', self.control_period, low=0.0, strict=True))
        k = self.physics_steps_per_control
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise ValueError(f'physics_steps_per_control must be an integer >= 1, got {k!r}')
        _set(self, 'gravity', _vector('gravity', self.gravity, length=3))
        for n in ('gui', 'surface_body'):
            if not isinstance(getattr(self, n), bool):
                raise ValueError(f'{n} must be true or false, got {getattr(self, n)!r}')
        if self.contact_model not in CONTACT_MODELS:
            raise ValueError(f'contact_model must be one of {CONTACT_MODELS}, got {self.contact_model!r}')
        _set(self, 'inertia_scale', _vector('inertia_scale', self.inertia_scale, low=0.0, strict=True))
        for n in ('joint_viscous_friction', 'joint_coulomb_friction'):
            _set(self, n, _vector(n, getattr(self, n), low=0.0))
        _set(self, 'joint_friction_velocity_eps',
             _check('joint_friction_velocity_eps', self.joint_friction_velocity_eps, low=0.0, strict=True))
        for n, cls in _SECTIONS.items():
            if not isinstance(getattr(self, n), cls):
                raise ValueError(f'{n} must be a {cls.__name__}, got {getattr(self, n)!r}')

    @property
    def physics_step(self) -> float:
        """h [s], the physics integration step: control_period / physics_steps_per_control."""
        return self.control_period / self.physics_steps_per_control

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> WorldConfig:
        """Build from nested (``{'surface': {'k_e': 1e3}}``) or dotted (``{'surface.k_e': 1e3}``)
        keys, or a mix; missing keys keep their defaults, unknown keys raise ValueError."""
        flat = _flatten(values)
        top: dict[str, Any] = {}
        sections: dict[str, dict[str, Any]] = {n: {} for n in _SECTIONS}
        top_names = {f.name for f in dataclasses.fields(cls)} - set(_SECTIONS)
        for key, value in flat.items():
            head, _, rest = key.partition('.')
            if head in _SECTIONS and rest in _field_names(_SECTIONS[head]):
                sections[head][rest] = _tuple_if_list(value)
            elif not rest and head in top_names:
                top[head] = _tuple_if_list(value)
            else:
                raise ValueError(f'unknown world parameter {key!r} (value {value!r})')
        return cls(**top, **{n: _SECTIONS[n](**kw) for n, kw in sections.items()})

    def to_dict(self) -> dict[str, Any]:
        """Dotted keys to plain values (lists for tuples), the inverse of :meth:`from_dict`."""
        return {k: list(v) if isinstance(v, tuple) else v
                for k, v in _flatten(dataclasses.asdict(self)).items()}


_SECTIONS: dict[str, type] = {'surface': SurfaceConfig, 'initial': InitialConfig,
                              'disturbance': DisturbanceConfig, 'noise': NoiseConfig}


def _field_names(cls: type) -> set[str]:
    return {f.name for f in dataclasses.fields(cls)}


def _tuple_if_list(value: Any) -> Any:
    return tuple(value) if isinstance(value, (list, tuple)) else value


def _flatten(values: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in values.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            out.update(_flatten(value, name + '.'))
        else:
            out[name] = value
    return out
