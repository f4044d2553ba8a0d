"""``choc.friction_band``: tau^a compensates the nominal friction at the
measured velocity only within a band around the velocity eq 7 asks for,
v_d = delta_ref_dot - K2 e_delta. The kernel
against a hand computation of the friction, the defaults per variant,
then the closed loop it was made for: the Scorbot at zoh whose load (and
with it its friction) falls to a quarter, where the measured-velocity
compensation feeds the model's excess friction back as negative damping
and the wrist runs away. Last, the sampled band's width per arm: 0.05
rad/s narrowed by the largest damping per sample r = d T / m of the arm's
joints with ``choc.friction_band_per_arm`` (``controllers/sampled/
friction_band.py``), by hand."""

import math

import numpy as np
import pytest

import chop_drake
from chop_drake.configuration import load_config
from chop_drake.controllers.choc import kernels as kn
from chop_drake.controllers.choc.config import ChocConfig, preset
from chop_drake.controllers.choc.sizing import SAMPLED_FRICTION_BAND
from chop_drake.controllers.sampled.friction_band import (
    damping_per_sample,
    sampled_friction_band,
)
from chop_drake.simulation import simulate
from chop_drake.systems.arms.registry import make_model

# Rows b (viscous), a (Coulomb), c (its square term) for two joints.
COEFFS = np.array([[0.52, 0.3], [0.019, 0.05], [0.004, 0.0]])
EPS = 0.02


def _friction(v):
    """F(v) = b v + a s + c s^2, s = tanh(v / eps), by hand."""
    s = np.tanh(np.asarray(v) / EPS)
    return COEFFS[0] * v + COEFFS[1] * s + COEFFS[2] * s * s


K2 = 10.0


def _band(v, qdr, band, e=(0.0, 0.0)):
    """The kernel's dh at q - qr = e (its cst holds only K2 here)."""
    n = 2
    cst = np.zeros(kn.cst_size(n))
    cst[kn.C_K2 * n:(kn.C_K2 + 1) * n] = K2
    dh = np.full(n, np.nan)
    qr = np.array([0.2, -0.4])
    kn.friction_band(qr + np.asarray(e, float), qr, np.asarray(v, float),
                     np.asarray(qdr, float), COEFFS, EPS, cst, band, dh)
    return dh


def test_inside_the_band_the_measured_velocity_is_kept():
    qdr = np.array([0.3, -0.1])
    assert np.array_equal(_band(qdr + [0.049, -0.03], qdr, 0.05),
                          np.zeros(2))


def test_beyond_the_band_the_friction_is_taken_at_its_edge():
    qdr = np.array([0.3, -0.1])
    v = qdr + np.array([5.0, -0.2])     # the joint running away
    edge = qdr + np.array([0.05, -0.05])
    np.testing.assert_allclose(_band(v, qdr, 0.05),
                               _friction(edge) - _friction(v), rtol=1e-12)
    # Band 0: eq 7's velocity itself (here the reference's: e = 0).
    np.testing.assert_allclose(_band(v, qdr, 0.0),
                               _friction(qdr) - _friction(v), rtol=1e-12)


def test_the_band_is_centred_on_eq_7s_velocity():
    """0.1 rad behind its reference, eq 7 asks for qdr + K2 0.1: a joint
    catching up at that speed keeps its friction compensated, one moving
    at the reference's own speed is banded at v_d - band."""
    qdr, e = np.array([0.3, -0.1]), np.array([-0.1, 0.05])
    vd = qdr - K2 * e
    assert np.array_equal(_band(vd + 0.01, qdr, 0.05, e), np.zeros(2))
    np.testing.assert_allclose(
        _band(qdr, qdr, 0.05, e),
        _friction(vd - 0.05 * np.sign(vd - qdr)) - _friction(qdr),
        rtol=1e-12)


def test_a_negative_band_is_the_measured_velocity():
    # The law packs choc.friction_band .inf as -1.
    assert np.array_equal(_band([5.0, 1.0], [0.0, 0.0], -1.0), np.zeros(2))


