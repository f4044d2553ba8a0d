"""The CHOC law's kernels composed with the Scorbot's analytic model
(eqs 53-56), so that one compiled call evaluates the model and the law:
the continuous critic and the feedforward run at every derivative
evaluation, and a separate model call costs as much as the law's own
arithmetic. Nothing here is a formula of its own: each function only calls
:mod:`chop_drake.controllers.choc.kernels` and
:mod:`chop_drake.systems.arms.scorbot`."""

import numpy as np

from chop_drake.controllers.choc.kernels import evaluate, tau_a
from chop_drake.jit import njit
from chop_drake.systems.arms.scorbot import (
    dynamics_into,
    friction_coeffs,
    mass_matrix_into,
)


@njit
def evaluate_analytic(q, v, qr, qdr, w, ps0, has_ps, learn, p, Gc, fex,
                      cst, flags, Zx, AZx, colscale, PI, PJ, stack_psi,
                      stack_kappa, out):
    """:func:`choc_kernels.evaluate` with H(q) of eq 53 at parameters p."""
    H = np.empty((3, 3), dtype=out.dtype)
    mass_matrix_into(q, p, H)
    evaluate(q, v, qr, qdr, w, ps0, has_ps, learn, H, Gc, fex, cst, flags,
             Zx, AZx, colscale, PI, PJ, stack_psi, stack_kappa, out)


@njit
def tau_a_analytic(q, v, qr, qdr, qddr, tau_star, psd, fex, p, eps, cst,
                   flags, out):
    """:func:`choc_kernels.tau_a` with H and h = C v + G + F of eqs 53-56
    at parameters p (Coulomb smoothing eps)."""
    H = np.empty((3, 3), dtype=out.dtype)
    h = np.empty(3, dtype=out.dtype)
    fcoef = friction_coeffs(p)
    dynamics_into(q, v, p, fcoef, eps, H, h)
    tau_a(q, v, qr, qdr, qddr, tau_star, psd, H, h, fex, fcoef, eps, cst,
          flags, out)
