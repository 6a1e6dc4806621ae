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
    phi = plane.phi(t)
    n_hat, t_hat = plane.normal(phi), plane.tangent(phi)
    r_f, _ = plane.task_coordinates(x, t)
    v_rel = plane.relative_velocity(x, xd, t)
    r_f_dot = float(n_hat @ v_rel)
    f_n = normal_force(r_f, r_f_dot, k_e, plane.r_fe, damping)
    force = f_n * n_hat + friction_force(f_n, v_rel - r_f_dot * n_hat, mu, v_eps)
    return ContactForce(force=force, f_n=f_n, f_t=float(t_hat @ force))
