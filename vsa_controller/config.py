"""Build the controller from flat parameters (the ROS parameters, the params YAML).

Structural parameters (read-only in the node): robot_description_file, joints,
tool_frame, gravity, workspace_axes, model_bodies with inertia_scale and
inertia_uncertainty (per body, see robot_model), effort_limits (empty: the URDF's),
sample_time, K_f_parameterization, surface.* (the known shape and motion of the
surfaces) and the desired trajectories r_pd.*, f_nd.* (offset, amplitude, omega, phase).
The gains are in gains.GAIN_TABLE. Defaults are the paper's Section 4 with the shipped arm.
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from vsa_shared.paths import DEFAULT_URDF, resolve

from .adaptation import ComplianceParameterization
from .controller import VSAController
from .gains import Gains, make_gains
from .robot_model import RobotModel
from .surfaces import surface_from_params
from .trajectories import CosineTrajectory

STRUCTURAL_DEFAULTS: dict[str, Any] = {
    'robot_description_file': DEFAULT_URDF,
    'joints': ['joint1', 'joint2'],
    'tool_frame': 'tool',
    'gravity': [0.0, 0.0, -9.81],
    'workspace_axes': 'xy',
    'model_bodies': ['link1', 'link2', 'tool'],
    'inertia_scale': [0.8, 0.8, 0.0],
    'inertia_uncertainty': [0.3, 0.3, 1.0],
    'effort_limits': [],
    'sample_time': 0.0025,
    'K_f_parameterization': 'diagonal',
    'surface.type': 'rotating_plane',
    'surface.phi_mean': 3 * np.pi / 8,
    'surface.phi_amplitude': -np.pi / 8,
    'surface.phi_omega': np.pi / 2,
    'surface.center': [0.0, 0.0],
    'surface.m': 1,
    'surface.normals': [0.0],
    'surface.tangents': [0.0],
    'surface.origin': [0.0],
    'r_pd.offset': [0.14], 'r_pd.amplitude': [-0.14], 'r_pd.omega': [0.5 * np.pi], 'r_pd.phase': [0.0],
    'f_nd.offset': [-10.0], 'f_nd.amplitude': [5.0], 'f_nd.omega': [np.pi], 'f_nd.phase': [0.0],
}

#: What each structural parameter means (ParameterDescriptor descriptions, README).
STRUCTURAL_DOC: dict[str, str] = {
    'robot_description_file': ('URDF of the arm (package://vsa_control/... or a path); the model starts from its '
                               'nominal values'),
    'joints': 'actuated joint names; orders q, the command and every joint array',
    'tool_frame': 'URDF frame whose origin is the contact point x(q); the wrench is expressed in it',
    'gravity': 'gravity in the world frame [m/s^2] for the model',
    'workspace_axes': "world axes of x: 'xy' planar, 'xyz' spatial (n = d, nonredundant)",
    'model_bodies': 'URDF links whose inertia estimates follow',
    'inertia_scale': 'estimate s_b of each body, in units of its URDF inertia (0 = left out)',
    'inertia_uncertainty': 'bound rho_b on |true - estimate| per body, in units of its URDF inertia',
    'effort_limits': 'torque limits [N m]; empty = the URDF limits',
    'sample_time': 'control period T [s] (zero-order hold)',
    'K_f_parameterization': "compliance parameters beta of (15): 'diagonal' (k = m) or 'full' (k = m(m+1)/2)",
    'surface.type': "'rotating_plane' (33) or 'static_planes'",
    'surface.phi_mean': 'phi(t) = phi_mean + phi_amplitude cos(phi_omega t) [rad] (33)',
    'surface.phi_amplitude': 'see surface.phi_mean [rad]',
    'surface.phi_omega': 'see surface.phi_mean [rad/s]',
    'surface.center': 'where the rotation axis crosses the plane of motion [m]',
    'surface.m': "static_planes: number m of planes",
    'surface.normals': 'static_planes: m unit normals (flat m*d), pointing to the free side',
    'surface.tangents': 'static_planes: n-m unit directions along the planes (flat)',
    'surface.origin': 'static_planes: the point where r = 0 [m] (d)',
    'r_pd.offset': 'r_pd(t) = offset + amplitude cos(omega t + phase) [m]',
    'r_pd.amplitude': 'see r_pd.offset [m]', 'r_pd.omega': 'see r_pd.offset [rad/s]',
    'r_pd.phase': 'see r_pd.offset [rad]',
    'f_nd.offset': 'f_nd(t) = offset + amplitude cos(omega t + phase) [N]',
    'f_nd.amplitude': 'see f_nd.offset [N]', 'f_nd.omega': 'see f_nd.offset [rad/s]',
    'f_nd.phase': 'see f_nd.offset [rad]',
}


def _surface_params(p: Mapping[str, Any]) -> dict[str, Any]:
    return {k[len('surface.'):]: v for k, v in p.items() if k.startswith('surface.')}


def build_controller(params: Mapping[str, Any]) -> VSAController:
    """The controller for the structural parameters ``params`` (missing ones: defaults)."""
    p = {**STRUCTURAL_DEFAULTS, **params}
    bodies = list(p['model_bodies'])
    for key in ('inertia_scale', 'inertia_uncertainty'):
        if len(p[key]) != len(bodies):
            raise ValueError(f'{key}: {list(p[key])!r} needs one value per model_bodies entry {bodies!r}')
    model = RobotModel(str(resolve(p['robot_description_file'])), list(p['joints']), p['tool_frame'],
                       list(p['gravity']), p['workspace_axes'], dict(zip(bodies, p['inertia_scale'])),
                       dict(zip(bodies, p['inertia_uncertainty'])))
    surface = surface_from_params(_surface_params(p))
    n, m = model.n, surface.m
    traj = {name: CosineTrajectory.from_params(name, size, p[f'{name}.offset'], p[f'{name}.amplitude'],
                                               p[f'{name}.omega'], p[f'{name}.phase'])
            for name, size in (('r_pd', n - m), ('f_nd', m))}
    limits = list(p['effort_limits']) or None
    return VSAController(model, surface, traj['r_pd'], traj['f_nd'],
                         ComplianceParameterization.named(p['K_f_parameterization'], m),
                         float(p['sample_time']), None if limits is None else np.asarray(limits, float))


def build(params: Mapping[str, Any]) -> tuple[VSAController, Gains]:
    """Controller and validated gains from one flat parameter mapping (ValueError on bad input)."""
    from .gains import GAIN_NAMES
    unknown = sorted(k for k in params if k not in STRUCTURAL_DEFAULTS and k not in GAIN_NAMES)
    if unknown:
        raise ValueError(f'{unknown[0]}: not a parameter of the VSA controller')
    ctrl = build_controller({k: v for k, v in params.items() if k in STRUCTURAL_DEFAULTS})
    gains = make_gains({k: v for k, v in params.items() if k in GAIN_NAMES}, ctrl.dims, ctrl.parameterization)
    return ctrl, gains
