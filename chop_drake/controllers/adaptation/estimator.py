"""``ParameterEstimator``: online identification of the arm's parameters
(issue 13), beside the critic.

The dynamics are linear in the parameters theta (the Scorbot's sigma_1..13;
a MultibodyPlant arm's lumped parameters, see
:class:`chop_drake.systems.arms.multibody.LumpedParameters`):

    tau = H v_dot + C v + G + F = d/dt(Yp theta) + Yr theta,

with Yp theta = H v (the momentum) and Yr theta = -C^T v + G + F. Filtering
both sides by 1/(lambda s + 1) needs no acceleration (the filtered
regressor form):

    tau_f = Y_f theta,  Y_f = (Yp - Yp_f) / lambda + Yr_f,

where x_f is x through the filter (Yp_f starts at Yp(0), tau_f and Yr_f at
0, so the identity holds from t = 0). The two regressor filters are one:
W = lambda Yr_f - Yp_f is itself Yr lambda - Yp through the filter, and
Y_f = (Yp + W) / lambda (n m states where there were 2 n m, for the
integrator to carry and check). The estimate follows the
residuals r_j = tau_f,j - Y_f,j theta_hat over a history stack of
(Y_f, tau_f) pairs recorded every ``record_period`` (concurrent learning:
a point enters while the stack has room, then replaces one only where that
raises the stack's smallest singular value). A jump of the current
residual relative to its running level purges the stack (stale data after
an abrupt change), and the records of the next five filter time constants
are skipped (the filters still remember the arm before the change). The
update is a Gauss-Newton step on the stack's residuals (as the critic's
learner is), theta_hat_dot = gain S (J^T J + mu I)^-1 J^T res in the
parameters' relative units (S: their scales), J the stacked scaled
regressors: every excited direction converges at the same rate ``gain``
whatever torque each parameter makes, and a direction no data excite does
not move. theta_hat stays in a box around the nominal parameters and keeps
H(q, theta_hat) positive definite (projection of the update).

Continuous in the continuous variant (the filters and theta_hat are
continuous state), discrete with period T in zoh (exact first-order
filters, forward-Euler theta_hat).
"""


import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    DiscreteStateIndex,
    LeafSystem,
    ValueProducer,
)

from chop_drake.controllers.adaptation.config import ZOH_DEAD_ZONE
from chop_drake.controllers.adaptation.kernels import (
    dominates,
    filter_rates,
    parameter_scales,
    sigma_min,
    sigma_mins,
    theta_rate,
)


