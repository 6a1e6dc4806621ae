"""Geometry of the rotating plane of the paper's Section 4, equations (33)-(34).

The plane turns about an axis parallel to world z through ``c = (c_x, c_y)``:

    phi(t) = phi_mean + phi_amplitude cos(phi_omega t)                     (33)
    r_f = -(x - c_x) sin(phi) + (y - c_y) cos(phi)                          (34)
    r_p =  (x - c_x) cos(phi) + (y - c_y) sin(phi)

so with the unit normal n_hat = (-sin phi, cos phi, 0) and tangent
t_hat = (cos phi, sin phi, 0): r_f = n_hat . (x - c), r_p = t_hat . (x - c). The
undeformed surface is r_f = r_fe; n_hat points to the free side r_f > r_fe, the surface
material lies on r_f < r_fe. Pure numpy; positions x are (3,) world vectors [m].
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import SurfaceConfig

E_Z = np.array([0.0, 0.0, 1.0])


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for (3,) vectors; numpy.cross costs ~10x more on one pair (hot physics loop)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@dataclass(frozen=True)
class RotatingPlane:
    """The plane r_f = r_fe turning as phi(t) about the z axis through ``center`` (2,) [m]."""

    phi_mean: float
    phi_amplitude: float
    phi_omega: float
    center: tuple[float, ...]
    r_fe: float

    @classmethod
    def from_config(cls, cfg: SurfaceConfig) -> RotatingPlane:
        return cls(cfg.phi_mean, cfg.phi_amplitude, cfg.phi_omega, cfg.center, cfg.r_fe)

    @property
    def c(self) -> np.ndarray:
        """(3,) a point on the rotation axis, z = 0 [m]."""
        return np.array([self.center[0], self.center[1], 0.0])

    def phi(self, t: float) -> float:
        """phi(t) of (33) [rad]."""
        return self.phi_mean + self.phi_amplitude * np.cos(self.phi_omega * t)

    def phi_dot(self, t: float) -> float:
        """phi'(t) [rad/s]."""
        return -self.phi_amplitude * self.phi_omega * np.sin(self.phi_omega * t)

    @staticmethod
    def normal(phi: float) -> np.ndarray:
        """n_hat (3,), unit normal pointing to the free side."""
        return np.array([-np.sin(phi), np.cos(phi), 0.0])

    @staticmethod
    def tangent(phi: float) -> np.ndarray:
        """t_hat (3,), unit tangent in the direction of increasing r_p."""
        return np.array([np.cos(phi), np.sin(phi), 0.0])

    def task_coordinates(self, x: np.ndarray, t: float) -> tuple[float, float]:
        """(r_f, r_p) [m] of (34) for the world point ``x`` (3,) at time ``t``."""
        phi = self.phi(t)
        d = np.asarray(x, dtype=float) - self.c
        return float(self.normal(phi) @ d), float(self.tangent(phi) @ d)

    def point(self, r_f: float, r_p: float, t: float, z: float = 0.0) -> np.ndarray:
        """World point (3,) with task coordinates (r_f, r_p) at time t and height z: inverse of (34)."""
        phi = self.phi(t)
        x = self.c + r_f * self.normal(phi) + r_p * self.tangent(phi)
        x[2] = z
        return x

    def velocity_at(self, x: np.ndarray, t: float) -> np.ndarray:
        """Velocity (3,) [m/s] of the surface material at world point ``x``: phi' e_z x (x - c)."""
        d = np.asarray(x, dtype=float) - self.c
        return self.phi_dot(t) * np.array([-d[1], d[0], 0.0])

    def relative_velocity(self, x: np.ndarray, xd: np.ndarray, t: float) -> np.ndarray:
        """Velocity (3,) [m/s] of a point at ``x`` moving with ``xd`` relative to the surface.

        Its n_hat component is r_f' and its t_hat component r_p' (the time derivatives of
        (34)), e.g. r_p' = t_hat . x' + phi' r_f, the sliding speed that sets the sign of the
        friction in (35).
        """
        return np.asarray(xd, dtype=float) - self.velocity_at(x, t)
