"""One sample of the sampled CHOC on a serial chain of revolute joints, as
ONE numba call: the stages of :mod:`step_stages` with the chain's own
dynamics kernel (:func:`~chop_drake.systems.arms.chain.chain_dynamics`)
between them.

:func:`step_general.general_step` sequences the same stages from Python
with ``model.dynamics`` between them, which costs a dozen calls from
Python per sample (about 100 us of the 1 kHz Panda sample, against 20 us
of arithmetic). A MultibodyModel whose plant is such a chain
(``model.chain_tables``) has its H(q) and C v + G + F in a numba kernel
(:func:`~chop_drake.systems.arms.chain.chain_model_dynamics`, the
model's own), so
the whole sample can be one call, in the order of
:func:`step_kernel.sampled_step` (the analytic Scorbot's fused kernel):
sense, observe, compensate, the dynamics, the law
(:func:`choc_kernels.evaluate`), tau^a (eq 10), the state's advance and
the drive. The one difference is the learner's step: with ``ahead_on``
the sample takes ``ahead`` ([w_dot (nw), relative residual], computed by
the learner's thread for exactly these weights, see
:mod:`~chop_drake.controllers.choc.prefetch`) in place of evaluating the
learner, as :meth:`LawStep.set_learner` does on the general path.

:class:`~chop_drake.controllers.sampled.step.SampledStep` runs it for a
float64 law with ``fpsi: pd`` on such a chain, without an adapted input
gain or a recorded stack (:func:`chain_unsupported` says why not
otherwise); the numbers are those of the general path to round-off (the
same kernels in the same order; tests/test_step_chain.py).
"""

import numpy as np

from chop_drake.controllers.choc.kernels import evaluate, output_offsets, tau_a
from chop_drake.controllers.sampled.step_kernel import drive, sense
from chop_drake.controllers.sampled.step_layout import (
    HF_COMPENSATE,
    HF_OBSERVER,
    IN_BLOCKS,
    SC_SAMPLE,
    input_offsets,
    state_offsets,
)
from chop_drake.controllers.sampled.step_stages import (
    advance_state,
    compensate,
    learner_runs,
    observe,
)
from chop_drake.jit import njit
from chop_drake.systems.arms.chain import chain_model_dynamics


def chain_unsupported(law, Gc=None, stack=None):
    """Why :func:`chain_step` cannot run ``law``'s sample (a string), or
    None.

    Args:
        law: a ChocLaw.
        Gc, stack: the sample's adapted input gain and recorded stack.
    """
    tables = getattr(law.model, "chain_tables", None)
    if tables is None:
        return f"{law.model.name} is not a serial chain of revolute joints"
    if law.dtype != np.float64:
        return "the chain kernels are float64"
    if law.c.fpsi != "pd":
        return f"choc.fpsi = {law.c.fpsi!r}"
    if Gc is not None or stack is not None:
        return "an adapted input gain or a recorded stack"
    return None


