"""``DiscreteChoc``: CHOC sampled with period T (the STM32F407's 10 ms).

The same :class:`ChocLaw` as the continuous critic and feedforward, run by a
periodic discrete update. At each sample t_k = k T:

1. the law is evaluated at the sampled state and reference (psi* by Newton,
   warm-started from the previous sample's psi*);
2. tau^a (eq 10) and tau* (eq 35) are computed and held until t_{k+1} (the
   discrete state is the zero-order hold);
3. the weights take one forward-Euler step of their law:
   w_{k+1} = w_k + T w_dot(t_k) (with ``choc.learning_period`` k > 1, the
   learner runs every k-th sample and steps by k T w_dot; with
   ``learning_until`` or ``learning_freeze_residual`` it stops for good;
   the ``schedule`` group holds [stopped, learner runs]);
4. with the paper learner's recorded stack, every ``record_period`` the
   sample's (Psi, kappa) is offered to the stack (:mod:`stack`).

The held tau^a and tau* go through the same Remark 3 band and physical clip
as the continuous variant (``choc.add_choc_torque_path``).

Hardware options: ``delay_samples: 1`` applies the torques computed from
sample k at sample k+1 (zero torque during the first period); a law of
dtype float32 runs the step in single precision, as the STM32F407's FPU
would (see ``ChocLaw(dtype=...)``).

Two options act on the state the law sees (formulas in
:mod:`chop_drake.controllers.sampled.kernels`):

- ``observer``: the sensed velocity is replaced by an observer's. At t_k
  it predicts its state [q, v, w] (w: an acceleration bias the model does
  not have) from t_{k-1} with the nominal model and the torque held over
  [t_{k-1}, t_k), then corrects it with the measured position. The law
  uses its q and v.
- ``delay_compensation`` (with ``delay_samples: 1``): the torque computed
  at t_k is applied over [t_{k+1}, t_{k+2}), and the torque over
  [t_k, t_{k+1}) is known (the pending one). The step predicts the state at
  t_{k+1} with the nominal model (plus the observer's bias) under that
  torque, and the reference at t_{k+1} from its derivatives, and evaluates
  the law there: the torque is computed for the instant it is applied.

Every sample runs on the step's vectors through a
:class:`~chop_drake.controllers.sampled.step.SampledStep` (the group
``memory`` holds the previous position reading of its on-board finite
difference). On the analytic Scorbot that is ONE kernel,
:func:`chop_drake.controllers.sampled.step_kernel.sampled_step`: steps
1-3 (the observer, the delay compensation and the learner's schedule
included) plus the hardware-facing scaling (encoder counts in, on-board
finite differences, the band, clip and PWM level out), the very source of
the generated C step; ``hardware.implementation: c`` runs that C instead.
On any other law (a MultibodyPlant arm, fpsi other than pd, the recorded
stack, a ``theta`` input) the same stage kernels are sequenced from
Python with the model's dynamics between them
(:mod:`chop_drake.controllers.sampled.step_general`); the stack's
recording (step 4) is done here, from the law's (Psi, kappa).
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from chop_drake.controllers.choc.critic import adapt
from chop_drake.controllers.choc.stack import StackLayout, stack_pairs
from chop_drake.controllers.sampled.step import (
    SampledStep,
    StepHardware,
    supports,
)

# The discrete-state groups, in packed order; the outputs they serve.
GROUPS = ("weights", "psi_star", "tau_a", "tau_star", "bellman_error",
          "pending", "stack", "observer", "schedule", "memory")
_OUTPUTS = ("tau_a", "tau_star", "psi_star", "weights", "bellman_error")


class DiscreteChoc(LeafSystem):
    """Sampled CHOC: critic weights, psi*, and the held torques as discrete
    state, updated every ``sample_period`` seconds.

    Each output is one discrete-state group, served by a state output port
    (no Python callback); :meth:`get_packed_state` gives them, the pending
    torques of the one-sample delay and the stack as the one vector that
    :meth:`step` maps.

    .. pydrake_system::

        name: DiscreteChoc
        input_ports:
        - state
        - delta_ref
        - delta_ref_dot
        - delta_ref_ddot
        - theta (optional)
        output_ports:
        - tau_a
        - tau_star
        - psi_star
        - weights
        - bellman_error

    Sizes for n joints: ``state`` 2n; ``weights`` nw; ``bellman_error`` 2;
    the rest n; ``theta`` the model parameters to use (an estimate; the
    nominal model's when unconnected). The ``observer`` group (3n:
    [q; v; w]) exists when the observer is on; ``schedule`` is 2: [learner
    stopped (0/1), learner runs so far]; ``memory`` is n + 1 (the step's
    previous position reading and its primed flag).
    """

    def __init__(self, law, initial_weights, sample_period,
                 delay_samples=0, num_parameters=0, hardware=None,
                 torque_limits=None, delay_compensation=False,
                 observer_gains=None, feedthrough=False,
                 emit_computed=False):
        """
        Args:
            law: a :class:`chop_drake.controllers.choc.law.ChocLaw` (its
                ``dtype`` sets the arithmetic of the step; its config's
                learning/stack fields the stack).
            initial_weights: the nw weights at t = 0.
            sample_period: T (s), > 0.
            delay_samples: 0, or 1 for a one-sample computation delay.
            num_parameters: the size of the ``theta`` input (0: none).
            hardware: a :class:`~chop_drake.controllers.sampled.step.
                StepHardware` for the fused step kernel (analytic Scorbot
                only: elsewhere the sensing is the diagram's; None: ideal
                sensing and driver, the torque_limits' chi or the model's
                bounds).
            torque_limits: (lo, hi, chi1, chi2), n each: the tau_a band and
                the physical clip the held torques go through (needed by
                the observer and the delay compensation).
            delay_compensation: evaluate the law at the state predicted for
                t_{k+1} (needs delay_samples 1).
            observer_gains: [l1, l2, l3] of the velocity observer, 3 or
                3 x n (:func:`chop_drake.controllers.sampled.design.
                observer_gains`), or None for the sensed velocity.
            feedthrough: the outputs are the step of the current sample's
                inputs (samples at 0, T, 2T, ...; no initialization
                event), for a discrete plant of step T: its update at t_k
                reads the torque computed from x(t_k). Off: the outputs
                are the held state (the zero-order hold of a continuous
                plant; on a discrete plant that adds a sample of delay).
            emit_computed: (feedthrough, delay_samples 1) the tau_a and
                tau_star outputs are the torques computed at this sample,
                not the ones applied (computed a sample earlier): for a
                transport that applies each torque at the next sample
                itself (a driver's next tick), so that the delay is the
                transport's, and the delay compensation predicts for it.
        """
        super().__init__()
        if not sample_period > 0:
            raise ValueError(f"sample_period must be > 0, got {sample_period}")
        if delay_samples not in (0, 1):
            raise ValueError(
                f"delay_samples must be 0 or 1, got {delay_samples}"
            )
        if delay_compensation and delay_samples != 1:
            raise ValueError("delay_compensation needs delay_samples = 1")
        if emit_computed and not (feedthrough and delay_samples == 1):
            raise ValueError("emit_computed needs feedthrough and "
                             "delay_samples = 1")
        self._law = law
        c, n, nw = law.c, law.n, law.num_weights
        self._n = n
        self._delay = int(delay_samples)
        self._period = float(sample_period)
        self._compensate = bool(delay_compensation)
        dt = law.dtype
        self._gains = (None if observer_gains is None else
                       np.ascontiguousarray(np.broadcast_to(
                           np.asarray(observer_gains, dtype=dt).reshape(3, -1),
                           (3, n))))
        if (self._compensate or self._gains is not None) and (
                torque_limits is None):
            raise ValueError("the observer and the delay compensation need "
                             "torque_limits")
        limits = None if torque_limits is None else tuple(
            np.broadcast_to(np.asarray(x, float), (n,)) for x in torque_limits)
        self._limits = None if limits is None else tuple(
            np.ascontiguousarray(x, dtype=dt) for x in limits)
        friction = law.model.friction
        self._fcoeffs = np.ascontiguousarray(friction.coeffs, dtype=dt)
        self._feps = dt.type(friction.epsilon)
        self._learn_until = c.learning_until
        self._freeze = c.learning_freeze_residual
        self._stack = None
        if c.learning == "paper" and c.stack == "recorded":
            self._stack = StackLayout(c.stack_size, nw, n)
            self._frozen = c.stack_points == "frozen"
            self._record_every = max(
                int(round(c.record_period / self._period)), 1
            )
        self._kernel = self._make_kernel(num_parameters, hardware, limits)
        sizes = (nw, n, n, n, 2, 2 * n,
                 0 if self._stack is None else self._stack.length,
                 0 if self._gains is None else 3 * n, 2, n + 1)
        self._slices, start = {}, 0
        for name, size in zip(GROUPS, sizes, strict=True):
            self._slices[name] = slice(start, start + size)
            start += size
        self._size = start
        self._state = self.DeclareVectorInputPort(name="state", size=2 * n)
        self._ref = self.DeclareVectorInputPort(name="delta_ref", size=n)
        self._ref_dot = self.DeclareVectorInputPort(
            name="delta_ref_dot", size=n
        )
        self._ref_ddot = self.DeclareVectorInputPort(
            name="delta_ref_ddot", size=n
        )
        self._theta = (self.DeclareVectorInputPort(
            name="theta", size=num_parameters) if num_parameters else None)
        x0 = np.zeros(self._size)
        x0[self._slices["weights"]] = initial_weights
        # One discrete-state group per output (Drake's state output ports
        # serve them in C++), one for the pending torques, one for the
        # stack (when it exists); packed in GROUPS order they give the
        # vector of :meth:`step`.
        self._groups = {
            name: self.DeclareDiscreteState(BasicVector(x0[sl]))
            for name, sl in self._slices.items() if sl.stop > sl.start
        }
        self._feedthrough = bool(feedthrough)
        if not self._feedthrough:
            # The first sample at t = 0 is taken at initialization; the
            # periodic event then fires at T, 2T, ...
            self.DeclareInitializationDiscreteUpdateEvent(self.Sample)
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=self._period, offset_sec=self._period,
                update=self.Sample,
            )
            for name in _OUTPUTS:
                self.DeclareStateOutputPort(name, self._groups[name])
            return
        # Feedthrough: the sample's torques are outputs of its inputs (a
        # cached step), for a discrete plant whose update at t_k reads them;
        # the update at t_k stores the same step's state.
        self._next = self.DeclareCacheEntry(
            description="the sample's step",
            value_producer=ValueProducer(
                allocate=AbstractValue.Make(np.zeros(0)).Clone,
                calc=self.CalcNext),
            prerequisites_of_calc={self.all_input_ports_ticket(),
                                   self.all_state_ticket(), self.time_ticket()},
        )
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self.StoreNext)
        emitted = dict(self._slices)
        if emit_computed:
            # The step leaves the torques it computed in "pending".
            p = self._slices["pending"]
            emitted["tau_a"] = slice(p.start, p.start + n)
            emitted["tau_star"] = slice(p.start + n, p.stop)
        for name in _OUTPUTS:
            sl = emitted[name]
            self.DeclareVectorOutputPort(
                name=name, size=sl.stop - sl.start,
                calc=lambda context, output, sl=sl: output.SetFromVector(
                    self._next.Eval(context)[sl]),
                prerequisites_of_calc={self._next.ticket()})

    def _make_kernel(self, num_parameters, hardware, limits):
        """The SampledStep of each sample: the fused kernel for the
        analytic Scorbot without a theta input, else the general sequencer
        (with the torque_limits' band and clip); ``limits``: the float64
        torque_limits, or None."""
        fused = supports(self._law) and not num_parameters
        impl = "python" if hardware is None else hardware.implementation
        if hardware is None or not fused:
            # Off the fused kernel the sensing is the diagram's (its
            # Encoder); SampledStep refuses implementation c there.
            chi = {} if limits is None else dict(chi1=tuple(limits[2]),
                                                 chi2=tuple(limits[3]))
            hardware = StepHardware(implementation=impl, **chi)
        # With a theta input the learner's input gain moves with the
        # estimate at every sample: a step computed ahead would not match.
        kernel = SampledStep(self._law, self._period, self._delay, hardware,
                             delay_compensation=self._compensate,
                             observer_gains=self._gains, fused=fused,
                             learner_thread=False if num_parameters else None)
        if limits is not None and not all(
                np.allclose(a, b, rtol=1e-12, atol=0.0)
                for a, b in zip(limits, kernel.limits(), strict=True)):
            raise ValueError("torque_limits differ from the step kernel's "
                             "band and clip (hardware.chi1, chi2)")
        return kernel

    @property
    def law(self):
        return self._law

    @property
    def sampled_step(self):
        """The SampledStep that runs each sample (``.fused``: the fused
        kernel, else the general sequencer)."""
        return self._kernel

    @property
    def sample_period(self):
        return self._period

    @property
    def delay_samples(self):
        return self._delay

    @property
    def slices(self):
        """{group: slice} of the packed state (:meth:`get_packed_state`)."""
        return dict(self._slices)

    def get_weights(self, context):
        """The critic weights in ``context``."""
        return context.get_discrete_state(self._groups["weights"]).value() \
            .copy()

    def get_packed_state(self, state):
        """The discrete state as the one vector :meth:`step` maps, from a
        Context or a DiscreteValues (e.g. what
        ``EvalUniquePeriodicDiscreteUpdate`` returns)."""
        values = (state.get_discrete_state()
                  if hasattr(state, "get_discrete_state") else state)
        return np.concatenate([values.value(g)
                               for g in self._groups.values()])

    def set_packed_state(self, state, packed):
        """Writes a :meth:`get_packed_state` vector into ``state`` (a
        Context or a DiscreteValues)."""
        if hasattr(state, "get_mutable_discrete_state"):
            state = state.get_mutable_discrete_state()
        for name, g in self._groups.items():
            state.set_value(g, packed[self._slices[name]])

    def step(self, xd, x, qr, qdr, qddr, sample=0, Gc=None):
        """One sample (the ``sample``-th): the next discrete state from the
        current packed one ``xd``, the sensed state x and the reference
        (``Gc``: the learner's input gain for adapted parameters, see
        ChocLaw.adapt)."""
        sl, law, stack = self._slices, self._law, None
        if self._stack is not None:
            stack = stack_pairs(law, self._stack, xd[sl["stack"]],
                                xd[sl["weights"]], self._frozen)
        xn, extra = self._kernel.advance(xd, sl, x, qr, qdr, qddr, sample,
                                         Gc=Gc, stack=stack)
        if self._stack is not None and sample % self._record_every == 0 \
                and sample > 0:
            s, qr_law, qdr_law = extra
            record = np.concatenate([np.asarray(x, law.dtype), qr_law,
                                     qdr_law]).astype(float)
            xn[sl["stack"]] = self._stack.offer(
                xd[sl["stack"]], s.Psi.astype(float), s.kappa, record)
        return xn

    def _sample(self, context):
        sample = int(round(context.get_time() / self._period))
        Gc = adapt(self._law, self._theta, context)
        return self.step(
            self.get_packed_state(context), self._state.Eval(context),
            self._ref.Eval(context), self._ref_dot.Eval(context),
            self._ref_ddot.Eval(context), sample, Gc,
        )

    def Sample(self, context, discrete_state):
        self.set_packed_state(discrete_state, self._sample(context))

    def CalcNext(self, context, abstract_value):
        abstract_value.set_value(self._sample(context))

    def StoreNext(self, context, discrete_state):
        self.set_packed_state(discrete_state, self._next.Eval(context))
