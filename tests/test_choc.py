"""The CHOC law against independent facts, for n = 2, 3 and 6 joints: the
basis against finite differences, the cost against eq 22 integrated
numerically, the policy as the Hamiltonian's saddle point (finite
differences), the Riccati limit near Z = 0, psi*'s fixed point of eq 7, the
feedforward by hand, the Gauss-Newton step's descent, gamma* of a known
linear case; then the systems alone and a short closed loop."""

import dataclasses
import warnings

import numpy as np
import pytest

from chop_drake.analysis.metrics import command_inside
from chop_drake.configuration import load_config
from chop_drake.controllers.choc.basis import Basis, num_weights
from chop_drake.controllers.choc.config import ChocConfig, preset
from chop_drake.controllers.choc.law import ChocLaw
from chop_drake.controllers.choc.riccati import (
    RhoBelowGammaStarWarning,
    game_riccati,
    gamma_star,
)
from chop_drake.jit import python_function
from chop_drake.systems.arms import scorbot
from chop_drake.systems.arms.registry import RobotConfig, make_model

RNG = np.random.default_rng(7)
ARMS = ("scorbot", "planar2", "puma560")


def _model(name):
    return make_model(RobotConfig(name=name))


def _law(name, **choc):
    model = _model(name)
    n = model.n
    q0 = {"scorbot": [0.01, 0.6, -0.4], "planar2": [0.1, 1.5],
          "puma560": [0.0, 0.8, -3.0, 0.0, 0.8, 0.0]}[name]
    nu = ((-0.1, 0.15) if name == "scorbot"
          else (0.4 * model.torque_lower, 0.4 * model.torque_upper))
    c = dataclasses.replace(ChocConfig(), nu1=list(np.broadcast_to(
        nu[0], n)), nu2=list(np.broadcast_to(nu[1], n)),
        psi_nu1=[-0.1] * n, psi_nu2=[0.15] * n, **choc)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RhoBelowGammaStarWarning)
        return ChocLaw(c, model, np.asarray(q0, float))


@pytest.fixture(scope="module", params=ARMS)
def law(request):
    return _law(request.param)


def test_basis_order_and_gradient():
    b = Basis(6)
    Z = RNG.normal(size=6)
    z = b.zeta(Z)
    assert b.num_weights == 21 == num_weights(3)
    assert num_weights(2) == 10 and num_weights(6) == 78
    # The paper's order: e_d1^2, e_d1 e_d2, ..., e_d1 e_psi3, e_d2^2, ...
    assert z[0] == pytest.approx(Z[0] ** 2)
    assert z[5] == pytest.approx(Z[0] * Z[5])
    assert z[6] == pytest.approx(Z[1] ** 2)
    assert z[20] == pytest.approx(Z[5] ** 2)
    J = b.zeta_jacobian(Z)
    h = 1e-6
    for k in range(6):
        dZ = np.zeros(6)
        dZ[k] = h
        fd = (b.zeta(Z + dZ) - b.zeta(Z - dZ)) / (2 * h)
        np.testing.assert_allclose(J[:, k], fd, atol=1e-8)
    Zd = RNG.normal(size=6)
    np.testing.assert_allclose(b.psi_vector(Z, Zd), J @ Zd, atol=1e-12)


@pytest.mark.parametrize("nz", [4, 6, 12])
def test_weights_matrix_roundtrip(nz):
    b = Basis(nz)
    w = RNG.normal(size=b.num_weights)
    P = b.weights_to_matrix(w)
    Z = RNG.normal(size=nz)
    assert w @ b.zeta(Z) == pytest.approx(Z @ P @ Z)
    np.testing.assert_allclose(b.matrix_to_weights(P), w)


@pytest.mark.parametrize("recenter", [True, False])
def test_cost_closed_form_matches_eq22_integrated(recenter):
    """F(mu) = sum_k 2 vs r int (atanh((s - vr)/vs) + a0) ds from the
    minimum (eq 22, recentred or from varrho), by the trapezoid rule."""
    law = _law("scorbot", recenter=recenter, R=[1.0])
    for _ in range(4):
        arg = RNG.normal(size=6) + law.a0
        mu = -law.vs * np.tanh(arg) + law.vr
        expected = 0.0
        for k in range(6):
            lower = 0.0 if recenter else law.vr[k]
            s = np.linspace(lower, mu[k], 20001)
            integrand = np.arctanh((s - law.vr[k]) / law.vs[k]) + law.a0[k]
            expected += 2 * law.vs[k] * law.r[k] * np.trapezoid(integrand, s)
        closed = law.cost(arg, mu)
        assert closed == pytest.approx(expected, rel=1e-6, abs=1e-10)
        assert closed >= 0.0


