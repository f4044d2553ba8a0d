"""The sampled step as ONE kernel (controllers.step_kernel): the same
numbers as the same stages sequenced from Python with the model's dynamics
(step_general, every other law's path), the hardware-facing scaling (counts
in, on-board finite differences, band, clip and PWM level out), the paper
scenario's zoh metrics unchanged, and the implementation option's checks."""

import math

import numpy as np
import pytest

from chop_drake.configuration import ConfigError, load_config
from chop_drake.controllers.sampled import discrete
from chop_drake.controllers.sampled import step_kernel as sk
from chop_drake.controllers.sampled.discrete import DiscreteChoc
from chop_drake.controllers.sampled.step import SampledStep, StepHardware
from chop_drake.diagram import make_law
from chop_drake.simulation import simulate
from chop_drake.systems.arms.registry import make_model
from chop_drake.systems.hardware import PwmQuantizer

T = 0.01
RNG = np.random.default_rng(7)


@pytest.fixture(scope="module")
def config():
    return load_config(data="variant: zoh")


def _law(config, dtype=np.float64):
    return make_law(config, make_model(config.robot), dtype)


def _run(ctrl, xs, qr, qdr):
    xd = ctrl.get_packed_state(ctrl.CreateDefaultContext())
    out = []
    for x in xs:
        xd = ctrl.step(xd, x, qr, qdr, np.zeros(3))
        out.append(xd)
    return np.array(out)


@pytest.mark.parametrize("delay", [0, 1])
def test_kernel_path_is_the_general_path_to_round_off(config, delay,
                                                      monkeypatch):
    """The same kernels in the same order: equal but for the learner's
    normal-equation sums, which njit_sums lets LLVM reorder (vectorize)
    differently in each compiled caller (1e-13 of the weights)."""
    law = _law(config)
    w0 = law.riccati_weights() * RNG.uniform(0.8, 1.2, 21)
    kernel = DiscreteChoc(law, w0, T, delay_samples=delay)
    assert kernel.sampled_step.fused
    monkeypatch.setattr(discrete, "supports", lambda law: False)
    general = DiscreteChoc(law, w0, T, delay_samples=delay)
    assert not general.sampled_step.fused
    qr, qdr = np.array([0.3, 0.5, -0.2]), np.array([0.01, -0.02, 0.0])
    xs = [np.concatenate([qr + RNG.normal(0, 2e-3, 3),
                          RNG.normal(0, 2e-2, 3)]) for _ in range(25)]
    b = _run(general, xs, qr, qdr)
    # One step of each from the general path's states (the same layout).
    before = np.vstack([general.get_packed_state(
        general.CreateDefaultContext()), b[:-1]])
    a = np.array([kernel.step(xd, x, qr, qdr, np.zeros(3))
                  for xd, x in zip(before, xs, strict=True)])
    with pytest.raises(ValueError, match="a state of 54"):
        kernel.sampled_step.run(np.zeros(30), np.zeros(15))
    w_scale = np.abs(b[:, :21]).max()
    np.testing.assert_allclose(a[:, :21], b[:, :21], rtol=0,
                               atol=1e-14 * w_scale)
    np.testing.assert_allclose(a[:, 21:], b[:, 21:], rtol=1e-12,
                               atol=1e-15)
    assert np.abs(a[:, 21:30]).max() > 1e-3  # torques were computed


