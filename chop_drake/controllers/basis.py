"""The critic's 21 quadratic basis functions (Section IV-A) and their algebra.

zeta(Z) = [Z_i Z_j for i <= j] in the paper's order (e_delta1^2,
e_delta1 e_delta2, ..., e_psi3^2), Z = [e_delta; e_psi]. With weights w,
V(Z) = w^T zeta(Z) = Z^T P(w) Z, where P_ii = w_ii and P_ij = w_ij / 2.
"""

import numpy as np

NUM_STATES = 6
PAIRS = [(i, j) for i in range(NUM_STATES) for j in range(i, NUM_STATES)]
NUM_WEIGHTS = len(PAIRS)  # 21
PI = np.array([i for i, _ in PAIRS])
PJ = np.array([j for _, j in PAIRS])

_INDEX = np.zeros((NUM_STATES, NUM_STATES), dtype=int)
for _k, (_i, _j) in enumerate(PAIRS):
    _INDEX[_i, _j] = _INDEX[_j, _i] = _k
_COEF = np.where(np.eye(NUM_STATES) > 0, 1.0, 0.5)
_OFFDIAG = np.where(PI == PJ, 1.0, 2.0)


def zeta(Z):
    """The 21 basis functions at Z (6,) or at each row of Z (N, 6)."""
    Z = np.asanyarray(Z)
    return Z[..., PI] * Z[..., PJ]


def zeta_jacobian(Z):
    """d zeta / d Z (21 x 6) at one Z (6,)."""
    Z = np.asanyarray(Z)
    J = np.zeros((NUM_WEIGHTS, NUM_STATES), dtype=Z.dtype)
    k = np.arange(NUM_WEIGHTS)
    J[k, PI] += Z[PJ]
    J[k, PJ] += Z[PI]
    return J


def psi_vector(Z, Zdot):
    """Psi = zeta_Z Zdot (eq 39), for one Z or rows of Z (N, 6)."""
    Z, Zdot = np.asanyarray(Z), np.asanyarray(Zdot)
    return Zdot[..., PI] * Z[..., PJ] + Z[..., PI] * Zdot[..., PJ]


def weights_to_matrix(w):
    """Symmetric P with w^T zeta(Z) = Z^T P Z."""
    w = np.asanyarray(w)
    return w[_INDEX] * _COEF.astype(w.dtype, copy=False)


def matrix_to_weights(P):
    """Inverse of :func:`weights_to_matrix` (P symmetric)."""
    P = np.asanyarray(P)
    return _OFFDIAG * P[PI, PJ]
