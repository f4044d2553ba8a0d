"""The value function's kernels of the CHOC law: the cost F(mu) of eq 22,
the policy mu* = [psi*; tau*] of eq 35 and d_hat of eq 36 from V_Z, and
the Bellman residual of eq 39 (:func:`bellman`, written once: the law's
evaluation and the Gauss-Newton learner's extrapolation states both call
it). Symbols as in :mod:`chop_drake.controllers.choc.kernels`."""

import math

from chop_drake.controllers.choc.layout import (
    C_A0,
    C_GI,
    C_HC,
    C_K4B,
    C_LCA0,
    C_R,
    C_TA0,
    C_THETA,
    C_UNITS,
    C_VR,
    C_VS,
    F_PRINTED,
    F_SOLVER,
    S_CUT,
    S_DD,
    S_RHO,
)
from chop_drake.jit import njit_inline

_LOG2 = math.log(2.0)


@njit_inline
def logcosh(a):
    """ln cosh(a) without overflow."""
    a = abs(a)
    return a + math.log(1.0 + math.exp(-2.0 * a)) - _LOG2


# Below this |x|, tanh_small takes tanh's Taylor series to x^5: the next
# term, 17 x^7 / 315, is below 4e-18 of tanh x there, under a 30th of
# float64's half-ulp, and the series costs a tenth of libm's tanh. The
# float64 Gauss-Newton learner's extrapolation states all lie there (their
# tanh arguments stay within the cost's cut, 2e-3, of a0): 14 tanh per
# state at n = 7, 196 states per learner step.
TANH_SERIES = 2e-3


@njit_inline
def tanh_small(x):
    """tanh x, by its Taylor series where |x| < TANH_SERIES."""
    if abs(x) < TANH_SERIES:
        x2 = x * x
        return x * (1.0 + x2 * (2.0 / 15.0 * x2 - 1.0 / 3.0))
    return math.tanh(x)


@njit_inline
def mu_of(delta, vs, vr, T, series):
    """mu_k = varrho - varsigma tanh(a0 + delta) without the cancellation of
    varrho against varsigma tanh(a0) near Z = 0 (tanh addition formula,
    T = tanh a0), kept inside [nu1, nu2]; with ``series``, tanh delta by
    :func:`tanh_small` (the learner's extrapolation states), else libm's
    (the law's own point, whose numbers stay those of every earlier
    release). Scalars only: an array passed into an inlined kernel costs
    two atomic reference counts."""
    t = tanh_small(delta) if series else math.tanh(delta)
    mu = (vr - vs * T) - vs * (1.0 - T * T) * t / (1.0 + T * t)
    return min(max(mu, vr - vs), vr + vs)


@njit_inline
def cost(arg, mu, cst, n, printed):
    """F(mu) of eq 22 (docs/readings.md#cost-form) at the tanh arguments
    ``arg`` (nz).

    integral: F = 2 sum_k vs_k^2 r_k h_k(arg_k - a0_k) with
    h(delta) = delta tanh(a0 + delta) - (ln cosh(a0 + delta) - ln cosh a0),
    by its Taylor series to O(delta^6) below the cut (the two terms cancel
    there). printed: eq 23 as printed, R(mu - varsigma)."""
    F = 0.0
    for k in range(2 * n):
        vs = cst[C_VS * n + k]
        r = cst[C_R * n + k]
        if printed:
            F += 2.0 * vs * (-arg[k]) * r * (mu[k] - vs) - 2.0 * vs * vs * r * (
                logcosh(arg[k])
            )
            continue
        delta = arg[k] - cst[C_A0 * n + k]
        if abs(delta) < cst[C_UNITS * n + S_CUT]:
            c2 = cst[C_HC * n + k]
            c3 = cst[(C_HC + 2) * n + k]
            c4 = cst[(C_HC + 4) * n + k]
            c5 = cst[(C_HC + 6) * n + k]
            h = delta * delta * (c2 + delta * (c3 + delta * (c4 + delta * c5)))
        else:
            h = delta * math.tanh(arg[k]) - (
                logcosh(arg[k]) - cst[C_LCA0 * n + k]
            )
        F += 2.0 * vs * vs * r * h
    return F


