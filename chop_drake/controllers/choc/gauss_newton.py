"""The Gauss-Newton learner of the critic (docs/readings.md#learning): the
least-squares step on eq 39's Bellman residuals at fixed extrapolation
states around Z = 0, by the normal equations (Cholesky, LU as a fallback)
or QR."""

import math

import numpy as np

from chop_drake.controllers.choc.layout import (
    C_UNITS,
    F_SOLVER,
    S_ALPHA,
    S_REG,
)
from chop_drake.controllers.choc.learning_kernels import (
    cholesky_solve,
    lstsq_qr,
    lu_solve,
    weights_to_matrix,
)
from chop_drake.controllers.choc.value import residual_at
from chop_drake.jit import njit, njit_inline


@njit_inline
def accumulate_normal(psi, r, N, rhs, idx, vals):
    """N += psi psi^T (its upper triangle) and rhs -= psi r over the
    nonzero entries of psi only. At an extrapolation state Z has one or two
    nonzero entries, so Psi_k = Zd_i Z_j + Z_i Zd_j vanishes exactly for
    every basis pair k = (i, j) that touches neither: 2 nz - 1 of the nw
    entries are left (27 of 105 at n = 7). idx, vals (nw) are scratch."""
    m = 0
    for k in range(psi.shape[0]):  # the nonzero entries, compacted
        idx[m] = k
        vals[m] = psi[k]
        m += 1 if psi[k] != 0.0 else 0
    for a in range(m):
        i = idx[a]
        va = vals[a]
        rhs[i] -= va * r
        for b in range(a, m):
            N[i, idx[b]] += va * vals[b]


@njit
def learn_gauss_newton(w, P, G, cst, flags, Zx, AZx, colscale, PI, PJ, n,
                       wdot):
    """The Gauss-Newton learner: w_dot = alpha dw with dw the least-squares
    step on the Bellman residuals (:func:`residual_at`) at the
    extrapolation states Zx (nx x nz), the policy there with input gain G
    (the critic's pose). AZx = Zx A^T and colscale (the basis columns'
    scale s_i s_j, Z = S xi) are the states' constant terms. Writes w_dot;
    returns the relative rms residual."""
    nx = Zx.shape[0]
    nw = w.shape[0]
    dt = w.dtype
    qr = flags[F_SOLVER] == 1
    # QR: Psi of the states as rows of Pt (nw x nx). The normal equations
    # instead accumulate N = sum Psi Psi^T state by state (upper triangle).
    Pt = np.empty((nw, nx if qr else 0), dtype=dt)
    res = np.empty(nx if qr else 0, dtype=dt)
    N = np.zeros((0 if qr else nw, 0 if qr else nw), dtype=dt)
    step = np.zeros(nw, dtype=dt)
    idx = np.empty(0 if qr else nw, dtype=np.int64)
    vals = np.empty(0 if qr else nw, dtype=dt)
    psi = np.empty(nw, dtype=dt)
    nz = 2 * n
    VZ = np.empty(nz, dtype=dt)
    arg = np.empty(nz, dtype=dt)
    mu = np.empty(nz, dtype=dt)
    d = np.empty(n, dtype=dt)
    Zd = np.empty(nz, dtype=dt)
    kk = 0.0
    rr = 0.0
    for x in range(nx):
        r, kx = residual_at(Zx[x], w, P, G, AZx[x], cst, flags, PI, PJ, n,
                            psi, VZ, arg, mu, d, Zd)
        for k in range(nw):
            psi[k] *= colscale[k]
        if qr:
            for k in range(nw):
                Pt[k, x] = psi[k]
            res[x] = -r
        else:
            accumulate_normal(psi, r, N, step, idx, vals)
        kk += kx * kx
        rr += r * r
    if qr:
        lstsq_qr(Pt, res, nx, nw, step)
    else:
        trace = 0.0
        for i in range(nw):
            trace += N[i, i]
        reg = cst[C_UNITS * n + S_REG] / nw * trace
        diag = np.empty(nw, dtype=dt)
        for i in range(nw):
            N[i, i] += reg
            diag[i] = N[i, i]
        rhs = step.copy()
        # Read from the upper triangle, which Cholesky keeps (no copy to
        # the lower one, which read N column by column).
        if not cholesky_solve(N, step, nw, True, True):
            # Cholesky overwrote the lower triangle and the diagonal only.
            for i in range(nw):
                N[i, i] = diag[i]
                for j in range(i):
                    N[i, j] = N[j, i]
            lu_solve(N, rhs, nw)
            step = rhs
    alpha = cst[C_UNITS * n + S_ALPHA]
    for k in range(nw):
        wdot[k] = alpha * step[k] * colscale[k]
    # 1e-30, not smaller: the float32 step (generated C) must keep it.
    return math.sqrt(rr / max(kk, 1e-30))


@njit
def gauss_newton_rate(w, G, cst, flags, Zx, AZx, colscale, PI, PJ, n,
                      wdot):
    """:func:`learn_gauss_newton` at the weights w alone, with P formed
    from w as the law's evaluation forms it: its w_dot and residual depend
    on nothing else (the extrapolation states are fixed, G is the critic
    pose's), so they can be computed ahead of the sample that uses them
    (:class:`~chop_drake.controllers.choc.prefetch.LearnerPrefetch`)."""
    nz = 2 * n
    P = np.empty((nz, nz), dtype=w.dtype)
    weights_to_matrix(w, nz, P)
    return learn_gauss_newton(w, P, G, cst, flags, Zx, AZx, colscale, PI,
                              PJ, n, wdot)
