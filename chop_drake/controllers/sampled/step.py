"""The sampled CHOC step of :mod:`step_kernel`, ready to run: its
constants, and a backend that runs it (numba, or the generated C).

:class:`DiscreteChoc` runs every sample through a :class:`SampledStep`:
the fused kernel on the analytic Scorbot (:func:`supports`), the same
stages sequenced with the model's dynamics on any other law
(:mod:`step_general`). For the fused kernel the same object hands the
generator (:mod:`chop_drake.codegen`) its kernel, the constants it writes
as C tables and the layout of its vectors, so the Python step and the C step
are the same kernel with the same numbers. The step chooses its backend;
the generator imports nothing of the controllers.
"""

import dataclasses
import math

import numpy as np

from chop_drake.controllers.choc.config import learner_period
from chop_drake.controllers.choc.prefetch import LearnerPrefetch, applies
from chop_drake.controllers.limits.saturation import (
    inward,
    step_band,
    tau_a_band,
)
from chop_drake.controllers.sampled import step_kernel as sk
from chop_drake.controllers.sampled.implementations import IMPLEMENTATIONS
from chop_drake.controllers.sampled.step_chain import (
    chain_sample,
    chain_unsupported,
)
from chop_drake.controllers.sampled.step_general import general_step
from chop_drake.controllers.sampled.step_packing import packing
from chop_drake.systems.arms.scorbot import ScorbotModel
from chop_drake.systems.hardware import GEAR_RATIO


@dataclasses.dataclass(frozen=True)
class StepHardware:
    """What the step needs of the set-up around it.

    Attributes:
        chi1, chi2: the torque bounds (N*m, n each; None: the model's).
        encoder_counts: counts per motor turn (0: positions in rad).
        gear_ratio: motor turns per joint turn.
        finite_difference: velocity from the position readings, on board.
        pwm_bits: the driver's PWM resolution (0: an ideal driver).
        implementation: python (numba) | c (the generated C, host-built).
        build_dir: the C build cache (None: codegen.default_build_dir()).
    """

    chi1: tuple | None = None
    chi2: tuple | None = None
    encoder_counts: int = 0
    gear_ratio: float = GEAR_RATIO
    finite_difference: bool = False
    pwm_bits: int = 0
    implementation: str = "python"
    build_dir: str | None = None

    @property
    def rad_per_count(self):
        """Radians per position unit of the step's input (1: radians)."""
        if self.encoder_counts <= 0:
            return 1.0
        return 2.0 * math.pi / (self.encoder_counts * self.gear_ratio)


def unsupported(law):
    """Why the fused step kernel cannot run ``law`` (a string), or None
    (then the general sequencer runs it, on the same stages).

    Args:
        law: a ChocLaw.
    """
    if not isinstance(law.model, ScorbotModel):
        return (f"the step kernel is the analytic Scorbot's, not "
                f"{law.model.name}")
    if law.c.fpsi != "pd":
        return f"choc.fpsi = {law.c.fpsi!r} (the step kernel has fpsi: pd)"
    if law.c.learning == "paper" and law.c.stack == "recorded":
        return "choc.learning: paper with a recorded stack (host-side SVDs)"
    return None


def supports(law):
    """Whether the fused :func:`step_kernel.sampled_step` runs ``law``.

    Args:
        law: a ChocLaw.
    """
    return unsupported(law) is None


