"""The plant node's parameters: one table for the declarations, the defaults, the docs.

World parameters take their defaults from :class:`~vsa_plant_sim.config.WorldConfig`
(the paper's Section 4 values) and are validated by it; the node's own parameters
(loop mode and timeouts) are validated here. ``dynamic`` marks numeric parameters that
take a double or a double array (one value for every joint, or one per joint), so a YAML
``k_e: 5000`` (an integer) is accepted too. No rclpy: usable by the launcher and the docs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from vsa_shared.param_check import TIMER_MAX_S

from .config import WorldConfig

MODES = ('lockstep', 'realtime')
COMMAND_INPUTS = ('auto', 'stamped', 'array', 'scheduled')


@dataclass(frozen=True)
class PlantParam:
    """name, default, description (with unit and valid range), read_only, dynamic typing."""

    name: str
    default: Any
    description: str
    read_only: bool = True
    dynamic: bool = False


_WORLD_DOCS: dict[str, tuple[str, bool]] = {
    'robot_description_file': ('arm URDF (package:// URI or path), the true plant', False),
    'tool_frame': ("URDF link whose origin is the contact point and the force/torque frame", False),
    'control_period': ('T [s] > 0, the period of /joint_states and of the effort hold', True),
    'physics_steps_per_control': ('K >= 1 physics steps of h = T / K per control period', False),
    'gravity': ('gravity (3,) [m/s^2] in the world frame', True),
    'gui': ('show the PyBullet GUI (when a display exists)', False),
    'contact_model': ("'analytic' (law (8), (35)) or 'pybullet' (Bullet soft contact)", False),
    'surface_body': ('the surface as a PyBullet body in the analytic model too (it always is with the '
                     "pybullet contact or the GUI; the arm's motion is the same either way)", False),
    'inertia_scale': ('mass and inertia factor > 0, one or one per URDF link', True),
    'joint_viscous_friction': ('b >= 0 [N m s/rad], one or one per joint', True),
    'joint_coulomb_friction': ('c >= 0 [N m], one or one per joint', True),
    'joint_friction_velocity_eps': ('eps_q > 0 [rad/s], tanh regularisation of Coulomb friction', True),
    'surface.phi_mean': ('phi(t) = phi_mean + phi_amplitude cos(phi_omega t) (33) [rad]', True),
    'surface.phi_amplitude': ('[rad], see surface.phi_mean', True),
    'surface.phi_omega': ('[rad/s], see surface.phi_mean', True),
    'surface.center': ('(x, y) [m] of the rotation axis (parallel to z)', True),
    'surface.k_e': ('k_e > 0 [N/m], true surface stiffness (8)', True),
    'surface.mu': ('mu >= 0, true Coulomb friction coefficient (35)', True),
    'surface.r_fe': ('r_fe [m], the undeformed surface offset (8)', True),
    'surface.damping': ('d >= 0 [N s/m], normal contact damping (0 = pure spring)', True),
    'surface.friction_velocity_eps': ('v_eps > 0 [m/s], tanh(v / v_eps) regularisation of sgn', True),
    'surface.size': ('(length, thickness, depth) > 0 [m] of the surface box', True),
    'initial.r_f': ('r_f(0) [m]; the arm starts still at (r_f(0), r_p(0))', True),
    'initial.r_p': ('r_p(0) [m]', True),
    'initial.z': ('tool height z(0) [m] (spatial arms)', True),
    'initial.q_guess': ('IK seed q (n,) [rad], picks the elbow', True),
    'disturbance.amplitude': ('a [N m] of f~ = a sin(2 pi f t), one or one per joint', True),
    'disturbance.frequency': ('f >= 0 [Hz], one or one per joint', True),
    'noise.qd_std': ('joint velocity noise std >= 0 [rad/s], one or one per joint', True),
    'noise.qd_bias': ('joint velocity bias [rad/s], one or one per joint', True),
    'noise.force_std': ('wrench force noise std >= 0 [N], one or 3 (tool axes)', True),
    'noise.force_bias': ('wrench force bias [N], one or 3 (tool axes)', True),
    'noise.seed': ('integer >= 0, seed of the sensor noise (re-seeded at reset)', False),
}

_DEFAULTS = WorldConfig().to_dict()
WORLD_PARAMS: tuple[PlantParam, ...] = tuple(
    PlantParam(name, _DEFAULTS[name], doc, read_only=True, dynamic=dynamic)
    for name, (doc, dynamic) in _WORLD_DOCS.items())
if set(_DEFAULTS) != set(_WORLD_DOCS):  # a WorldConfig field without its parameter, or the reverse
    raise RuntimeError(f'plant parameter table out of date: {sorted(set(_DEFAULTS) ^ set(_WORLD_DOCS))}')

NODE_PARAMS: tuple[PlantParam, ...] = (
    PlantParam('mode', 'lockstep', "'lockstep' (step when the command answers) or 'realtime' (wall clock)"),
    PlantParam('lockstep_timeout', 0.5, 'wall seconds > 0 after which a lockstep plant still waiting for the '
               'answer to its state says so (once per wait; it keeps waiting, so lockstep stays deterministic)',
               read_only=False, dynamic=True),
    PlantParam('command_timeout', 0.05, 'wall seconds > 0 after which an UNSTAMPED realtime command '
               '(effort_controller/commands) is stale and replaced by the stale action (stale_damping)',
               read_only=False, dynamic=True),
    PlantParam('max_command_delay', 8.0, 'realtime: periods > 0; a stamped command answering a state more than '
               'this many periods before the period it would act in is stale and never applied (the stale '
               'action instead: see stale_damping)', read_only=False, dynamic=True),
    PlantParam('stale_damping', 0.0, 'realtime: b_s >= 0 [N m s/rad], the stale action: a period with no fresh '
               "command holds tau = -b_s q' (q' of the state the plant just published, clipped to the effort "
               'limits), as a drive damps its joints when its commands stop; 0 = zero effort. Per arm: above '
               "about 2 / (T lambda_max(M^-1)) the period-held damping is unstable", read_only=False, dynamic=True),
    PlantParam('command_input', 'auto', "'stamped' (effort_controller/commands_stamped, sensor_msgs/JointState "
               "stamped with the state it answers), 'array' (effort_controller/commands, Float64MultiArray, "
               "unstamped), 'auto' (both; once a stamped command came, unstamped ones are ignored), or "
               "'scheduled' (effort_controller/commands_scheduled, trajectory_msgs/JointTrajectory: stamped with the "
               "state it answers, one point whose time_from_start is the delay it was computed for; realtime applies "
               "it from that period boundary on, never earlier)"),
    PlantParam('clock_decimation', 1.0, 'publish /clock every this many periods (integer >= 1)', dynamic=True),
    PlantParam('fault.wrench_gap', [0.0, 0.0], 'fault injection: [start, length] sim s during which no wrench is '
               'published (length 0 = off)', dynamic=True),
    PlantParam('fault.stiffness_jump', [0.0, 0.0], 'fault injection: [time, k_e]: at this sim time the surface '
               'stiffness becomes k_e N/m (k_e 0 = off)', dynamic=True),
    PlantParam('start_timeout', 30.0, 'wall seconds >= 0 to wait for the loop peers before '
               'the first step (lockstep and realtime)', dynamic=True),
    PlantParam('duration', 0.0, 'sim seconds >= 0 to run, then exit 0 (0 = forever)', dynamic=True),
    PlantParam('wait_for_observers', 0.0, 'lockstep: before the first step also wait (up to start_timeout) '
               'for this many observers (e.g. 1 recorder) subscribed to joint_states and ~/ground_truth '
               'besides the controller', dynamic=True),
)
"""``joints`` (string array, default the URDF's joint order) is declared once the URDF is loaded."""


def check_node_value(name: str, value: Any) -> None:
    """ValueError naming ``name`` and ``value`` when a node parameter is out of range."""
    if name == 'mode':
        if value not in MODES:
            raise ValueError(f'mode must be one of {MODES}, got {value!r}')
        return
    if name == 'command_input':
        if value not in COMMAND_INPUTS:
            raise ValueError(f'command_input must be one of {COMMAND_INPUTS}, got {value!r}')
        return
    if name.startswith('fault.'):
        v = list(value) if isinstance(value, (list, tuple)) else None
        if v is None or len(v) != 2 or any(isinstance(x, bool) or not isinstance(x, (int, float)) or not
                                           math.isfinite(x) or x < 0 for x in v):
            raise ValueError(f'{name} must be two finite numbers >= 0, got {value!r}')
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f'{name} must be a number, got {value!r}')
    strict = name in ('lockstep_timeout', 'command_timeout', 'max_command_delay')
    if not value == value or value < 0 or (strict and value == 0) or value == float('inf'):
        raise ValueError(f"{name} must be {'> 0' if strict else '>= 0'} and finite, got {value!r}")
    if name == 'clock_decimation' and (value < 1 or value != int(value)):
        raise ValueError(f'clock_decimation must be a whole number >= 1, got {value!r}')
    if name in _TIMED and value > TIMER_MAX_S:  # wall times become deadlines: keep int64 ns far away
        raise ValueError(f'{name} must be <= {TIMER_MAX_S:g} s, got {value!r}')
    if name in ('wait_for_observers', 'max_command_delay', 'stale_damping') and value > 1000:
        raise ValueError(f'{name} must be <= 1000, got {value!r}')


_TIMED = ('lockstep_timeout', 'command_timeout', 'start_timeout')
