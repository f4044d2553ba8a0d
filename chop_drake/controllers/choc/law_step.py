"""What one evaluation of the CHOC law returns (:class:`LawStep`, views
into the kernel's packed output), and the array helpers of
:class:`~chop_drake.controllers.choc.law.ChocLaw`."""

import numpy as np


class LawStep:
    """One evaluation of the law: views into the kernel's packed output."""

    __slots__ = ("packed", "H", "fex", "_o")

    def __init__(self, packed, offsets, H, fex):
        self.packed, self._o, self.H, self.fex = packed, offsets, H, fex

    def _get(self, a, b):
        return self.packed[self._o[a]:self._o[b]]

    Z = property(lambda s: s._get(0, 1))  # [e_delta; e_psi]
    mu = property(lambda s: s._get(1, 2))  # [psi*; tau*], eq 35
    d_hat = property(lambda s: s._get(2, 3))  # eq 36
    wdot = property(lambda s: s._get(3, 4))  # weight rate
    psi_star_dot = property(lambda s: s._get(4, 5))
    bellman = property(lambda s: s._get(5, 6))  # [eq 37 at Z, stack rms]
    Psi = property(lambda s: s._get(6, 7))  # eq 39
    kappa = property(lambda s: float(s.packed[s._o[7]]))  # eq 39

    def set_learner(self, wdot, residual):
        """Writes a learner step computed elsewhere (prefetch.learner_rate)
        where the evaluation's learner would have: w_dot and bellman[1]."""
        self.packed[self._o[3]:self._o[4]] = wdot
        self.packed[self._o[5] + 1] = residual


def _vector(value, size, name):
    """A per-joint (size n) or per-state (size 2n) gain from a scalar, from
    two numbers (2n: the e_delta and the e_psi blocks) or from ``size``."""
    x = np.asarray(value, dtype=float).reshape(-1)
    if x.size == 1:
        return np.full(size, x[0])
    if x.size == 2 and size % 2 == 0 and size > 2:
        return np.repeat(x, size // 2)
    if x.size != size:
        raise ValueError(f"choc.{name}: {x.size} entries, need {size}")
    return x


def _as_all(xs, dtype):
    """:func:`_as` of each of ``xs`` (a list)."""
    return [x if type(x) is np.ndarray and x.dtype == dtype
            and x.flags.c_contiguous else np.ascontiguousarray(x, dtype=dtype)
            for x in xs]


def _as(x, dtype):
    """x as a contiguous array of ``dtype`` (no copy when it already is)."""
    if (type(x) is np.ndarray and x.dtype == dtype
            and x.flags.c_contiguous):
        return x
    return np.ascontiguousarray(x, dtype=dtype)