@njit_inline
def policy(z, P, G, cst, n, VZ, arg, mu, d, series):
    """The policy at Z = z (nz): V_Z = 2 P z, the tanh arguments arg of
    eq 35 (u = B^T V_Z with B = [I 0; -diag(k4b) G], G = diag(cb) H^-1 of
    eq 12, times 1/(2 gain r), plus a0), mu* = varrho - varsigma tanh(arg)
    (eq 35) and d_hat = -G^T V_Z,psi / dden (eq 36). Fills VZ, arg, mu
    (nz) and d (n); ``series``: tanh as :func:`mu_of` takes it."""
    nz = 2 * n
    # V_Z = 2 P z. An extrapolation state of the learner has one or two
    # nonzero entries (196 states at n = 7): there V_Z sums over those
    # alone. The sum keeps its order and its accumulator's type and skips
    # only products with an exact zero, so for a finite P its numbers are
    # the full sum's (a non-finite P no longer turns VZ into NaN here;
    # the Bellman residual's w . psi still does).
    m = 0
    j1 = 0
    j2 = 0
    for j in range(nz):
        if z[j] != 0.0:
            if m == 0:
                j1 = j
            elif m == 1:
                j2 = j
            m += 1
    for i in range(nz):
        s = 0.0
        if m > 2:
            for j in range(nz):
                s += P[i, j] * z[j]
        elif m > 0:
            s += P[i, j1] * z[j1]
            if m == 2:
                s += P[i, j2] * z[j2]
        VZ[i] = 2.0 * s
    dd = cst[C_UNITS * n + S_DD]
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += G[j, i] * VZ[n + j]
        # The psi and tau entries k = i and n + i (eq 35).
        u = VZ[i] - cst[C_K4B * n + i] * VZ[n + i]
        for k in (i, n + i):
            delta = u * cst[C_GI * n + k]
            arg[k] = delta + cst[C_A0 * n + k]
            mu[k] = mu_of(delta, cst[C_VS * n + k], cst[C_VR * n + k],
                          cst[C_TA0 * n + k], series)
            u = s
        d[i] = s * dd


@njit_inline
def bellman(z, Zd, w, arg, mu, d, cst, flags, PI, PJ, n, psi):
    """Eq 39 at Z = z with Z_dot = Zd: Psi (the basis' rate, psi_k =
    Zd_i z_j + z_i Zd_j) into ``psi`` (nw), and (the Bellman residual
    Psi^T w + kappa, kappa) with kappa = Z^T Theta Z + F(mu) - rho^2 |d|^2
    (the integrand of the game's value, eq 20 with eq 22's cost); arg and
    mu are the policy's (eq 35), d the disturbance's (eq 36)."""
    r = 0.0
    for k in range(w.shape[0]):
        i, j = PI[k], PJ[k]
        psi[k] = Zd[i] * z[j] + z[i] * Zd[j]
        r += w[k] * psi[k]
    kap = 0.0
    for k in range(2 * n):
        kap += cst[C_THETA * n + k] * z[k] * z[k]
    dsq = 0.0
    for i in range(n):
        dsq += d[i] * d[i]
    rho = cst[C_UNITS * n + S_RHO]
    kap += cost(arg, mu, cst, n, flags[F_PRINTED] != 0) - rho * rho * dsq
    return r + kap, kap


@njit_inline
def residual_at(z, w, P, G, Az, cst, flags, PI, PJ, n, psi, VZ, arg, mu, d,
                Zd):
    """The Bellman residual of eq 39 at Z = z under the policy, with
    Z_dot = A z + B mu* + D d_hat (eq 12, A z given as Az): fills Psi (nw);
    returns (residual, kappa) (:func:`bellman`). VZ, arg, mu, Zd (nz) and
    d (n) are scratch space."""
    # The series in float64 only: float32 (the STM32's step, whose C calls
    # tanhf) keeps libm's tanh.
    policy(z, P, G, cst, n, VZ, arg, mu, d, flags[F_SOLVER] == 0)
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += G[i, j] * (mu[n + j] - d[j])
        Zd[i] = Az[i] + mu[i]
        Zd[n + i] = Az[n + i] - cst[C_K4B * n + i] * mu[i] + s
    r, kap = bellman(z, Zd, w, arg, mu, d, cst, flags, PI, PJ, n, psi)
    return r, kap
