"""Analytic contact law of the compliant surface, equations (8) and (35) of the paper.

Sign convention (the paper's): ``F`` is the force the end effector exerts ON the surface,
a (3,) world vector [N]; the surface pushes the arm with -F. With n_hat the unit normal
pointing to the free side and t_hat the tangent of increasing r_p (see
:mod:`vsa_plant_sim.surface`):

    f_n = k_e (r_f - r_fe) + d r_f'   while r_f < r_fe, clipped to f_n <= 0;  0 otherwise   (8)
    F_t = mu |f_n| tanh(|v_t| / v_eps) v_t / |v_t|                                         (35)
    F   = f_n n_hat + F_t,     f_t = t_hat . F

v_t (3,) [m/s] is the end effector's velocity relative to the moving surface with its
normal part removed; its t_hat component is r_p'. tanh(|v| / v_eps) is the small-velocity
regularisation of sgn(r_p') in (35): within a few v_eps of rest the friction fades to zero
continuously, which keeps the explicit physics step stable (the friction's slope
mu |f_n| / v_eps acts as a damper of that many N s/m). d = 0 is the paper's pure spring;
the clip keeps a damped contact from pulling. Pure numpy, no simulator.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .surface import RotatingPlane


@dataclass(frozen=True)
class ContactForce:
    """``force`` F (3,) [N] exerted by the end effector on the surface, world frame;
    ``f_n`` = n_hat . F <= 0 and ``f_t`` = t_hat . F [N], as in (35)."""

    force: np.ndarray
    f_n: float
    f_t: float


def normal_force(r_f: float, r_f_dot: float, k_e: float, r_fe: float, damping: float = 0.0) -> float:
    """f_n [N] of (8): k_e (r_f - r_fe) + d r_f' in contact (r_f < r_fe), clipped to <= 0.

    r_f, r_fe [m]; r_f_dot [m/s]; k_e [N/m]; damping d [N s/m].
    """
    if r_f >= r_fe:
        return 0.0
    return min(0.0, k_e * (r_f - r_fe) + damping * r_f_dot)


def friction_force(f_n: float, v_t: np.ndarray, mu: float, v_eps: float) -> np.ndarray:
    """F_t (3,) [N] of (35): magnitude mu |f_n| tanh(|v_t| / v_eps) along the sliding
    velocity v_t (3,) [m/s] (the end effector drags the surface along; the surface's
    reaction on the arm opposes the sliding)."""
    v_t = np.asarray(v_t, dtype=float)
    speed = float(np.linalg.norm(v_t))
    if speed == 0.0 or f_n == 0.0:
        return np.zeros(3)
    return mu * abs(f_n) * np.tanh(speed / v_eps) * (v_t / speed)


def analytic_contact(plane: RotatingPlane, x: np.ndarray, xd: np.ndarray, t: float, *,
                     k_e: float, mu: float, damping: float, v_eps: float) -> ContactForce:
    """The contact force F for the end effector at ``x`` (3,) [m] moving with ``xd`` (3,)
    [m/s] at time ``t`` [s] against ``plane``: (8) for the normal part, (35) for friction."""
    F_x, F_y, F_z, f_n, f_t = contact_components(plane, x, xd, t, k_e=k_e, mu=mu, damping=damping, v_eps=v_eps)
    if f_n == 0.0:
        return ContactForce(force=np.zeros(3), f_n=0.0, f_t=0.0)
    return ContactForce(force=np.array([F_x, F_y, F_z]), f_n=f_n, f_t=f_t)


def contact_components(plane: RotatingPlane, x, xd, t: float, *, k_e: float, mu: float, damping: float,
                       v_eps: float) -> tuple[float, float, float, float, float]:
    """analytic_contact as plain numbers (F_x, F_y, F_z, f_n, f_t): :func:`plane_contact` at
    phi(t), phi'(t). x, xd: any sequences of 3 numbers [m], [m/s]."""
    return plane_contact(contact_constants(plane, k_e=k_e, mu=mu, damping=damping, v_eps=v_eps),
                         plane.phi(t), plane.phi_dot(t), x, xd)


ContactConstants = tuple[float, float, float, float, float, float, float]
"""(c_x, c_y [m], r_fe [m], k_e [N/m], mu, d [N s/m], v_eps [m/s]): what (8), (35) need of the
plane and the surface material, as plain numbers (:func:`contact_constants`)."""

_NO_CONTACT = (0.0, 0.0, 0.0, 0.0, 0.0)


def contact_constants(plane: RotatingPlane, *, k_e: float, mu: float, damping: float,
                      v_eps: float) -> ContactConstants:
    """The constants of :func:`plane_contact`, packed once (they change only with the surface)."""
    return (float(plane.center[0]), float(plane.center[1]), float(plane.r_fe), float(k_e), float(mu),
            float(damping), float(v_eps))


def plane_contact(k: ContactConstants, phi: float, phi_dot: float, x, xd) -> tuple[float, float, float,
                                                                                    float, float]:
    """(F_x, F_y, F_z, f_n, f_t) of (8), (35) at the plane angle phi [rad] turning at phi'
    [rad/s], for the end effector at ``x`` moving with ``xd`` (sequences of 3 numbers [m],
    [m/s]); constants ``k`` from :func:`contact_constants`.

    Written out in scalars (it runs before every physics step): with d = x - c, the surface
    velocity phi' e_z x d, v_rel = x' - phi' e_z x d, r_f' = n_hat . v_rel and the sliding
    velocity v_t = v_rel - r_f' n_hat, which for this plane is (t_hat . v_rel) t_hat plus
    the z component of v_rel. f_n is :func:`normal_force` and the friction
    :func:`friction_force`, the same operations in the same order."""
    c_x, c_y, r_fe, k_e, mu, damping, v_eps = k
    s, c = math.sin(phi), math.cos(phi)
    dx, dy = float(x[0]) - c_x, float(x[1]) - c_y
    vx, vy, vz = float(xd[0]) + phi_dot * dy, float(xd[1]) - phi_dot * dx, float(xd[2])
    r_f, r_f_dot, v_p = -s * dx + c * dy, -s * vx + c * vy, c * vx + s * vy
    if r_f >= r_fe:                                   # (8): out of contact
        return _NO_CONTACT
    f_n = k_e * (r_f - r_fe) + damping * r_f_dot
    if not f_n < 0.0:                                 # (8): min(0, f_n), and f_n = 0 is no contact
        return _NO_CONTACT
    speed = math.sqrt(v_p * v_p + vz * vz)
    g = mu * abs(f_n) * math.tanh(speed / v_eps) / speed if speed > 0.0 else 0.0
    f_t = g * v_p
    return -s * f_n + c * f_t, c * f_n + s * f_t, g * vz, f_n, f_t
