"""The CHOC law of Section III for n joints, written once.

Every formula of the law is here, as numba kernels over plain arrays:
psi* of eq 7 (Newton's method), the policy mu* = [psi*; tau*] of eq 35 and
d_hat of eq 36, the cost F(mu) of eq 22, the augmented dynamics Z_dot of
eq 12, Psi and kappa of eq 39, d/dt psi*, the feedforward tau^a of eq 10,
the Gauss-Newton learner (docs/readings.md#learning) and, in
:mod:`chop_drake.controllers.choc.learning_kernels`, eq 39's learner and the
linear algebra, each in its module. The
Python run is the same code with numba's JIT disabled; the kernels also
compile for float32 arrays (the STM32's single-precision step).

Symbols: Z = [e_delta; e_psi] (nz = 2n), mu = [psi*; tau*] (nz),
varsigma = (nu2 - nu1)/2 and varrho = (nu2 + nu1)/2 per entry of mu, the
basis zeta(Z) = [Z_i Z_j, i <= j] (nw = nz (nz + 1)/2 weights), V = Z^T P Z.
The model enters only through H(q) and, for tau^a, h = C v + G + F: the
caller evaluates them (analytic or MultibodyPlant) and passes arrays.

``cst`` packs the law's constants and ``flags`` its options (their layout:
:mod:`chop_drake.controllers.choc.layout`, re-exported here);
:class:`chop_drake.controllers.choc.law.ChocLaw` fills both. The value
function's kernels (the cost, the policy, the Bellman residual) are in
:mod:`chop_drake.controllers.choc.value`, the Gauss-Newton learner in
:mod:`chop_drake.controllers.choc.gauss_newton`.
"""

import math

import numpy as np

from chop_drake.controllers.choc.gauss_newton import learn_gauss_newton
from chop_drake.controllers.choc.layout import (  # noqa: F401 (the layout)
    C_A0,
    C_A21,
    C_A22,
    C_CB,
    C_GI,
    C_HC,
    C_K1,
    C_K2,
    C_K3,
    C_K4,
    C_K4B,
    C_LCA0,
    C_R,
    C_TA0,
    C_THETA,
    C_UNITS,
    C_VR,
    C_VS,
    F_COUPLED,
    F_CURRENT,
    F_FPSI,
    F_LEARNING,
    F_MODE,
    F_PRINTED,
    F_PSD,
    F_SIZE,
    F_SOLVER,
    S_ALPHA,
    S_CUT,
    S_DD,
    S_FBAND,
    S_REG,
    S_RHO,
    S_SIZE,
    cst_size,
    output_offsets,
)
from chop_drake.controllers.choc.learning_kernels import (
    cholesky_solve,
    learn_paper,
    lu_solve,
    weights_to_matrix,
)
from chop_drake.controllers.choc.value import (  # noqa: F401 (re-exported)
    bellman,
    cost,
    logcosh,
    policy,
    residual_at,
)
from chop_drake.jit import njit
from chop_drake.systems.arms.base import friction_into

_NEWTON_ITERATIONS = 12
_NEWTON_TOL = 1e-13


@njit
def psi_star(e, ed, P, ps0, has_ps, cst, n, ps):
    """psi* of eq 7 into ``ps`` (n): the fixed point psi* = mu_psi(Z(psi*))
    with e_psi = (e_delta_dot + K2 e_delta - psi*) / (1 + K1), by Newton's
    method from ``ps0`` (or 0), projected on [nu1, nu2].

    The tanh argument is affine in psi*: a(psi) = a(0) + M psi with
    M_ij = -2 gi_i kc_j (P_i,n+j - k4b_i P_n+i,n+j), kc = 1/(1 + K1)."""
    nz = 2 * n
    Z0 = np.empty(nz, dtype=P.dtype)
    for i in range(n):
        Z0[i] = e[i]
        Z0[n + i] = (ed[i] + cst[C_K2 * n + i] * e[i]) / (
            1.0 + cst[C_K1 * n + i]
        )
    a = np.empty(n, dtype=P.dtype)
    M = np.empty((n, n), dtype=P.dtype)
    for i in range(n):
        k4b = cst[C_K4B * n + i]
        gi = cst[C_GI * n + i]
        s = 0.0
        for j in range(nz):
            s += 2.0 * (P[i, j] - k4b * P[n + i, j]) * Z0[j]
        a[i] = gi * s + cst[C_A0 * n + i]
        for j in range(n):
            kc = 1.0 / (1.0 + cst[C_K1 * n + j])
            M[i, j] = -2.0 * gi * kc * (P[i, n + j] - k4b * P[n + i, n + j])
        ps[i] = ps0[i] if has_ps else 0.0
    J = np.empty((n, n), dtype=P.dtype)
    g = np.empty(n, dtype=P.dtype)
    for _ in range(_NEWTON_ITERATIONS):
        worst = 0.0
        for i in range(n):
            arg = a[i]
            for j in range(n):
                arg += M[i, j] * ps[j]
            t = math.tanh(arg)
            vs = cst[C_VS * n + i]
            g[i] = ps[i] - (cst[C_VR * n + i] - vs * t)
            worst = max(worst, abs(g[i]))
            sj = vs * (1.0 - t * t)
            for j in range(n):
                J[i, j] = sj * M[i, j] + (1.0 if i == j else 0.0)
        if worst < _NEWTON_TOL:
            break
        lu_solve(J, g, n)
        for i in range(n):
            vs = cst[C_VS * n + i]
            vr = cst[C_VR * n + i]
            ps[i] = min(max(ps[i] - g[i], vr - vs), vr + vs)


