"""The time-only terms of the physics steps, evaluated a block of steps at a time.

Before physics step i (at t_i = i h, h [s] the physics step) the world needs the plane's
angle phi(t_i) [rad] and rate phi'(t_i) [rad/s] of (33) and the periodic part
a sin(2 pi f t_i) (n,) [N m] of the disturbance f~ of (1). None depends on the state, and
one numpy call per scalar costs more than the arithmetic around it, so they are evaluated
for ``block`` steps in one vectorised call each and kept as plain numbers. The numbers are
those of the scalar formulas (RotatingPlane.phi, phi_dot, JointDisturbance): t_i is the
same product i h, and numpy's elementwise functions give each element the value they give
it alone (test_plant_fast_step checks this).
"""
from __future__ import annotations

import numpy as np

from .effects import JointDisturbance
from .surface import RotatingPlane

BLOCK = 4096
"""Physics steps per evaluation (about 10 s of simulated time at h = 0.5 ms, ~100 kB)."""


class TimeTerms:
    """phi(t_i), phi'(t_i) and a sin(2 pi f t_i) for physics steps i, by blocks."""

    def __init__(self, plane: RotatingPlane, h: float, disturbance: JointDisturbance,
                 block: int = BLOCK) -> None:
        if block < 1:
            raise ValueError(f'block must be >= 1, got {block!r}')
        self.plane, self.h, self.disturbance, self.block = plane, float(h), disturbance, int(block)
        self.first = 0
        self.phi: list[float] = []
        self.phi_dot: list[float] = []
        self.periodic: list[list[float]] = []

    def cover(self, i: int, count: int) -> int:
        """Make steps i .. i + count - 1 available; returns the offset o such that step j
        is at ``phi[j - o]``, ``phi_dot[j - o]`` and ``periodic[j - o]``."""
        if i < self.first or i + count > self.first + len(self.phi):
            t = np.arange(i, i + max(count, self.block)) * self.h       # t_i = i h, as World.t
            self.phi = self.plane.phi(t).tolist()
            self.phi_dot = self.plane.phi_dot(t).tolist()
            self.periodic = self.disturbance.periodic(t).tolist() if self.disturbance.active else []
            self.first = i
        return self.first