class SampledStep:
    """One control sample of ``law``: the stages, their constants and the
    layout of their vectors, for every RobotModel.

    On the analytic Scorbot (:func:`supports`) the sample is ONE kernel,
    :func:`step_kernel.sampled_step` (numba, or the generated C); on any
    other law the same stage kernels on the same vectors are sequenced by
    :func:`step_general.general_step` with the model's dynamics between
    them.

    Args:
        law: a ChocLaw; its config's learning_period (config.
            learner_period), learning_until and learning_freeze_residual
            set the learner's schedule.
        sample_period: T (s).
        delay_samples: 0, or 1 for the one-sample delay.
        hardware: a StepHardware (None: ideal sensing and driver).
        delay_compensation: evaluate the law at the state predicted for
            t_k+1 (needs delay_samples 1).
        observer_gains: the velocity observer's gains (3 x n), or None
            for the sensed velocity.
        fused: run the fused kernel (True: the law must be supported;
            None: whenever it is; False: the general sequencer).
        learner_thread: the general sequencer's learner computes ahead
            in a thread (prefetch.LearnerPrefetch) where that applies
            (None: the law's choc.learning_thread).
        chain: run a serial chain's sample as one call
            (step_chain.chain_step) whenever chain_unsupported accepts
            it (None or True), or always by the general sequencer (False).
    """

    def __init__(self, law, sample_period, delay_samples=0, hardware=None,
                 delay_compensation=False, observer_gains=None, fused=None,
                 learner_thread=None, chain=None):
        why = unsupported(law)
        if fused and why is not None:
            raise ValueError(why)
        self.fused = why is None if fused is None else bool(fused)
        hw = StepHardware() if hardware is None else hardware
        if hw.implementation not in IMPLEMENTATIONS:
            raise ValueError(f"implementation must be one of "
                             f"{IMPLEMENTATIONS}, got {hw.implementation!r}")
        if hw.implementation == "c" and not self.fused:
            raise ValueError("hardware.implementation: c needs the fused "
                             "step kernel (the analytic Scorbot, no theta "
                             "input)")
        if delay_compensation and delay_samples != 1:
            raise ValueError("delay_compensation needs delay_samples = 1")
        self.law, self.hardware, self.period = law, hw, float(sample_period)
        self.delay = int(delay_samples)
        self.compensate = bool(delay_compensation)
        # The learner's period in samples.
        self.learning_period = learner_period(law.c, self.period)
        self.gains = (None if observer_gains is None else np.broadcast_to(
            np.asarray(observer_gains, float).reshape(3, -1), (3, law.n)))
        n, nw, dt = law.n, law.num_weights, law.dtype
        self.n, self.dtype = n, dt
        self.state_size = sk.state_offsets(n, nw)[-1]
        self.input_size = sk.input_offsets(n)[-1]
        self.output_size = sk.output_offsets_step(n)[-1]
        # The fused kernel of one sample, whichever backend runs it (None:
        # the general sequencer).
        self.kernel = sk.sampled_step if self.fused else None
        self.constants = self._constants()
        self.recording = None
        self._layouts = {}  # id(slices) -> (slices, step_packing.Packing)
        thread = (law.c.learning_thread if learner_thread is None
                  else learner_thread)
        # The learner's thread (general sequencer only; None: none), which
        # chains on with the weights' step of the table (H_TLEARN).
        self.prefetch = (LearnerPrefetch(law, self.constants[-2][sk.H_TLEARN])
                         if thread and not self.fused and applies(law)
                         else None)
        # The chain step (one numba call) where it applies, and its
        # buffer for the thread's learner step.
        self.chain = (chain is not False and not self.fused
                      and chain_unsupported(law) is None)
        self.ahead_buffer = np.zeros(law.num_weights + 1)
        self._c = None
        if hw.implementation == "c":
            from chop_drake.codegen import host_step

            self._c = host_step(self, hw.build_dir)

    def _constants(self):
        """The kernel's arguments after (state, inp, out), in order."""
        law, hw, n, dt = self.law, self.hardware, self.n, self.dtype
        model, c = law.model, law.c
        lo, hi, chi1, chi2 = self.limits()
        levels = 2.0**hw.pwm_bits - 1.0 if hw.pwm_bits > 0 else 1.0
        table = np.zeros(sk.hw_size(n))
        scale = hw.rad_per_count
        table[[sk.H_T, sk.H_SCALE, sk.H_VSCALE]] = (
            self.period, scale, scale / self.period)
        table[sk.H_TLEARN] = self.learning_period * self.period
        table[sk.H_UNTIL] = learning_stop(c.learning_until, self.period)
        table[sk.H_FREEZE] = c.learning_freeze_residual or 0.0
        # The clip in the step's precision, rounded inward: float32(-0.8)
        # is below -0.8, and a clip there would leave the bound.
        clip1, clip2 = (inward(x, dt, toward) for x, toward in (
            (chi1, np.inf), (chi2, -np.inf)))
        for unit, values in ((sk.B_LO, lo), (sk.B_HI, hi), (sk.B_CHI1, clip1),
                             (sk.B_CHI2, clip2),
                             (sk.B_DUTY, levels / (chi2 - chi1))):
            table[sk.H_BLOCKS + unit * n:sk.H_BLOCKS + (unit + 1) * n] = values
        flags = np.zeros(sk.HF_SIZE, dtype=np.int64)
        flags[[sk.HF_FD, sk.HF_DELAY, sk.HF_PWM, sk.HF_OBSERVER,
               sk.HF_COMPENSATE, sk.HF_LEARN, sk.HF_EVERY, sk.HF_UNTIL,
               sk.HF_FREEZE]] = (
            hw.finite_difference, self.delay, hw.pwm_bits > 0,
            self.gains is not None, self.compensate, c.learning != "off",
            self.learning_period, c.learning_until is not None,
            c.learning_freeze_residual is not None)
        Gc, cst, lflags, Zx, AZx, cs, PI, PJ = law._static
        sp, skap = law._no_stack
        arr = lambda x: np.ascontiguousarray(x, dtype=dt)  # noqa: E731
        gains = np.zeros((3, n)) if self.gains is None else self.gains
        # The analytic model's parameters (the fused kernel's dynamics).
        p = arr(model.p) if self.fused else np.zeros(0, dt)
        return (p, arr(model.friction.coeffs),
                float(model.friction.epsilon), cst, lflags, Gc, Zx, AZx, cs,
                PI, PJ, sp, skap, arr(gains), arr(table), flags)

    def limits(self):
        """(lo, hi, chi1, chi2), n each (float64): the tau^a band and the
        clip of the step's table (the hardware's chi, else the model's)."""
        law, hw, n = self.law, self.hardware, self.n
        model, c = law.model, law.c
        chi1 = model.torque_lower if hw.chi1 is None else hw.chi1
        chi2 = model.torque_upper if hw.chi2 is None else hw.chi2
        chi1, chi2 = (np.broadcast_to(np.asarray(x, float), n)
                      for x in (chi1, chi2))
        nu = [np.broadcast_to(np.asarray(x, float), n) for x in (c.nu1, c.nu2)]
        lo, hi = step_band(*tau_a_band(chi1, chi2, nu[0], nu[1], c.tau_a_band),
                           chi1, chi2, law)
        return lo, hi, chi1, chi2

    def layout(self):
        """The step's sizes and the layout of its state, input and output
        vectors (text: the generated C header's comment)."""
        n, nw = self.n, self.law.num_weights
        s, i, o = self.state_size, self.input_size, self.output_size
        hw = self.hardware
        unit = "rad"
        if hw.encoder_counts > 0:
            unit = (f"encoder counts, {hw.encoder_counts} per motor turn x "
                    f"{hw.gear_ratio:g}")
        velocity = ("ignored: on-board differences" if hw.finite_difference
                    else "used")
        return f"""n = {n} joints, nw = {nw} weights, T = {self.period:g} s.

state  ({s}): w ({nw}), psi* ({n}), pending tau_a, tau* ({2 * n}),
            previous position reading ({n}), primed (1),
            held tau_a, tau* ({2 * n}), observer q, v, w ({3 * n}),
            schedule ({sk.SCHEDULE_SIZE}: sample, phase, stopped, runs, last
            residual)
input  ({i}): position ({n}; {unit}),
            velocity ({n}; rad/s, {velocity}),
            delta_ref, delta_ref_dot, delta_ref_ddot ({n} each)
output ({o}): tau_a, tau* (applied), psi*, bellman (2),
            tau (band, sum, clip), pwm ({n} each but bellman)"""

    @property
    def names(self):
        """The kernel's argument names after (state, inp, out)."""
        return ("p", "fcoef", "feps", "cst", "flags", "Gc", "Zx", "AZx",
                "colscale", "PI", "PJ", "stack_psi", "stack_kappa", "gains",
                "hw", "hflags")

    def initial_state(self, weights, psi_star=None):
        """The state vector at t = 0.

        Args:
            weights: the nw weights.
            psi_star: psi* (n), or None for zeros.
        """
        x = np.zeros(self.state_size, dtype=self.dtype)
        x[:self.law.num_weights] = weights
        if psi_star is not None:
            o = sk.state_offsets(self.n, self.law.num_weights)[1]
            x[o:o + self.n] = psi_star
        return x

    def sensed_input(self, x, qr, qdr, qddr):
        """The input vector from the sensed [q; v] (radians, rad/s) and
        the reference: q in encoder counts when the encoder is quantized
        (the reading is on the grid, so the count is exact).

        Args:
            x: the sensed [q; v] (2n).
            qr, qdr, qddr: the reference (n each).
        """
        n = self.n
        pos = np.asarray(x[:n], dtype=float)
        if self.hardware.encoder_counts > 0:
            pos = np.round(pos / self.hardware.rad_per_count)
        return np.concatenate([pos, x[n:2 * n], qr, qdr, qddr]).astype(
            self.dtype)

    def run(self, state, inp, Gc=None, stack=None):
        """One sample: (new_state, output); the arguments are not
        modified (and recorded when ``recording`` is a list).

        Args:
            state: the step's state (state_size values).
            inp: its input (input_size values).
            Gc, stack: the general sequencer's adapted input gain and
                recorded stack (:func:`step_general.general_step`).
        """
        return self._run(state, inp, Gc, stack)[:2]

    def _run(self, state, inp, Gc, stack):
        """run(), and the general sequencer's (LawStep, qr, qdr) (None
        for the fused kernel)."""
        if np.size(state) != self.state_size or np.size(inp) != (
                self.input_size):
            # numba does not check indices: a short vector would be
            # written past its end.
            raise ValueError(f"the step takes a state of {self.state_size} "
                             f"and an input of {self.input_size} values, got "
                             f"{np.size(state)} and {np.size(inp)}")
        if self.fused and (Gc is not None or stack is not None):
            raise ValueError("the fused kernel has no theta input or "
                             "recorded stack")
        extra = None
        if self._c is not None:
            new, out = self._c.step(state, inp)
        else:
            new = np.array(state, dtype=self.dtype).reshape(-1)
            inp = np.ascontiguousarray(inp, dtype=self.dtype).reshape(-1)
            out = np.empty(self.output_size, dtype=self.dtype)
            if self.fused:
                self.kernel(new, inp, out, *self.constants)
            elif (self.chain and Gc is None and stack is None
                  and self.law.model.chain_tables is not None):
                chain_sample(self, new, inp, out)
            else:
                extra = general_step(self, new, inp, out, Gc, stack)
        if self.recording is not None:
            self.recording.append((np.array(state, self.dtype),
                                   np.array(inp, self.dtype), out.copy()))
        return new, out, extra

    def advance(self, xd, slices, x, qr, qdr, qddr, sample=0, Gc=None,
                stack=None):
        """DiscreteChoc's packed discrete state after one sample, and the
        general sequencer's (LawStep, qr, qdr) (None for the fused kernel).

        Args:
            xd: the packed state (DiscreteChoc.get_packed_state).
            slices: DiscreteChoc's group slices (with "memory", and
                "observer" when the observer is on).
            x, qr, qdr, qddr: the sensed state and the reference.
            sample: the sample's index (the step's schedule block).
            Gc, stack: as for :meth:`run`.
        """
        xd = np.asarray(xd, dtype=float)
        g = self._gather(slices)
        state = np.empty(self.state_size)
        state[:g.held_end] = xd[g.state_from]
        if g.observer is not None:
            state[g.held_end:g.sched] = xd[g.observer]
        else:
            state[g.held_end:g.sched] = 0.0
        schedule = xd[g.schedule]
        state[g.sched:] = (sample, sample % self.learning_period,
                           schedule[0], schedule[1], xd[g.residual])
        new, out, extra = self._run(
            state, self.sensed_input(x, qr, qdr, qddr), Gc, stack)
        xn = xd.copy()
        xn[g.state_to] = new[g.state_back]
        xn[g.out_to] = out[g.out_back]
        return xn, extra

    def _gather(self, slices):
        """:func:`step_packing.packing` of DiscreteChoc's group
        ``slices`` (cached per slices dict)."""
        cached = self._layouts.get(id(slices))
        if cached is None or cached[0] is not slices:
            cached = (slices, packing(slices, self.n, self.law.num_weights,
                                      self.gains is not None))
            self._layouts[id(slices)] = cached
        return cached[1]


def learning_stop(until, period):
    """The first sample index at which ``learning_until`` (s, or None)
    stops the learner: the smallest k with not k T < until - 1e-12, as a
    float (exact in float32 below 2^24); 0 for
    None (unused).

    Args:
        until: choc.learning_until.
        period: T (s).
    """
    if until is None:
        return 0.0
    k = max(int(math.floor((until - 1e-12) / period)) - 1, 0)
    while k * period < until - 1e-12:
        k += 1
    return float(k)