def test_cost_finite_at_the_bounds():
    law = _law("scorbot")
    arg = np.array([50.0, -50.0, 300.0, -300.0, 0.0, 1e3])
    mu = -law.vs * np.tanh(arg) + law.vr
    assert np.isfinite(law.cost(arg, mu)) and law.cost(arg, mu) >= 0


def _hamiltonian(law, Z, w, G, mu, d):
    """V_Z^T (A Z + B mu + D d) + Z^T Theta Z + F(mu) - rho^2 |d|^2 with
    F from eq 22 (the kernel's closed form, checked against the integral
    above) and tanh^-1 of mu for its argument."""
    n = law.n
    P = law.basis.weights_to_matrix(w)
    Hinv = G / law.cb[:, None]
    B, D = law.input_matrices(Hinv)
    VZ = 2 * P @ Z
    arg = -np.arctanh((mu - law.vr) / law.vs)
    assert n == len(d)
    return (VZ @ (law.A @ Z + B @ mu + D @ d) + Z @ (law.theta * Z)
            + law.cost(arg, mu) - law.rho**2 * d @ d)


def test_policy_is_the_saddle_point_of_the_hamiltonian(law):
    """mu* minimizes and d_hat maximizes the Hamiltonian at V_Z = 2 P Z
    (eqs 28-29 from eq 24): its partial derivatives vanish, by central
    differences."""
    n = law.n
    w = law.riccati_weights() * RNG.uniform(0.8, 1.2, law.num_weights)
    G = law.input_gain(law.q_init + 0.1)
    dense = [1e-3 * RNG.normal(size=2 * n) * law.S * 30 for _ in range(3)]
    # Z with one and two nonzero entries, as at the learner's states (the
    # policy sums V_Z over Z's nonzero entries only).
    sparse = [np.where(np.arange(2 * n) == n, dense[0], 0.0),
              np.where(np.isin(np.arange(2 * n), (0, 2 * n - 1)), dense[1],
                       0.0)]
    for Z in dense + sparse:
        mu, d, _ = law.policy(Z, w, G)
        assert np.all(mu > law.vr - law.vs) and np.all(mu < law.vr + law.vs)
        Hs = _hamiltonian(law, Z, w, G, mu, d)
        scale = abs(Hs) + np.abs(2 * law.basis.weights_to_matrix(w) @ Z).max()
        for k in range(2 * n):
            h = 1e-6 * law.vs[k]
            e = np.zeros(2 * n)
            e[k] = h
            g = (_hamiltonian(law, Z, w, G, mu + e, d)
                 - _hamiltonian(law, Z, w, G, mu - e, d)) / (2 * h)
            assert abs(g) < 1e-6 * scale, (k, g)
        for k in range(n):
            h = 1e-6
            e = np.zeros(n)
            e[k] = h
            g = (_hamiltonian(law, Z, w, G, mu, d + e)
                 - _hamiltonian(law, Z, w, G, mu, d - e)) / (2 * h)
            assert abs(g) < 1e-6 * scale, (k, g)


def test_policy_tends_to_the_riccati_game_gains_near_zero(law):
    """With the linearized game's P, mu*(eps z) / eps -> -R_eff^-1 B^T P z
    and d_hat(eps z) / eps -> D^T P z / rho^2 as eps -> 0."""
    n = law.n
    G = law.input_gain(law.q_init)
    B, D = law.input_matrices(G / law.cb[:, None])
    w = law.riccati_weights()
    P = law.basis.weights_to_matrix(w)
    z = RNG.normal(size=2 * n) * law.S
    lin_mu = -np.diag(1 / law.r_eff) @ B.T @ P @ z
    lin_d = D.T @ P @ z / law.rho**2
    errors = []
    for eps in (1e-2, 1e-3, 1e-4):
        mu, d, _ = law.policy(eps * z, w, G)
        errors.append(np.abs(mu / eps - lin_mu).max() / np.abs(lin_mu).max())
        np.testing.assert_allclose(d / eps, lin_d, rtol=1e-9, atol=1e-12)
    # The tanh's curvature: the error falls in proportion to eps.
    assert errors[2] < 1e-3
    assert 5 < errors[0] / errors[1] < 20 and 5 < errors[1] / errors[2] < 20