@njit
def input_gain(H, cst, n, G):
    """G = diag(cb) H^-1 (n x n): how tau* enters e_psi_dot (eq 12)."""
    L = H.copy()
    col = np.empty(n, dtype=H.dtype)
    for j in range(n):
        for i in range(n):
            col[i] = 1.0 if i == j else 0.0
        if j == 0:
            cholesky_solve(L, col, n, True, False)
        else:
            cholesky_solve(L, col, n, False, False)
        for i in range(n):
            G[i, j] = cst[C_CB * n + i] * col[i]


@njit
def evaluate(q, v, qr, qdr, w, ps0, has_ps, learn, H, Gc, fex, cst, flags,
             Zx, AZx, colscale, PI, PJ, stack_psi, stack_kappa, out):
    """The law at state (q, v), reference (qr, qdr), weights w, with the
    nominal H(q): fills ``out`` (layout :func:`output_offsets`).

    ``Gc`` is G at the critic's fixed pose (critic_pose reference), ``fex``
    the F_psi(e_delta, e_psi) term of eq 10 (zeros for fpsi pd), Zx, AZx,
    colscale the Gauss-Newton learner's extrapolation states, PI, PJ the
    basis indices, and stack_psi, stack_kappa the paper learner's
    points."""
    n = q.shape[0]
    nz = 2 * n
    nw = w.shape[0]
    o_z, o_mu, o_d, o_wdot, o_psd, o_bell, o_psi, o_kap, _ = output_offsets(n)
    dt = out.dtype
    e = np.empty(n, dtype=dt)
    ed = np.empty(n, dtype=dt)
    for i in range(n):
        e[i] = q[i] - qr[i]
        ed[i] = v[i] - qdr[i]
    G = np.empty((n, n), dtype=dt)
    input_gain(H, cst, n, G)
    P = np.empty((nz, nz), dtype=dt)
    weights_to_matrix(w, nz, P)
    ps = np.empty(n, dtype=dt)
    psi_star(e, ed, P, ps0, has_ps, cst, n, ps)
    # Z (eq 12), V_Z = 2 P Z and the policy (eqs 35, 36).
    for i in range(n):
        out[o_z + i] = e[i]
        out[o_z + n + i] = (ed[i] + cst[C_K2 * n + i] * e[i] - ps[i]) / (
            1.0 + cst[C_K1 * n + i]
        )
    VZ = np.empty(nz, dtype=dt)
    arg = np.empty(nz, dtype=dt)
    policy(out[o_z:o_z + nz], P, G, cst, n, VZ, arg, out[o_mu:o_mu + nz],
           out[o_d:o_d + n], False)
    for i in range(n):
        out[o_mu + i] = ps[i]  # the fixed point of eq 7 (Newton's tol)
    # Z_dot of eq 12 (Zd) and its disturbance-free part (Zn, for psi*_dot).
    Zd = np.empty(nz, dtype=dt)
    Zn = np.empty(nz, dtype=dt)
    for i in range(n):
        ep = out[o_z + n + i]
        top = (1.0 + cst[C_K1 * n + i]) * ep - cst[C_K2 * n + i] * e[i] + (
            ps[i]
        )
        gm = 0.0
        gd = 0.0
        for j in range(n):
            gm += G[i, j] * out[o_mu + n + j]
            gd += G[i, j] * out[o_d + j]
        bot = (cst[C_A21 * n + i] * e[i] + cst[C_A22 * n + i] * ep
               - cst[C_K4B * n + i] * ps[i] + gm + fex[i])
        Zn[i] = top
        Zn[n + i] = bot
        Zd[i] = Zn[i]
        if flags[F_COUPLED] != 0:
            Zd[n + i] = Zn[n + i] - gd
        else:  # As printed: F_bar_psi with the measured e_delta_dot.
            Zd[n + i] = (-(1.0 + cst[C_K3 * n + i]) * e[i]
                         - cst[C_K4 * n + i] * ed[i] + fex[i] + gm - gd)
    # Psi, kappa and the Bellman residual of eq 39.
    residual, kap = bellman(
        out[o_z:o_z + nz], Zd, w, arg, out[o_mu:o_mu + nz], out[o_d:o_d + n],
        cst, flags, PI, PJ, n, out[o_psi:o_psi + nw])
    out[o_bell] = residual
    out[o_kap] = kap
    out[o_bell + 1] = 0.0
    for k in range(nw):
        out[o_wdot + k] = 0.0
    learning = flags[F_LEARNING]
    if learn and learning == 1:
        out[o_bell + 1] = learn_gauss_newton(
            w, P, G if flags[F_CURRENT] != 0 else Gc, cst, flags, Zx, AZx,
            colscale, PI, PJ, n, out[o_wdot:o_wdot + nw],
        )
    elif learn and learning == 2:
        out[o_bell + 1] = learn_paper(
            out[o_psi:o_psi + nw], w, out[o_bell],
            cst[C_UNITS * n + S_ALPHA], stack_psi, stack_kappa,
            out[o_wdot:o_wdot + nw],
        )
    # d/dt psi* by the chain rule through Z and w (psi_ref_dot, eq 10).
    for i in range(n):
        out[o_psd + i] = 0.0
    if flags[F_PSD] != 0:
        Pd = np.empty((nz, nz), dtype=dt)
        weights_to_matrix(out[o_wdot:o_wdot + nw], nz, Pd)
        for i in range(n):
            k4b = cst[C_K4B * n + i]
            x = 0.0
            for j in range(nz):
                x += 2.0 * ((P[i, j] - k4b * P[n + i, j]) * Zn[j]
                            + (Pd[i, j] - k4b * Pd[n + i, j]) * out[o_z + j])
            t = math.tanh(arg[i])
            out[o_psd + i] = (-cst[C_VS * n + i] * (1.0 - t * t) * x
                              * cst[C_GI * n + i])