def test_defaults_per_variant_and_preset():
    assert load_config(data="variant: zoh\n").choc.friction_band == 0.05
    assert math.isinf(load_config(data="").choc.friction_band)
    assert math.isinf(preset("paper").friction_band)
    model = make_model(load_config(data="").robot)
    bounds = {"torque_lower": [-0.8] * 3, "torque_upper": [0.9] * 3}
    sampled = chop_drake.ChocController(model, sample_period=0.01, **bounds)
    continuous = chop_drake.ChocController(model, **bounds)
    assert sampled.law.c.friction_band == 0.05
    assert math.isinf(continuous.law.c.friction_band)
    # An explicit value is kept.
    kept = chop_drake.ChocController(
        model, options=ChocConfig(friction_band=0.2), sample_period=0.01,
        **bounds)
    assert kept.law.c.friction_band == 0.2


@pytest.mark.parametrize("text", ["-0.1", ".nan"])
def test_a_bad_band_names_the_field(text):
    with pytest.raises(Exception, match=r"choc\.friction_band"):
        load_config(data=f"choc: {{friction_band: {text}}}\n")


def _quarter_load(band):
    extra = "" if band is None else f"choc: {{friction_band: {band}}}\n"
    return simulate(load_config(data=(
        "variant: zoh\nduration: 13.5\n"
        "parameter_change: {time: 12.0, factor: 0.25}\n" + extra)))


def _error_after(result, t0):
    log = result.log
    e = np.abs(log["delta"] - log["delta_ref"])
    return e[log["t"] >= t0].max(axis=0)


def test_the_quarter_load_runs_away_with_the_measured_velocity():
    result = _quarter_load(".inf")
    assert result.status == "lost_tracking"
    lost = result.metrics["tracking"]["lost"]
    assert 12.0 < lost["time_s"] < 12.5


def test_the_default_band_holds_the_quarter_load():
    result = _quarter_load(None)
    assert result.status == "ok"
    assert _error_after(result, 12.0).max() < 2e-2
    # The command before the clip stays inside the bounds.
    assert result.log["tau_cmd"].min() >= -0.8
    assert result.log["tau_cmd"].max() <= 0.9


def test_a_float32_step_keeps_its_command_inside_the_bounds():
    """float32(-0.1) < -0.1: the exact band [chi1 - nu1, chi2 - nu2] is
    moved inward just enough that the band's edge plus tau*'s float32
    extreme stays inside [chi1, chi2]; the printed band is kept."""
    from chop_drake.controllers.limits.saturation import step_band

    model = make_model(load_config(data="").robot)
    bounds = {"torque_lower": [-0.8] * 3, "torque_upper": [0.9] * 3}
    hw = load_config(data="variant: zoh\nhardware: {float32: true}\n")
    block = chop_drake.ChocController(model, sample_period=0.01,
                                      hardware=hw.hardware, **bounds)
    law = block.law
    assert law.dtype == np.float32
    lo, hi = step_band(np.full(3, -0.7), np.full(3, 0.75), np.full(3, -0.8),
                       np.full(3, 0.9), law)
    star_lo = float(np.float32(-0.1))
    star_hi = float(np.float32(np.float32(0.025) + np.float32(0.125)))
    assert np.all(lo > -0.7) and np.all(lo + star_lo >= -0.8)
    assert np.all(hi + star_hi <= 0.9) and np.all(hi - 0.75 < 1e-7)
    law.c.tau_a_band = "paper"
    assert step_band(-0.72, 0.79, -0.8, 0.9, law) == (-0.72, 0.79)


class _TwoJoints:
    """A light joint behind a strong damper (a random arm's wrist: m =
    4e-4 kg m^2, d = 1 N m s) and a heavy, lightly damped one, both with
    Coulomb friction (flat at the analysis velocity, 20 eps)."""

    n, name = 2, "two joints"

    class friction:
        epsilon = 0.02
        # rows b, a, c (viscous, Coulomb mean, Coulomb asymmetry)
        coeffs = np.array([[1.0, 0.01], [0.3, 0.2], [0.05, 0.0]])

    def mass_matrix(self, q):
        return np.array([[4.0e-4, 1.0e-5], [1.0e-5, 0.1]])


