"""The Gauss-Newton learner's next step, computed ahead in a second thread
(``choc.learning_thread``).

The learner's w_dot is a function of the weights alone: its extrapolation
states are fixed, and its input gain is the critic pose's (critic_pose
"reference"), not the current state's. So once a learner sample has
updated the weights, the next learner sample's w_dot is known in
principle, and a thread can compute it while the control loop runs the
samples in between (or, in a simulation, while Drake integrates the
plant). The numba kernel releases the GIL, so on two cores the two run at
once. When the next learner sample comes, :meth:`LearnerPrefetch.take`
returns the thread's result if it was computed for exactly that sample's
weights (and input gain), waiting for it if it is not finished, and
nothing otherwise; the caller then evaluates the learner itself. Either
way the sample's numbers are the same, bit for bit: the thread runs the
same kernel call on the same arrays.

It applies only where w_dot depends on the weights alone: the
Gauss-Newton learner (``learning: gauss_newton``), without
``psi_star_dot`` (whose d/dt psi* reads the same evaluation's w_dot) and
with ``critic_pose: reference``. The adaptive CHOC's input gain changes
at every sample with its estimate, so its lookups miss (and the caller
evaluates, as without the thread).
"""

import concurrent.futures

import numpy as np

from chop_drake.controllers.choc.gauss_newton import gauss_newton_rate
from chop_drake.controllers.choc.law_step import _as

# One worker thread per process, shared by every LearnerPrefetch: a
# campaign worker builds one diagram after another, and each would
# otherwise leave an idle thread behind.
_POOL = []


def _pool():
    if not _POOL:
        _POOL.append(concurrent.futures.ThreadPoolExecutor(
            max_workers=1, thread_name_prefix="choc-learner"))
    return _POOL[0]


def learner_rate(law, w, Gc=None):
    """(w_dot, relative rms residual) of ``law``'s Gauss-Newton learner at
    weights w, with the critic pose's input gain (``Gc``: an adapted one,
    see ChocLaw.adapt): what ChocLaw.evaluate computes at a learner
    sample."""
    G0, cst, flags, Zx, AZx, cs, PI, PJ = law.kernel_constants
    dt = law.dtype
    wdot = np.empty(law.num_weights, dt)
    residual = gauss_newton_rate(_as(w, dt), G0 if Gc is None else _as(Gc, dt),
                                 cst, flags, Zx, AZx, cs, PI, PJ, law.n, wdot)
    return wdot, residual


def applies(law):
    """Whether ``law``'s learner step depends on the weights alone (and
    the critic pose's input gain)."""
    c = law.c
    return (c.learning == "gauss_newton" and not c.psi_star_dot
            and c.critic_pose != "current")


class LearnerPrefetch:
    """One learner step computed ahead, in the process's learner thread.

    Args:
        law: the ChocLaw whose learner runs (:func:`applies` must hold).
    """

    def __init__(self, law):
        if not applies(law):
            raise ValueError("the learner's step depends on more than the "
                             "weights: no step can be computed ahead")
        self._law = law
        # (key, future) of the pending step, read and replaced as one
        # (a diagram simulated from two Python threads shares it).
        self._pending = None
        # Lookups answered by the thread, and those it had not computed.
        self.hits = 0
        self.misses = 0

    @staticmethod
    def _key_of(w, Gc):
        return (np.asarray(w).tobytes(),
                None if Gc is None else np.asarray(Gc).tobytes())

    def submit(self, w, Gc=None):
        """Starts computing the learner's step at weights w (a copy is
        taken); a request for the pending weights is not repeated."""
        key = self._key_of(w, Gc)
        pending = self._pending
        if pending is not None and pending[0] == key:
            return
        w = np.array(w, copy=True)
        Gc = None if Gc is None else np.array(Gc, copy=True)
        self._pending = (key, _pool().submit(learner_rate, self._law, w, Gc))

    def take(self, w, Gc=None):
        """(w_dot, residual) computed ahead for exactly these weights and
        input gain (waiting for the thread if needed), or None."""
        pending = self._pending
        if pending is None or self._key_of(w, Gc) != pending[0]:
            self.misses += 1
            return None
        self.hits += 1
        return pending[1].result()

    def __getstate__(self):
        # A pending computation does not pickle: a copy starts without one.
        state = dict(self.__dict__)
        state["_pending"] = None
        return state
