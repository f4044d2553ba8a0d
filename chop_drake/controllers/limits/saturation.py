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