@pytest.mark.parametrize("choc", [
    "{}",
    "{learning_period: 3, learning_until: 0.155}",
    "{learning_period: 2, learning_freeze_residual: 0.5, "
    "extrapolation_states: minimal}",
    "{learning: 'off'}",
])
def test_kernel_runs_the_observer_compensation_and_schedule(choc,
                                                            monkeypatch):
    """The sampled CHOC's options in the step kernel: the velocity
    observer, the delay compensation and the learner's schedules give the
    general path's states (0 difference measured in float64), sample by
    sample with numbered samples (the schedule and the observer's start
    depend on them)."""
    from chop_drake.controllers.limits.saturation import tau_a_band
    from chop_drake.controllers.sampled.design import design_observer_gains

    config = load_config(data=f"variant: zoh\nchoc: {choc}")
    law = _law(config)
    c, model = law.c, law.model
    chi1, chi2 = np.asarray(config.chi1), np.asarray(config.chi2)
    lo, hi = tau_a_band(chi1, chi2, c.nu1, c.nu2, c.tau_a_band)
    options = dict(delay_samples=1, torque_limits=(lo, hi, chi1, chi2),
                   delay_compensation=True,
                   observer_gains=design_observer_gains(
                       model, law.q_critic, T, 40.0))
    w0 = law.riccati_weights() * RNG.uniform(0.5, 1.5, law.num_weights)
    kernel = DiscreteChoc(law, w0, T, **options)
    assert kernel.sampled_step.fused
    monkeypatch.setattr(discrete, "supports", lambda law: False)
    general = DiscreteChoc(law, w0, T, **options)
    assert not general.sampled_step.fused
    qr, qdr = np.array([0.3, 0.5, -0.2]), np.array([0.01, -0.02, 0.0])
    xk = kernel.get_packed_state(kernel.CreateDefaultContext())
    xg = general.get_packed_state(general.CreateDefaultContext())
    sl = general.slices
    for k in range(30):
        x = np.concatenate([qr + RNG.normal(0, 2e-2, 3),
                            RNG.normal(0, 2e-1, 3)])
        xk = kernel.step(xk, x, qr, qdr, np.full(3, 0.1), sample=k)
        xg = general.step(xg, x, qr, qdr, np.full(3, 0.1), sample=k)
        w = sl["weights"]
        np.testing.assert_allclose(xk[w], xg[w], rtol=0,
                                   atol=1e-14 * np.abs(xg[w]).max())
        np.testing.assert_allclose(xk[w.stop:], xg[w.stop:], rtol=1e-12,
                                   atol=1e-15)
    runs = xg[sl["schedule"]][1]
    expected = {"{}": 30, "{learning: 'off'}": 0}.get(choc)
    if expected is not None:
        assert runs == expected
    elif "until" in choc:
        assert runs == 6  # samples 0, 3, ..., 15 (0.155 s)
    else:
        assert runs == 1 and xg[sl["schedule"]][0] == 1  # frozen at once
    assert np.abs(xg[sl["observer"]]).max() > 0.1


def test_float32_step_is_float32_and_near_float64(config):
    law64, law32 = _law(config), _law(config, np.float32)
    w = law64.riccati_weights()
    s64, s32 = SampledStep(law64, T), SampledStep(law32, T)
    state = s64.initial_state(w)
    inp = np.concatenate([[0.31, 0.52, -0.19, 0.1, 0.0, -0.1],
                          [0.3, 0.5, -0.2], np.zeros(6)])
    n64, o64 = s64.run(state, inp)
    n32, o32 = s32.run(state.astype(np.float32), inp)
    assert n32.dtype == o32.dtype == np.float32
    # tau_a, tau*, psi*: float32 round-off of the model and the law.
    np.testing.assert_allclose(o32[:9], o64[:9], rtol=1e-4, atol=1e-6)
    assert not np.array_equal(o32[:9], o64[:9])