def test_riccati_weights_make_the_bellman_residual_third_order(law):
    """V = Z^T P Z solves the HJI equation to second order: the residual
    at eps z falls like eps^3 (its kappa like eps^2)."""
    n = law.n
    G = law.input_gain(law.q_init)
    w = law.riccati_weights()
    z = RNG.normal(size=2 * n) * law.S
    r1, k1, _ = law.bellman_residual(1e-2 * z, w, G)
    r2, k2, _ = law.bellman_residual(1e-3 * z, w, G)
    assert abs(k2 / k1) == pytest.approx(1e-2, rel=0.05)
    assert abs(r2 / k2) < 1e-3
    assert abs(r2 / k2) < 0.2 * abs(r1 / k1)


def test_riccati_weights_solve_the_game(law):
    A, B, D = law.linearization(law.q_init)
    P = law.basis.weights_to_matrix(law.riccati_weights())
    G = B @ np.diag(1 / law.r_eff) @ B.T - D @ D.T / law.rho**2
    res = A.T @ P + P @ A + np.diag(law.theta) - P @ G @ P
    assert np.abs(res).max() < 1e-6 * np.abs(np.diag(law.theta)).max()
    assert np.linalg.eigvalsh(P).min() > 0


def test_recentring_and_the_paper_offset():
    law = _law("scorbot")
    G = law.input_gain(law.q_init)
    w = law.riccati_weights()
    mu, _, _ = law.policy(np.zeros(6), w, G)
    np.testing.assert_allclose(mu, 0.0, atol=1e-15)  # recentred
    paper = _law("scorbot", recenter=False)
    mu, _, _ = paper.policy(np.zeros(6), w, G)
    np.testing.assert_allclose(mu, paper.vr)  # docs/readings.md#recenter


def test_psi_star_is_the_fixed_point_of_eq_7(law):
    n = law.n
    w = law.riccati_weights()
    q = law.q_init + 1e-3
    v = RNG.normal(size=n) * 0.02
    step = law.evaluate(q, v, law.q_init, np.zeros(n), w)
    ps = step.mu[:n]
    ep = (v + law.K2 * 1e-3 - ps) / (1 + law.K1)
    np.testing.assert_allclose(step.Z[n:], ep, atol=1e-14)
    mu, _, _ = law.policy(step.Z, w, law.input_gain(q))
    np.testing.assert_allclose(mu[:n], ps, atol=1e-12)
    np.testing.assert_allclose(mu[n:], step.mu[n:], atol=1e-15)


def test_gauss_newton_step_descends():
    """w_dot is a descent direction of the Bellman residual at the
    extrapolation states: a short step along it lowers the rms."""
    law = _law("scorbot")
    w = law.riccati_weights() * RNG.uniform(0.5, 1.5, 21)
    step = law.evaluate(law.q_init, np.zeros(3), law.q_init, np.zeros(3), w)

    def rms(weights):
        G = law.Gc
        return np.sqrt(np.mean([law.bellman_residual(z, weights, G)[0] ** 2
                                for z in law.Zx]))

    assert rms(w + 1e-3 * step.wdot) < rms(w)
    assert step.bellman[1] > 0


def test_feedforward_by_hand():
    law = _law("scorbot")
    q = np.array([0.2, 0.5, -0.3])
    v = np.array([0.1, -0.2, 0.05])
    qr, qdr, qddr = q - 0.01, v + 0.02, np.array([0.3, -0.1, 0.2])
    tau_star, psd = np.array([0.01, -0.02, 0.03]), np.array([0.1, 0, -0.1])
    tau = law.tau_a(q, v, qr, qdr, qddr, tau_star, psd, np.zeros(3))
    K1, K2, K3, K4 = 1.0, 10.0, 10.0, 10.0
    e, ed = q - qr, v - qdr
    H = scorbot.mass_matrix(q)
    h = (scorbot.coriolis_matrix(q, v) @ v + scorbot.gravity(q)
         + scorbot.friction(v, coulomb_epsilon=0.01))
    acc = qddr - K2 * ed + psd + (1 + K1) * (-K3 * e - K4 * ed - e)
    np.testing.assert_allclose(tau, H @ acc + h, rtol=1e-12)


