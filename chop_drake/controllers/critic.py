"""``ChocCritic``: the single-critic ADP solution of the HJI equation
(eqs 28-39) as a Drake LeafSystem whose continuous state is the 21 critic
weights."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from chop_drake.controllers import basis
from chop_drake.controllers.choc_law import ChocLaw


class ChocCritic(LeafSystem):
    """The critic, the optimal inputs mu* = [psi*; tau*] and d_hat.

    .. pydrake_system::

        name: ChocCritic
        input_ports:
        - state
        - delta_ref
        - delta_ref_dot
        output_ports:
        - mu_star
        - d_hat
        - weights
        - bellman_error
        - z
        - psi_star_dot

    ``mu_star`` is eq 35 (psi* in rad/s, tau* in N*m), ``d_hat`` eq 36
    (tau_d channel), ``weights`` the continuous state w (21, the basis of
    :mod:`chop_drake.controllers.basis`), ``bellman_error`` = [eq 37's
    residual at the current Z, rms residual over the learning stack],
    ``z`` = [e_delta; e_psi] (the critic forms Z because e_psi depends on
    psi* through eq 7) and ``psi_star_dot`` = d/dt psi* for the
    feedforward's psi_ref_dot. One cache entry holds the whole evaluation, so
    every port and the derivatives share it.

    With ``learning: paper`` the concurrent-learning stack of eq 39 is an
    abstract state: every ``record_period`` seconds an event offers the
    current (Psi, kappa); it is added while the stack has fewer than
    ``stack_size`` points and raises its rank, and afterwards it replaces the
    point whose removal most increases the smallest singular value of the
    normalized stack. ``stack_points: frozen`` keeps (Psi_i, kappa_i) as
    recorded; ``recomputed`` keeps the recorded (delta, delta_dot, delta_ref,
    delta_ref_dot) and re-evaluates Psi_i, kappa_i with the current weights.
    """

    def __init__(self, law, initial_weights):
        """
        Args:
            law: a :class:`chop_drake.controllers.choc_law.ChocLaw`.
            initial_weights: the 21 weights at t = 0 (see
                ``ChocLaw.initial_weights``).
        """
        super().__init__()
        self._law = law
        c = law.c
        self._state = self.DeclareVectorInputPort(name="state", size=6)
        self._ref = self.DeclareVectorInputPort(name="delta_ref", size=3)
        self._ref_dot = self.DeclareVectorInputPort(
            name="delta_ref_dot", size=3
        )
        w0 = np.asarray(initial_weights, dtype=float)
        weights = self.DeclareContinuousState(BasicVector(w0))
        self._use_stack = c.learning == "paper" and c.stack == "recorded"
        if self._use_stack:
            self._stack_index = self.DeclareAbstractState(
                AbstractValue.Make(_Stack())
            )
            self.DeclarePeriodicUnrestrictedUpdateEvent(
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
        self.DeclareVectorOutputPort(
            name="mu_star", size=6, calc=self.CalcMuStar,
            prerequisites_of_calc=deps,
        )
        self.DeclareVectorOutputPort(
            name="d_hat", size=3, calc=self.CalcDHat,
            prerequisites_of_calc=deps,
        )
        # The weights are the continuous state: Drake serves them in C++.
        self.DeclareStateOutputPort("weights", weights)
        self.DeclareVectorOutputPort(
            name="bellman_error", size=2, calc=self.CalcBellman,
            prerequisites_of_calc=deps,
        )
        self.DeclareVectorOutputPort(
            name="z", size=6, calc=self.CalcZ, prerequisites_of_calc=deps,
        )
        self.DeclareVectorOutputPort(
            name="psi_star_dot", size=3, calc=self.CalcPsiStarDot,
            prerequisites_of_calc=deps,
        )

    @property
    def law(self):
        return self._law

    def get_weights(self, context):
        """The 21 critic weights in ``context``."""
        return context.get_continuous_state_vector().CopyToVector()

    def _stack_pairs(self, context, w):
        if not self._use_stack:
            return ()
        stack = context.get_abstract_state(self._stack_index).get_value()
        if self._law.c.stack_points == "frozen":
            return list(zip(stack.Psi, stack.kappa, strict=False))
        pairs = []
        for q, v, qr, qdr in stack.states:
            s = self._law.evaluate(q, v, qr, qdr, w, learn=False)
            pairs.append((s.Psi, s.kappa))
        return pairs

    def CalcStep(self, context, abstract_value):
        x = self._state.Eval(context)
        w = self.get_weights(context)
        step = self._law.evaluate(
            x[:3], x[3:], self._ref.Eval(context),
            self._ref_dot.Eval(context), w,
            stack=self._stack_pairs(context, w),
        )
        abstract_value.set_value(step)

    def EvalStep(self, context):
        """The cached :class:`ChocStep` at ``context``."""
        return self._step.Eval(context)

    def CalcMuStar(self, context, output):
        output.SetFromVector(self.EvalStep(context).mu)

    def CalcDHat(self, context, output):
        output.SetFromVector(self.EvalStep(context).d_hat)

    def CalcBellman(self, context, output):
        output.SetFromVector(self.EvalStep(context).bellman)

    def CalcZ(self, context, output):
        output.SetFromVector(self.EvalStep(context).Z)

    def CalcPsiStarDot(self, context, output):
        output.SetFromVector(self.EvalStep(context).psi_star_dot)

    def DoCalcTimeDerivatives(self, context, derivatives):
        derivatives.SetFromVector(
            self.EvalStep(context).wdot
        )

    def RecordPoint(self, context, state):
        step = self.EvalStep(context)
        stack = context.get_abstract_state(self._stack_index).get_value()
        x = self._state.Eval(context)
        record = (
            x[:3].copy(), x[3:].copy(), self._ref.Eval(context).copy(),
            self._ref_dot.Eval(context).copy(),
        )
        new = stack.offer(step.Psi, step.kappa, record, self._law.c.stack_size)
        state.get_mutable_abstract_state(self._stack_index).set_value(new)


class _Stack:
    """The concurrent-learning history stack {Psi_i, kappa_i} of eq 39."""

    def __init__(self, Psi=None, kappa=None, states=None):
        self.Psi = np.zeros((0, basis.NUM_WEIGHTS)) if Psi is None else Psi
        self.kappa = np.zeros(0) if kappa is None else kappa
        self.states = [] if states is None else states

    def __len__(self):
        return len(self.kappa)

    @staticmethod
    def _smin(rows):
        normed = rows / (1.0 + (rows**2).sum(axis=1, keepdims=True))
        s = np.linalg.svd(normed, compute_uv=False)
        return s[-1] if len(s) >= rows.shape[0] else 0.0

    def offer(self, Psi, kappa, state, size):
        """A new stack with (Psi, kappa) added or swapped in, if useful."""
        if size <= 0 or np.linalg.norm(Psi) < 1e-12:
            return self
        if len(self) < size:
            cand = np.vstack([self.Psi, Psi])
            unit = cand / np.linalg.norm(cand, axis=1, keepdims=True)
            if np.linalg.matrix_rank(unit, tol=1e-6) == len(cand):
                return _Stack(
                    cand, np.append(self.kappa, kappa),
                    self.states + [state],
                )
            return self
        best, best_i = self._smin(self.Psi), -1
        for i in range(len(self)):
            trial = self.Psi.copy()
            trial[i] = Psi
            s = self._smin(trial)
            if s > best:
                best, best_i = s, i
        if best_i < 0:
            return self
        Psi_new, kappa_new = self.Psi.copy(), self.kappa.copy()
        Psi_new[best_i], kappa_new[best_i] = Psi, kappa
        states = list(self.states)
        states[best_i] = state
        return _Stack(Psi_new, kappa_new, states)


__all__ = ["ChocCritic", "ChocLaw"]
