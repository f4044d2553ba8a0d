"""One sample of the sampled CHOC for every RobotModel: the stages of the
fused kernel (:func:`step_kernel.sampled_step`), on its vectors, sequenced
from Python with the model's own dynamics between them.

numba cannot call a MultibodyPlant, so where the fused kernel evaluates the
analytic Scorbot's ``dynamics_into``, :func:`general_step` evaluates
``model.dynamics(q, v)`` and hands H, h to the same stage kernels
(:mod:`step_stages`). The law is :meth:`ChocLaw.evaluate` with that H,
which runs :func:`choc_kernels.evaluate` (the fused kernel's call) and also
takes what the fused kernel does not: the paper learner's recorded stack
(its (Psi, kappa) rows), the adaptive CHOC's input gain ``Gc`` and the
F_psi term of fpsi other than pd. With the step's ``prefetch`` (a
:class:`~chop_drake.controllers.choc.prefetch.LearnerPrefetch`), each
learner sample hands its updated weights to the learner's thread and the
next one takes the step computed there.
"""

import numpy as np

from chop_drake.controllers.choc.law_step import _as
from chop_drake.controllers.sampled.step_kernel import drive, sense
from chop_drake.controllers.sampled.step_layout import (
    HF_COMPENSATE,
    HF_OBSERVER,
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


def general_step(step, state, inp, out, Gc=None, stack=None):
    """One control sample of ``step.law`` on any RobotModel: advances
    ``state`` in place and fills ``out`` (the fused kernel's vectors).

    Args:
        step: a :class:`~chop_drake.controllers.sampled.step.SampledStep`
            (its law, constants and options).
        state, inp, out: the step's vectors (its dtype).
        Gc: the learner's input gain for adapted parameters (ChocLaw.adapt),
            or None.
        stack: the paper learner's (Psi rows, kappas), or None.

    Returns:
        (the law's LawStep, the reference (qr, qdr) the law was evaluated
        at: the one predicted for t_k+1 with the delay compensation).
    """
    law = step.law
    model, n, nw, dt = law.model, law.n, law.num_weights, law.dtype
    fcoef, feps, gains, hw, hflags = (step.constants[1], step.constants[2],
                                      *step.constants[-3:])

    def dynamics(q, v):
        H, h = model.dynamics(q.astype(float), v.astype(float))
        return _as(H, dt), _as(h, dt)

    q, v = np.empty(n, dt), np.empty(n, dt)
    sense(state, inp, hw, hflags, n, nw, q, v)
    _, _, i_qr, i_qdr, i_qddr, _ = input_offsets(n)
    qr, qdr = inp[i_qr:i_qr + n].copy(), inp[i_qdr:i_qdr + n].copy()
    qddr = inp[i_qddr:i_qddr + n]
    if hflags[HF_OBSERVER] != 0:
        _, _, _, _, _, _, s_obs, s_sched, _ = state_offsets(n, nw)
        H, h = (np.empty((n, n), dt), np.empty(n, dt))  # unread at sample 0
        if state[s_sched + SC_SAMPLE] > 0.0:  # the observer's last (q, v)
            H, h = dynamics(state[s_obs:s_obs + n],
                            state[s_obs + n:s_obs + 2 * n])
        observe(state, H, h, fcoef, feps, gains, hw, n, nw, q, v)
    if hflags[HF_COMPENSATE] != 0:
        H, h = dynamics(q, v)
        compensate(state, H, h, fcoef, feps, hw, hflags, n, nw, q, v, qr, qdr,
                   qddr)
    H, h = dynamics(q, v)
    learn = learner_runs(state, hw, hflags, n, nw)
    prefetch = step.prefetch
    ahead = (prefetch.take(state[:nw], Gc) if learn and prefetch is not None
             else None)
    s = law.evaluate(q, v, qr, qdr, state[:nw], ps=state[nw:nw + n],
                     learn=learn != 0 and ahead is None, stack=stack, H=H,
                     Gc=Gc)
    if ahead is not None:
        s.set_learner(*ahead)
    ta = law.tau_a(q, v, qr, qdr, qddr, s.mu[n:], s.psi_star_dot, s.fex,
                   dynamics=(H, h))
    advance_state(state, out, s.packed, ta, learn, hw, hflags, n, nw)
    drive(out, hw, hflags, n)
    if learn and prefetch is not None:
        # The weights the next learner sample will find (unless the
        # schedule stops it first).
        prefetch.submit(state[:nw], Gc)
    return s, qr, qdr