def test_gamma_star_of_an_integrator():
    # x_dot = u + d, cost x^2 + r u^2 - rho^2 d^2: gamma* = sqrt(r).
    A, B, D = np.zeros((1, 1)), np.ones((1, 1)), np.ones((1, 1))
    assert gamma_star(A, B, D, [1.0], [4.0]) == pytest.approx(2.0, rel=1e-6)
    assert game_riccati(A, B, D, [1.0], [4.0], 1.9) is None
    P = game_riccati(A, B, D, [1.0], [4.0], 4.0)
    # 1 - P^2 (1/4 - 1/16) = 0.
    assert P[0, 0] == pytest.approx(1.0 / np.sqrt(3.0 / 16.0))


def test_gamma_star_formula_and_paper_rho_warning():
    law = _law("scorbot")
    # docs/readings.md#rho: gamma* = sqrt(r_tau / (1 - (varrho/varsigma)^2)).
    expected = np.sqrt(law.r[3] / (1 - (law.vr[3] / law.vs[3]) ** 2))
    assert law.gamma_star == pytest.approx(expected, rel=1e-4)
    assert law.rho == pytest.approx(2 * law.gamma_star)
    c = dataclasses.replace(preset("paper"), nu1=[-0.1], nu2=[0.15])
    with pytest.warns(RhoBelowGammaStarWarning, match="gamma"):
        ChocLaw(c, _model("scorbot"), np.full(3, 0.01))


def test_python_run_is_the_compiled_code():
    """NUMBA_DISABLE_JIT's path: the kernels' Python functions give what
    numba's machine code gives (the same source, not a second copy)."""
    from chop_drake.controllers.choc import kernels as kn

    law = _law("planar2")
    q, v = law.q_init + 0.01, np.array([0.1, -0.2])
    w = law.riccati_weights()
    step = law.evaluate(q, v, law.q_init, np.zeros(2), w)
    out = np.empty_like(step.packed)
    python_function(kn.evaluate)(
        q, v, law.q_init, np.zeros(2), w, np.zeros(2), False, True,
        law.model.mass_matrix(q), *law._static[:1], np.zeros(2),
        *law._static[1:], *law._no_stack, out,
    )
    np.testing.assert_allclose(out, step.packed, rtol=1e-9, atol=1e-12)


def test_float32_law_agrees_with_float64_to_single_precision():
    law64 = _law("scorbot")
    law32 = ChocLaw(law64.c, law64.model, law64.q_init, dtype=np.float32)
    # Weights off the solution: Bellman residuals well above round-off.
    w = law64.riccati_weights() * RNG.uniform(0.5, 1.5, 21)
    q, v = law64.q_init + 2e-3, np.array([0.01, -0.02, 0.03])
    s64 = law64.evaluate(q, v, law64.q_init, np.zeros(3), w)
    s32 = law32.evaluate(q, v, law64.q_init, np.zeros(3), w)
    assert s32.packed.dtype == np.float32
    np.testing.assert_allclose(s32.mu, s64.mu, rtol=1e-4, atol=1e-6)
    # The learner's least-squares problem has a condition number near 1e8,
    # so w_dot itself is only determined where the data are: compare what
    # it does, the rate of the Bellman residuals at the extrapolation
    # states (Psi_x^T w_dot; float32 solves it by QR).
    J = np.array([law64.bellman_residual(z, w, law64.Gc)[2]
                  for z in law64.Zx])
    r64, r32 = J @ s64.wdot, J @ s32.wdot.astype(float)
    assert np.abs(r32 - r64).max() < 1e-4 * np.abs(r64).max()


@pytest.mark.parametrize("name", ARMS)
def test_short_closed_loop_converges(name):
    from chop_drake.simulation import simulate

    config = load_config(data=(
        f"robot: {{name: {name}}}\nduration: 2.0\nparameter_change: null\n"
        "windows: [[1.5, 2.0]]"
    ))
    result = simulate(config)
    assert result.status == "ok", result.reason
    m = result.metrics
    assert max(m["windows"][0]["max_abs_joint_error_rad"]) < 2e-4
    # The command before the actuator clip (log["tau"] is after it) stays
    # inside [chi1, chi2] to BOUND_TOLERANCE_NM (1e-12 N*m), so the clip
    # never acts. Measured closest approach to a bound: 0.32 N*m on the
    # Scorbot, 3.4 on planar2, 9.8e-3 on the PUMA (its sixth joint).
    log = result.log
    assert command_inside(log["tau_cmd"], config.chi1, config.chi2), (
        log["tau_cmd"].min(0), log["tau_cmd"].max(0))
    np.testing.assert_array_equal(log["tau"], log["tau_cmd"])
