"""The CHOC control law (Section III) as pure numpy, shared by the
continuous critic, the feedforward and the sampled (zoh) controller.

Symbols follow the paper: Z = [e_delta; e_psi] (eq 12), mu = [psi*; tau*],
varsigma = (nu2 - nu1)/2, varrho = (nu2 + nu1)/2 (eq 22). Every NOTES.md
reading is a field of :class:`ChocConfig`; this module implements each.
"""

import dataclasses

import numpy as np

from chop_drake import model
from chop_drake.controllers import basis
from chop_drake.controllers.riccati import (
    game_riccati,
    gamma_star,
    warn_if_infeasible,
)
from chop_drake.model import PAPER_PARAMS

# Coulomb smoothing of the controller's nominal friction model (rad/s).
MODEL_COULOMB_EPSILON = 0.01
_NEWTON_ITERATIONS = 12
_NEWTON_TOL = 1e-13


def _logcosh(a):
    return np.logaddexp(a, -a) - np.log(2.0)


@dataclasses.dataclass
class ChocStep:
    """Everything one evaluation of the law produces (one cache entry)."""

    Z: np.ndarray  # [e_delta; e_psi] (6)
    mu: np.ndarray  # [psi*; tau*] (6), eq 35
    d_hat: np.ndarray  # (3), eq 36 (tau_d channel)
    wdot: np.ndarray  # critic weight rate (21), eq 39 or Gauss-Newton
    psi_star_dot: np.ndarray  # d/dt psi* (3), for psi_ref_dot
    bellman: np.ndarray  # [eq 37 residual at Z, rms over the stack] (2)
    H: np.ndarray  # nominal H(delta) (3 x 3)
    Psi: np.ndarray  # Psi at Z (21), eq 39
    kappa: float  # kappa at Z, eq 39
    fex: np.ndarray  # F_psi(e_delta, e_psi) term of eq 10 (3), 0 for "pd"


