"""Small dense linear algebra whose bits are the same on every machine.

LAPACK through numpy and scipy runs OpenBLAS kernels chosen by the CPU (Haswell, SkylakeX,
Zen, ...), which sum in different orders: the array's least-squares map or a Riccati solution
then differs in its last bits from machine to machine, and so does every tick after it. The few
matrices a run is built from are small (the array's 12 unknowns, a 3-state LQR), so they are
solved here in Python floats: every dot product is ``math.fsum`` of the products (each product
rounded once, the sum rounded once: no order to differ), and the algorithms are the textbook
ones (Householder QR, Gaussian elimination with partial pivoting). A few milliseconds a rig.
"""

from __future__ import annotations

import math

import numpy as np


def _dot(a, b) -> float:
    return math.fsum(x * y for x, y in zip(a, b))


def pinv(D: np.ndarray) -> np.ndarray:
    """The least-squares inverse (D'D)^-1 D' of a full-column-rank ``D`` (m x n, m >= n) by
    Householder QR: R X = Q', column by column (the pseudo-inverse numpy's SVD would give, to
    rounding)."""
    m, n = D.shape
    R = [[float(D[i, j]) for j in range(n)] for i in range(m)]
    Qt = [[1.0 if i == j else 0.0 for j in range(m)] for i in range(m)]  # Q' built as it goes
    for k in range(n):
        col = [R[i][k] for i in range(k, m)]
        norm = math.sqrt(_dot(col, col))
        if norm == 0.0:
            raise np.linalg.LinAlgError("the matrix is rank deficient")
        alpha = -norm if col[0] >= 0.0 else norm
        v = col[:]
        v[0] -= alpha
        vv = _dot(v, v)
        if vv == 0.0:
            continue
        for rows in (R, Qt):
            for j in range(len(rows[0])):
                s = 2.0 * _dot(v, [rows[i][j] for i in range(k, m)]) / vv
                for i in range(k, m):
                    rows[i][j] -= s * v[i - k]
    X = [[0.0] * m for _ in range(n)]
    for c in range(m):  # back substitution, R[:n, :n] X[:, c] = Qt[:n, c]
        for i in range(n - 1, -1, -1):
            acc = math.fsum([Qt[i][c]] + [-R[i][j] * X[j][c] for j in range(i + 1, n)])
            X[i][c] = acc / R[i][i]
    return np.array(X)


def solve(A, B) -> np.ndarray:
    """X with A X = B (A n x n, B n x k or length n) by Gaussian elimination with partial
    pivoting."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    vector = B.ndim == 1
    n = A.shape[0]
    M = [[float(v) for v in A[i]] + ([float(B[i])] if vector else [float(v) for v in B[i]])
         for i in range(n)]  # fmt: skip
    width = len(M[0])
    for k in range(n):
        p = max(range(k, n), key=lambda i: abs(M[i][k]))
        if M[p][k] == 0.0:
            raise np.linalg.LinAlgError("the matrix is singular")
        M[k], M[p] = M[p], M[k]
        for i in range(k + 1, n):
            f = M[i][k] / M[k][k]
            if f != 0.0:
                row, piv = M[i], M[k]
                for j in range(k, width):
                    row[j] -= f * piv[j]
    X = [[0.0] * (width - n) for _ in range(n)]
    for c in range(width - n):
        for i in range(n - 1, -1, -1):
            acc = math.fsum([M[i][n + c]] + [-M[i][j] * X[j][c] for j in range(i + 1, n)])
            X[i][c] = acc / M[i][i]
    out = np.array(X)
    return out[:, 0] if vector else out


def matmul(A, B) -> np.ndarray:
    """A B, each entry a correctly rounded sum of its products."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    cols = [B[:, j].tolist() for j in range(B.shape[1])]
    return np.array([[_dot(row, c) for c in cols] for row in A.tolist()])


def lyapunov(A, M) -> np.ndarray:
    """P with A' P + P A + M = 0 (A n x n stable, M symmetric), by the Kronecker form's
    n^2 x n^2 linear system."""
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    eye = np.eye(n)
    K = np.kron(eye, A.T) + np.kron(A.T, eye)  # each entry a sum of at most two products: exact
    P = solve(K, -np.asarray(M, dtype=float).reshape(-1, order="F")).reshape((n, n), order="F")
    return 0.5 * (P + P.T)
