"""``choc.friction_band`` left null in a sampled CHOC with
``choc.friction_band_per_arm``: the band for the arm's friction and sample
period.

tau^a compensates the nominal friction at the measured velocity while it
is within the band of the velocity eq 7 asks for (the kernel's
``friction_band``; docs/readings.md#friction-band). Sampled, that
compensation is held over the period: it cancels the joint's own damping
d (the friction's slope) with a sample's lag. Over one period T the
cancelled damping changes the joint's velocity by up to

    d T / m * (v - v_d),    m = H_jj,

so a joint whose ratio r = d T / m is large (a light wrist behind a
strong damper: the damping's own time constant m / d far below T) turns
the band's width into a velocity kick r times as large at every sample.
The band is SAMPLED_FRICTION_BAND (0.05 rad/s) scaled down by the largest
r over the joints where r > 1, so that no joint's kick exceeds 0.05 rad/s:

    band = SAMPLED_FRICTION_BAND * min(1, 1 / max_j r_j).

The shipped arms have r <= 1 at 10 ms except the Panda's joint 7 (1.15):
the Scorbot's largest is 0.87 (joint 3). Random 7-joint arms
(``random_arm.py 7 S``) have r = 8 to 63 on their wrists, and track 2-4
times closer at 10 ms with it; but the Scorbot at 50 ms (r = 4.3)
chatters, so it is an option, off by default
(docs/readings.md#friction-band).
"""

import numpy as np

from chop_drake.controllers.choc.sizing import SAMPLED_FRICTION_BAND
from chop_drake.controllers.sampled.design import inertia_and_damping


def damping_per_sample(model, q, period):
    """r_j = d_j T / m_j of every joint of ``model`` at pose q (m, d from
    :func:`~chop_drake.controllers.sampled.design.inertia_and_damping`)
    for the sample period T."""
    m, d = inertia_and_damping(model, np.asarray(q, dtype=float))
    return d * float(period) / m


def sampled_friction_band(model, q, period):
    """The friction band (rad/s) of a sampled CHOC on ``model``, designed
    at pose q, sampled every ``period`` s (module docstring)."""
    r = float(np.max(damping_per_sample(model, q, period)))
    if not np.isfinite(r):
        raise ValueError(f"the damping per sample of {model.name} at "
                         f"{np.asarray(q).tolist()} is {r}")
    return SAMPLED_FRICTION_BAND / r if r > 1.0 else SAMPLED_FRICTION_BAND


__all__ = ["damping_per_sample", "sampled_friction_band"]