class ParameterEstimator(LeafSystem):
    """theta_hat from the sensed state and the applied torque.

    .. pydrake_system::

        name: ParameterEstimator
        input_ports:
        - state
        - tau
        output_ports:
        - theta_hat
        - residual
        - stack_sigma_min

    ``state`` = [delta; delta_dot] (2n), ``tau`` the torque the controller
    applies (n, after the actuator clip), ``theta_hat`` the estimate (m),
    ``residual`` the filtered residual tau_f - Y_f theta_hat (n), and
    ``stack_sigma_min`` the smallest singular value of the stack's
    normalized regressors (0 while it holds fewer rows than parameters).
    """

    def __init__(self, config, model, sample_period=None):
        """
        Args:
            config: an :class:`~chop_drake.controllers.adaptation.config.
                AdaptationConfig`.
            model: a RobotModel of the arm (its ``parameters`` are the
                nominal theta; ``regressor``, ``set_parameters`` and
                ``initial_mass_matrix`` are used), this block's own
                instance, fresh (it sets parameters in it; the parameters
                it was built with are the nominal ones).
            sample_period: None (continuous) or T (s) for the discrete
                variant.
        """
        super().__init__()
        self._c = config
        self._model = model
        self._theta0 = np.asarray(model.parameters, dtype=float)
        n, m = model.n, self._theta0.size
        self._n, self._m = n, m
        self._scale = parameter_scales(self._theta0, n)
        lo, hi = config.bounds
        t0 = self._theta0
        self._lo = np.where(t0 > 0, lo * t0, np.where(t0 < 0, hi * t0,
                                                      -hi * self._scale))
        self._hi = np.where(t0 > 0, hi * t0, np.where(t0 < 0, lo * t0,
                                                      hi * self._scale))
        self._T = None if sample_period is None else float(sample_period)
        # The parameters that scale PSD terms of H (a MultibodyPlant arm's
        # lumped body and rotor scales): H(theta) dominates margin H0
        # wherever each is above margin times its nominal, no H needed.
        lumped = getattr(model, "lumped", None)
        self._psd = 0 if lumped is None else lumped.inertia_scales
        dz = config.dead_zone
        self._dead_zone = float(dz if dz is not None else (
            0.0 if self._T is None else ZOH_DEAD_ZONE))
        self._state = self.DeclareVectorInputPort(name="state", size=2 * n)
        self._tau = self.DeclareVectorInputPort(name="tau", size=n)
        # Continuous: tau_f, W = lambda Yr_f - Yp_f, theta. Discrete: the
        # filtered per-sample equation u_f = Phi_f theta and the last
        # sample's Yp, Yr.
        names = (("tau_f", n), ("W", n * m),
                 ("theta", m)) if sample_period is None else (
            ("tau_f", n), ("Phi_f", n * m), ("Yp_prev", n * m),
            ("Yr_prev", n * m), ("theta", m))
        self._sl, size = {}, 0
        for name, k in names:
            self._sl[name] = slice(size, size + k)
            size += k
        self._xi0 = self._theta0 / self._scale
        self._x0 = np.zeros(size)
        self._x0[self._sl["theta"]] = self._theta0
        # The continuous filters are kept in units of their joint's torque
        # scale, max(1 N m, |chi|): the integrator's error control is
        # absolute, and in N m it held a 150 N m joint's filters to 1e-4 N m
        # (twice the nominal run's steps on the PUMA 560). The Scorbot's
        # scale is 1 N m. theta_hat and the discrete variant: unscaled.
        self._unit = np.ones(size)
        if self._T is None:
            u = np.maximum(1.0, np.maximum(-np.asarray(model.torque_lower),
                                           np.asarray(model.torque_upper)))
            self._unit[self._sl["tau_f"]] = u
            self._unit[self._sl["W"]] = np.repeat(u, m)
            self._xs = self.DeclareContinuousState(BasicVector(self._x0))
        else:
            self._xs = self.DeclareDiscreteState(BasicVector(self._x0))
            # From T on: the sample at t_k sees the torque held over
            # [t_k-1, t_k).
            self.DeclarePeriodicDiscreteUpdateEvent(
                self._T, self._T, self.Update)
        P = config.stack_size
        # [count, residual level, records to skip, rows..., taus...]
        self._stack = self.DeclareDiscreteState(
            BasicVector(np.zeros(3 + P * (n * m + n)))
        )
        # Records skipped after a purge: the filters' memory of the arm
        # before the change (5 time constants).
        self._hold = int(np.ceil(5.0 * config.filter_time_constant
                                 / config.record_period))
        self.DeclarePeriodicDiscreteUpdateEvent(
            config.record_period, config.record_period, self.Record)
        self.DeclareInitializationUnrestrictedUpdateEvent(self.Initialize)
        self._info = self.DeclareCacheEntry(
            description="the stack's normal equations",
            value_producer=ValueProducer(
                allocate=AbstractValue.Make(object()).Clone,
                calc=self.CalcStackInfo),
            prerequisites_of_calc={self.discrete_state_ticket(
                DiscreteStateIndex(self._stack))},
        )
        self._eval = self.DeclareCacheEntry(
            description="estimator terms", value_producer=ValueProducer(
                allocate=AbstractValue.Make(object()).Clone,
                calc=self.CalcTerms),
            prerequisites_of_calc={self.all_input_ports_ticket(),
                                   self.all_state_ticket()},
        )
        deps = {self._eval.ticket()}
        self.DeclareVectorOutputPort("theta_hat", m, self.CalcTheta,
                                     prerequisites_of_calc={
                                         self.all_state_ticket()})
        self.DeclareVectorOutputPort("residual", n, self.CalcResidual,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("stack_sigma_min", 1, self.CalcSigma,
                                     prerequisites_of_calc={
                                         self._info.ticket()})

    @property
    def nominal(self):
        """The nominal parameters (the estimate's start)."""
        return self._theta0.copy()

    @property
    def parameter_names(self):
        """A name per parameter."""
        lumped = getattr(self._model, "lumped", None)
        return (list(lumped.names) if lumped is not None
                else [f"sigma_{i + 1}" for i in range(self._m)])

    # -- the state -------------------------------------------------------
    def _x(self, context):
        if self._T is None:
            return (context.get_continuous_state_vector().CopyToVector()
                    * self._unit)
        return context.get_discrete_state(self._xs).CopyToVector()

    def Initialize(self, context, state):
        """The momentum filter starts at Yp(x(0)), so W at -Yp(x(0))
        (tau_f = Y_f theta from t = 0); the discrete variant remembers Yp,
        Yr at x(0)."""
        x = self._x(context)
        s = self._state.Eval(context)
        n = self._n
        Yp, Yr = self._model.regressor(s[:n], s[n:])
        if self._T is None:
            x[self._sl["W"]] = -Yp.ravel()
        else:
            x[self._sl["Yp_prev"]] = Yp.ravel()
            x[self._sl["Yr_prev"]] = Yr.ravel()
        if self._T is None:
            state.get_mutable_continuous_state().SetFromVector(
                x / self._unit)
        else:
            state.get_mutable_discrete_state(self._xs).SetFromVector(x)

    def _unpack_stack(self, context):
        z = context.get_discrete_state(self._stack).value()
        n, m, P = self._n, self._m, self._c.stack_size
        count = int(round(z[0]))
        Y = z[3:3 + P * n * m].reshape(P, n, m)[:count]
        t = z[3 + P * n * m:].reshape(P, n)[:count]
        return count, float(z[1]), Y, t

    # -- the estimate's rate -------------------------------------------
    def CalcTerms(self, context, value):
        x = self._x(context)
        s = self._state.Eval(context)
        n, m, lam = self._n, self._m, self._c.filter_time_constant
        q, v = s[:n], s[n:]
        theta = x[self._sl["theta"]]
        if self._T is None:
            Yp, Yr = self._model.regressor(q, v)
            Yf = (Yp + x[self._sl["W"]].reshape(n, m)) / lam
            tau_f = x[self._sl["tau_f"]]
        else:  # The per-sample equation, filtered, per unit time.
            Yp = Yr = None
            Yf = x[self._sl["Phi_f"]].reshape(n, m) / self._T
            tau_f = x[self._sl["tau_f"]] / self._T
        r = tau_f - Yf @ theta
        value.set_value((Yp, Yr, Yf, r, theta, q, tau_f, x))

    def rates(self, context):
        """(filter rates or None in the discrete variant, theta_hat rate)
        at ``context``."""
        Yp, Yr, _, _, theta, q, _, x = self._eval.Eval(context)
        filt = None
        if self._T is None:
            filt = np.empty(self._n * (self._m + 1))
            filter_rates(self._tau.Eval(context), x[self._sl["tau_f"]], Yp,
                         Yr, x[self._sl["W"]],
                         self._c.filter_time_constant, filt)
        return filt, self._theta_rate(context, theta, q)

    def _theta_rate(self, context, theta, q):
        A_stack, c_stack, _, tt, _ = self._info.Eval(context)
        dtheta = np.empty(self._m)
        if theta_rate(A_stack, c_stack, tt, self._dead_zone, theta,
                      self._scale, self._xi0, self._c.prior == "load_factor",
                      self._c.gain, self._c.regularization, self._lo,
                      self._hi, self._psd, self._theta0, self._c.pd_margin,
                      dtheta):
            dtheta = self._keep_positive_definite(theta, dtheta, q)
        return dtheta

    def CalcStackInfo(self, context, value):
        """sum Y_j^T Y_j and sum Y_j^T t_j over the stack (scaled), its
        smallest singular value and sum t_j^T t_j, and the stack they were
        formed from. Drake marks every discrete group changed at each
        discrete update (zoh: every sample), the stack changes only at its
        records: a last value formed from the same stack stands."""
        z = context.get_discrete_state(self._stack).value()
        last = value.get_value()
        if isinstance(last, tuple) and np.array_equal(last[4], z):
            return
        _, _, Y, t = self._unpack_stack(context)
        S = self._scale
        A = np.zeros((self._m, self._m))
        c = np.zeros(self._m)
        for Yj, tj in zip(Y, t, strict=True):
            Ys = Yj * S
            A += Ys.T @ Ys
            c += Ys.T @ tj
        value.set_value((A, c, sigma_min(Y, S), float(np.sum(t * t)),
                         z.copy()))

    def _keep_positive_definite(self, theta, out, q):
        """The update (inside the box) with the component that makes
        H(q, theta) lose positive definiteness removed."""
        margin = self._c.pd_margin
        model = self._model
        H0 = model.initial_mass_matrix(q)
        model.set_parameters(theta)
        H = model.mass_matrix(q)
        if dominates(H, H0, margin):
            return out  # H >= margin H0: positive definite with room.
        # Project the update on the tangent of the generalized eigenvalue
        # lambda_min(H, H0) = margin: d lambda / d theta_i = u^T H_i u.
        L = np.linalg.cholesky(H0)
        Li = np.linalg.inv(L)
        w, V = np.linalg.eigh(Li @ H @ Li.T)
        u = Li.T @ V[:, 0]
        grad, _ = model.regressor(q, u)  # the columns H_i u
        grad = u @ grad
        if grad @ out < 0:
            out = out - (grad @ out) / (grad @ grad) * grad
        return out

    def DoCalcTimeDerivatives(self, context, derivatives):
        if self._T is not None:
            return  # the discrete variant has no continuous state
        filt, dtheta = self.rates(context)
        derivatives.SetFromVector(
            np.concatenate([filt, dtheta]) / self._unit)

    def Update(self, context, discrete_state):
        """One sample of the discrete variant at t_k: the equation of the
        last interval, integrated exactly for its held torque,

            tau_k-1 T = (Yp_k - Yp_k-1) theta + (T/2) (Yr_k + Yr_k-1) theta

        (the trapezoid for the integral of Yr), through a discrete
        first-order filter on both sides; theta_hat by forward Euler,
        clipped to the box."""
        x = self._x(context)
        _, dtheta = self.rates(context)
        T = self._T
        a = np.exp(-T / self._c.filter_time_constant)
        s = self._state.Eval(context)
        n = self._n
        Yp, Yr = self._model.regressor(s[:n], s[n:])
        Yp0, Yr0 = x[self._sl["Yp_prev"]], x[self._sl["Yr_prev"]]
        Phi = (Yp.ravel() - Yp0) + 0.5 * T * (Yr.ravel() + Yr0)
        for name, u in (("tau_f", T * self._tau.Eval(context)),
                        ("Phi_f", Phi)):
            x[self._sl[name]] = a * x[self._sl[name]] + (1.0 - a) * u
        x[self._sl["Yp_prev"]], x[self._sl["Yr_prev"]] = (
            Yp.ravel(), Yr.ravel())
        theta = x[self._sl["theta"]] + T * dtheta
        x[self._sl["theta"]] = np.clip(theta, self._lo, self._hi)
        discrete_state.get_mutable_vector(self._xs).SetFromVector(x)

    # -- the stack ------------------------------------------------------
    def Record(self, context, discrete_state):
        _, _, Yf, r, theta, _, tau_f, _ = self._eval.Eval(context)
        count, level, Y, t = self._unpack_stack(context)
        skip = int(context.get_discrete_state(self._stack).value()[2])
        c, n, m, P = self._c, self._n, self._m, self._c.stack_size
        size = np.linalg.norm(r) / (np.linalg.norm(tau_f) + 1e-12)
        if count and size > c.purge_threshold * max(level, 1e-9):
            # An abrupt change: purge, and skip the records that the
            # filters' memory of the arm before it still spoils.
            count, Y, t, skip = 0, Y[:0], t[:0], self._hold
        level = size if level == 0.0 else 0.9 * level + 0.1 * size
        rows, taus = list(Y), list(t)
        if skip > 0:
            skip -= 1
        elif count < P:
            rows.append(Yf.copy())
            taus.append(tau_f.copy())
        else:
            # The stack as it is, then with each point replaced by Yf.
            trials = np.repeat(np.array(rows)[None], P + 1, axis=0)
            trials[np.arange(1, P + 1), np.arange(P)] = Yf
            sig = sigma_mins(trials, self._scale)
            best, best_i = sig[0], -1
            for i in range(P):
                if sig[i + 1] > best:
                    best, best_i = sig[i + 1], i
            if best_i >= 0:
                rows[best_i], taus[best_i] = Yf.copy(), tau_f.copy()
        z = np.zeros(3 + P * (n * m + n))
        z[0], z[1], z[2] = len(rows), level, skip
        z[3:3 + len(rows) * n * m] = np.array(rows).ravel()
        z[3 + P * n * m:3 + P * n * m + len(taus) * n] = np.array(
            taus).ravel()
        discrete_state.get_mutable_vector(self._stack).SetFromVector(z)

    # -- outputs ------------------------------------------------------------
    def CalcTheta(self, context, output):
        output.SetFromVector(self._x(context)[self._sl["theta"]])

    def CalcResidual(self, context, output):
        output.SetFromVector(self._eval.Eval(context)[3])

    def CalcSigma(self, context, output):
        output.SetFromVector([self._info.Eval(context)[2]])

