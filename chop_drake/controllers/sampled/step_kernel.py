"""One sample of the zoh CHOC on the analytic Scorbot, as ONE kernel: the
stages of :mod:`step_stages` fused with the Scorbot's analytic model.

:func:`sampled_step` is the whole control step that the STM32F407 runs
every T: the hardware-facing input scaling, the velocity estimate, the
nominal model (eqs 53-56), the law (:func:`choc_kernels.evaluate`: psi* by
Newton, the policy, the learner), tau^a (eq 10), the one-sample delay, the
Remark 3 band, the eq 4 clip and the PWM output scaling. It is composed
only of calls into the formula kernels, so :class:`DiscreteChoc` (numba,
float64 or float32) and the generated C (:mod:`chop_drake.codegen`) run
one source. The stages take the nominal model as arrays (H, h): here the
Scorbot's ``dynamics_into`` evaluates them between the stages; for every
other RobotModel :func:`step_general.general_step` calls the same stages
on the same vectors with ``model.dynamics``.

Vectors, for n joints and nw weights (offsets: :func:`state_offsets`,
:func:`input_offsets`, :func:`output_offsets_step`):

- state: [w (nw), psi* (n), pending tau^a, tau* (2n), the previous
  position reading (n), primed (1: a previous reading exists), the held
  tau^a, tau* (2n: the applied ones of the last sample), the observer's
  [q, v, w] (3n), the schedule (5: the sample's index, its phase in the
  learner's period, the learner stopped (0/1), the learner's runs, its
  last relative residual)];
- input: [position (n), velocity (n), delta_ref, delta_ref_dot,
  delta_ref_ddot (n each)]. The position is in encoder counts when
  ``hw[H_SCALE]`` is rad per count (1: radians). With HF_FD the velocity
  input is ignored: v = (p_k - p_{k-1}) * hw[H_VSCALE] on the counts
  themselves (an exact integer difference, then one rounding), 0 at the
  first sample, as the encoder timer of the MCU gives it;
- output: [tau^a, tau* (the applied ones: after the delay), psi*,
  bellman (2), tau (band, sum, clip), pwm (n)]. pwm is the driver's level
  k in [0, 2^bits - 1], tau ~ chi1 + k lsb (HF_PWM; the PwmQuantizer's
  model), else the unquantized (tau - chi1) / (chi2 - chi1).

``hw`` packs T, the scales, the learner's step and schedule limits and the
band and clip bounds (the ``H_*`` offsets below), ``hflags`` the options
(``HF_*``), ``gains`` the velocity observer's 3 x n gains.

The sampled CHOC's options (:mod:`chop_drake.controllers.sampled.kernels`
has their formulas;
:class:`~chop_drake.controllers.sampled.discrete.DiscreteChoc` describes
them): HF_OBSERVER replaces the sensed (q, v) by the velocity observer's,
HF_COMPENSATE evaluates the law at the state and reference predicted for
t_k+1, and the learner runs every HF_EVERY-th sample, while
the sample's index is below hw[H_UNTIL] (HF_UNTIL) and until its residual
falls below hw[H_FREEZE] (HF_FREEZE). The sample's index is a float: exact
up to 2^24 samples (46 h at 10 ms) in float32.
"""

import numpy as np

from chop_drake.controllers.choc.kernels import evaluate, output_offsets, tau_a
from chop_drake.controllers.sampled.step_layout import (  # noqa: F401 (the layout)
    B_CHI1,
    B_CHI2,
    B_DUTY,
    B_HI,
    B_LO,
    H_BLOCKS,
    H_FREEZE,
    H_SCALE,
    H_T,
    H_TLEARN,
    H_UNITS,
    H_UNTIL,
    H_VSCALE,
    HF_COMPENSATE,
    HF_DELAY,
    HF_EVERY,
    HF_FD,
    HF_FREEZE,
    HF_LEARN,
    HF_OBSERVER,
    HF_PWM,
    HF_SIZE,
    HF_UNTIL,
    IN_BLOCKS,
    SC_PHASE,
    SC_RESIDUAL,
    SC_RUNS,
    SC_SAMPLE,
    SC_STOPPED,
    SCHEDULE_SIZE,
    hw_size,
    input_offsets,
    output_offsets_step,
    state_offsets,
)
from chop_drake.controllers.sampled.step_stages import (
    advance_state,
    compensate,
    learner_runs,
    observe,
)
from chop_drake.jit import njit
from chop_drake.systems.arms.scorbot import dynamics_into


@njit
def sense(state, inp, hw, hflags, n, nw, q, v):
    """The state estimate (q, v) from the input; updates the reading memory
    of the finite difference.

    Args:
        state, inp: the step's vectors.
        hw, hflags: the hardware table and options.
        n, nw: joints and weights.
        q, v: written (n each).
    """
    o = state_offsets(n, nw)
    s_prev, s_primed = o[3], o[4]
    _, i_vel, _, _, _, _ = input_offsets(n)
    scale = hw[H_SCALE]
    for i in range(n):
        pos = inp[i]
        q[i] = pos * scale
        if hflags[HF_FD] != 0:
            if state[s_primed] > 0.0:
                v[i] = (pos - state[s_prev + i]) * hw[H_VSCALE]
            else:
                v[i] = 0.0
            state[s_prev + i] = pos
        else:
            v[i] = inp[i_vel + i]
    state[s_primed] = 1.0