@njit
def chain_step(state, inp, out, tables, fcoef, feps, cst, flags, Gc, Zx,
               AZx, colscale, PI, PJ, stack_psi, stack_kappa, gains, hw,
               hflags, ahead, ahead_on):
    """One control sample: advances ``state`` in place and fills ``out``
    (the layouts of :mod:`step_kernel`); returns 1 if the learner's step
    was taken at this sample (evaluated or from ``ahead``), else 0.

    Args:
        state, inp, out: the step's vectors (float64).
        tables: the chain's (E, p, axis, mass, mc, Io, g, reflected)
            (``MultibodyModel.chain_tables``).
        fcoef, feps: the friction coefficients and smoothing.
        cst, flags, Gc, Zx, AZx, colscale, PI, PJ: the law's constants.
        stack_psi, stack_kappa: empty (no recorded stack).
        gains, hw, hflags: the observer's gains, the hardware table and
            the options (as for :func:`step_kernel.sampled_step`).
        ahead: [w_dot (nw), relative residual] of the learner at these
            weights, used when ``ahead_on`` and the learner runs.
        ahead_on: whether ``ahead`` holds that step.
    """
    n = inp.shape[0] // IN_BLOCKS
    nw = colscale.shape[0]
    s_w, s_ps, _, _, _, _, s_obs, s_sched, _ = state_offsets(n, nw)
    _, _, i_qr, i_qdr, i_qddr, _ = input_offsets(n)
    _, o_mu, _, o_wdot, o_psd, o_b, _, _, size = output_offsets(n)
    q = np.empty(n)
    v = np.empty(n)
    sense(state, inp, hw, hflags, n, nw, q, v)
    qr = inp[i_qr:i_qr + n].copy()
    qdr = inp[i_qdr:i_qdr + n].copy()
    qddr = inp[i_qddr:i_qddr + n]
    H = np.empty((n, n))
    h = np.empty(n)
    if hflags[HF_OBSERVER] != 0:
        if state[s_sched + SC_SAMPLE] > 0.0:  # the observer's last (q, v)
            chain_model_dynamics(state[s_obs:s_obs + n].copy(),
                      state[s_obs + n:s_obs + 2 * n].copy(), tables, fcoef,
                      feps, H, h)
        observe(state, H, h, fcoef, feps, gains, hw, n, nw, q, v)
    if hflags[HF_COMPENSATE] != 0:
        chain_model_dynamics(q, v, tables, fcoef, feps, H, h)
        compensate(state, H, h, fcoef, feps, hw, hflags, n, nw, q, v, qr, qdr,
                   qddr)
    chain_model_dynamics(q, v, tables, fcoef, feps, H, h)
    fex = np.zeros(n)
    law = np.empty(size)
    learn = learner_runs(state, hw, hflags, n, nw)
    evaluate(q, v, qr, qdr, state[s_w:s_w + nw], state[s_ps:s_ps + n], True,
             learn != 0 and not ahead_on, H, Gc, fex, cst, flags, Zx, AZx,
             colscale, PI, PJ, stack_psi, stack_kappa, law)
    if learn != 0 and ahead_on:
        for k in range(nw):
            law[o_wdot + k] = ahead[k]
        law[o_b + 1] = ahead[nw]
    ta = np.empty(n)
    tau_a(q, v, qr, qdr, qddr, law[o_mu + n:o_mu + 2 * n],
          law[o_psd:o_psd + n], H, h, fex, fcoef, feps, cst, flags, ta)
    advance_state(state, out, law, ta, learn, hw, hflags, n, nw)
    drive(out, hw, hflags, n)
    return learn


def chain_sample(step, state, inp, out):
    """One sample of ``step`` (a SampledStep whose law
    :func:`chain_unsupported` accepts) by :func:`chain_step`, with the
    learner's thread (``step.prefetch``) as on the general path: a
    learner sample takes the thread's step when it was computed for these
    weights, and hands the thread the weights it leaves.

    Args:
        step: the SampledStep.
        state, inp, out: its vectors (float64; ``state`` advanced in
            place, ``out`` filled).
    """
    law = step.law
    nw = law.num_weights
    (_, fcoef, feps, cst, flags, Gc, Zx, AZx, cs, PI, PJ, sp, skap, gains,
     hw, hflags) = step.constants
    prefetch = step.prefetch
    ahead, ahead_on = step.ahead_buffer, False
    if prefetch is not None and learner_runs(state, hw, hflags, law.n, nw):
        taken = prefetch.take(state[:nw])
        if taken is not None:
            ahead[:nw], ahead[nw] = taken
            ahead_on = True
    learn = chain_step(state, inp, out, law.model.chain_tables, fcoef, feps,
                       cst, flags, Gc, Zx, AZx, cs, PI, PJ, sp, skap, gains,
                       hw, hflags, ahead, ahead_on)
    if learn and prefetch is not None:
        prefetch.submit(state[:nw])
