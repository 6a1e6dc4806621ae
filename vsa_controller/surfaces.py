"""Constraint surfaces and their task coordinates (2)-(5), (33)-(34).

Yao, Chan and Wang, Automatica 30(9), 1994. The m surfaces Phi(x, t) = Phi_e (2) and the
n - m coordinates Psi(x, t) along them define the task coordinates r = [r_f; r_p] (3).
A surface gives, at (x, x', t), everything the task-space transform needs:

    r (n,), J_r = dr/dx (n, d), v_t = dr/dt (n,)                                  (4)-(5)
    J_r' = dJ_r/dt along the motion (n, d), v_t' = dv_t/dt along the motion (n,)
    N (d, m): the unit normals, columns J_rf^T / ||J_rf|| of (9), pointing to the free side

The surface *shape and motion* are known to the controller; where the undeformed surface
is (Phi_e = r_fe), its stiffness and its friction are not, and nothing here uses them.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class SurfaceGeometry:
    """Task coordinates and their derivatives at one instant (see the module docstring)."""

    r: np.ndarray
    J_r: np.ndarray
    v_t: np.ndarray
    J_r_dot: np.ndarray
    v_t_dot: np.ndarray
    N: np.ndarray


class Surface(Protocol):
    """m surfaces in a d-dimensional workspace with n = d task coordinates."""

    m: int
    d: int

    def evaluate(self, x: np.ndarray, x_dot: np.ndarray, t: float) -> SurfaceGeometry:
        """Geometry at position x (d,) [m], velocity x' (d,) [m/s], time t [s]."""
        ...


class RotatingPlane:
    """The paper's surface S (33): a plane through the world z axis turning with phi(t).

        -x sin(phi) + y cos(phi) = r_fe,   phi(t) = phi_mean + phi_amplitude cos(phi_omega t)
        r_f = -x sin(phi) + y cos(phi),    r_p = x cos(phi) + y sin(phi)            (34)

    (x, y) are measured from ``center`` [m], the point where the rotation axis crosses the
    plane of motion. The paper: phi_mean = 3 pi/8, phi_amplitude = -pi/8, phi_omega = pi/2.
    """

    m = 1
    d = 2

    def __init__(self, phi_mean: float = 3 * np.pi / 8, phi_amplitude: float = -np.pi / 8,
                 phi_omega: float = np.pi / 2, center: tuple[float, float] = (0.0, 0.0)):
        vals = dict(phi_mean=phi_mean, phi_amplitude=phi_amplitude, phi_omega=phi_omega)
        for k, v in vals.items():
            if not np.isfinite(v):
                raise ValueError(f'surface.{k}: {v!r} must be finite')
        c = np.asarray(center, dtype=float)
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise ValueError(f'surface.center: {center!r} must be 2 finite numbers')
        self.phi_mean, self.phi_amplitude, self.phi_omega = float(phi_mean), float(phi_amplitude), float(phi_omega)
        self.center = c

    def phi(self, t: float) -> tuple[float, float, float]:
        """phi(t) [rad] and its first two time derivatives of (33)."""
        a, w = self.phi_amplitude, self.phi_omega
        return (self.phi_mean + a * np.cos(w * t), -a * w * np.sin(w * t), -a * w * w * np.cos(w * t))

    def evaluate(self, x: np.ndarray, x_dot: np.ndarray, t: float) -> SurfaceGeometry:
        phi, dphi, ddphi = self.phi(t)
        c, s = np.cos(phi), np.sin(phi)
        p = np.asarray(x, dtype=float) - self.center
        J_r = np.array([[-s, c], [c, s]])
        r = J_r @ p
        # dJ_r/dphi = [[-c, -s], [-s, c]];  v_t = dr/dt = dphi * dJ_r/dphi p = dphi [-r_p; r_f]
        dJ = np.array([[-c, -s], [-s, c]])
        v_t = dphi * np.array([-r[1], r[0]])
        r_dot = J_r @ x_dot + v_t
        v_t_dot = ddphi * np.array([-r[1], r[0]]) + dphi * np.array([-r_dot[1], r_dot[0]])
        N = J_r[:1].T.copy()
        return SurfaceGeometry(r=r, J_r=J_r, v_t=v_t, J_r_dot=dphi * dJ, v_t_dot=v_t_dot, N=N)


class StaticPlanes:
    """m fixed planes and n - m fixed directions along them, in a d = n workspace.

        r_f = normals (x - origin),   r_p = tangents (x - origin)

    normals: (m, d) unit normals pointing to the free side; tangents: (n - m, d) unit
    directions; together they must be linearly independent. Two planes meeting in an edge
    for a spatial arm: two normals and the edge direction as the one tangent.
    """

    def __init__(self, normals, tangents, origin):
        A_f = np.atleast_2d(np.asarray(normals, dtype=float))
        A_p = np.atleast_2d(np.asarray(tangents, dtype=float)) if np.size(tangents) else np.zeros((0, A_f.shape[1]))
        o = np.asarray(origin, dtype=float)
        self.m, self.d = A_f.shape
        if A_p.shape[1] != self.d or self.m + A_p.shape[0] != self.d or o.shape != (self.d,):
            raise ValueError(f'surface: normals {A_f.shape}, tangents {A_p.shape} and origin {o.shape} '
                             'must give d coordinates in a d-dimensional workspace')
        A = np.vstack([A_f, A_p])
        if not np.all(np.isfinite(A)) or not np.all(np.isfinite(o)):
            raise ValueError('surface: normals, tangents and origin must be finite')
        norms = np.linalg.norm(A, axis=1)
        if np.any(np.abs(norms - 1.0) > 1e-9):
            raise ValueError(f'surface: normals and tangents must be unit vectors, norms are {norms.tolist()!r}')
        if abs(np.linalg.det(A)) < 1e-6:
            raise ValueError('surface: normals and tangents must be linearly independent')
        self.J_r = A
        self.origin = o

    def evaluate(self, x: np.ndarray, x_dot: np.ndarray, t: float) -> SurfaceGeometry:
        zero_n = np.zeros(self.d)
        return SurfaceGeometry(r=self.J_r @ (np.asarray(x, dtype=float) - self.origin), J_r=self.J_r,
                               v_t=zero_n, J_r_dot=np.zeros_like(self.J_r), v_t_dot=zero_n.copy(),
                               N=self.J_r[:self.m].T.copy())


def surface_from_params(params: dict) -> Surface:
    """Build a surface from the ``surface.*`` parameters (keys without the prefix).

    type 'rotating_plane': phi_mean, phi_amplitude, phi_omega, center.
    type 'static_planes': normals (flat m*d), tangents (flat (d-m)*d), origin (d), m.
    """
    kind = params.get('type', 'rotating_plane')
    if kind == 'rotating_plane':
        return RotatingPlane(params.get('phi_mean', 3 * np.pi / 8), params.get('phi_amplitude', -np.pi / 8),
                             params.get('phi_omega', np.pi / 2), tuple(params.get('center', (0.0, 0.0))))
    if kind == 'static_planes':
        origin = np.asarray(params['origin'], dtype=float)
        d, m = origin.size, int(params['m'])
        return StaticPlanes(np.reshape(params['normals'], (m, d)),
                            np.reshape(params['tangents'], (d - m, d)), origin)
    raise ValueError(f"surface.type: {kind!r} must be 'rotating_plane' or 'static_planes'")
