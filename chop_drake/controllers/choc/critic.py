"""``ChocCritic``: the single-critic ADP solution of the HJI equation
(eqs 28-39) as a Drake LeafSystem whose continuous state is the critic
weights (nw = n (2n + 1): 21 for the Scorbot)."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from chop_drake.controllers.choc.config import LEARNER_INTERVAL
from chop_drake.controllers.choc.prefetch import applies, learner_rate
from chop_drake.controllers.choc.stack import StackLayout, stack_pairs


class ChocCritic(LeafSystem):
    """The critic, the optimal inputs mu* = [psi*; tau*] and d_hat.

    .. pydrake_system::

        name: ChocCritic
        input_ports:
        - state
        - delta_ref
        - delta_ref_dot
        - theta (optional)
        output_ports:
        - mu_star
        - d_hat
        - weights
        - bellman_error
        - z
        - psi_star_dot

    For n joints: ``state`` = [delta; delta_dot] (2n), ``mu_star`` eq 35
    (2n: psi* in rad/s, tau* in N*m), ``d_hat`` eq 36 (n, the tau_d
    channel), ``weights`` the continuous state w (nw, the basis of
    :mod:`chop_drake.controllers.choc.basis`), ``bellman_error`` = [eq 37's
    residual at the current Z, rms residual over the learning stack],
    ``z`` = [e_delta; e_psi] (2n: the critic forms Z because e_psi depends
    on psi* through eq 7) and ``psi_star_dot`` = d/dt psi* (n) for the
    feedforward's psi_ref_dot. One cache entry holds the whole evaluation,
    so every port and the derivatives share it.

    With ``learning: paper`` and ``stack: recorded`` the concurrent-learning
    stack of eq 39 is a discrete-state group (:mod:`stack`): every
    ``record_period`` seconds an event offers the current (Psi, kappa).
    ``stack_points: frozen`` keeps (Psi_i, kappa_i) as recorded;
    ``recomputed`` keeps the recorded (delta, delta_dot, delta_ref,
    delta_ref_dot) and re-evaluates Psi_i, kappa_i with the current weights.

    ``theta`` (the adaptive CHOC, issue 13): the model parameters to use
    (an estimate); the nominal model's when unconnected. The law's H(q) and
    the learner's extrapolation at the critic pose both use them, so the
    critic re-learns when they move.

    ``learning_interval`` T_L > 0 (the config's; 0 by default): the
    learner runs in a periodic event every T_L seconds (from t = 0) at the
    current state and weights, and its w_dot is held until the next event
    (a discrete-state group with the learner's residual); the weights stay
    continuous state, integrating the held rate. The law's evaluation at
    each derivative then leaves the learner out (on 7 joints the learner
    costs about 40 times the rest of the law, ``chop-drake bench``), and
    with ``psi_star_dot`` on, d/dt psi* leaves out the weights' rate. T_L
    = 0: the learner at every derivative evaluation, the ODE of eq 39.

    ``learning_rest_rate`` r > 0 (the config's; 1e-9 /s by default, with
    the Gauss-Newton learner at every evaluation): every LEARNER_INTERVAL
    an event runs the learner at the current weights and pose, and the
    learner rests while |w_dot| <= r |w| there (a discrete-state group
    [resting, the learner's residual]): w_dot = 0 and the evaluations leave
    the learner out, until a check finds it moving again (theta or the
    pose moved its fixed point). Its flow is autonomous in the weights and
    G, so a converged learner's evaluation changes nothing but its cost.
    """

    def __init__(self, law, initial_weights, num_parameters=0):
        """
        Args:
            law: a :class:`chop_drake.controllers.choc.law.ChocLaw` (its
                config's learning, stack, stack_size, stack_points and
                record_period set the stack).
            initial_weights: the nw weights at t = 0 (see
                ``ChocLaw.initial_weights``).
            num_parameters: the size of the ``theta`` input (0: no such
                port).
        """
        super().__init__()
        self._law = law
        c, n = law.c, law.n
        self._n = n
        self._state = self.DeclareVectorInputPort(name="state", size=2 * n)
        self._ref = self.DeclareVectorInputPort(name="delta_ref", size=n)
        self._ref_dot = self.DeclareVectorInputPort(
            name="delta_ref_dot", size=n
        )
        self._theta = (self.DeclareVectorInputPort(
            name="theta", size=num_parameters) if num_parameters else None)
        w0 = np.asarray(initial_weights, dtype=float)
        weights = self.DeclareContinuousState(BasicVector(w0))
        self._interval = float(c.learning_interval)
        self._held = None
        if self._interval > 0.0 and c.learning != "off":
            # [w_dot (nw), the learner's residual]: bellman_error[1].
            self._held = self.DeclareDiscreteState(law.num_weights + 1)
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=self._interval, offset_sec=0.0,
                update=self.UpdateLearner,
            )
        self._rest = None
        self._rest_rate = float(c.learning_rest_rate)
        if (self._held is None and c.learning == "gauss_newton"
                and self._rest_rate > 0.0):
            # [resting (1) or not (0), the learner's residual at the check]
            self._rest = self.DeclareDiscreteState(2)
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=LEARNER_INTERVAL, offset_sec=0.0,
                update=self.UpdateRest,
            )
        # A resting check whose learner step depends on the weights and G
        # alone (prefetch.applies) runs the learner kernel only, and keeps
        # its result for the last (w, G): a resting learner's weights do
        # not move, so every check after the first is a lookup of the same
        # numbers (12,000 law evaluations of a 120 s run otherwise).
        self._rest_alone = self._rest is not None and applies(law)
        self._rest_memo = None
        self._stack = None
        if c.learning == "paper" and c.stack == "recorded":
            self._stack = StackLayout(c.stack_size, law.num_weights, n)
            self._frozen = c.stack_points == "frozen"
            self._stack_index = self.DeclareDiscreteState(
                BasicVector(self._stack.empty())
            )
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=c.record_period, offset_sec=c.record_period,
                update=self.RecordPoint,
            )
        self._step = self.DeclareCacheEntry(
            description="CHOC law evaluation",
            value_producer=ValueProducer(
                allocate=AbstractValue.Make(object()).Clone,
                calc=self.CalcStep,
            ),
            prerequisites_of_calc={
                self.all_input_ports_ticket(), self.all_state_ticket(),
            },
        )
        deps = {self._step.ticket()}
        nz = 2 * n
        for name, size, calc in (
                ("mu_star", nz, self.CalcMuStar), ("d_hat", n, self.CalcDHat)):
            self.DeclareVectorOutputPort(
                name=name, size=size, calc=calc, prerequisites_of_calc=deps
            )
        # The weights are the continuous state: Drake serves them in C++.
        self.DeclareStateOutputPort("weights", weights)
        for name, size, calc in (
                ("bellman_error", 2, self.CalcBellman), ("z", nz, self.CalcZ),
                ("psi_star_dot", n, self.CalcPsiStarDot)):
            self.DeclareVectorOutputPort(
                name=name, size=size, calc=calc, prerequisites_of_calc=deps
            )

    @property
    def law(self):
        return self._law

    def get_weights(self, context):
        """The critic weights in ``context``."""
        return context.get_continuous_state_vector().CopyToVector()

    def _pairs(self, context, w):
        if self._stack is None:
            return None
        x = context.get_discrete_state(self._stack_index).value()
        return stack_pairs(self._law, self._stack, x, w, self._frozen)

    def _evaluate(self, context, learn):
        x = self._state.Eval(context)
        w = self.get_weights(context)
        n = self._n
        Gc = adapt(self._law, self._theta, context)
        return self._law.evaluate(
            x[:n], x[n:], self._ref.Eval(context),
            self._ref_dot.Eval(context), w,
            stack=self._pairs(context, w) if learn else None, learn=learn,
            Gc=Gc,
        )

    def _resting(self, context):
        return (self._rest is not None and context.get_discrete_state(
            self._rest).GetAtIndex(0) > 0.5)

    def CalcStep(self, context, abstract_value):
        abstract_value.set_value(self._evaluate(
            context, self._held is None and not self._resting(context)))

    def EvalStep(self, context):
        """The cached :class:`~chop_drake.controllers.choc.law_step.LawStep`."""
        return self._step.Eval(context)

    def CalcMuStar(self, context, output):
        output.SetFromVector(self.EvalStep(context).mu)

    def CalcDHat(self, context, output):
        output.SetFromVector(self.EvalStep(context).d_hat)

    def CalcBellman(self, context, output):
        bellman = self.EvalStep(context).bellman
        if self._held is not None:
            bellman = [bellman[0], context.get_discrete_state(
                self._held).GetAtIndex(self._law.num_weights)]
        elif self._resting(context):
            bellman = [bellman[0], context.get_discrete_state(
                self._rest).GetAtIndex(1)]
        output.SetFromVector(bellman)

    def CalcZ(self, context, output):
        output.SetFromVector(self.EvalStep(context).Z)

    def CalcPsiStarDot(self, context, output):
        output.SetFromVector(self.EvalStep(context).psi_star_dot)

    def DoCalcTimeDerivatives(self, context, derivatives):
        if self._held is not None:
            held = context.get_discrete_state(self._held).value()
            derivatives.SetFromVector(held[:-1])
            return
        # Resting, the step left the learner out: its w_dot is 0.
        derivatives.SetFromVector(self.EvalStep(context).wdot)

    def UpdateRest(self, context, discrete_state):
        """The resting learner's check: the learner at this instant; it
        rests while |w_dot| <= learning_rest_rate |w|. Not resting, the
        cached step already ran it here."""
        if self._resting(context):
            wdot, residual = self._resting_rate(context)
        else:
            step = self.EvalStep(context)
            wdot, residual = step.wdot, step.bellman[1]
        w = self.get_weights(context)
        scale = float(np.linalg.norm(w))
        resting = scale > 0.0 and (
            float(np.linalg.norm(wdot)) <= self._rest_rate * scale)
        discrete_state.get_mutable_vector(self._rest).SetFromVector(
            [float(resting), residual])

    def _resting_rate(self, context):
        """(w_dot, residual) of the learner at this instant, for the
        resting check."""
        if not self._rest_alone:
            step = self._evaluate(context, True)
            return step.wdot, step.bellman[1]
        w = self.get_weights(context)
        Gc = adapt(self._law, self._theta, context)
        key = (w.tobytes(), None if Gc is None else np.asarray(Gc).tobytes())
        if self._rest_memo is None or self._rest_memo[0] != key:
            self._rest_memo = (key, learner_rate(self._law, w, Gc))
        return self._rest_memo[1]

    def UpdateLearner(self, context, discrete_state):
        """The held learner's event: w_dot and the residual at this
        instant."""
        step = self._evaluate(context, True)
        discrete_state.get_mutable_vector(self._held).SetFromVector(
            np.append(step.wdot, step.bellman[1]))

    def RecordPoint(self, context, discrete_state):
        step = self.EvalStep(context)
        record = np.concatenate([
            self._state.Eval(context), self._ref.Eval(context),
            self._ref_dot.Eval(context),
        ])
        x = context.get_discrete_state(self._stack_index).value()
        discrete_state.get_mutable_vector(self._stack_index).SetFromVector(
            self._stack.offer(x, step.Psi, step.kappa, record)
        )


def adapt(law, port, context):
    """The law's model set to the ``theta`` input (if connected); returns
    the learner's input gain for it (None: the nominal)."""
    if port is None or not port.HasValue(context):
        return law.adapt(None)
    return law.adapt(port.Eval(context))