@njit
def friction_band(q, qr, v, qdr, fcoef, feps, cst, band, dh):
    """dh = F(v_b) - F(v): what compensating the nominal friction F
    (coefficients ``fcoef``, Coulomb smoothing ``feps``) at v_b = v_d +
    clip(v - v_d, -band, band) adds to compensating it at the measured v,
    where v_d = qdr - K2 (q - qr) is the velocity eq 7's virtual control
    asks for (without psi*; docs/readings.md#friction-band). Zero within
    the band; beyond it a model whose friction exceeds the arm's pushes no
    harder as the joint runs away from v_d, while a joint catching up with
    its reference keeps the friction of that motion compensated. band < 0
    (choc.friction_band .inf): zero (F(v), the paper's feedforward)."""
    n = v.shape[0]
    for i in range(n):
        dh[i] = 0.0
    if band < 0.0:
        return
    vb = np.empty(n, dtype=dh.dtype)
    for i in range(n):
        vd = qdr[i] - cst[C_K2 * n + i] * (q[i] - qr[i])
        vb[i] = vd + min(max(v[i] - vd, -band), band)
    fv = np.empty(n, dtype=dh.dtype)
    friction_into(v, fcoef, feps, fv)
    friction_into(vb, fcoef, feps, dh)
    for i in range(n):
        dh[i] -= fv[i]


@njit
def tau_a(q, v, qr, qdr, qddr, tau_star, psd, H, h, fex, fcoef, feps, cst,
          flags, out):
    """tau^a of eq 10 (before the Remark 3 band) into ``out`` (n), with the
    nominal H(q) and h = C v + G + F (friction coefficients ``fcoef``,
    smoothing ``feps``):

    tau^a = H (psi_ref_dot + F_bar_psi - e_delta) + h, with F_bar_psi =
    -K3 e_delta - K4 e_delta_dot + fex, psi_ref_dot formed as
    ``psi_ref_dot`` says (docs/readings.md#psi-ref-dot): nominal | exact
    (adds K1 tau*) | ddot_ref (delta_ref_ddot), and the friction of h
    taken within ``friction_band`` of eq 7's velocity
    (:func:`friction_band`)."""
    n = q.shape[0]
    mode = flags[F_MODE]
    dh = np.empty(n, dtype=out.dtype)
    friction_band(q, qr, v, qdr, fcoef, feps, cst, cst[C_UNITS * n + S_FBAND],
                  dh)
    acc = np.empty(n, dtype=out.dtype)
    for i in range(n):
        e = q[i] - qr[i]
        ed = v[i] - qdr[i]
        fbar = -cst[C_K3 * n + i] * e - cst[C_K4 * n + i] * ed + fex[i]
        if mode == 2:
            acc[i] = qddr[i] + fbar - e
        else:
            acc[i] = (qddr[i] - cst[C_K2 * n + i] * ed + psd[i]
                      + (1.0 + cst[C_K1 * n + i]) * (fbar - e))
    for i in range(n):
        s = h[i] + dh[i]
        for j in range(n):
            s += H[i, j] * acc[j]
        if mode == 1:
            s += cst[C_K1 * n + i] * tau_star[i]
        out[i] = s
