"""The compliance parameterisation (15) and the adaptation law (17), with its remedies.

Yao, Chan and Wang, Automatica 30(9), 1994. The unknown compliance K_f = K_e^-1 (m, m),
s.p.d., is written with k <= m(m+1)/2 independent parameters beta as

    K_f(beta) = K_f0 + sum_l beta_l E_l,   so   K_f f' = Y_1(f') beta + Y_2(f')          (15)
    Y_1(f') = [E_1 f', ..., E_k f']  (m, k),   Y_2(f') = K_f0 f'  (m,)

with symmetric basis matrices E_l and a known part K_f0. The adaptation (17) is
beta_hat' = -Gamma Y_1(f_nd')^T e_f. Remark 2's remedies for drift inside a boundary
layer are available: sigma-modification, beta_hat' = -Gamma (Y_1^T e_f + sigma (beta_hat -
beta_0)), and projection of beta_hat onto a box [beta_min, beta_max].
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ComplianceParameterization:
    """K_f(beta) = K_f0 + sum_l beta_l E_l. basis: (k, m, m) [-]; K_f0: (m, m) [m/N]."""

    basis: np.ndarray
    K_f0: np.ndarray

    @property
    def m(self) -> int:
        return self.K_f0.shape[0]

    @property
    def k(self) -> int:
        return self.basis.shape[0]

    @classmethod
    def diagonal(cls, m: int) -> 'ComplianceParameterization':
        """k = m: beta are the diagonal compliances (for m = 1 the paper's beta = k_f)."""
        basis = np.zeros((m, m, m))
        for i in range(m):
            basis[i, i, i] = 1.0
        return cls(basis, np.zeros((m, m)))

    @classmethod
    def full_symmetric(cls, m: int) -> 'ComplianceParameterization':
        """k = m(m+1)/2: beta are the upper-triangle entries K_f[i, j], i <= j, row by row."""
        mats = []
        for i in range(m):
            for j in range(i, m):
                E = np.zeros((m, m))
                E[i, j] = E[j, i] = 1.0
                mats.append(E)
        return cls(np.array(mats), np.zeros((m, m)))

    @classmethod
    def named(cls, kind: str, m: int) -> 'ComplianceParameterization':
        """'diagonal' or 'full' (ValueError otherwise)."""
        if kind == 'diagonal':
            return cls.diagonal(m)
        if kind == 'full':
            return cls.full_symmetric(m)
        raise ValueError(f"K_f_parameterization: {kind!r} must be 'diagonal' or 'full'")

    @classmethod
    def for_size(cls, m: int, k: int) -> 'ComplianceParameterization':
        """The named parameterisation with k parameters for m normals: 'diagonal' (k = m) or
        'full' (k = m(m+1)/2; for m = 1 both are the paper's beta = k_f). ValueError otherwise."""
        if k == m:
            return cls.diagonal(m)
        if k == m * (m + 1) // 2:
            return cls.full_symmetric(m)
        raise ValueError(f'K_f_parameterization: k = {k} parameters fit neither diagonal (k = {m}) nor full '
                         f'(k = {m * (m + 1) // 2}) for m = {m}')

    def compliance_entries(self) -> np.ndarray:
        """Which entries of beta are compliances, bool (k,): beta_l is the diagonal entry
        K_f[i, i] itself (E_l = e_i e_i^T, no other basis matrix and no K_f0 on (i, i)).

        K_f = K_e^-1 is s.p.d. (8), so such an entry [m/N] must be > 0; an off-diagonal
        entry of the full parameterisation is a coupling and may have either sign (only
        K_f(beta) as a whole must be s.p.d.)."""
        out = np.zeros(self.k, dtype=bool)
        for l_ in range(self.k):
            E = self.basis[l_]
            nz = np.argwhere(E != 0)
            if len(nz) != 1 or nz[0][0] != nz[0][1] or E[tuple(nz[0])] != 1.0:
                continue
            i = int(nz[0][0])
            alone = np.count_nonzero(self.basis[:, i, i]) == 1 and self.K_f0[i, i] == 0
            out[l_] = alone
        return out

    def K_f(self, beta: np.ndarray) -> np.ndarray:
        """K_f(beta) (m, m)."""
        return self.K_f0 + (np.asarray(beta) @ self.basis.reshape(self.k, -1)).reshape(self.m, self.m)

    def Y_1(self, f_dot: np.ndarray) -> np.ndarray:
        """Y_1(f') (m, k) of (15)."""
        return (self.basis @ f_dot).T

    def Y_2(self, f_dot: np.ndarray) -> np.ndarray:
        """Y_2(f') (m,) of (15)."""
        return self.K_f0 @ f_dot

    def beta_of(self, K_f: np.ndarray) -> np.ndarray:
        """The beta that gives K_f (least squares on the basis; exact when K_f is in the span)."""
        A = self.basis.reshape(self.k, -1).T
        return np.linalg.lstsq(A, (np.asarray(K_f) - self.K_f0).ravel(), rcond=None)[0]


def adaptation_rate(Gamma: np.ndarray, Y_1: np.ndarray, e_f: np.ndarray, beta_hat: np.ndarray,
                    sigma: float = 0.0, beta_0: np.ndarray | None = None) -> np.ndarray:
    """beta_hat' of (17), with optional sigma-modification toward beta_0 (Remark 2).

    Gamma: (k, k) s.p.d. [m/N^2/s... per unit of Y_1^T e_f]; Y_1: (m, k); e_f: (m,) [N];
    beta_hat, beta_0: (k,); sigma >= 0 [1/s].
    """
    drive = Y_1.T @ e_f
    if sigma:
        drive = drive + sigma * (beta_hat - (beta_0 if beta_0 is not None else 0.0))
    return -Gamma @ drive


def project_rate(beta_hat: np.ndarray, rate: np.ndarray, beta_min: np.ndarray, beta_max: np.ndarray
                 ) -> np.ndarray:
    """Zero the components of the rate that would push beta_hat out of [beta_min, beta_max]."""
    out = rate.copy()
    out[(beta_hat <= beta_min) & (rate < 0)] = 0.0
    out[(beta_hat >= beta_max) & (rate > 0)] = 0.0
    return out
