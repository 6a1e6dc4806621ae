"""Small dense linear algebra for the compiled step (numba, no LAPACK needed).

numba's own ``np.linalg`` and ``@`` call SciPy's LAPACK/BLAS, which this package does not
depend on. The matrices of the VSA step are tiny (n <= 6 task coordinates, m <= n
surfaces), so plain loops are as fast as a library call and keep the kernel
self-contained. Every function works for any size, allocates its result and leaves its
arguments untouched. Results equal numpy's to rounding (different summation order).
"""
from __future__ import annotations

import numba as nb
import numpy as np

#: numba options shared by every compiled function of the step: on-disk cache (a fresh
#: process loads the machine code instead of compiling it), numpy's float semantics
#: (x / 0 gives inf or nan as in the reference path, no ZeroDivisionError).
jit = nb.njit(cache=True, error_model='numpy', nogil=True)

#: Jacobi sweeps before sigma_min gives up (each sweep squares the off-diagonal error;
#: 2 x 2 needs one or two, 6 x 6 about six).
_MAX_SWEEPS = 60


@jit
def mm(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A B for A (p, r), B (r, q)."""
    p, r = A.shape
    q = B.shape[1]
    out = np.zeros((p, q))
    for i in range(p):
        for k in range(r):
            a = A[i, k]
            for j in range(q):
                out[i, j] += a * B[k, j]
    return out


@jit
def mv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A x for A (p, r), x (r,)."""
    p, r = A.shape
    out = np.zeros(p)
    for i in range(p):
        acc = 0.0
        for k in range(r):
            acc += A[i, k] * x[k]
        out[i] = acc
    return out


@jit
def transpose(A: np.ndarray) -> np.ndarray:
    """A^T as a new C-ordered array."""
    p, r = A.shape
    out = np.empty((r, p))
    for i in range(p):
        for j in range(r):
            out[j, i] = A[i, j]
    return out


@jit
def inv(A: np.ndarray) -> np.ndarray:
    """A^-1 (p, p) by Gauss-Jordan elimination with partial pivoting; all nan when a
    pivot is exactly zero (the callers test conditioning before they invert)."""
    p = A.shape[0]
    a = A.copy()
    X = np.eye(p)
    for c in range(p):
        piv = c
        for r in range(c + 1, p):
            if abs(a[r, c]) > abs(a[piv, c]):
                piv = r
        if a[piv, c] == 0.0:
            X[:, :] = np.nan
            return X
        if piv != c:
            for j in range(p):
                a[c, j], a[piv, j] = a[piv, j], a[c, j]
                X[c, j], X[piv, j] = X[piv, j], X[c, j]
        d = a[c, c]
        for j in range(p):
            a[c, j] /= d
            X[c, j] /= d
        for r in range(p):
            if r != c:
                f = a[r, c]
                if f != 0.0:
                    for j in range(p):
                        a[r, j] -= f * a[c, j]
                        X[r, j] -= f * X[c, j]
    return X


@jit
def solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x with A x = b, A (p, p) (via inv: p is at most a few)."""
    return mv(inv(A), b)


@jit
def sigma_min(A: np.ndarray) -> float:
    """The smallest singular value of A (p, p), by one-sided Jacobi rotations (Hestenes):
    rotate column pairs until all are orthogonal; the column norms are then the singular
    values, to high relative accuracy. nan if A is not finite."""
    p = A.shape[0]
    for i in range(p):
        for j in range(p):
            if not np.isfinite(A[i, j]):
                return np.nan
    U = A.copy()
    eps = np.finfo(np.float64).eps
    for _ in range(_MAX_SWEEPS):
        rotated = False
        for j in range(p - 1):
            for k in range(j + 1, p):
                alpha = 0.0
                beta = 0.0
                gamma = 0.0
                for i in range(p):
                    alpha += U[i, j] * U[i, j]
                    beta += U[i, k] * U[i, k]
                    gamma += U[i, j] * U[i, k]
                if abs(gamma) <= eps * np.sqrt(alpha * beta) or gamma == 0.0:
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                t = (1.0 if zeta >= 0.0 else -1.0) / (abs(zeta) + np.sqrt(1.0 + zeta * zeta))
                c = 1.0 / np.sqrt(1.0 + t * t)
                s = c * t
                for i in range(p):
                    uj, uk = U[i, j], U[i, k]
                    U[i, j] = c * uj - s * uk
                    U[i, k] = s * uj + c * uk
        if not rotated:
            break
    smallest = np.inf
    for j in range(p):
        norm = 0.0
        for i in range(p):
            norm += U[i, j] * U[i, j]
        smallest = min(smallest, np.sqrt(norm))
    return smallest


@jit
def is_positive_definite(A: np.ndarray) -> bool:
    """Whether the symmetric part (A + A^T) / 2 of A (p, p) is positive definite: every
    Cholesky pivot > 0 (the same test as lambda_min > 0, up to rounding at lambda = 0)."""
    p = A.shape[0]
    L = np.zeros((p, p))
    for j in range(p):
        d = 0.5 * (A[j, j] + A[j, j])
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return False
        L[j, j] = np.sqrt(d)
        for i in range(j + 1, p):
            v = 0.5 * (A[i, j] + A[j, i])
            for k in range(j):
                v -= L[i, k] * L[j, k]
            L[i, j] = v / L[j, j]
    return True
