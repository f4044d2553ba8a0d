"""The parameter estimator's update (issue 13) as a numba kernel, and
the numpy helpers of its parameters' scales and its stack."""

import numpy as np

from chop_drake.controllers.choc.learning_kernels import cholesky_solve
from chop_drake.jit import njit


@njit
def gauss_newton_rate(Yf, r, A_stack, c_stack, theta, scale, xi0, prior,
                      gain, reg, out):
    """theta_hat_dot = gain S (A + mu I)^-1 (b + mu (xi_p - xi)), in the
    parameters' relative units xi = S^-1 theta (S = diag(scale)): A = J^T J
    and b = J^T res over the current point (Yf, r: n x m, n) and the stack,
    whose part is A_stack = sum Y_j^T Y_j and c_stack = sum Y_j^T t_j
    (scaled: Y S), so that its residual part is c_stack - A_stack xi. The
    prior xi_p: with ``prior``, k xi0 (xi0 = the nominal), k = xi0^T A xi /
    xi0^T A xi0 the load factor the data show; else xi itself. Fills
    ``out`` (m)."""
    n, m = Yf.shape
    A = np.empty((m, m), dtype=Yf.dtype)
    b = np.empty(m, dtype=Yf.dtype)
    for i in range(m):
        s = c_stack[i]
        for j in range(m):
            s -= A_stack[i, j] * theta[j] / scale[j]
        for k in range(n):
            s += Yf[k, i] * scale[i] * r[k]
        b[i] = s
        for j in range(i, m):
            a = A_stack[i, j]
            for k in range(n):
                a += Yf[k, i] * Yf[k, j] * scale[i] * scale[j]
            A[i, j] = a
            A[j, i] = a
    trace = 0.0
    for i in range(m):
        trace += A[i, i]
    mu = reg * max(trace / m, 1e-300)
    k = 1.0
    if prior:
        num = 0.0
        den = 0.0
        for i in range(m):
            for j in range(m):
                num += xi0[i] * A[i, j] * theta[j] / scale[j]
                den += xi0[i] * A[i, j] * xi0[j]
        if den > 0.0:
            k = num / den
    for i in range(m):
        A[i, i] += mu
        if prior:
            b[i] += mu * (k * xi0[i] - theta[i] / scale[i])
    if not cholesky_solve(A, b, m, True, False):
        for i in range(m):
            b[i] = 0.0
    for i in range(m):
        out[i] = gain * scale[i] * b[i]


@njit
def theta_rate(A_stack, c_stack, tt, dead_zone, theta, scale, xi0, prior,
               gain, reg, lo, hi, psd, theta0, margin, out):
    """theta_hat_dot into ``out`` (m): zero while the stack is empty or in
    its dead zone (the stack's residual sum_j |t_j - Y_j theta|^2 = tt -
    2 xi^T c + xi^T A xi, xi = S^-1 theta, below dead_zone^2 tt), else
    :func:`gauss_newton_rate` on the stack alone, with the
    components that leave the box [lo, hi] removed. Returns whether
    H(q, theta) must still be checked against margin H0: always for a
    nonzero update, unless the first ``psd`` parameters scale positive
    semidefinite terms of H and each is above margin times its nominal
    theta0 (then H dominates;
    :attr:`~chop_drake.systems.arms.lumped.LumpedParameters.
    inertia_scales`)."""
    m = theta.shape[0]
    for i in range(m):
        out[i] = 0.0
    empty = True
    for i in range(m):
        for j in range(m):
            if A_stack[i, j] != 0.0:
                empty = False
    if not empty and dead_zone > 0.0:
        res = tt
        for i in range(m):
            xi = theta[i] / scale[i]
            res -= 2.0 * xi * c_stack[i]
            for j in range(m):
                res += xi * A_stack[i, j] * theta[j] / scale[j]
        empty = res < dead_zone * dead_zone * tt
    if not empty:  # no current point: a zero row
        gauss_newton_rate(np.zeros((1, m)), np.zeros(1), A_stack, c_stack,
                          theta, scale, xi0, prior, gain, reg, out)
    for i in range(m):
        if ((theta[i] <= lo[i] and out[i] < 0.0)
                or (theta[i] >= hi[i] and out[i] > 0.0)):
            out[i] = 0.0
    moves = False
    for i in range(m):
        if out[i] != 0.0:
            moves = True
    if not moves:
        return False  # a zero update keeps H as it is
    if psd == 0:
        return True
    for i in range(psd):
        if not theta[i] > margin * theta0[i]:
            return True
    return False


@njit
def filter_rates(tau, tau_f, Yp, Yr, W, lam, out):
    """The continuous filters' rates into out[:n + n m]: tau_f_dot =
    (tau - tau_f) / lambda and W_dot = (lambda Yr - Yp - W) / lambda (W
    = lambda Yr_f - Yp_f, row-major n x m)."""
    n, m = Yp.shape
    for i in range(n):
        out[i] = (tau[i] - tau_f[i]) / lam
        for j in range(m):
            k = i * m + j
            out[n + k] = (lam * Yr[i, j] - Yp[i, j] - W[k]) / lam


@njit
def dominates(H, H0, margin):
    """True when H - margin H0 is positive definite (Cholesky)."""
    n = H.shape[0]
    A = np.empty((n, n), dtype=H.dtype)
    for i in range(n):
        for j in range(n):
            A[i, j] = H[i, j] - margin * H0[i, j]
    b = np.zeros(n, dtype=H.dtype)
    return cholesky_solve(A, b, n, True, False)


def parameter_scales(theta0, n):
    """Per-parameter scale: |theta0_i|, or (for a zero nominal, such as a
    symmetric Coulomb's c) the largest nominal magnitude of the last 3n
    (friction) or of all entries."""
    s = np.abs(theta0).astype(float)
    fallback = np.abs(theta0[-3 * n:]).max() if theta0.size >= 3 * n else (
        np.abs(theta0).max())
    return np.where(s > 0, s, max(fallback, 1e-9))


def sigma_min(Y, scale):
    """Smallest singular value of the stacked, scaled, normalized rows."""
    if len(Y) == 0:
        return 0.0
    return float(sigma_mins(np.asarray(Y)[None], scale)[0])


def sigma_mins(stacks, scale):
    """:func:`sigma_min` of each stack of ``stacks`` (k stacks of the same
    count of points), in one batched SVD: LAPACK runs on each matrix as it
    does alone, so each value is the one stack's."""
    k = len(stacks)
    rows = (np.asarray(stacks) * scale).reshape(k, -1, scale.size)
    rows = rows / (1.0 + np.linalg.norm(rows, axis=-1, keepdims=True))
    if rows.shape[1] < rows.shape[2]:
        return np.zeros(k)
    return np.linalg.svd(rows, compute_uv=False)[:, -1]
