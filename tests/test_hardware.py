"""The zoh variant's hardware effects, each system alone: the float32
step computes in float32, the one-sample delay shifts the torques and
nothing else, the encoder quantizes/differentiates/holds, the PWM rounds
to its per-joint grid, the actuator fault clips one joint from its time
on; and the flop counter of the step."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from chop_drake.analysis.flops import count_flops, counting_kernels, step_cost
from chop_drake.configuration import load_config
from chop_drake.controllers.sampled.discrete import DiscreteChoc
from chop_drake.diagram import make_law
from chop_drake.systems.arms import base, scorbot
from chop_drake.systems.arms.registry import make_model
from chop_drake.systems.hardware import (
    ActuatorFault,
    ActuatorFaultConfig,
    Encoder,
    EncoderDropoutConfig,
    HardwareConfig,
    PwmQuantizer,
)

T = 0.01
OUTPUTS = ("tau_a", "tau_star", "psi_star", "weights", "bellman_error")


@pytest.fixture(scope="module", params=["scorbot", "planar2"])
def setup(request):
    """(config, nominal model, a state near the reference, the reference)."""
    config = load_config(data=f"robot: {{name: {request.param}}}\n"
                              "variant: zoh\nduration: 1.0")
    model = make_model(config.robot)
    n = model.n
    x0 = np.asarray(config.plant.initial_state, dtype=float)
    qr = x0[:n] - 0.01
    x = np.concatenate([x0[:n] + 0.002, 0.05 * np.ones(n)])
    return config, model, x, qr


def _sample(ctrl, ctx, x, qr):
    """One sample of a DiscreteChoc from ``ctx``: the inputs fixed, the
    update written back; returns its outputs after the update."""
    n = len(qr)
    for name, value in (("state", x), ("delta_ref", qr),
                        ("delta_ref_dot", np.zeros(n)),
                        ("delta_ref_ddot", np.zeros(n))):
        ctrl.GetInputPort(name).FixValue(ctx, value)
    update = ctrl.EvalUniquePeriodicDiscreteUpdate(ctx)
    ctrl.set_packed_state(ctx, ctrl.get_packed_state(update))
    return {name: ctrl.GetOutputPort(name).Eval(ctx).copy()
            for name in OUTPUTS}


def test_float32_step_differs_from_float64_by_rounding_only(setup):
    config, model, x, qr = setup
    w0 = make_law(config, model).riccati_weights()
    out = {}
    for dtype in (np.float64, np.float32):
        ctrl = DiscreteChoc(make_law(config, model, dtype), w0, T)
        out[dtype] = _sample(ctrl, ctrl.CreateDefaultContext(), x, qr)
    for name in ("tau_a", "tau_star", "psi_star"):
        a, b = out[np.float64][name], out[np.float32][name]
        # A float32 number, close to but not equal to the float64 value.
        np.testing.assert_array_equal(b, b.astype(np.float32))
        assert not np.array_equal(a, b), name
        np.testing.assert_allclose(b, a, rtol=1e-4,
                                   atol=1e-6 * np.abs(a).max())


def test_delay_shifts_the_torque_and_nothing_else(setup):
    config, model, x, qr = setup
    law = make_law(config, model)
    w0 = law.riccati_weights()
    n = model.n
    states = [x, x + 1e-3 * np.concatenate([np.ones(n), -np.ones(n)])]
    runs = {}
    for delay in (0, 1):
        ctrl = DiscreteChoc(law, w0, T, delay_samples=delay)
        ctx = ctrl.CreateDefaultContext()
        runs[delay] = [_sample(ctrl, ctx, s, qr) for s in states]
    for plain, delayed in zip(runs[0], runs[1], strict=True):
        for name in ("weights", "psi_star", "bellman_error"):
            np.testing.assert_array_equal(plain[name], delayed[name])
    for name in ("tau_a", "tau_star"):
        # The first period applies zero; then what the plain one applied.
        np.testing.assert_array_equal(runs[1][0][name], np.zeros(n))
        np.testing.assert_array_equal(runs[1][1][name], runs[0][0][name])
        assert np.abs(runs[0][0][name]).max() > 0


def test_discrete_choc_holds_between_samples_in_a_simulation(setup):
    """Under a Simulator the outputs change only at t_k = k T."""
    config, model, x, qr = setup
    law = make_law(config, model)
    n = model.n
    builder = DiagramBuilder()
    ctrl = builder.AddSystem(DiscreteChoc(law, law.riccati_weights(), T))
    for name, value in (("state", x), ("delta_ref", qr),
                        ("delta_ref_dot", np.zeros(n)),
                        ("delta_ref_ddot", np.zeros(n))):
        src = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(src.get_output_port(), ctrl.GetInputPort(name))
    simulator = Simulator(builder.Build())
    context = ctrl.GetMyContextFromRoot(simulator.get_mutable_context())
    port = ctrl.GetOutputPort("weights")
    simulator.AdvanceTo(0.5 * T)
    w_half = port.Eval(context).copy()
    simulator.AdvanceTo(0.99 * T)
    np.testing.assert_array_equal(port.Eval(context), w_half)
    simulator.AdvanceTo(1.01 * T)
    assert not np.array_equal(port.Eval(context), w_half)


def _encoder_output(hw, states, x0):
    enc = Encoder(hw, T, x0)
    ctx = enc.CreateDefaultContext()
    outs = []
    for k, x in enumerate(states):
        ctx.SetTime(k * T)
        enc.get_input_port(0).FixValue(ctx, x)
        # What the controller reads at t_k, then the sample event of t_k.
        outs.append(enc.get_output_port(0).Eval(ctx).copy())
        ctx.SetDiscreteState(
            enc.EvalUniquePeriodicDiscreteUpdate(ctx).value().copy()
        )
    return np.array(outs)


@pytest.mark.parametrize("n", [3, 2])
def test_encoder_quantization_and_finite_differences(n):
    x0 = [0.01] * n + [0.0] * n
    q = np.array([0.1, 0.2, -0.3][:n])
    v = np.array([0.01, 0.0, -0.02][:n])
    states = [np.concatenate([q + 1e-4 * k, v]) for k in range(5)]
    ideal = _encoder_output(HardwareConfig(), states, x0)
    np.testing.assert_array_equal(ideal, np.array(states))
    quant = _encoder_output(HardwareConfig(encoder_counts=2000), states, x0)
    step = 2 * math.pi / (2000 * 127.7)
    np.testing.assert_allclose(quant[:, :n] / step,
                               np.round(quant[:, :n] / step), atol=1e-9)
    assert np.abs(quant[:, :n] - ideal[:, :n]).max() <= step / 2 + 1e-15
    # Velocity untouched without finite differences.
    np.testing.assert_array_equal(quant[:, n:], ideal[:, n:])
    hw = HardwareConfig(encoder_counts=2000, finite_difference_velocity=True)
    fd = _encoder_output(hw, states, x0)
    np.testing.assert_allclose(fd[2:, n:], np.diff(fd[:, :n], axis=0)[1:] / T)


def test_encoder_dropout_holds_the_position():
    states = [np.array([0.01 * k, 0, 0, 0, 0, 0]) for k in range(8)]
    hw = HardwareConfig(
        encoder_dropout=EncoderDropoutConfig(time=2 * T, samples=3)
    )
    out = _encoder_output(hw, states, [0.0] * 6)
    assert out[1, 0] == pytest.approx(0.01)
    np.testing.assert_allclose(out[2:5, 0], 0.01)  # held for 3 samples
    assert out[5, 0] == pytest.approx(0.05)  # then back


def test_pwm_quantizer_grid_per_joint():
    lo, hi = np.array([-0.8, -22.0]), np.array([0.9, 25.0])
    pwm = PwmQuantizer(8, lo, hi)
    ctx = pwm.CreateDefaultContext()
    lsb = (hi - lo) / 255
    for u in ([0.1234, 3.3], [-0.8, 25.0], [0.333, -21.9]):
        pwm.get_input_port(0).FixValue(ctx, u)
        y = pwm.get_output_port(0).Eval(ctx)
        assert np.all(np.abs(y - np.array(u)) <= lsb / 2 + 1e-12)
        np.testing.assert_allclose((y - lo) / lsb, np.round((y - lo) / lsb),
                                   atol=1e-9)
    # The bounds themselves are grid points.
    pwm.get_input_port(0).FixValue(ctx, lo)
    np.testing.assert_allclose(pwm.get_output_port(0).Eval(ctx), lo,
                               atol=1e-12)


def test_actuator_fault_clips_one_joint_from_its_time():
    lo, hi = np.array([-0.8, -22.0, -3.0]), np.array([0.9, 25.0, 2.0])
    fault = ActuatorFault(
        ActuatorFaultConfig(joint=1, time=0.5, capacity=0.25), lo, hi
    )
    builder = DiagramBuilder()
    u = np.array([0.85, 20.0, -2.9])
    src = builder.AddSystem(ConstantVectorSource(u))
    builder.AddSystem(fault)
    builder.Connect(src.get_output_port(), fault.GetInputPort("tau_in"))
    simulator = Simulator(builder.Build())
    context = fault.GetMyContextFromRoot(simulator.get_mutable_context())
    simulator.AdvanceTo(0.49)
    np.testing.assert_array_equal(fault.GetOutputPort("tau").Eval(context), u)
    simulator.AdvanceTo(0.51)
    # Joint 1 to 0.25 [-22, 25] = [-5.5, 6.25]; the others untouched.
    np.testing.assert_array_equal(fault.GetOutputPort("tau").Eval(context),
                                  [0.85, 6.25, -2.9])


def test_flop_counter_on_kernels_by_hand():
    """The counter on two kernels counted by hand: friction_into is, per
    joint, v / eps, tanh (20), 4 multiplications and 2 additions (27; with
    eps = 0 the sign is comparisons, free: 6); eq 56's
    gravity_into is 2 cosines (40) and 5 multiplications."""
    k = counting_kernels(base, scorbot)
    coeffs = np.ones((3, 4))
    v = np.array([0.1, -0.2, 0.0, 3.0])
    assert count_flops(k["friction_into"], v, coeffs, 0.01, np.empty(4)) \
        == 4 * 27
    assert count_flops(k["friction_into"], v, coeffs, 0.0, np.empty(4)) \
        == 4 * 6
    assert count_flops(k["gravity_into"], np.zeros(3), scorbot.PAPER_PARAMS
                       .to_vector(), np.empty(3)) == 45
    # The counting copy computes what the kernel computes.
    out, ref = np.empty(4), np.empty(4)
    k["friction_into"](v, coeffs, 0.01, out)
    base.friction_into(v, coeffs, 0.01, ref)
    np.testing.assert_array_equal(out, ref)


def test_step_cost(setup):
    """At least the Gauss-Newton normal matrix and its Cholesky factor: m
    (m + 1) flops per extrapolation state for the m nonzero entries of its
    Psi (nz at the nz states e_i, 2 nz - 1 at the nz (nz - 1) states
    e_i +- e_j), and nw^3 / 3; a sample the schedule skips costs less.
    (The Cortex-M4F estimate against the instructions measured on the
    target: test_firmware.py.)"""
    config, model, _, _ = setup
    law = make_law(config, model)
    cost = step_cost(DiscreteChoc(law, law.riccati_weights(), T), samples=3)
    nz, nw = 2 * model.n, law.num_weights
    learner = (nz * nz * (nz + 1) + nz * (nz - 1) * (2 * nz - 1) * 2 * nz
               + nw**3 / 3)
    assert cost["flops_per_step"] > learner
    assert 0 < cost["flops_per_step_without_learner"] < (
        cost["flops_per_step"] - learner)
    assert cost["python_step_median_us"] > 0