def test_counts_and_on_board_finite_differences(config):
    """Positions in encoder counts, velocity (c_k - c_k-1) rad/count / T
    on board, 0 at the first sample: the same outputs as a step fed with
    the radians and that velocity."""
    law = _law(config)
    hw = StepHardware(encoder_counts=2000, finite_difference=True)
    counted, plain = SampledStep(law, T, hardware=hw), SampledStep(law, T)
    step = 2 * math.pi / (2000 * 127.7)
    assert hw.rad_per_count == pytest.approx(step, rel=1e-15)
    w = law.riccati_weights()
    sc, sp = counted.initial_state(w), plain.initial_state(w)
    counts = np.array([[12000, 20500, -7700], [12003, 20499, -7700],
                       [12007, 20497, -7702]], float)
    ref = np.concatenate([counts[0] * step + 1e-4, np.zeros(6)])
    for k, c in enumerate(counts):
        v = np.zeros(3) if k == 0 else (c - counts[k - 1]) * (step / T)
        sc, oc = counted.run(sc, np.concatenate([c, RNG.normal(size=3),
                                                 ref]))
        sp, op = plain.run(sp, np.concatenate([c * step, v, ref]))
        np.testing.assert_array_equal(oc, op)
        np.testing.assert_array_equal(sc[30:33], c)  # the reading memory
    # The Encoder's reading (radians on the grid) maps back to the count.
    x = np.concatenate([counts[1] * step, np.zeros(3)])
    np.testing.assert_array_equal(
        counted.sensed_input(x, *np.zeros((3, 3)))[:3], counts[1])


def test_band_clip_and_pwm_level():
    n, bits = 3, 8
    chi1, chi2 = np.array([-0.8] * 3), np.array([0.9] * 3)
    lo, hi = chi1 + 0.1, chi2 - 0.15
    levels = 2**bits - 1
    hw = np.zeros(sk.hw_size(n))
    for unit, values in ((sk.B_LO, lo), (sk.B_HI, hi), (sk.B_CHI1, chi1),
                         (sk.B_CHI2, chi2),
                         (sk.B_DUTY, levels / (chi2 - chi1))):
        hw[sk.H_BLOCKS + unit * n:sk.H_BLOCKS + (unit + 1) * n] = values
    out = np.zeros(sk.output_offsets_step(n)[-1])
    out[:3] = [2.0, -0.1234, 0.3]  # tau_a: above the band, inside, inside
    out[3:6] = [0.15, -0.1, 0.7]  # tau*: the last sum clips at chi2
    sk.drive(out, hw, np.array([0, 0, 1]), n)
    tau, pwm = out[11:14], out[14:17]
    np.testing.assert_allclose(tau, [hi[0] + 0.15, -0.2234, 0.9])
    assert np.array_equal(pwm, np.round(pwm))
    # The level is the PwmQuantizer's: tau_pwm = chi1 + level lsb.
    quant = PwmQuantizer(bits, chi1, chi2)
    ctx = quant.CreateDefaultContext()
    quant.get_input_port(0).FixValue(ctx, tau)
    np.testing.assert_allclose(
        chi1 + pwm * (chi2 - chi1) / levels,
        quant.get_output_port(0).Eval(ctx), atol=1e-12)


def _windows(metrics):
    return np.array([w["max_abs_joint_error_rad"]
                     for w in metrics["windows"]
                     if w["max_abs_joint_error_rad"]])


def _kernel_vs_general(data, monkeypatch):
    config = load_config(data=data)
    kernel = simulate(config).metrics
    monkeypatch.setattr(discrete, "supports", lambda law: False)
    general = simulate(config).metrics
    return _windows(kernel), _windows(general), kernel, general


def test_zoh_scenario_unchanged_short(monkeypatch):
    """12 s of the paper scenario at zoh: the kernel path's metrics are the
    general path's but for the normal equations' round-off (6.9e-13 rad
    measured)."""
    a, b, ka, kb = _kernel_vs_general(
        "variant: zoh\nduration: 12.0\nwindows: [[1, 10], [10, 12]]",
        monkeypatch)
    assert np.abs(a - b).max() <= 1e-11
    for key in ("tau_min", "tau_max", "tau_star_max"):
        assert ka[key] == pytest.approx(kb[key], abs=1e-12), key


@pytest.mark.slow
def test_zoh_paper_scenario_unchanged(monkeypatch):
    a, b, _, _ = _kernel_vs_general("variant: zoh", monkeypatch)
    assert np.abs(a - b).max() <= 1e-9