def test_the_damping_per_sample_and_the_band_by_hand():
    model = _TwoJoints()
    r = damping_per_sample(model, np.zeros(2), 0.01)
    # d T / m with the viscous d (the Coulomb term's slope is ~1e-17 at
    # 20 eps): 1 * 0.01 / 4e-4 and 0.01 * 0.01 / 0.1.
    np.testing.assert_allclose(r, [25.0, 1.0e-3], rtol=1e-12)
    band = sampled_friction_band(model, np.zeros(2), 0.01)
    assert band == pytest.approx(SAMPLED_FRICTION_BAND / 25.0, rel=1e-12)
    # Ten times faster sampling: r = 2.5, the band 0.02.
    assert sampled_friction_band(model, np.zeros(2), 0.001) == pytest.approx(
        0.02, rel=1e-12)
    # No joint's damping acts within a sample (r <= 1): the band itself.
    assert sampled_friction_band(model, np.zeros(2), 1e-4) == (
        SAMPLED_FRICTION_BAND)


def test_a_pose_where_the_inertia_is_not_finite_is_an_error():
    class Bad(_TwoJoints):
        def mass_matrix(self, q):
            return np.full((2, 2), np.nan)

    with pytest.raises(ValueError, match="damping per sample of two joints"):
        sampled_friction_band(Bad(), np.zeros(2), 0.01)


PER_ARM = "choc: {friction_band_per_arm: true}\n"


@pytest.mark.parametrize("text,band", [
    ("variant: zoh\nchoc: {friction_band: 0.02, friction_band_per_arm: "
     "true}\n", 0.02),  # the user's
    ("robot: {name: planar2}\nvariant: zoh\n" + PER_ARM,
     SAMPLED_FRICTION_BAND),
    ("robot: {name: puma560}\nvariant: zoh\n" + PER_ARM,
     SAMPLED_FRICTION_BAND),
    ("robot: {name: panda}\nvariant: zoh\nsample_period: 0.001\n" + PER_ARM,
     SAMPLED_FRICTION_BAND),
    # Off (the default): 0.05 where the rule would narrow it.
    ("robot: {name: panda}\nvariant: zoh\n", SAMPLED_FRICTION_BAND),
    ("variant: zoh\nsample_period: 0.05\n", SAMPLED_FRICTION_BAND),
], ids=["set", "planar2-zoh", "puma560-zoh", "panda-1ms", "off-panda",
        "off-scorbot-50ms"])
def test_the_loader_fills_the_band_per_arm(text, band):
    assert load_config(data=text).choc.friction_band == band


def test_the_scorbot_at_20_ms_narrows_it():
    """The Scorbot's joint 3 has r = 0.87 at 10 ms, so 1.73 at 20 ms: the
    band is 0.05 / 1.73 there."""
    config = load_config(data="variant: zoh\nsample_period: 0.02\n"
                         + PER_ARM)
    model = make_model(config.robot)
    r = damping_per_sample(model, config.plant.initial_state[:3], 0.02)
    assert 1.6 < r.max() < 1.8 and np.argmax(r) == 2
    assert config.choc.friction_band == pytest.approx(
        SAMPLED_FRICTION_BAND / r.max(), rel=1e-12)


def test_the_panda_at_10_ms_narrows_it_and_the_block_agrees():
    """The Panda's joint 7 (its sigmoid friction's slope behind the
    lightest link) has r = 1.15 at 10 ms: the band is 0.05 / 1.15, in the
    loader and in a ChocController built at the same pose."""
    config = load_config(data="robot: {name: panda}\nvariant: zoh\n"
                         + PER_ARM)
    band = config.choc.friction_band
    model = make_model(config.robot)
    q0 = np.asarray(config.plant.initial_state[:7])
    r = damping_per_sample(model, q0, 0.01).max()
    assert 1.0 < r < 1.3
    assert band == pytest.approx(SAMPLED_FRICTION_BAND / r, rel=1e-12)
    block = chop_drake.ChocController(
        model, torque_lower=model.torque_lower,
        torque_upper=model.torque_upper, sample_period=0.01,
        options=ChocConfig(sampled_design="hold",
                           friction_band_per_arm=True), design_pose=q0)
    assert block.options.friction_band == band
    default = chop_drake.ChocController(
        model, torque_lower=model.torque_lower,
        torque_upper=model.torque_upper, sample_period=0.01,
        options=ChocConfig(sampled_design="hold"), design_pose=q0)
    assert default.options.friction_band == SAMPLED_FRICTION_BAND
