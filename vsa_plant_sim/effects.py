"""Unmodelled effects of the plant: the f~(t) of equation (1), and sensor errors.

    M(q) q'' + C(q, q') q' + G(q) + J^T F + f~ = tau                      (1)
    f~_i = b_i q'_i + c_i tanh(q'_i / eps_q) + a_i sin(2 pi f_i t)

b [N m s/rad] viscous and c [N m] Coulomb joint friction (regularised over eps_q
[rad/s]), a [N m] and f [Hz] a sinusoidal disturbance. Sensors read
true + bias + std * N(0, 1) from a numpy generator seeded at every reset, so a run is
repeatable. Pure numpy.
"""
from __future__ import annotations

import math

import numpy as np

from .config import NoiseConfig, WorldConfig


def per_joint(name: str, values: tuple[float, ...], n: int) -> np.ndarray:
    """``values`` broadcast to (n,): one value for all, or exactly n; ValueError otherwise."""
    if len(values) == 1:
        return np.full(n, values[0])
    if len(values) != n:
        raise ValueError(f'{name} must have 1 or {n} values, got {list(values)!r}')
    return np.array(values, dtype=float)


class JointDisturbance:
    """f~(t, q') (n,) [N m] of (1): joint friction plus the sinusoidal disturbance."""

    def __init__(self, cfg: WorldConfig, n: int) -> None:
        self.b = per_joint('joint_viscous_friction', cfg.joint_viscous_friction, n)
        self.c = per_joint('joint_coulomb_friction', cfg.joint_coulomb_friction, n)
        self.eps = cfg.joint_friction_velocity_eps
        self.a = per_joint('disturbance.amplitude', cfg.disturbance.amplitude, n)
        self.f = per_joint('disturbance.frequency', cfg.disturbance.frequency, n)
        self._omega = 2.0 * np.pi * self.f          # [rad/s], the same products as 2 pi f t
        self._b, self._c = self.b.tolist(), self.c.tolist()
        self.active = bool(np.any(self.b) or np.any(self.c) or np.any(self.a))

    def __call__(self, t: float, qd: np.ndarray) -> np.ndarray:
        """f~ (n,) [N m] at time t [s] and joint velocity qd (n,) [rad/s]. The tanh is
        math.tanh per element (numpy's array tanh may round differently, and the physics
        steps use the scalar one)."""
        coulomb = np.array([math.tanh(v) for v in (np.asarray(qd, dtype=float) / self.eps).ravel().tolist()])
        return (self.b * qd + self.c * coulomb.reshape(np.shape(qd))
                + self.a * np.sin(self._omega * t))

    def periodic(self, t: np.ndarray) -> np.ndarray:
        """a sin(2 pi f t) (len(t), n) [N m] at the times t (N,) [s]: the time-only part of
        f~, per row the same products as :meth:`__call__` makes for one t."""
        return self.a * np.sin(np.multiply.outer(np.asarray(t, dtype=float), self._omega))

    def subtract_from_states(self, tau: list[float], states: tuple, periodic: list[float]) -> list[float]:
        """tau - f~ (n numbers) [N m] for tau (n numbers), q' the second entry of each of
        PyBullet's joint ``states`` (getJointStates) and the row of :meth:`periodic` at the
        same t: :meth:`__call__` in plain numbers, the same operations in the same order."""
        tanh, eps = math.tanh, self.eps
        return [u - ((b * s[1] + c * tanh(s[1] / eps)) + a)
                for u, b, s, c, a in zip(tau, self._b, states, self._c, periodic)]


class SensorNoise:
    """Bias and white noise on the joint velocities (n,) and on the wrench force (3,)."""

    def __init__(self, cfg: NoiseConfig, n: int) -> None:
        self.seed = cfg.seed
        self.qd_std = per_joint('noise.qd_std', cfg.qd_std, n)
        self.qd_bias = per_joint('noise.qd_bias', cfg.qd_bias, n)
        self.force_std = per_joint('noise.force_std', cfg.force_std, 3)
        self.force_bias = per_joint('noise.force_bias', cfg.force_bias, 3)
        # Without white noise a reading is true + bias exactly: std * N(0, 1) is then a zero,
        # and adding a zero changes a sum only when the sum is -0, which true + bias is only
        # for a bias of -0. The draws are then skipped (nothing else reads the generator).
        biases = np.concatenate([self.qd_bias, self.force_bias])
        self.draws = bool(np.any(self.qd_std) or np.any(self.force_std)
                          or np.any((biases == 0.0) & np.signbit(biases)))
        self._qd_bias, self._force_bias = self.qd_bias.tolist(), self.force_bias.tolist()
        self.reset()

    def reset(self) -> None:
        """Re-seed: the noise sequence starts again."""
        self.rng = np.random.default_rng(self.seed)

    def qd(self, qd_true: np.ndarray) -> np.ndarray:
        """Measured joint velocities (n,) [rad/s]."""
        if not self.draws:
            return qd_true + self.qd_bias
        return qd_true + self.qd_bias + self.qd_std * self.rng.standard_normal(qd_true.shape)

    def qd_values(self, qd_true: list[float]) -> list[float]:
        """:meth:`qd` for n plain numbers: the same sums, as plain numbers."""
        if not self.draws:
            return [v + b for v, b in zip(qd_true, self._qd_bias)]
        return self.qd(np.array(qd_true)).tolist()

    def force_values(self, f_true: list[float]) -> list[float]:
        """:meth:`force` for 3 plain numbers: the same sums, as plain numbers."""
        if not self.draws:
            return [v + b for v, b in zip(f_true, self._force_bias)]
        return self.force(np.array(f_true)).tolist()

    def force(self, f_true: np.ndarray) -> np.ndarray:
        """Measured force (3,) [N] in the sensor frame."""
        if not self.draws:
            return f_true + self.force_bias
        return f_true + self.force_bias + self.force_std * self.rng.standard_normal(3)