@pytest.mark.parametrize("data, field", [
    ("variant: zoh\nhardware: {implementation: c}", "hardware.float32"),
    ("hardware: {implementation: c}", "variant"),
    ("variant: zoh\nhardware: {float32: true, implementation: fortran}",
     "hardware.implementation"),
    ("variant: zoh\ncontroller: rac\nhardware: {float32: true, "
     "implementation: c}", "controller"),
    ("variant: zoh\nhardware: {preset: stm32, implementation: c}\n"
     "choc: {fpsi: literal}", "choc.fpsi"),
    ("variant: zoh\nhardware: {preset: stm32, implementation: c}\n"
     "robot: {name: planar2}", "robot"),
    ("variant: zoh\nhardware: {preset: stm32, implementation: c}\n"
     "adaptation: {kind: concurrent_learning}", "adaptation.kind"),
])
def test_implementation_c_needs_a_float32_scorbot_choc(data, field):
    with pytest.raises(ConfigError, match=f"^{field} = .*implementation: c"
                       if field != "hardware.implementation" else field):
        load_config(data=data)


def test_implementation_c_needs_the_fused_kernel(config):
    """A theta input runs the general sequencer, which has no C."""
    law = _law(config)
    with pytest.raises(ValueError, match="needs the fused step kernel"):
        DiscreteChoc(law, law.riccati_weights(), T, num_parameters=2,
                     hardware=StepHardware(implementation="c"))
    general = DiscreteChoc(law, law.riccati_weights(), T, num_parameters=2)
    assert not general.sampled_step.fused
    with pytest.raises(ValueError, match="no theta input"):
        DiscreteChoc(law, law.riccati_weights(), T).sampled_step.run(
            np.zeros(54), np.zeros(15), Gc=np.eye(3))


def test_the_step_kernel_knows_every_option():
    """A tripwire for merges: every DiscreteChoc sample runs the step's
    stages (step_stages; fused with the analytic model in
    step_kernel.sampled_step, sequenced with model.dynamics in
    step_general), so an option added to DiscreteChoc, ChocConfig or
    HardwareConfig must be implemented in the stages (or excluded from
    the fused kernel by step.unsupported and handed to the law by
    step_general); then add it here."""
    import dataclasses
    import inspect

    from chop_drake.controllers.choc.config import ChocConfig
    from chop_drake.systems.hardware import HardwareConfig

    assert list(inspect.signature(DiscreteChoc.__init__).parameters) == [
        "self", "law", "initial_weights", "sample_period", "delay_samples",
        "num_parameters", "hardware", "torque_limits", "delay_compensation",
        # feedthrough changes when the step's result is served (the events
        # and output ports), emit_computed which of its torques the ports
        # serve, not the step: the kernel is the same.
        "observer_gains", "feedthrough", "emit_computed"]
    assert {f.name for f in dataclasses.fields(HardwareConfig)} == {
        "preset", "float32", "encoder_counts", "gear_ratio",
        "finite_difference_velocity", "delay_samples", "pwm_bits",
        "encoder_dropout", "implementation", "delay_compensation",
        "velocity_observer", "observer_bandwidth"}
    assert {f.name for f in dataclasses.fields(ChocConfig)} == {
        "preset", "K1", "K2", "K3", "K4", "theta", "R", "rho", "alpha",
        "nu1", "nu2", "psi_nu1", "psi_nu2", "tau_a_band", "tanh_gain",
        # The loader's rule for a null nu: it only sets nu1, nu2 before the
        # law is made.
        "nu_from_reference",
        # The law's R (design time).
        "max_loop_rate", "loop_rate_modes", "loop_rate_poses",
        "d_gain", "cost_form", "recenter", "fpsi", "input_matrix",
        "psi_ref_dot", "psi_star_dot", "learning", "stack", "stack_size",
        # In the law's cst, read by choc_kernels.tau_a in every path; the
        # per-arm rule only sets friction_band before the law is made.
        "friction_band", "friction_band_per_arm",
        "stack_points", "record_period", "critic_pose",
        "extrapolation_amplitude", "gn_regularization",
        # In the kernel: the minimal states are the law's Zx, the sampled
        # design scales Theta before the law is made, the schedule is the
        # kernel's (HF_EVERY, HF_UNTIL, HF_FREEZE).
        "extrapolation_states", "sampled_design", "sampled_damping",
        "sampled_design_loads",
        "learning_period", "learning_until", "learning_freeze_residual",
        # Where the general step computes the learner (step_general and
        # prefetch), not what it computes: the fused kernel has no thread.
        "learning_thread",
        # The continuous critic's schedule: validation refuses the first
        # at zoh; the second is the continuous critic's only (zoh's
        # learner rests by learning_freeze_residual).
        "learning_interval", "learning_rest_rate"}


