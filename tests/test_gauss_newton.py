"""The Gauss-Newton learner's step against numpy's least squares, built
independently from the Bellman residuals of each extrapolation state
(ChocLaw.bellman_residual), its sparse normal equations against the
dense outer product, and the series tanh of the policy against libm's."""

import math

import numpy as np
import pytest

from chop_drake.configuration import load_config
from chop_drake.controllers.choc.gauss_newton import accumulate_normal
from chop_drake.controllers.choc.learning_kernels import cholesky_solve
from chop_drake.controllers.choc.value import TANH_SERIES, tanh_small
from chop_drake.diagram import make_law
from chop_drake.systems.arms.registry import make_model

RNG = np.random.default_rng(11)


def _law(name, dtype=np.float64):
    config = load_config(data=f"robot: {{name: {name}}}")
    return make_law(config, make_model(config.robot), dtype)


def _jacobian(law, w):
    """Rows Psi_x s_i s_j and residuals r_x at the extrapolation states."""
    rows, res = [], []
    for z in law.Zx:
        r, _, psi = law.bellman_residual(z, w, law.Gc)
        rows.append(psi * law.colscale)
        res.append(r)
    return np.array(rows), np.array(res)


def test_sparse_normal_equations_are_the_outer_product():
    nw = 40
    psi = np.where(RNG.random(nw) < 0.3, RNG.standard_normal(nw), 0.0)
    N, rhs = np.zeros((nw, nw)), np.zeros(nw)
    accumulate_normal(psi, 0.7, N, rhs, np.empty(nw, np.int64),
                      np.empty(nw))
    accumulate_normal(2.0 * psi, -0.1, N, rhs, np.empty(nw, np.int64),
                      np.empty(nw))
    full = 5.0 * np.outer(psi, psi)
    np.testing.assert_allclose(np.triu(N), np.triu(full), rtol=1e-15)
    assert not np.tril(N, -1).any()  # the upper triangle only
    np.testing.assert_allclose(rhs, -(0.7 - 0.2) * psi, rtol=1e-15)


@pytest.mark.parametrize("upper", [False, True])
def test_cholesky_solves_from_either_triangle(upper):
    """The learner's Cholesky reads the normal matrix's upper triangle and
    leaves it as it was (the LU fallback rebuilds the matrix from it); the
    other triangle may hold anything."""
    n = 30
    X = RNG.standard_normal((n, n))
    A = X @ X.T + n * np.eye(n)
    b = RNG.standard_normal(n)
    M = A.copy()
    M[np.tril_indices(n, -1) if upper else np.triu_indices(n, 1)] = np.nan
    x = b.copy()
    assert cholesky_solve(M, x, n, True, upper)
    np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-12)
    if upper:
        np.testing.assert_array_equal(np.triu(M, 1), np.triu(A, 1))
    # Not positive definite: False, and b untouched.
    M = A.copy()
    M[n - 1, n - 1] = -1.0
    x = b.copy()
    assert not cholesky_solve(M, x, n, True, upper)
    np.testing.assert_array_equal(x, b)


def test_series_tanh_is_libm_tanh_to_an_ulp():
    x = np.concatenate([np.linspace(-TANH_SERIES, TANH_SERIES, 20001),
                        [1e-300, -5e-324, 0.0, TANH_SERIES * (1 - 1e-16)]])
    got = np.array([tanh_small(a) for a in x])
    want = np.tanh(x)
    assert np.all(np.abs(got - want) <= np.spacing(np.abs(want)))
    # Beyond the series' range it is libm's tanh itself.
    for a in (TANH_SERIES, -TANH_SERIES, 0.3, -7.0):
        assert tanh_small(a) == math.tanh(a)


@pytest.mark.parametrize("name", ["scorbot", "panda"])
def test_step_is_the_regularized_least_squares_solution(name):
    law = _law(name)
    w = law.riccati_weights() * RNG.uniform(0.7, 1.3, law.num_weights)
    J, r = _jacobian(law, w)
    # At an extrapolation state most entries of Psi vanish exactly.
    assert (J == 0.0).mean() > (0.5 if law.n == 7 else 0.2)
    JtJ = J.T @ J
    reg = law.c.gn_regularization / law.num_weights * np.trace(JtJ)
    s = np.linalg.solve(JtJ + reg * np.eye(law.num_weights), -J.T @ r)
    step = law.evaluate(law.q_init, np.zeros(law.n), law.q_init,
                        np.zeros(law.n), w, H=law.model.mass_matrix(
                            law.q_init))
    expected = law.c.alpha * s * law.colscale
    np.testing.assert_allclose(step.wdot, expected, rtol=1e-7,
                               atol=1e-9 * np.abs(expected).max())
    rel = np.sqrt(np.sum(r**2) / np.sum(
        [law.bellman_residual(z, w, law.Gc)[1] ** 2 for z in law.Zx]))
    np.testing.assert_allclose(step.bellman[1], rel, rtol=1e-10)


def test_single_precision_step_is_the_plain_least_squares_solution():
    """float32 (the STM32's) solves by QR, without the regularization."""
    law = _law("scorbot")
    law32 = _law("scorbot", np.float32)
    w = law.riccati_weights() * RNG.uniform(0.7, 1.3, law.num_weights)
    J, r = _jacobian(law, w)
    s = np.linalg.lstsq(J, -r, rcond=None)[0]
    step = law32.evaluate(law.q_init, np.zeros(3), law.q_init, np.zeros(3),
                          w)
    expected = law.c.alpha * s * law.colscale
    np.testing.assert_allclose(step.wdot, expected, rtol=0,
                               atol=2e-3 * np.abs(expected).max())
