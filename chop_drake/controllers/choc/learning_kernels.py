"""The critic's learners (eq 39 and its Gauss-Newton repair) and the small
dense linear algebra they need, as numba kernels over plain arrays.

- :func:`learn_gauss_newton`: Gauss-Newton on the Bellman residual at fixed
  extrapolation states near Z = 0 (the repair, docs/readings.md#learning):
  the step
  solves min || Psi_x dw + residual_x || over the states x, by the
  regularized normal equations (float64) or Householder QR (float32, whose
  precision cannot hold the normal matrix's squared condition number).
- :func:`learn_paper`: eq 39 as printed, the normalized gradient over the
  current point and the recorded concurrent-learning stack.

The policy at the extrapolation states uses the same kernels as the law
(:mod:`chop_drake.controllers.choc.kernels`).
"""

import math

from chop_drake.jit import njit, njit_sums


@njit
def weights_to_matrix(w, nz, P):
    """The symmetric P with w^T zeta(Z) = Z^T P Z (basis order i <= j)."""
    k = 0
    for i in range(nz):
        P[i, i] = w[k]
        k += 1
        for j in range(i + 1, nz):
            P[i, j] = 0.5 * w[k]
            P[j, i] = P[i, j]
            k += 1


@njit
def lu_solve(A, b, n):
    """b <- A^-1 b (Gaussian elimination with partial pivoting; A and b
    are overwritten)."""
    for k in range(n):
        piv = k
        for i in range(k + 1, n):
            if abs(A[i, k]) > abs(A[piv, k]):
                piv = i
        if piv != k:
            for j in range(n):
                tmp = A[k, j]
                A[k, j] = A[piv, j]
                A[piv, j] = tmp
            tmp = b[k]
            b[k] = b[piv]
            b[piv] = tmp
        for i in range(k + 1, n):
            m = A[i, k] / A[k, k]
            for j in range(k + 1, n):
                A[i, j] -= m * A[k, j]
            b[i] -= m * b[k]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= A[i, j] * b[j]
        b[i] = s / A[i, i]


@njit_sums
def cholesky_solve(A, b, n, factor, upper):
    """b <- A^-1 b for a symmetric positive definite A. With ``factor``, A
    is first overwritten by its Cholesky factor L (lower triangle and
    diagonal), which a later call with factor=False reuses. ``upper``: A
    is read from its upper triangle, which is left as it was (the lower
    one need not hold A). Returns False (b untouched) when A is not
    positive definite."""
    if factor:
        for j in range(n):
            s = A[j, j]
            for k in range(j):
                s -= A[j, k] * A[j, k]
            if not s > 0.0:
                return False
            d = math.sqrt(s)
            A[j, j] = d
            for i in range(j + 1, n):
                s = A[j, i] if upper else A[i, j]
                for k in range(j):
                    s -= A[i, k] * A[j, k]
                A[i, j] = s / d
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= A[i, k] * b[k]
        b[i] = s / A[i, i]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for k in range(i + 1, n):
            s -= A[k, i] * b[k]
        b[i] = s / A[i, i]
    return True


@njit
def lstsq_qr(At, b, m, k, x):
    """x = argmin ||A x - b|| for A = At^T (At: k x m, m >= k, full column
    rank: A's columns are At's rows) by Householder QR; At and b are
    overwritten."""
    for j in range(k):
        norm = 0.0
        for i in range(j, m):
            norm += At[j, i] * At[j, i]
        norm = math.sqrt(norm)
        if norm == 0.0:
            continue
        alpha = -norm if At[j, j] > 0.0 else norm
        # v = a_j - alpha e_j, stored in place of a_j's lower part.
        At[j, j] -= alpha
        vnorm2 = 0.0
        for i in range(j, m):
            vnorm2 += At[j, i] * At[j, i]
        for c in range(j + 1, k):
            s = 0.0
            for i in range(j, m):
                s += At[j, i] * At[c, i]
            f = 2.0 * s / vnorm2
            for i in range(j, m):
                At[c, i] -= f * At[j, i]
        s = 0.0
        for i in range(j, m):
            s += At[j, i] * b[i]
        f = 2.0 * s / vnorm2
        for i in range(j, m):
            b[i] -= f * At[j, i]
        At[j, j] = alpha
    for i in range(k - 1, -1, -1):
        s = b[i]
        for c in range(i + 1, k):
            s -= At[c, i] * x[c]
        x[i] = s / At[i, i]


@njit
def learn_paper(Psi, w, residual, alpha, stack_psi, stack_kappa, wdot):
    """Eq 39: w_dot = -alpha sum_i Psi_i (Psi_i^T w + kappa_i) /
    (Psi_i^T Psi_i + 1)^2 over the current point (residual = Psi^T w +
    kappa) and the stack; returns the rms residual over all of them."""
    nw = w.shape[0]
    ss = 0.0
    for k in range(nw):
        ss += Psi[k] * Psi[k]
    den = (ss + 1.0) ** 2
    for k in range(nw):
        wdot[k] = -alpha * Psi[k] / den * residual
    rr = residual * residual
    for m in range(stack_psi.shape[0]):
        ss = 0.0
        ri = stack_kappa[m]
        for k in range(nw):
            ss += stack_psi[m, k] * stack_psi[m, k]
            ri += stack_psi[m, k] * w[k]
        den = (ss + 1.0) ** 2
        for k in range(nw):
            wdot[k] -= alpha * stack_psi[m, k] / den * ri
        rr += ri * ri
    return math.sqrt(rr / (stack_psi.shape[0] + 1))
