"""Asymmetric input saturation: eq 4 and Remark 3, with Drake's Saturation.

The CHOC torque is tau = tau_a + tau_star (eq 9). Remark 3 bounds tau_a to a
band so that, with tau_star inside [nu1, nu2], tau stays inside
[chi1, chi2]; the physical clip to [chi1, chi2] (eq 4) is kept as well,
because transients can still leave the band (see
docs/readings.md#tau-a-band). Every bound is per joint.
"""

import numpy as np
from pydrake.systems.primitives import Adder, Saturation

# The band of Remark 3, as printed: [chi1 - nu1 tanh(1), chi2 - nu2 tanh(1)].
BAND_PAPER = "paper"
# The band that makes tau_a + tau_star in [chi1, chi2] exact whenever
# tau_star is in [nu1, nu2]: [chi1 - nu1, chi2 - nu2].
BAND_EXACT = "exact"
BANDS = (BAND_PAPER, BAND_EXACT)


def tau_a_band(chi1, chi2, nu1, nu2, band=BAND_EXACT):
    """The (lower, upper) limits on tau_a (N*m), per joint (arrays)."""
    chi1, chi2, nu1, nu2 = (np.asarray(x, dtype=float)
                            for x in (chi1, chi2, nu1, nu2))
    if band == BAND_PAPER:
        return chi1 - nu1 * np.tanh(1.0), chi2 - nu2 * np.tanh(1.0)
    if band == BAND_EXACT:
        return chi1 - nu1, chi2 - nu2
    raise ValueError(f"tau_a band must be one of {BANDS}, got {band!r}")


def band_within(lo, hi, chi1, chi2, star_lo, star_hi):
    """The tau_a band (lo, hi) moved inward (to chi - star, then a float64
    ulp at a time) until lo + star_lo >= chi1 and hi + star_hi <= chi2
    hold as computed: tau*'s
    extremes star_lo, star_hi as a float32 step computes them lie just
    outside [nu1, nu2] (float32(-0.1) < -0.1), and the exact band alone
    then lets the command leave [chi1, chi2] by an ulp of float32."""
    star_lo, star_hi = (np.asarray(x, dtype=float) for x in (star_lo, star_hi))
    chi1, chi2 = np.asarray(chi1, float), np.asarray(chi2, float)
    lo = np.maximum(np.asarray(lo, dtype=float), chi1 - star_lo)
    hi = np.minimum(np.asarray(hi, dtype=float), chi2 - star_hi)
    for _ in range(64):
        low, high = lo + star_lo < chi1, hi + star_hi > chi2
        if not (low.any() or high.any()):
            return lo, hi
        lo = np.where(low, np.nextafter(lo, np.inf), lo)
        hi = np.where(high, np.nextafter(hi, -np.inf), hi)
    raise ValueError("band_within: the band did not close in 64 ulps")


def step_band(lo, hi, chi1, chi2, law):
    """The tau_a band of a step in ``law``'s precision: (lo, hi) for a
    float64 law or the printed band (``tau_a_band: paper``, which the
    clip completes by design); for a float32 law with the exact band,
    :func:`band_within` of tau*'s extremes varrho -+ varsigma as float32
    rounds them."""
    if law.dtype != np.float32 or law.c.tau_a_band != BAND_EXACT:
        return lo, hi
    n, f32 = law.n, np.float32
    vs, vr = (np.asarray(x[n:], f32).astype(float) for x in (law.vs, law.vr))
    return band_within(lo, hi, chi1, chi2,
                       np.asarray(vr - vs, f32).astype(float),
                       np.asarray(vr + vs, f32).astype(float))


def make_physical_saturation(builder, lower, upper):
    """Adds the actuator clip of eq 4: each tau_i to [chi1_i, chi2_i]."""
    sat = builder.AddSystem(Saturation(np.asarray(lower, dtype=float),
                                       np.asarray(upper, dtype=float)))
    sat.set_name("torque_limits")
    return sat


def add_choc_torque_path(builder, tau_a_port, tau_star_port, lower, upper):
    """tau_a -> band Saturation -> + tau_star. Returns the sum's output."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    band = builder.AddSystem(Saturation(lower, upper))
    band.set_name("tau_a_band")
    adder = builder.AddSystem(Adder(2, lower.size))
    adder.set_name("tau_sum")
    builder.Connect(tau_a_port, band.get_input_port(0))
    builder.Connect(band.get_output_port(0), adder.get_input_port(0))
    builder.Connect(tau_star_port, adder.get_input_port(1))
    return adder.get_output_port(0)


def inward(x, dtype, toward):
    """x (float64) as the nearest value of ``dtype`` on the side of
    ``toward`` (+inf: not below x; -inf: not above x), as float64."""
    y = np.asarray(x, dtype=dtype)
    y = np.where((y < x) if toward > 0 else (y > x),
                 np.nextafter(y, np.asarray(toward, dtype=dtype)), y)
    return y.astype(float)
