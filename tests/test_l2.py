"""Definition 2's gain and the disturbance that enters eq 12, measured on
short runs started on the reference (the H-infinity study's setting)."""

import numpy as np
import pytest

from chop_drake.analysis.l2 import entering_disturbance, l2_gain
from chop_drake.diagram import make_law
from chop_drake.simulation import simulate
from chop_drake.studies.hinf import hinf_config
from chop_drake.systems.arms.registry import make_model


def _run(variant):
    config = hinf_config(variant, 0.5, 2.0, 2.0)
    model = make_model(config.robot)
    result = simulate(config)
    assert result.status == "ok", result.reason
    return result.log, make_law(config, model), model


@pytest.fixture(scope="module")
def without_psi_star_dot():
    return _run("default")


def test_entering_disturbance_is_tau_d_without_psi_star_dot(
        without_psi_star_dot):
    """Without d/dt psi* in psi_ref_dot (the default) the feedforward leaves
    eq 12 exact:
    the disturbance recovered from Z_dot - A Z - B mu is the plant's tau_d
    to 5 % rms at 0.5 Hz (what eq 12 leaves out of the loop's dynamics
    leads tau_d by about 6 ms: 2 % at 0.5 Hz, 8 % at 2 Hz), and the
    e_delta rows carry none."""
    log, law, model = without_psi_star_dot
    d, top = entering_disturbance(log, law, model)
    m = log["t"] > 0.01
    err = np.sqrt(((d[m] - log["tau_d"][m]) ** 2).sum()
                  / (log["tau_d"][m] ** 2).sum())
    assert err < 0.05, err  # 2.1 % measured
    assert top < 1e-6
    assert l2_gain(log, law, disturbance=d) == pytest.approx(
        l2_gain(log, law), rel=0.1)


def test_psi_star_dot_amplifies_the_entering_disturbance():
    """With d/dt psi* from the disturbance-free Z_dot, dpsi*/dZ D d stays
    in the loop: the disturbance entering eq 12 is larger than tau_d."""
    log, law, model = _run("with d/dt psi*")
    d, _ = entering_disturbance(log, law, model)
    m = log["t"] > 0.01
    ratio = np.sqrt((d[m] ** 2).sum() / (log["tau_d"][m] ** 2).sum())
    assert ratio > 1.3, ratio


def test_l2_gain_by_hand(without_psi_star_dot):
    """l2_gain is the ratio of the trapezoid integrals: doubling the
    disturbance divides it by four."""
    log, law, _ = without_psi_star_dot
    g = l2_gain(log, law)
    assert l2_gain(log, law, disturbance=2.0 * log["tau_d"]) == (
        pytest.approx(g / 4.0, rel=1e-12))
    assert g > 0
