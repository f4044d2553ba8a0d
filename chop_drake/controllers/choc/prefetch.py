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
same kernel call on the same arrays. Given the weights' step per learner
run, the thread also knows the weights that a learner sample leaves (the
step's own Euler update) and chains on to them without being asked: a
1 kHz loop's learner sample then pays a lookup, not a thread's wake-up.

It applies only where w_dot depends on the weights alone: the
Gauss-Newton learner (``learning: gauss_newton``), without
``psi_star_dot`` (whose d/dt psi* reads the same evaluation's w_dot) and
with ``critic_pose: reference``. The adaptive CHOC's input gain changes
at every sample with its estimate, so its lookups miss (and the caller
evaluates, as without the thread).
"""

import concurrent.futures
import threading
import time

import numpy as np

from chop_drake.controllers.choc.gauss_newton import gauss_newton_rate
from chop_drake.controllers.choc.law_step import _as

# One worker thread per process, shared by every LearnerPrefetch: a
# campaign worker builds one diagram after another, and each would
# otherwise leave an idle thread behind.
_POOL = []
# The LearnerPrefetch whose chain the thread runs (a chain ends when
# another one starts).
_OWNER = [None]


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
    """The learner's steps computed ahead, in the process's learner thread.

    :meth:`submit` hands the thread a learner sample's weights; the thread
    computes their step and publishes it for :meth:`take`. With ``step``
    (the weights' step per learner run, learning_period T) the thread then
    goes on by itself: the weights that sample leaves are w + step w_dot
    (the step's own Euler update, the same two roundings), so it computes
    their step next, up to DEPTH steps ahead of the takes. A loop whose
    learner samples take those steps then calls into the thread no more
    (its :meth:`submit` finds the weights already in hand): the learner
    sample pays a lookup, not a thread's wake-up. A chain ends after
    ``IDLE`` s without a request, or when another LearnerPrefetch of the
    process starts one (one thread serves them all).

    Args:
        law: the ChocLaw whose learner runs (:func:`applies` must hold).
        step: the weights' step per learner run (s), or None (no chain:
            only the submitted weights are computed).
    """

    # How long a chain waits for a take or a submit before it ends (s),
    # how many steps it computes ahead of the takes, and how often it looks
    # for room while they are all in hand (s): a take wakes it only when it
    # leaves none in hand, so a loop's learner sample rarely pays a wake-up.
    # (A chain that idles out also lets the process exit: the executor
    # joins its thread at exit.)
    IDLE = 0.1
    DEPTH = 2
    POLL = 2e-3

    def __init__(self, law, step=None):
        if not applies(law):
            raise ValueError("the learner's step depends on more than the "
                             "weights: no step can be computed ahead")
        self._law = law
        self._step = None if step is None else float(step)
        self._reset()
        # Lookups answered by the thread, and those it had not computed.
        self.hits = 0
        self.misses = 0
        # The jobs that submit() handed over (not chained by the thread).
        self.handed = 0

    def _reset(self):
        # Under _cond: the published steps not yet taken ({key: (w_dot,
        # residual)}, in the chain's order), the weights to compute next
        # (key, w, Gc), the key being computed, and whether a chain runs in
        # the thread.
        self._cond = threading.Condition()
        self._ready = {}
        self._job = self._busy = None
        self._running = False
        self._touched = time.monotonic()

    @staticmethod
    def _key_of(w, Gc):
        return (np.asarray(w).tobytes(),
                None if Gc is None else np.asarray(Gc).tobytes())

    def submit(self, w, Gc=None):
        """Has the thread compute the learner's step at weights w (a copy
        is taken), unless it has it in hand already."""
        key = self._key_of(w, Gc)
        with self._cond:
            if key in self._ready or (self._running and self._coming(key)):
                return
            self._job = (key, np.array(w, copy=True),
                         None if Gc is None else np.array(Gc, copy=True))
            self._ready.clear()
            self.handed += 1
            self._touched = time.monotonic()
            start, self._running = not self._running, True
            self._cond.notify_all()
        previous, _OWNER[0] = _OWNER[0], self
        if previous is not None and previous is not self:
            with previous._cond:  # its chain ends at once
                previous._cond.notify_all()
        if start:
            _pool().submit(self._chain)

    def take(self, w, Gc=None):
        """(w_dot, residual) computed ahead for exactly these weights and
        input gain (waiting for the thread if it is computing them), or
        None."""
        key = self._key_of(w, Gc)
        with self._cond:
            while (self._running and self._coming(key)
                   and key not in self._ready):
                self._cond.wait()
            result = self._ready.pop(key, None)
            if result is None:
                self.misses += 1
                return None
            self.hits += 1
            self._touched = time.monotonic()
            if not self._ready:
                self._cond.notify_all()  # none left in hand: chain on now
            return result

    def _coming(self, key):
        """Whether the chain is computing, or computes next, ``key``
        (under _cond)."""
        return self._busy == key or (self._job is not None
                                     and self._job[0] == key)

    def _chain(self):
        """The thread's loop: compute the job, publish it, chain on while
        fewer than DEPTH steps wait to be taken."""
        while True:
            with self._cond:
                while (_OWNER[0] is self
                       and time.monotonic() - self._touched < self.IDLE
                       and (self._job is None
                            or len(self._ready) >= self.DEPTH)):
                    self._cond.wait(self.POLL)
                if (_OWNER[0] is not self or self._job is None
                        or len(self._ready) >= self.DEPTH):
                    self._running = False
                    self._cond.notify_all()
                    return
                key, w, Gc = self._job
                self._job, self._busy = None, key
            try:
                result = learner_rate(self._law, w, Gc)
            except BaseException:
                # The chain ends; take() misses, and the caller's own
                # evaluation meets the same error in its own thread.
                with self._cond:
                    self._busy, self._running = None, False
                    self._cond.notify_all()
                raise
            nxt = None
            if self._step is not None:
                w_next = w + self._step * result[0]
                nxt = (self._key_of(w_next, Gc), w_next, Gc)
                if nxt[0] == key:
                    # The step rounds away (float32 weights at rest): the
                    # weights are their own next ones, and this result
                    # answers them; chaining on would recompute it forever
                    # while take() waited for it to be done.
                    nxt = None
            with self._cond:
                self._busy = None
                self._ready[key] = result
                if self._job is None:
                    self._job = nxt
                self._cond.notify_all()

    def __getstate__(self):
        # The thread's state does not pickle: a copy starts without it.
        state = dict(self.__dict__)
        for name in ("_cond", "_ready", "_job", "_busy", "_running"):
            state.pop(name)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._reset()
