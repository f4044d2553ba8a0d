"""What serve feeds its controller for the samples whose status never came.

A status lost on the wire, or one superseded because serve was late (two
statuses pending: the newest is answered), leaves a gap in the sample
indices. The sampled CHOC steps at every sample; crossing the gap with a
status it did not get (the one before the gap, or the one after it) makes
it see the arm stand still for a period, or jump ahead of its reference:
measured on the Scorbot at 100 Hz, one lost status at t = 1.5 s made a
2.8e-4 rad transient against 2.9e-7 rad without it.

Serve knows the statuses on both sides of the gap, positions and
velocities: the samples between them are bridged with the cubic Hermite
interpolant of each joint (exact for a motion that is cubic in time
across the gap), and the controller steps through them as it would have
with the statuses.
"""

import numpy as np


def hermite_bridge(x0, x1, n, duration, s):
    """The state [q; v] at time ``s`` into a gap of ``duration`` seconds
    between the states ``x0`` (at 0) and ``x1`` (at ``duration``), of
    ``n`` joints each: per joint, the cubic with the given positions and
    velocities at both ends."""
    x0, x1 = np.asarray(x0, dtype=float), np.asarray(x1, dtype=float)
    if not duration > 0.0:
        raise ValueError(f"a gap of {duration!r} s")
    q0, v0, q1, v1 = x0[:n], x0[n:], x1[:n], x1[n:]
    u = s / duration
    # The Hermite basis on [0, 1] and its derivatives (per unit of u).
    h00, h10 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u
    h01, h11 = -2 * u**3 + 3 * u**2, u**3 - u**2
    d00, d10 = 6 * u**2 - 6 * u, 3 * u**2 - 4 * u + 1
    d01, d11 = -6 * u**2 + 6 * u, 3 * u**2 - 2 * u
    q = h00 * q0 + h10 * duration * v0 + h01 * q1 + h11 * duration * v1
    v = (d00 * q0 + d01 * q1) / duration + d10 * v0 + d11 * v1
    return np.concatenate([q, v])


__all__ = ["hermite_bridge"]
