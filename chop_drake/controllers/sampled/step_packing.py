"""How :meth:`SampledStep.advance` maps DiscreteChoc's packed discrete
state to the step's state vector and back: index arrays, computed once per
group layout, so that a sample moves its numbers with a few fancy-indexed
copies instead of a concatenation of every group.

The step's state (:func:`step_layout.state_offsets`) is [w, psi*, pending
tau^a and tau*, previous position, primed, held tau^a and tau*, observer,
schedule]; the packed state is DiscreteChoc's groups (``weights``,
``psi_star``, ``tau_a``, ``tau_star``, ``bellman_error``, ``pending``,
``stack``, ``observer``, ``schedule``, ``memory``) in their own order.
"""

import dataclasses

import numpy as np

from chop_drake.controllers.sampled import step_kernel as sk


@dataclasses.dataclass(frozen=True)
class Packing:
    """The index arrays of one group layout."""

    state_from: np.ndarray  # packed -> state[:held_end] (w ... held tau*)
    held_end: int  # where the observer block starts in the state
    observer: np.ndarray  # packed observer, or None (zeros in the state)
    sched: int  # where the schedule block starts in the state
    schedule: np.ndarray  # packed [stopped, runs]
    residual: int  # packed index of the stack's rms residual
    state_to: np.ndarray  # packed indices written from the new state
    state_back: np.ndarray  # ... taken at these state indices
    out_to: np.ndarray  # packed tau_a, tau*, bellman_error
    out_back: np.ndarray  # ... taken at these output indices


def packing(slices, n, nw, observer):
    """The Packing of DiscreteChoc's group ``slices`` for n joints and nw
    weights (``observer``: whether the observer group exists)."""
    o = sk.state_offsets(n, nw)
    s = o[7]

    def idx(*names):
        return np.concatenate([np.arange(slices[k].start, slices[k].stop)
                               for k in names]).astype(np.intp)

    def span(a, b):
        return np.arange(a, b, dtype=np.intp)

    body = ("weights", "psi_star", "pending", "memory")
    to, back = [idx(*body)], [span(0, nw), span(o[1], o[2]),
                              span(o[2], o[3]), span(o[3], o[5])]
    if observer:
        to.append(idx("observer"))
        back.append(span(o[6], o[7]))
    start = slices["schedule"].start
    to.append(np.array([start, start + 1], dtype=np.intp))
    back.append(np.array([s + sk.SC_STOPPED, s + sk.SC_RUNS], dtype=np.intp))
    return Packing(
        state_from=idx(*body, "tau_a", "tau_star"), held_end=o[6],
        observer=idx("observer") if observer else None, sched=s,
        schedule=idx("schedule"),
        residual=slices["bellman_error"].start + 1,
        state_to=np.concatenate(to), state_back=np.concatenate(back),
        out_to=idx("tau_a", "tau_star", "bellman_error"),
        out_back=np.concatenate([span(0, 2 * n),
                                 span(3 * n, 3 * n + 2)]))


__all__ = ["Packing", "packing"]