@njit
def drive(out, hw, hflags, n):
    """The Remark 3 band on tau^a, the sum with tau*, the eq 4 clip and the
    PWM level, from the applied tau^a, tau* in ``out``.

    Args:
        out: the step's output (read and written).
        hw, hflags: the hardware table and options.
        n: joints.
    """
    o_ta, o_ts, _, _, o_tau, o_pwm, _ = output_offsets_step(n)
    for i in range(n):
        lo = hw[H_BLOCKS + B_LO * n + i]
        hi = hw[H_BLOCKS + B_HI * n + i]
        chi1 = hw[H_BLOCKS + B_CHI1 * n + i]
        chi2 = hw[H_BLOCKS + B_CHI2 * n + i]
        ta = min(max(out[o_ta + i], lo), hi)
        tau = min(max(ta + out[o_ts + i], chi1), chi2)
        out[o_tau + i] = tau
        level = (tau - chi1) * hw[H_BLOCKS + B_DUTY * n + i]
        if hflags[HF_PWM] != 0:
            level = float(int(level + 0.5))
        out[o_pwm + i] = level


@njit
def sampled_step(state, inp, out, p, fcoef, feps, cst, flags, Gc, Zx, AZx,
                 colscale, PI, PJ, stack_psi, stack_kappa, gains, hw,
                 hflags):
    """One control sample: advances ``state`` in place and fills ``out``
    (layouts in the module docstring).

    Args:
        state, inp, out: the step's vectors.
        p: the Scorbot's parameter vector (ScorbotParams.to_vector()).
        fcoef, feps: the friction coefficients (3 x n) and smoothing.
        cst, flags, Gc, Zx, AZx, colscale, PI, PJ: the law's constants
            (ChocLaw; :func:`choc_kernels.evaluate`).
        stack_psi, stack_kappa: the paper learner's points (may be empty).
        gains: the velocity observer's gains (3 x n; unused without
            HF_OBSERVER).
        hw, hflags: the sample period, scales, bounds and options.
    """
    n = inp.shape[0] // IN_BLOCKS
    nw = colscale.shape[0]
    s_w, s_ps, _, _, _, _, s_obs, s_sched, _ = state_offsets(n, nw)
    _, _, i_qr, i_qdr, i_qddr, _ = input_offsets(n)
    _, o_mu, _, _, o_psd, _, _, _, size = output_offsets(n)
    dt = out.dtype
    q = np.empty(n, dtype=dt)
    v = np.empty(n, dtype=dt)
    sense(state, inp, hw, hflags, n, nw, q, v)
    qr = np.empty(n, dtype=dt)
    qdr = np.empty(n, dtype=dt)
    for i in range(n):
        qr[i] = inp[i_qr + i]
        qdr[i] = inp[i_qdr + i]
    qddr = inp[i_qddr:i_qddr + n]
    # The nominal model H(q), h = C v + G + F, wherever a stage needs it.
    H = np.empty((n, n), dtype=dt)
    h = np.empty(n, dtype=dt)
    if hflags[HF_OBSERVER] != 0:
        if state[s_sched + SC_SAMPLE] > 0.0:  # the observer's last (q, v)
            dynamics_into(state[s_obs:s_obs + n],
                          state[s_obs + n:s_obs + 2 * n], p, fcoef, feps, H,
                          h)
        observe(state, H, h, fcoef, feps, gains, hw, n, nw, q, v)
    if hflags[HF_COMPENSATE] != 0:
        dynamics_into(q, v, p, fcoef, feps, H, h)
        compensate(state, H, h, fcoef, feps, hw, hflags, n, nw, q, v, qr, qdr,
                   qddr)
    dynamics_into(q, v, p, fcoef, feps, H, h)
    fex = np.zeros(n, dtype=dt)
    law = np.empty(size, dtype=dt)
    learn = learner_runs(state, hw, hflags, n, nw)
    evaluate(q, v, qr, qdr, state[s_w:s_w + nw], state[s_ps:s_ps + n], True,
             learn != 0, H, Gc, fex, cst, flags, Zx, AZx, colscale, PI, PJ,
             stack_psi, stack_kappa, law)
    ta = np.empty(n, dtype=dt)
    tau_a(q, v, qr, qdr, qddr, law[o_mu + n:o_mu + 2 * n],
          law[o_psd:o_psd + n], H, h, fex, fcoef, feps, cst, flags, ta)
    advance_state(state, out, law, ta, learn, hw, hflags, n, nw)
    drive(out, hw, hflags, n)
