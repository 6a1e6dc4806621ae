"""Desired trajectories r_pd(t) (motion along the surfaces) and f_nd(t) (normal force).

Yao, Chan and Wang, Automatica 30(9), 1994, Section 4:
r_pd(t) = 0.14 (1 - cos(0.5 pi t)) m and f_nd(t) = -10 + 5 cos(pi t) N. Both are
instances of a per-component cosine, offset + amplitude cos(omega t + phase), which also
gives constants (amplitude 0). The law needs each trajectory and its first two time
derivatives ((16), (21)).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class CosineTrajectory:
    """y(t) = offset + amplitude cos(omega t + phase), per component; all (p,) arrays."""

    offset: np.ndarray
    amplitude: np.ndarray
    omega: np.ndarray
    phase: np.ndarray

    @classmethod
    def from_params(cls, name: str, size: int, offset, amplitude=0.0, omega=0.0, phase=0.0) -> 'CosineTrajectory':
        """Build from scalars or lists of length ``size``; ValueError naming ``name.field``."""
        vals = {}
        for field, v in (('offset', offset), ('amplitude', amplitude), ('omega', omega), ('phase', phase)):
            a = np.atleast_1d(np.asarray(v, dtype=float))
            if a.size == 1:
                a = np.full(size, float(a[0]))
            if a.shape != (size,) or not np.all(np.isfinite(a)):
                raise ValueError(f'{name}.{field}: {v!r} must be {size} finite numbers (or one)')
            vals[field] = a
        return cls(**vals)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(y, y', y'') at time t [s]."""
        arg = self.omega * t + self.phase
        c, s = np.cos(arg), np.sin(arg)
        return (self.offset + self.amplitude * c, -self.amplitude * self.omega * s,
                -self.amplitude * self.omega ** 2 * c)

    @cached_property
    def _terms(self) -> list[tuple[float, float, float, float]]:
        """(offset, amplitude, omega, phase) per component as Python floats (made once)."""
        return list(zip(self.offset.tolist(), self.amplitude.tolist(), self.omega.tolist(), self.phase.tolist()))

    def value(self, t: float) -> np.ndarray:
        """y(t) (p,) alone: offset + amplitude cos(omega t + phase), the same operations in
        the same order per component on Python floats (math.cos; numpy's cos on (p,) arrays
        costs more than the rest of it), so within an ulp of ``self(t)[0]`` (equal where both
        take the platform's cos). For callers that need y every control period and not
        bitwise numpy's (the controller node's f_nd for its supervisor and diagnostics)."""
        return np.array([o + a * math.cos(w * t + ph) for o, a, w, ph in self._terms])


def paper_r_pd() -> CosineTrajectory:
    """r_pd(t) = 0.14 (1 - cos(0.5 pi t)) m of Section 4."""
    return CosineTrajectory.from_params('r_pd', 1, 0.14, -0.14, 0.5 * np.pi)


def paper_f_nd() -> CosineTrajectory:
    """f_nd(t) = -10 + 5 cos(pi t) N of Section 4."""
    return CosineTrajectory.from_params('f_nd', 1, -10.0, 5.0, np.pi)
