"""The CHOC law of a :class:`ChocConfig` for an n-joint
:class:`~chop_drake.systems.arms.base.RobotModel`: its resolved constants
and the calls into the kernels of :mod:`chop_drake.controllers.choc.kernels`
(where every formula is written), shared by the continuous critic, the
feedforward and the sampled controller.

Symbols follow the paper: Z = [e_delta; e_psi] (eq 12), mu = [psi*; tau*],
varsigma = (nu2 - nu1)/2, varrho = (nu2 + nu1)/2 (eq 22), per joint.
"""

import numpy as np

from chop_drake.controllers.choc import analytic_kernels
from chop_drake.controllers.choc import kernels as kn
from chop_drake.controllers.choc.basis import Basis
from chop_drake.controllers.choc.law_step import LawStep, _as, _as_all, _vector
from chop_drake.controllers.choc.loop_rate import limit_law_rate
from chop_drake.controllers.choc.riccati import (
    game_riccati,
    gamma_star,
    warn_if_infeasible,
)

_LEARNING = {"off": 0, "gauss_newton": 1, "paper": 2}
_FPSI = {"pd": 0, "no_gravity": 1, "literal": 2}
_MODE = {"nominal": 0, "exact": 1, "ddot_ref": 2}


class ChocLaw:
    """The CHOC law of ``choc`` on ``model``.

    Args:
        choc: a ChocConfig. K1..K4, nu1, nu2 are n numbers or one for
            every joint; theta and R are 2n numbers, two (the e_delta and
            e_psi blocks) or one.
        model: the controller's nominal RobotModel.
        q_init: the pose (n) at which gamma*, rho = 2 gamma* and the
            Riccati start are computed (the paper's delta(0)).
        q_critic: the pose of critic_pose "reference" (default q_init).
        rate_poses: more poses (n each) at which max_loop_rate holds,
            besides q_init and q_critic (``loop_rate_poses: reference``:
            the poses along the reference; ignored with ``start``).
        dtype: float64, or float32 for the STM32's single precision (the
            kernels then run on float32 arrays; gamma* and the Riccati
            equation stay float64 design-time computations).
    """

    def __init__(self, choc, model, q_init, q_critic=None, dtype=np.float64,
                 rate_poses=()):
        c = self.c = choc
        self.model = model
        n = self.n = model.n
        nz = self.nz = 2 * n
        self.basis = Basis(nz)
        self.num_weights = self.basis.num_weights
        self.dtype = np.dtype(dtype)
        vec = lambda name, size: _vector(getattr(c, name), size, name)  # noqa: E731
        self.K1, self.K2, self.K3, self.K4 = (
            vec(k, n) for k in ("K1", "K2", "K3", "K4")
        )
        nu1, nu2 = vec("nu1", n), vec("nu2", n)
        pnu1 = nu1 if c.psi_nu1 is None else vec("psi_nu1", n)
        pnu2 = nu2 if c.psi_nu2 is None else vec("psi_nu2", n)
        # varsigma and varrho per entry of mu = [psi*; tau*].
        self.vs = 0.5 * np.concatenate([pnu2 - pnu1, nu2 - nu1])
        self.vr = 0.5 * np.concatenate([pnu2 + pnu1, nu2 + nu1])
        # R null: Bryson's rule on the bound of each entry of mu.
        self.r = 1.0 / self.vs**2 if c.R is None else vec("R", nz)
        self.theta = vec("theta", nz)
        self.a0 = (np.arctanh(self.vr / self.vs) if c.recenter
                   else np.zeros(nz))
        # Curvature of F at its minimum (mu = 0 recentred, varrho if not).
        self.r_eff = (self.r / (1.0 - (self.vr / self.vs) ** 2)
                      if c.recenter else self.r.copy())
        # tau* enters e_psi_dot through H^-1/(1+K1) when psi_ref_dot is
        # formed from tau_a alone ("nominal"), through H^-1 otherwise.
        self.cb = (1.0 / (1.0 + self.K1) if c.psi_ref_dot == "nominal"
                   else np.ones(n))
        K1, K2, K3, K4 = self.K1, self.K2, self.K3, self.K4
        self.A = np.block([
            [np.diag(-K2), np.diag(1.0 + K1)],
            [np.diag(-(1.0 + K3) + K4 * K2), np.diag(-K4 * (1.0 + K1))],
        ])
        self.q_init = np.asarray(q_init, dtype=float)
        A, B, D = self.linearization(self.q_init)
        # max_loop_rate: Bryson's tau* weights raised where the loop at
        # delta(0), the critic's pose or (loop_rate_poses: reference) a
        # pose along the reference is faster than the limit (loop_rate;
        # loop_rate_modes: the coupled loop or each joint's).
        self.loop_rate = None
        if c.R is None and c.max_loop_rate is not None:
            poses = [self.q_init, q_init if q_critic is None else q_critic]
            if c.loop_rate_poses == "reference":
                poses += [np.asarray(q, float) for q in rate_poses]
            self.r, self.r_eff, self.loop_rate = limit_law_rate(
                self, A, B, poses)
        self.gamma_star = gamma_star(A, B, D, self.theta, self.r_eff)
        self.rho = c.rho if c.rho is not None else 2.0 * self.gamma_star
        warn_if_infeasible(self.rho, self.gamma_star)
        self.q_critic = np.asarray(
            self.q_init if q_critic is None else q_critic, dtype=float
        )
        self._init_learner()
        self._pack()
        self._adapted = (None, None)
        # The Scorbot's analytic model evaluates inside the law's kernels
        # (one compiled call; see analytic_kernels).
        self._analytic = hasattr(model, "p") and model.n == 3
    # -- the augmented system (12) -----------------------------------------
    def input_matrices(self, Hinv):
        """B (nz x nz, mu) and D (nz x n, tau_d) of eq 12 at H^-1."""
        n = self.n
        B = np.zeros((self.nz, self.nz))
        B[:n, :n] = np.eye(n)
        if self.c.input_matrix == "coupled":
            B[n:, :n] = np.diag(-self.K4)
        B[n:, n:] = Hinv * self.cb[:, None]
        D = np.zeros((self.nz, n))
        D[n:, :] = -Hinv * self.cb[:, None]
        return B, D

    def linearization(self, q):
        """(A, B, D) of the error system at pose q (nominal model)."""
        Hinv = np.linalg.inv(self.model.mass_matrix(q))
        B, D = self.input_matrices(Hinv)
        return self.A, B, D

    def riccati_weights(self, q=None):
        """Critic weights of the linearized game's value at q (nw)."""
        A, B, D = self.linearization(self.q_init if q is None else q)
        P = game_riccati(A, B, D, self.theta, self.r_eff, self.rho)
        if P is None:
            raise ValueError(
                f"the linearized zero-sum game has no stabilizing solution "
                f"at rho = {self.rho:g} (gamma* = {self.gamma_star:.4g})"
            )
        return self.basis.matrix_to_weights(P)

    def initial_weights(self, spec):
        """Weights for ``initial_weights``: zero | riccati | nw numbers."""
        if isinstance(spec, str):
            if spec == "zero":
                return np.zeros(self.num_weights)
            if spec == "riccati":
                return self.riccati_weights()
            raise ValueError(f"initial_weights: unknown {spec!r}")
        w = np.asarray(spec, dtype=float)
        if w.shape != (self.num_weights,):
            raise ValueError(
                f"initial_weights must have {self.num_weights} entries"
            )
        return w

    # -- constants of the kernels -----------------------------------------
    def _init_learner(self):
        """The Gauss-Newton learner's extrapolation states: e_i and
        e_i +- e_j (extrapolation_states "pairs"; e_i and e_i + e_j for
        "minimal") in the Theta-balanced coordinates xi, Z = S xi with
        S = Theta^-1/2, of amplitude ``extrapolation_amplitude``."""
        nz, b = self.nz, self.basis
        self.S = 1.0 / np.sqrt(self.theta)
        E = np.eye(nz)
        X = [E[i] for i in range(nz)]
        X += [E[i] + E[j] for i in range(nz) for j in range(i + 1, nz)]
        if self.c.extrapolation_states == "pairs":
            X += [E[i] - E[j] for i in range(nz) for j in range(i + 1, nz)]
        self.Zx = self.c.extrapolation_amplitude * np.array(X) * self.S
        self.weight_scale = self.S[b.PI] * self.S[b.PJ]
        self.colscale = 1.0 / self.weight_scale
        Hc_inv = np.linalg.inv(self.model.mass_matrix(self.q_critic))
        self.Gc = Hc_inv * self.cb[:, None]

    def _pack(self):
        c, n, nz = self.c, self.n, self.nz
        cst = np.zeros(kn.cst_size(n))

        def put(unit, values):
            values = np.asarray(values, dtype=float).ravel()
            cst[unit * n:unit * n + values.size] = values

        coupled = c.input_matrix == "coupled"
        K1, K2, K3, K4 = self.K1, self.K2, self.K3, self.K4
        for unit, values in (
                (kn.C_K1, K1), (kn.C_K2, K2), (kn.C_K3, K3), (kn.C_K4, K4),
                (kn.C_K4B, K4 if coupled else np.zeros(n)), (kn.C_CB, self.cb),
                (kn.C_A21, -(1.0 + K3) + K4 * K2), (kn.C_A22, -K4 * (1.0 + K1)),
                (kn.C_THETA, self.theta), (kn.C_R, self.r),
                (kn.C_VS, self.vs), (kn.C_VR, self.vr), (kn.C_A0, self.a0)):
            put(unit, values)
        gain = self.vs if c.tanh_gain == "varsigma" else np.full(nz, self.rho)
        put(kn.C_GI, 1.0 / (2.0 * gain * self.r))
        T = np.tanh(self.a0)
        S = 1.0 - T * T
        put(kn.C_TA0, T)
        put(kn.C_LCA0, [kn.logcosh(a) for a in self.a0])
        for m, coef in enumerate((
                0.5 * S, -(2.0 / 3.0) * S * T, S * (6.0 * T * T - 2.0) / 8.0,
                S * T * (16.0 - 24.0 * T * T) / 30.0)):
            put(kn.C_HC + 2 * m, coef)
        dden = 2.0 * self.rho**2 if c.d_gain == "rho_squared" else (
            2.0 * self.rho
        )
        s = kn.C_UNITS * n
        cst[s + kn.S_RHO], cst[s + kn.S_DD] = self.rho, -1.0 / dden
        cst[s + kn.S_ALPHA] = c.alpha
        cst[s + kn.S_REG] = c.gn_regularization
        single = self.dtype == np.float32
        cst[s + kn.S_CUT] = 1e-2 if single else 2e-3
        band = c.friction_band
        cst[s + kn.S_FBAND] = -1.0 if band is None or np.isinf(band) else band
        flags = np.zeros(kn.F_SIZE, dtype=np.int64)
        flags[kn.F_COUPLED] = coupled
        flags[kn.F_FPSI] = _FPSI[c.fpsi]
        flags[kn.F_PRINTED] = c.cost_form == "printed"
        flags[kn.F_PSD] = bool(c.psi_star_dot)
        flags[kn.F_LEARNING] = _LEARNING[c.learning]
        flags[kn.F_CURRENT] = c.critic_pose == "current"
        flags[kn.F_MODE] = _MODE[c.psi_ref_dot]
        flags[kn.F_SOLVER] = 1 if single else 0
        dt = self.dtype
        self.cst, self.flags = cst.astype(dt), flags
        arr = lambda x: np.ascontiguousarray(x, dtype=dt)  # noqa: E731
        self._static = (
            arr(self.Gc), self.cst, flags, arr(self.Zx),
            arr(self.Zx @ self.A.T), arr(self.colscale), self.basis.PI,
            self.basis.PJ,
        )
        self._offsets = kn.output_offsets(n)
        self._no_stack = (np.zeros((0, self.num_weights), dt), np.zeros(0, dt))
        self._zeros = np.zeros(n, dt)

    @property
    def kernel_constants(self):
        """(Gc, cst, flags, Zx, AZx, colscale, PI, PJ): the kernels' args."""
        return self._static

    # -- one evaluation --------------------------------------------------
    def evaluate(self, q, v, qr, qdr, w, ps=None, learn=True, stack=None,
                 H=None, Gc=None):
        """The law at state (q, v), reference (qr, qdr) and weights w.

        Args:
            ps: the previous psi* (Newton's warm start), or None.
            learn: evaluate the learner (w_dot), or leave w_dot = 0.
            stack: (Psi rows, kappas) of the paper learner's recorded
                points, or None.
            H: the nominal H(q), if already evaluated.
            Gc: the learner's input gain at the critic pose (diag(cb)
                H(q_critic)^-1) when the model's parameters moved from
                those at construction (the adaptive CHOC), or None.
        """
        dt = self.dtype
        q, v, qr, qdr, w = _as_all((q, v, qr, qdr, w), dt)
        if (self._analytic and H is None and stack is None
                and self.flags[kn.F_FPSI] == 0):
            return self._evaluate_analytic(q, v, qr, qdr, w, ps, learn, Gc)
        if H is None:
            H = self.model.mass_matrix(q)
        H = _as(H, dt)
        has_ps = ps is not None
        ps = self._zeros if ps is None else _as(ps, dt)
        sp, sk = self._no_stack if stack is None else (
            _as(stack[0], dt), _as(stack[1], dt)
        )
        out = np.empty(self._offsets[-1], dt)
        fex = self._zeros
        if self.flags[kn.F_FPSI] != 0:
            # F_psi(e_delta, e_psi) needs e_psi, hence psi*: a first pass.
            self._pass(q, v, qr, qdr, w, ps, has_ps, False, H, fex, sp, sk,
                       out, Gc)
            Z = out[:self.nz]
            fex = _as(self.fpsi_error(Z[:self.n], Z[self.n:]), dt)
            o_mu = self._offsets[1]
            ps, has_ps = out[o_mu:o_mu + self.n].copy(), True
        self._pass(q, v, qr, qdr, w, ps, has_ps, bool(learn), H, fex, sp, sk,
                   out, Gc)
        return LawStep(out, self._offsets, H, fex)

    def _evaluate_analytic(self, q, v, qr, qdr, w, ps, learn, Gc):
        """evaluate() for the analytic Scorbot: model and law in one call."""
        dt = self.dtype
        Gc0, cst, flags, Zx, AZx, cs, PI, PJ = self._static
        out = np.empty(self._offsets[-1], dt)
        analytic_kernels.evaluate_analytic(
            q, v, qr, qdr, w, self._zeros if ps is None else _as(ps, dt),
            ps is not None, bool(learn), _as(self.model.p, dt),
            Gc0 if Gc is None else _as(Gc, dt), self._zeros, cst, flags, Zx,
            AZx, cs, PI, PJ, *self._no_stack, out,
        )
        return LawStep(out, self._offsets, None, self._zeros)

    def _pass(self, q, v, qr, qdr, w, ps, has_ps, learn, H, fex, sp, sk,
              out, Gc=None):
        Gc0, cst, flags, Zx, AZx, cs, PI, PJ = self._static
        Gc = Gc0 if Gc is None else _as(Gc, self.dtype)
        kn.evaluate(q, v, qr, qdr, w, ps, has_ps, learn, H, Gc, fex, cst,
                    flags, Zx, AZx, cs, PI, PJ, sp, sk, out)

    def adapt(self, theta):
        """Sets the nominal model's parameters to ``theta`` (an estimate);
        returns the learner's input gain at the critic pose for them
        (cached: None while theta is the construction's)."""
        key = None if theta is None else np.asarray(theta).tobytes()
        if key == getattr(self, "_adapted", (None,))[0]:
            return self._adapted[1]
        if theta is None:
            self._adapted = (None, None)
            return None
        self.model.set_parameters(np.asarray(theta, dtype=float))
        Gc = self.model_input_gain(self.q_critic)
        self._adapted = (key, Gc)
        return Gc

    def model_input_gain(self, q):
        """diag(cb) H(q)^-1 with the model's current parameters."""
        return np.linalg.inv(self.model.mass_matrix(q)) * self.cb[:, None]

    # -- the law's parts at one point (analysis and tests) --------------
    def input_gain(self, q=None, H=None):
        """G = diag(cb) H^-1 at pose q (or of H)."""
        H = self.model.mass_matrix(q) if H is None else H
        G = np.empty((self.n, self.n))
        kn.input_gain(_as(H, np.float64), self.cst.astype(float), self.n, G)
        return G

    def policy(self, Z, w, G):
        """(mu*, d_hat, arg) at Z (nz) for weights w and input gain G."""
        n, nz = self.n, self.nz
        VZ, arg, mu, d = (np.empty(nz), np.empty(nz), np.empty(nz),
                          np.empty(n))
        kn.policy(_as(Z, np.float64), self.basis.weights_to_matrix(
            _as(w, np.float64)), _as(G, np.float64), self.cst.astype(float),
            n, VZ, arg, mu, d, False)
        return mu, d, arg

    def bellman_residual(self, Z, w, G):
        """(Psi^T w + kappa, kappa, Psi) at Z under the policy (eq 39)."""
        Z, w = _as(Z, np.float64), _as(w, np.float64)
        psi = np.empty(self.num_weights)
        n, nz = self.n, self.nz
        r, kap = kn.residual_at(
            Z, w, self.basis.weights_to_matrix(w), _as(G, np.float64),
            self.A @ Z, self.cst.astype(float), self.flags, self.basis.PI,
            self.basis.PJ, n, psi, *(np.empty(k) for k in (nz, nz, nz, n, nz)),
        )
        return r, kap, psi

    def cost(self, arg, mu):
        """F(mu) of eq 22 at one point (arg, mu: nz)."""
        return kn.cost(_as(arg, np.float64), _as(mu, np.float64),
                       self.cst.astype(float), self.n,
                       self.c.cost_form == "printed")

    def fpsi_error(self, e, ep):
        """F_psi(e_delta, e_psi) of eq 10 (docs/readings.md#f-psi):
        -H(e)^-1 (C(e, ep) ep + F(ep) [+ G(e) for "literal"]) with the
        nominal model; zero for fpsi "pd"."""
        if self.c.fpsi == "pd":
            return self._zeros
        m = self.model
        e, ep = np.asarray(e, float), np.asarray(ep, float)
        n = m.bias(e, ep, gravity=self.c.fpsi == "literal") + m.friction(ep)
        return -np.linalg.solve(m.mass_matrix(e), n)

    def tau_a(self, q, v, qr, qdr, qddr, tau_star, psi_star_dot, fex,
              dynamics=None):
        """tau^a of eq 10 (before the Remark 3 band), given tau*, d/dt psi*
        and the F_psi term (:meth:`fpsi_error`; a LawStep's ``fex``);
        ``dynamics`` = (H, h) if already evaluated (model.dynamics)."""
        dt = self.dtype
        out = np.empty(self.n, dt)
        if self._analytic and dynamics is None:
            analytic_kernels.tau_a_analytic(
                *_as_all((q, v, qr, qdr, qddr, tau_star, psi_star_dot, fex,
                          self.model.p), dt),
                self.model.coulomb_epsilon, self.cst, self.flags, out,
            )
            return out
        H, h = self.model.dynamics(q, v) if dynamics is None else dynamics
        friction = self.model.friction
        kn.tau_a(*_as_all((q, v, qr, qdr, qddr, tau_star, psi_star_dot, H, h,
                           fex, friction.coeffs), dt),
                dt.type(friction.epsilon), self.cst, self.flags, out)
        return out

    def psi_ref(self, qdr, Z, psi_star):
        """psi_ref = psi_ref^a + psi* (eq 7), for logging."""
        n = self.n
        return qdr + self.K1 * Z[n:] - self.K2 * Z[:n] + psi_star