def test_single_precision_clip_stays_inside_the_bounds():
    """float32(-0.8) is below -0.8: the float32 step's clip is rounded
    inward (the nearest float32 inside each bound), the float64 one kept
    exactly."""
    from chop_drake.controllers.limits.saturation import inward
    from chop_drake.controllers.sampled import step_kernel as sk
    from chop_drake.diagram import build_diagram

    assert float(np.float32(-0.8)) < -0.8
    lo = inward(np.array([-0.8, 97.6]), np.float32, np.inf)
    hi = inward(np.array([0.9, 97.6]), np.float32, -np.inf)
    assert np.all(lo >= [-0.8, 97.6]) and np.all(hi <= [0.9, 97.6])
    assert np.all(lo.astype(np.float32) == lo)
    assert np.all(np.abs(lo - [-0.8, 97.6]) <= np.spacing(
        np.float32([0.8, 97.6])))
    np.testing.assert_array_equal(inward(np.array([-0.8]), np.float64,
                                         np.inf), [-0.8])
    for preset, dtype in (("stm32", np.float32), ("none", np.float64)):
        h = build_diagram(load_config(data=(
            f"variant: zoh\nhardware: {{preset: {preset}}}\nduration: 1")))
        step = h.controller.systems["critic"].sampled_step
        table = step.constants[-2]
        assert table.dtype == dtype
        n, b = 3, sk.H_BLOCKS
        chi1 = table[b + sk.B_CHI1 * n:b + (sk.B_CHI1 + 1) * n]
        chi2 = table[b + sk.B_CHI2 * n:b + (sk.B_CHI2 + 1) * n]
        assert np.all(chi1.astype(float) >= -0.8)
        assert np.all(chi2.astype(float) <= 0.9)


@pytest.mark.parametrize("period, every", [
    (0.01, 1), (0.001, 10), (0.005, 2), (0.02, 1), (0.0005, 20)])
def test_the_default_learner_runs_at_a_fixed_rate(period, every):
    """choc.learning_period: null (the default) is the samples in 10 ms,
    at least 1; an explicit period is kept."""
    config = load_config(data=f"variant: zoh\nsample_period: {period}\n")
    law = _law(config)
    assert SampledStep(law, period).learning_period == every
    law.c.learning_period = 3
    assert SampledStep(law, period).learning_period == 3


def test_the_fixed_rate_is_the_explicit_period_closed_loop():
    """At 1 ms the default schedule is learning_period: 10, sample for
    sample; learning_period: 1 is another run (the learner at every
    sample)."""
    logs = {}
    for choc in ("{}", "{learning_period: 10}", "{learning_period: 1}"):
        config = load_config(data=(
            "robot: {name: planar2}\nvariant: zoh\nsample_period: 0.001\n"
            f"duration: 0.2\nparameter_change: null\nchoc: {choc}\n"))
        result = simulate(config)
        assert result.status == "ok", result.reason
        logs[choc] = result.log["weights"]
    np.testing.assert_array_equal(logs["{}"], logs["{learning_period: 10}"])
    assert not np.array_equal(logs["{}"], logs["{learning_period: 1}"])