class ChocLaw:
    """The CHOC law of a :class:`ChocConfig`, with its resolved constants.

    Args:
        choc: a ChocConfig.
        q_init: the pose (3) at which rho = 2 gamma* and the Riccati start
            are computed (the paper's delta(0)).
        params: the controller's nominal ScorbotParams.
    """

    def __init__(self, choc, q_init, params=PAPER_PARAMS):
        self.c = c = choc
        self.params = params
        self.p = params.to_vector()
        self.K1, self.K2, self.K3, self.K4 = (
            np.asarray(getattr(c, k), dtype=float)
            for k in ("K1", "K2", "K3", "K4")
        )
        self.vs = 0.5 * (c.nu2 - c.nu1)
        self.vr = 0.5 * (c.nu2 + c.nu1)
        self.r = np.asarray(c.R, dtype=float)
        self.theta = np.asarray(c.theta, dtype=float)
        self.a0 = np.arctanh(self.vr / self.vs) if c.recenter else 0.0
        # Curvature of F at its minimum (mu = 0 recentred, varrho if not).
        if c.recenter:
            self.r_eff = self.r / (1.0 - (self.vr / self.vs) ** 2)
        else:
            self.r_eff = self.r.copy()
        # tau* enters e_psi_dot through H^-1/(1+K1) when psi_ref_dot is
        # formed from tau_a alone ("nominal"), through H^-1 otherwise.
        self.cb = (
            1.0 / (1.0 + self.K1) if c.psi_ref_dot == "nominal" else
            np.ones(3)
        )
        K1, K2, K3, K4 = self.K1, self.K2, self.K3, self.K4
        self.A = np.block([
            [np.diag(-K2), np.diag(1.0 + K1)],
            [np.diag(-(1.0 + K3) + K4 * K2), np.diag(-K4 * (1.0 + K1))],
        ])
        q_init = np.asarray(q_init, dtype=float)
        A, B, D = self.linearization(q_init)
        self.gamma_star = gamma_star(A, B, D, self.theta, self.r_eff)
        self.rho = c.rho if c.rho is not None else 2.0 * self.gamma_star
        warn_if_infeasible(self.rho, self.gamma_star)
        self.q_init = q_init
        # Extrapolation states (Gauss-Newton learner): +-e_i and e_i +- e_j
        # in the Theta-balanced coordinates xi, Z = S xi, S = Theta^-1/2.
        self.S = 1.0 / np.sqrt(self.theta)
        E = np.eye(6)
        X = [E[i] for i in range(6)]
        X += [E[i] + E[j] for i in range(6) for j in range(i + 1, 6)]
        X += [E[i] - E[j] for i in range(6) for j in range(i + 1, 6)]
        self.Zx = c.extrapolation_amplitude * np.array(X) * self.S
        self.colscale = 1.0 / (self.S[basis.PI] * self.S[basis.PJ])

    # -- the augmented system (12) ----------------------------------------
    def input_matrices(self, Hinv):
        """B (6 x 6, mu) and D (6 x 3, tau_d) of eq 12 at H^-1."""
        B = np.zeros((6, 6))
        B[:3, :3] = np.eye(3)
        if self.c.input_matrix == "coupled":
            B[3:, :3] = np.diag(-self.K4)
        B[3:, 3:] = Hinv * self.cb[:, None]
        D = np.zeros((6, 3))
        D[3:, :] = -Hinv * self.cb[:, None]
        return B, D

    def linearization(self, q):
        """(A, B, D) of the error system at pose q (nominal model)."""
        Hinv = np.linalg.inv(model.mass_matrix(q, self.p))
        B, D = self.input_matrices(Hinv)
        return self.A, B, D

    def riccati_weights(self, q=None):
        """Critic weights of the linearized game's value at q (21)."""
        A, B, D = self.linearization(self.q_init if q is None else q)
        P = game_riccati(A, B, D, self.theta, self.r_eff, self.rho)
        if P is None:
            raise ValueError(
                f"the linearized zero-sum game has no stabilizing solution "
                f"at rho = {self.rho:g} (gamma* = {self.gamma_star:.4g})"
            )
        return basis.matrix_to_weights(P)

    def initial_weights(self, spec):
        """Weights for ``initial_weights``: zero | riccati | 21 numbers."""
        if isinstance(spec, str):
            if spec == "zero":
                return np.zeros(basis.NUM_WEIGHTS)
            if spec == "riccati":
                return self.riccati_weights()
            raise ValueError(f"initial_weights: unknown {spec!r}")
        w = np.asarray(spec, dtype=float)
        if w.shape != (basis.NUM_WEIGHTS,):
            raise ValueError("initial_weights must have 21 entries")
        return w

    # -- eqs 35, 36 and the cost (22) --------------------------------------
    def policy(self, Z, P, B, D):
        """mu_hat (N x 6), d_hat (N x 3) and the tanh argument at rows Z."""
        VZ = 2.0 * Z @ P
        u = VZ @ B
        gain = self.vs if self.c.tanh_gain == "varsigma" else self.rho
        arg = u / (2.0 * gain * self.r) + self.a0
        mu = -self.vs * np.tanh(arg) + self.vr
        dden = 2.0 * self.rho**2 if self.c.d_gain == "rho_squared" else (
            2.0 * self.rho
        )
        return mu, VZ @ D / dden, arg

    def cost(self, arg, mu):
        """F(mu) (eq 22 integrated; item 3), finite at the bounds."""
        vs, r, a0 = self.vs, self.r, self.a0
        if self.c.cost_form == "printed":
            # Eq 23 as printed: 2 vs atanh(u)^T R (mu - vs) + vs^2 R ln(1-u^2)
            # with u = (mu - varrho)/vs = -tanh(arg).
            F = 2.0 * vs * (-arg) * r * (mu - vs) - 2.0 * vs**2 * r * (
                _logcosh(arg)
            )
            return F.sum(axis=-1)
        F = 2.0 * vs**2 * r * (
            arg * np.tanh(arg) - _logcosh(arg)
            - (a0 * np.tanh(a0) - _logcosh(a0))
        ) + 2.0 * vs * r * a0 * mu
        return F.sum(axis=-1)

    def kappa(self, Z, arg, mu, d):
        """kappa = Z^T Theta Z + F(mu) - rho^2 d^T d (eq 39)."""
        return (
            (Z**2 * self.theta).sum(axis=-1) + self.cost(arg, mu)
            - self.rho**2 * (d**2).sum(axis=-1)
        )

    # -- eq 10's F_psi(e_delta, e_psi) (NOTES item 4) ----------------------
    def fpsi_error(self, e, ep):
        if self.c.fpsi == "pd":
            return np.zeros(3)
        H = model.mass_matrix(e, self.p)
        n = model.coriolis_matrix(e, ep, self.p) @ ep + model.friction(
            ep, self.p, MODEL_COULOMB_EPSILON
        )
        if self.c.fpsi == "literal":
            n = n + model.gravity(e, self.p)
        return -np.linalg.solve(H, n)

    # -- eq 7: e_psi depends on psi* (NOTES item 5) -------------------------
    def solve_psi_star(self, e, ed, P, B, D, ps=None):
        """psi* with e_psi = (e_delta_dot + K2 e_delta - psi*)/(1 + K1).

        Newton's method on the 3-dim fixed point, from ``ps`` (or 0).
        """
        K1, K2 = self.K1, self.K2
        ps = np.zeros(3) if ps is None else np.array(ps, dtype=float)
        dZ = np.zeros((6, 3))
        dZ[3:] = -np.diag(1.0 / (1.0 + K1))
        gain = self.vs if self.c.tanh_gain == "varsigma" else self.rho
        M = (B[:, :3].T @ (2.0 * P) @ dZ) / (2.0 * gain * self.r[:3, None])
        for _ in range(_NEWTON_ITERATIONS):
            ep = (ed + K2 * e - ps) / (1.0 + K1)
            Z = np.concatenate([e, ep])
            mu, _, arg = self.policy(Z[None], P, B, D)
            g = ps - mu[0, :3]
            if np.abs(g).max() < _NEWTON_TOL:
                break
            J = -self.vs * (1.0 - np.tanh(arg[0, :3]) ** 2)[:, None] * M
            ps = ps - np.linalg.solve(np.eye(3) + J, g)
        return ps

    # -- one evaluation --------------------------------------------------
    def evaluate(self, q, v, qr, qdr, w, stack=(), ps=None, learn=True):
        """The law at state (q, v), reference (qr, qdr) and weights w.

        ``stack`` holds (Psi_i, kappa_i) pairs of the recorded concurrent-
        learning points (paper learner).
        """
        c = self.c
        e, ed = q - qr, v - qdr
        H = model.mass_matrix(q, self.p)
        Hinv = np.linalg.inv(H)
        B, D = self.input_matrices(Hinv)
        P = basis.weights_to_matrix(w)
        ps = self.solve_psi_star(e, ed, P, B, D, ps)
        ep = (ed + self.K2 * e - ps) / (1.0 + self.K1)
        Z = np.concatenate([e, ep])
        mu, d, arg = self.policy(Z[None], P, B, D)
        mu, d, arg = mu[0].copy(), d[0], arg[0]
        mu[:3] = ps
        fex = self.fpsi_error(e, ep)
        ext = np.concatenate([np.zeros(3), fex])
        if c.input_matrix == "coupled":
            Zdot = self.A @ Z + B @ mu + D @ d + ext
        else:
            # As printed: F_bar_psi uses the measured e_delta_dot.
            Zdot = np.concatenate([
                (1.0 + self.K1) * ep - self.K2 * e + ps,
                -(1.0 + self.K3) * e - self.K4 * ed + fex
                + B[3:, 3:] @ mu[3:] + D[3:] @ d,
            ])
        Psi = basis.psi_vector(Z, Zdot)
        kap = float(self.kappa(Z, arg, mu, d))
        residual = float(Psi @ w + kap)
        if learn:
            wdot, rms = self._learn(w, P, B, D, Psi, kap, stack)
        else:
            wdot, rms = np.zeros(basis.NUM_WEIGHTS), 0.0
        # d/dt psi* by the chain rule through Z and w (psi_ref_dot, eq 10).
        if c.psi_star_dot:
            Pd = basis.weights_to_matrix(wdot)
            Zd_nom = self.A @ Z + B @ mu + ext
            ud = (2.0 * (P @ Zd_nom + Pd @ Z)) @ B[:, :3]
            gain = self.vs if c.tanh_gain == "varsigma" else self.rho
            psd = -self.vs * (1.0 - np.tanh(arg[:3]) ** 2) * ud / (
                2.0 * gain * self.r[:3]
            )
        else:
            psd = np.zeros(3)
        return ChocStep(
            Z=Z, mu=mu, d_hat=d, wdot=wdot,
            psi_star_dot=psd, bellman=np.array([residual, rms]), H=H,
            Psi=Psi, kappa=kap, fex=fex,
        )

    def _learn(self, w, P, B, D, Psi, kap, stack):
        c = self.c
        if c.learning == "off":
            return np.zeros(basis.NUM_WEIGHTS), 0.0
        if c.learning == "paper":
            wdot = -c.alpha * Psi / (Psi @ Psi + 1.0) ** 2 * (Psi @ w + kap)
            res = [Psi @ w + kap]
            for Pi, ki in stack:
                wdot = wdot - c.alpha * Pi / (Pi @ Pi + 1.0) ** 2 * (
                    Pi @ w + ki
                )
                res.append(Pi @ w + ki)
            return wdot, float(np.sqrt(np.mean(np.square(res))))
        # Gauss-Newton on the Bellman residual at the extrapolation states.
        mux, dx, argx = self.policy(self.Zx, P, B, D)
        Zdx = self.Zx @ self.A.T + mux @ B.T + dx @ D.T
        Psix = basis.psi_vector(self.Zx, Zdx)
        kx = self.kappa(self.Zx, argx, mux, dx)
        res = Psix @ w + kx
        Ps = Psix * self.colscale
        N = Ps.T @ Ps
        N[np.diag_indices_from(N)] += c.gn_regularization * np.trace(N) / 21
        step = np.linalg.solve(N, -Ps.T @ res)
        rms = np.sqrt(np.mean(res**2) / max(np.mean(kx**2), 1e-300))
        return c.alpha * step * self.colscale, float(rms)

    # -- eq 10: the feedforward torque -------------------------------------
    def tau_a(self, q, v, qr, qdr, qddr, Z, tau_star, psi_star_dot):
        """tau^a of eq 10 (before the Remark 3 band)."""
        e, ed = q - qr, v - qdr
        n = (
            model.coriolis_matrix(q, v, self.p) @ v
            + model.gravity(q, self.p)
            + model.friction(v, self.p, MODEL_COULOMB_EPSILON)
        )
        fbar = -self.K3 * e - self.K4 * ed + self.fpsi_error(Z[:3], Z[3:])
        H = model.mass_matrix(q, self.p)
        mode = self.c.psi_ref_dot
        if mode == "ddot_ref":
            return H @ (qddr + fbar - e) + n
        acc = qddr - self.K2 * ed + psi_star_dot + (1.0 + self.K1) * (
            fbar - e
        )
        tau = H @ acc + n
        if mode == "exact":
            tau = tau + self.K1 * tau_star
        return tau

    def psi_ref(self, qdr, Z, psi_star):
        """psi_ref = psi_ref^a + psi* (eq 7), for logging."""
        return qdr + self.K1 * Z[3:] - self.K2 * Z[:3] + psi_star
