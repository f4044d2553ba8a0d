"""The sampled CHOC of issue 16: the prediction and observer kernels, the
sampled design (the linearized sampled loop and its damping), the options'
wiring and validation, the learning schedules, the torque-variation
metrics, and short closed-loop runs. The 120 s claims are slow checks."""

import dataclasses

import numpy as np
import pytest

from chop_drake import disk_cache, simulation
from chop_drake.analysis.flops import step_flops
from chop_drake.analysis.metrics import torque_variation, window_chatter
from chop_drake.configuration import ConfigError, load_config
from chop_drake.controllers.limits.saturation import tau_a_band
from chop_drake.controllers.sampled import design as sd
from chop_drake.controllers.sampled import kernels as sk
from chop_drake.controllers.sampled import plant_period
from chop_drake.controllers.sampled import tuning as sampled_tuning
from chop_drake.controllers.sampled.discrete import DiscreteChoc
from chop_drake.controllers.sampled.tuning import design_for_config
from chop_drake.diagram import build_diagram, make_law
from chop_drake.simulation import simulate
from chop_drake.systems.arms.registry import make_model

T = 0.01


@pytest.fixture(scope="module")
def scorbot():
    config = load_config(data="variant: zoh")
    return config, make_model(config.robot)


def _controller(config, model, learning="off", theta_scale=1.0, **kwargs):
    choc = dataclasses.replace(
        config.choc, learning=learning,
        theta=[theta_scale * x for x in config.choc.theta])
    law = make_law(dataclasses.replace(config, choc=choc), model)
    chi1, chi2 = np.asarray(config.chi1), np.asarray(config.chi2)
    lo, hi = tau_a_band(chi1, chi2, choc.nu1, choc.nu2, choc.tau_a_band)
    return DiscreteChoc(law, law.riccati_weights(law.q_critic), T,
                        torque_limits=(lo, hi, chi1, chi2), **kwargs)


# -- the prediction kernel ---------------------------------------------
def test_prediction_by_hand_without_velocity_dependence():
    """h constant and no friction slope: q_n = q + T v + T^2 a / 2 and
    v_n = v + T a, a = H^-1 (tau - h) + w, exactly."""
    H = np.array([[2.0, 0.3], [0.3, 1.0]])
    h = np.array([0.5, -0.2])
    tau = np.array([1.0, 0.4])
    w = np.array([0.1, -0.3])
    q, v = np.array([0.2, -0.1]), np.array([0.5, 0.25])
    qn, vn = np.empty(2), np.empty(2)
    sk.predict_state(q, v, tau, w, H, h, np.zeros((3, 2)), 0.01, T, qn, vn)
    a = np.linalg.solve(H, tau - h) + w
    np.testing.assert_allclose(vn, v + T * a, rtol=0, atol=1e-15)
    np.testing.assert_allclose(qn, q + T * v + 0.5 * T * T * a, rtol=0,
                               atol=1e-15)


def _predicted_and_integrated(model, q, v, tau, period):
    H, h = model.dynamics(q, v)
    qn, vn = np.empty(model.n), np.empty(model.n)
    sk.predict_state(q, v, tau, np.zeros(model.n), H, h,
                     model.friction.coeffs, model.friction.epsilon, period,
                     qn, vn)
    x = plant_period._plant_period(model, np.concatenate([q, v]), tau, period,
                         substeps=200)
    return qn - x[:model.n], vn - x[model.n:], vn - v


@pytest.mark.parametrize("v0", [0.2, 0.003])  # outside / inside the band
def test_prediction_against_the_plant_over_one_period(scorbot, v0):
    """Against the nominal plant's own integration over T (RK4, 200
    steps): second order in T, in and out of the Coulomb band (where the
    friction's slope changes by sigma / eps = 1.9 N*m*s/rad within the
    period, on inertias of 0.006-0.02)."""
    _, model = scorbot
    q = np.array([0.05, 0.9, -0.5])
    v = np.full(3, v0)
    tau = model.dynamics(q, v)[1] + np.array([0.02, -0.03, 0.04])
    dq, dv, change = _predicted_and_integrated(model, q, v, tau, T)
    # Within 2 % of what the torque does over the period on the velocity
    # (v_n - v), 5 % on the position (T (v_n - v) / 2).
    assert np.all(np.abs(dv) < 0.02 * np.abs(change))
    assert np.all(np.abs(dq) < 0.05 * 0.5 * T * np.abs(change))
    dq2, dv2, _ = _predicted_and_integrated(model, q, v, tau, T / 2)
    assert np.abs(dv2).max() < np.abs(dv).max() / 2.5  # second order


def test_friction_slope_is_the_derivative(scorbot):
    _, model = scorbot
    v = np.array([0.003, -0.02, 0.2])
    slope = np.empty(3)
    sk.friction_slope(v, model.friction.coeffs, model.friction.epsilon,
                      slope)
    e = 1e-7
    fd = (model.friction(v + e) - model.friction(v - e)) / (2 * e)
    np.testing.assert_allclose(slope, fd, rtol=1e-6)


def test_reference_ahead_and_applied_torque():
    qr1, qdr1 = np.empty(1), np.empty(1)
    sk.reference_ahead(np.array([1.0]), np.array([2.0]), np.array([4.0]),
                       0.1, qr1, qdr1)
    assert qr1[0] == pytest.approx(1.0 + 0.2 + 0.02)
    assert qdr1[0] == pytest.approx(2.4)
    out = np.empty(2)
    sk.applied_torque(np.array([2.0, -0.1]), np.array([0.1, -0.9]),
                      np.array([-0.7, -0.7]), np.array([0.75, 0.75]),
                      np.array([-0.8, -0.8]), np.array([0.9, 0.9]), out)
    np.testing.assert_allclose(out, [0.85, -0.8])


# -- the observer -------------------------------------------------------
def test_observer_gains_deadbeat_and_alpha_beta_gamma():
    """Poles at 0 on the undamped triple integrator: the deadbeat
    alpha-beta-gamma gains [1, 3/2, 1]; any bandwidth puts the three
    poles of (I - K C) Phi at exp(-bandwidth T)."""
    np.testing.assert_allclose(sd.observer_gains(T, 1e5)[:, 0],
                               [1.0, 1.5, 1.0], atol=1e-9)
    for bw, m, d in ((40.0, 0.0126, 0.52), (100.0, 0.006, 2.4)):
        g = sd.observer_gains(T, bw, [m], [d])[:, 0]
        den = m + 0.5 * T * d
        a, c = (m - 0.5 * T * d) / den, T * m / den
        Phi = np.array([[1, 0.5 * T * (1 + a), 0.5 * T * c], [0, a, c],
                        [0, 0, 1.0]])
        K = np.array([g[0], g[1] / T, g[2] / T**2])
        M = (np.eye(3) - np.outer(K, [1.0, 0.0, 0.0])) @ Phi
        np.testing.assert_allclose(np.poly(M), np.poly([np.exp(-bw * T)] * 3),
                                   atol=1e-9)


def test_observer_error_poles_of_the_kernels(scorbot):
    """The observer stage of the sampled step (prediction and correction
    kernels), linearized in its own state at a fixed measurement, has its
    poles near exp(-bandwidth T) (designed on the diagonal of H: the
    coupling moves them a little)."""
    from chop_drake.controllers.sampled.step_layout import (
        SC_SAMPLE,
        state_offsets,
    )
    from chop_drake.controllers.sampled.step_stages import observe

    config, model = scorbot
    ctrl = _controller(config, model, delay_samples=1,
                       observer_gains=sd.design_observer_gains(
                           model, make_law(config, model).q_critic, T, 40.0))
    law, step, n = ctrl.law, ctrl.sampled_step, 3
    fcoef, feps = step.constants[1:3]
    gains, hw = step.constants[-3:-1]
    nw = law.num_weights
    _, _, _, _, _, s_held, s_obs, s_sched, _ = state_offsets(n, nw)
    q, v = law.q_critic, np.full(3, 0.2)
    base = step.initial_state(np.zeros(nw))
    base[s_held:s_held + n] = model.dynamics(q, v)[1]  # the held tau^a
    base[s_sched + SC_SAMPLE] = 5.0

    def obs(x):
        state = base.copy()
        state[s_obs:s_sched] = x
        H, h = model.dynamics(x[:n], x[n:2 * n])
        y, vs = q + T * v, v.copy()
        observe(state, H, h, fcoef, feps, gains, hw, n, nw, y, vs)
        return state[s_obs:s_sched]

    x0 = np.concatenate([q, v, np.zeros(n)])
    J = np.array([(obs(x0 + 1e-7 * e) - obs(x0 - 1e-7 * e)) / 2e-7
                  for e in np.eye(3 * n)]).T
    poles = np.abs(np.linalg.eigvals(J))
    assert np.all(np.abs(poles - np.exp(-40.0 * T)) < 0.08)


# -- the sampled design ---------------------------------------------------
def test_equivalent_damping():
    zeta, w = 0.3, 50.0
    lam = -zeta * w + 1j * w * np.sqrt(1 - zeta**2)
    assert sd.equivalent_damping([np.exp(lam * T)], T)[0] == pytest.approx(
        zeta)
    z = -0.5  # the Nyquist mode
    a = np.log(0.5)
    assert sd.equivalent_damping([z], T)[0] == pytest.approx(
        -a / np.hypot(a, np.pi))
    assert sd.equivalent_damping([0.9, 0.0], T).tolist() == [1.0, 1.0]
    assert sd.equivalent_damping([-1.2], T)[0] < 0


def _closed_loop_jacobian(ctrl, model, q, v):
    """The continuous loop x_dot = f(x, tau(x)), linearized (tau from the
    law's step at x: the same law, without the hold)."""
    n = model.n
    sl = ctrl.slices
    xd = ctrl.get_packed_state(ctrl.CreateDefaultContext())
    lo, hi, chi1, chi2 = ctrl._limits

    def f(x):
        out = ctrl.step(xd, x, q, v, np.zeros(n), sample=1)
        tau = np.clip(np.clip(out[sl["tau_a"]], lo, hi) + out[sl["tau_star"]],
                      chi1, chi2)
        return np.concatenate([x[n:], model.forward_dynamics(x[:n], x[n:],
                                                             tau)])

    x0 = np.concatenate([q, v])
    return np.array([(f(x0 + 1e-7 * e) - f(x0 - 1e-7 * e)) / 2e-7
                     for e in np.eye(2 * n)]).T


def test_sampled_loop_tends_to_the_continuous_loop(scorbot):
    """As T -> 0 the sampled loop's eigenvalues z are exp(lambda T) with
    lambda the continuous closed loop's (an independent linearization of
    the same law without the hold); and the design keeps Theta (s = 1)."""
    config, model = scorbot
    q = make_law(config, model).q_critic
    v = sd.analysis_velocity(model)
    lam = np.linalg.eigvals(_closed_loop_jacobian(
        _controller(config, model), model, q, v))
    period = 1e-4
    ctrl = _controller(config, model)
    ctrl._period = period
    J = sd.loop_jacobian(ctrl, model, q, v, False)
    z = np.linalg.eigvals(J)
    z = z[np.abs(z) > 1e-3]
    lam_d = np.log(z.astype(complex)) / period
    for x in lam:
        assert np.min(np.abs(lam_d - x)) < 0.02 * abs(x) + 0.5
    zoh1 = build_diagram(load_config(data="{variant: zoh, sample_period: "
                                          "0.001, duration: 1}"))
    assert zoh1.controller.systems["law"].sampled_design.theta_scale == 1.0


def test_loop_with_compensated_delay_is_the_undelayed_loop(scorbot):
    """With the delay compensated by an exact model, the delayed loop's
    nonzero eigenvalues are the undelayed loop's (u_k+1 = K x_k+1); the
    prediction is second order, so they agree closely, and without the
    compensation the delay makes the loop worse."""
    config, model = scorbot
    q = make_law(config, model).q_critic
    v = sd.analysis_velocity(model)

    def radius(**kw):
        ctrl = _controller(config, model, theta_scale=0.5, **kw)
        return np.abs(np.linalg.eigvals(
            sd.loop_jacobian(ctrl, model, q, v, False))).max()

    r0 = radius()
    r_comp = radius(delay_samples=1, delay_compensation=True)
    r_delay = radius(delay_samples=1)
    assert abs(r_comp - r0) < 0.05
    assert r_delay > r0 + 0.2


def test_emitted_torques_are_the_ones_applied_a_sample_later(scorbot):
    """emit_computed (for a transport that applies each torque at the next
    sample itself): what sample k emits is what the block without it
    applies at sample k + 1, over random states and references; the
    block without it applies zero at sample 0."""
    config, model = scorbot
    blocks = [_controller(config, model, learning=config.choc.learning,
                          delay_samples=1, delay_compensation=True,
                          feedthrough=True, emit_computed=emit)
              for emit in (True, False)]
    contexts = [b.CreateDefaultContext() for b in blocks]
    rng = np.random.default_rng(3)
    out = {True: [], False: []}
    for k in range(6):
        x = np.concatenate([[0.1, 0.6, -0.7] + 0.05 * rng.standard_normal(3),
                            0.2 * rng.standard_normal(3)])
        ref = [[0.1, 0.6, -0.7] + 0.05 * rng.standard_normal(3),
               0.1 * rng.standard_normal(3), rng.standard_normal(3)]
        for emit, block, ctx in zip((True, False), blocks, contexts,
                                    strict=True):
            ctx.SetTime(k * T)
            block.GetInputPort("state").FixValue(ctx, x)
            for name, value in zip(("delta_ref", "delta_ref_dot",
                                    "delta_ref_ddot"), ref, strict=True):
                block.GetInputPort(name).FixValue(ctx, value)
            out[emit].append(np.concatenate([
                block.GetOutputPort(name).Eval(ctx)
                for name in ("tau_a", "tau_star")]))
            block.set_packed_state(ctx, block.step(
                block.get_packed_state(ctx), x, *ref, sample=k))
    assert not np.any(out[False][0])
    assert np.any(out[True][0])
    np.testing.assert_array_equal(out[False][1:], out[True][:-1])
    with pytest.raises(ValueError, match="emit_computed needs"):
        _controller(config, model, delay_samples=1, emit_computed=True)


def test_design_finds_the_stiffest_damped_theta(scorbot):
    """The default zoh design: the unscaled (hold) design's sampled loop
    is unstable (damping < 0: the chatter), the chosen scale meets the
    target, and a 20 % stiffer one does not."""
    config, model = scorbot
    h = build_diagram(load_config(data="{variant: zoh, duration: 1}"))
    d = h.controller.systems["law"].sampled_design
    assert d.damping_unscaled < 0
    assert 0.2 < d.theta_scale < 1.0
    assert d.damping >= d.target == config.choc.sampled_damping
    v = sd.analysis_velocity(model)
    stiffer = sd.loop_damping(_controller(config, model,
                                          theta_scale=1.2 * d.theta_scale),
                              model, d.poses, False, v)
    assert stiffer < d.target
    law = h.controller.systems["law"]
    np.testing.assert_allclose(law.theta, d.theta_scale * np.repeat(
        config.choc.theta, 3))


def test_design_over_loads_holds_the_lighter_arm(scorbot):
    """The nominal design's loop is unstable on a plant of half the load
    (the arm lighter than the model: tau* acts through a smaller
    inertia); sampled_design_loads [0.5, 1] finds a softer Theta whose
    loop meets the target on both plants."""
    config, model = scorbot
    v = sd.analysis_velocity(model)
    half = model.scaled(0.5)
    nominal = build_diagram(load_config(data="{variant: zoh, duration: 1}"))
    d1 = nominal.controller.systems["law"].sampled_design
    ctrl1 = _controller(config, model, theta_scale=d1.theta_scale)
    assert sd.loop_damping(ctrl1, half, d1.poses, False, v) < 0
    both = build_diagram(load_config(data=(
        "{variant: zoh, duration: 1, choc: {sampled_design_loads: "
        "[0.5, 1.0]}}")))
    d2 = both.controller.systems["law"].sampled_design
    assert d2.theta_scale < d1.theta_scale
    ctrl2 = _controller(config, model, theta_scale=d2.theta_scale)
    for plant in (model, half):
        assert sd.loop_damping(ctrl2, plant, d2.poses, False, v) >= (
            d2.target - 1e-9)


@pytest.mark.parametrize("loads", ["[]", "[0.0]", "[.nan]", "[-1.0]"])
def test_bad_design_loads_name_the_field(loads):
    with pytest.raises(ConfigError, match="choc.sampled_design_loads"):
        load_config(data=f"{{variant: zoh, choc: {{sampled_design_loads: "
                         f"{loads}}}}}")


# -- wiring and validation ---------------------------------------------
def test_stm32_preset_wires_compensation_and_observer():
    config = load_config(data="{variant: zoh, hardware: {preset: stm32}, "
                              "duration: 1}")
    hw = config.hardware
    assert hw.delay_compensation and hw.velocity_observer
    assert hw.delay_samples == 1
    ctrl = build_diagram(config).controller.systems["critic"]
    assert ctrl._compensate and ctrl._gains.shape == (3, 3)
    assert ctrl.slices["observer"].stop - ctrl.slices["observer"].start == 9
    plain = build_diagram(load_config(data="{variant: zoh, duration: 1}"))
    ctrl = plain.controller.systems["critic"]
    assert not ctrl._compensate and ctrl._gains is None


@pytest.mark.parametrize("text, field", [
    ("{variant: zoh, hardware: {delay_compensation: true}}",
     "hardware.delay_compensation"),
    ("{variant: zoh, hardware: {velocity_observer: true, "
     "observer_bandwidth: 0}}", "hardware.observer_bandwidth"),
    ("{hardware: {velocity_observer: true}}", "hardware"),
    ("{variant: zoh, controller: rac, hardware: {delay_samples: 1, "
     "delay_compensation: true}}", "hardware.delay_compensation"),
    ("{variant: zoh, choc: {sampled_design: dt}}", "choc.sampled_design"),
    ("{variant: zoh, choc: {sampled_damping: 1.0}}",
     "choc.sampled_damping"),
    ("{variant: zoh, choc: {learning_period: 0}}", "choc.learning_period"),
    ("{variant: zoh, choc: {learning_period: 40}}", "choc.learning_period"),
    # The default period (null: the samples in 10 ms) is no field of the
    # user's: the too-large step is alpha's.
    ("{variant: zoh, sample_period: 0.001, choc: {alpha: 250}}",
     "choc.alpha"),
    ("{variant: zoh, choc: {learning_until: -1}}", "choc.learning_until"),
    ("{variant: zoh, choc: {learning_freeze_residual: 0}}",
     "choc.learning_freeze_residual"),
    ("{choc: {learning_period: 2}}", "choc.learning_period"),
    ("{choc: {learning_until: 5}}", "choc.learning_until"),
    ("{variant: zoh, choc: {extrapolation_states: all}}",
     "choc.extrapolation_states"),
    ("{steady_windows: [[5, 1]]}", "steady_windows[0]"),
])
def test_validation_names_the_field(text, field):
    with pytest.raises(ConfigError) as e:
        load_config(data=text)
    assert str(e.value).startswith(field)


# -- learning schedules -------------------------------------------------
def _schedule_run(choc, duration=0.5):
    config = load_config(data=f"{{variant: zoh, duration: {duration}, "
                              f"choc: {choc}}}")
    h = build_diagram(config)
    ctrl = h.controller.systems["critic"]
    ctx = ctrl.CreateDefaultContext()
    xd = ctrl.get_packed_state(ctx)
    law = ctrl.law
    x = np.concatenate([law.q_init + 1e-3, np.zeros(3)])
    ref = (law.q_critic, np.zeros(3), np.zeros(3))
    ws = []
    for k in range(int(round(duration / T))):
        xd = ctrl.step(xd, x, *ref, sample=k)
        ws.append(xd[ctrl.slices["weights"]].copy())
    return ctrl, xd, np.array(ws)


def test_learning_every_k_samples():
    ctrl, xd, ws = _schedule_run("{learning_period: 5}")
    moved = np.any(np.diff(ws, axis=0) != 0, axis=1)
    # The learner runs at samples 0, 5, 10, ...: the weights move into
    # samples 5, 10, ... only.
    assert np.flatnonzero(moved).tolist() == list(range(4, 49, 5))
    assert xd[ctrl.slices["schedule"]][1] == 10


def test_learning_until_and_freeze():
    ctrl, xd, ws = _schedule_run("{learning_until: 0.2}")
    assert np.all(np.diff(ws[20:], axis=0) == 0)
    assert np.any(np.diff(ws[:20], axis=0) != 0)
    assert xd[ctrl.slices["schedule"]][1] == 20
    ctrl, xd, ws = _schedule_run("{learning_freeze_residual: 0.5}")
    sched = xd[ctrl.slices["schedule"]]
    assert sched[0] == 1 and 0 < sched[1] < 50
    assert np.all(np.diff(ws[int(sched[1]):], axis=0) == 0)


def test_minimal_extrapolation_states_solve_the_step_exactly():
    """21 states for 21 weights: the Gauss-Newton step zeroes the
    linearized residuals (a square, full-rank system)."""
    config = load_config(data="{variant: zoh, choc: {extrapolation_states: "
                              "minimal}}")
    law = make_law(config, make_model(config.robot))
    assert law.Zx.shape == (law.num_weights, law.nz)
    full = make_law(load_config(data="variant: zoh"),
                    make_model(config.robot))
    assert full.Zx.shape == (law.nz**2, law.nz)


def test_schedules_cut_the_counted_cost():
    config = load_config(data="{variant: zoh, duration: 1, choc: "
                              "{learning_until: 0.5, extrapolation_states: "
                              "minimal}}")
    r = simulate(config)
    cost = r.metrics["control_step_cost"]
    base = simulate(load_config(data="{variant: zoh, duration: 0.05}"))
    full = base.metrics["control_step_cost"]["flops_per_step"]
    assert cost["flops_per_step"] < 0.7 * full
    assert cost["learner_runs"] == 50 and cost["samples"] == 100
    mean = cost["flops_per_step_without_learner"] + 0.5 * (
        cost["flops_per_step"] - cost["flops_per_step_without_learner"])
    assert cost["flops_per_step_mean"] == pytest.approx(mean)


# -- torque variation ---------------------------------------------------
def test_torque_variation_and_alternation_by_hand():
    t = np.arange(10)
    tau = np.stack([0.01 * (-1.0) ** t, 1e-3 * t, 1e-4 * (-1.0) ** t], 1)
    rms, alt = torque_variation(tau, np.ones(10, bool), 1e-3)
    np.testing.assert_allclose(rms, [0.02, 1e-3, 2e-4])
    # Joint 1 flips every sample; joint 2 never; joint 3 flips but its
    # changes are below the threshold.
    assert alt == [1.0, 0.0, 0.0]


def test_short_zoh_run_has_no_alternation():
    """Joint 3 of the hold design chatters by 8-12 s (the limit cycle of
    the period-2 mode); the default sampled design does not."""
    text = ("{variant: zoh, duration: 12, parameter_change: null, "
            "windows: [[8, 12]], steady_windows: [[8, 12]]%s}")
    default = simulate(load_config(data=text % ""))
    hold = simulate(load_config(
        data=text % ", choc: {sampled_design: hold}"))
    d = default.metrics["steady_windows"][0]
    h = hold.metrics["steady_windows"][0]
    assert max(d["torque_variation_rms"]) < 1e-3
    assert max(d["torque_alternation"]) == 0.0
    assert max(d["max_abs_joint_error_rad"]) < 1e-4
    assert max(h["torque_variation_rms"]) > 1e-2
    assert max(h["torque_alternation"]) > 0.1
    assert default.metrics["windows"][0]["torque_alternation"] is not None
    # The windows name the chatter, the joint that does it.
    assert default.metrics["windows"][0]["torque_chatter"] is None
    chatter = hold.metrics["windows"][0]["torque_chatter"]
    assert chatter["joint"] == 2 and chatter["alternation"] > 0.1


def test_window_chatter_by_hand():
    """A joint chatters when more than 10 % of its samples reverse and its
    rms step exceeds 1 % of its range; the worst such joint is named."""
    rng = [2.0, 2.0, 2.0]
    # Joint 0 reverses often but by 0.5 % of its range; joint 1 by 5 %;
    # joint 2 by 20 % but at 5 % of its samples.
    assert window_chatter([0.01, 0.1, 0.4], [0.5, 0.5, 0.05], rng) == {
        "joint": 1, "alternation": 0.5, "step_rms_nm": 0.1,
        "step_fraction_of_range": 0.05}
    assert window_chatter([0.01, 0.1, 0.4], [0.5, 0.1, 0.05], rng) is None
    assert window_chatter(None, None, rng) is None


# -- the claims (slow) ------------------------------------------------
def _claims(metrics):
    errs = [max(w["max_abs_joint_error_rad"]) for w in metrics["windows"]]
    return errs[0] <= 1.2e-3 and errs[1] <= 4e-3 and errs[2] <= 1.2e-3


@pytest.mark.slow
def test_default_zoh_meets_the_claims_smoothly():
    m = simulate(load_config(data="variant: zoh")).metrics
    assert _claims(m)
    for w in m["steady_windows"]:
        assert max(w["torque_variation_rms"]) <= 1e-3
        assert max(w["torque_alternation"]) == 0.0


@pytest.mark.slow
def test_stm32_meets_the_claims():
    m = simulate(load_config(data="{variant: zoh, hardware: "
                                  "{preset: stm32}}")).metrics
    assert _claims(m)
    for w in m["steady_windows"]:
        assert max(w["torque_variation_rms"]) <= 5e-3


def test_the_design_is_kept_on_disk_and_redone_when_its_inputs_change(
        tmp_path, monkeypatch):
    """A second process (here: the in-process cache emptied) reads the
    design from its file instead of searching again; another
    sampled_damping is another file, designed anew."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(disk_cache, "_MEMORY", {})
    config = load_config(data="variant: zoh\nduration: 1.0\n")
    model = make_model(config.robot)
    first = design_for_config(config, model, make_law)
    files = list((tmp_path / "sampled_designs").glob("*.json"))
    assert len(files) == 1

    def no_search(*args, **kwargs):
        raise AssertionError("searched again")

    monkeypatch.setattr(disk_cache, "_MEMORY", {})
    monkeypatch.setattr(sampled_tuning, "theta_scale", no_search)
    again = design_for_config(config, model, make_law)
    assert again.theta_scale == first.theta_scale < 1.0
    assert again.damping == first.damping
    np.testing.assert_array_equal(again.poses, first.poses)
    other = dataclasses.replace(
        config, choc=dataclasses.replace(config.choc, sampled_damping=0.2))
    with pytest.raises(AssertionError, match="searched again"):
        design_for_config(other, model, make_law)
    # An unreadable file is designed anew, not an error.
    files[0].write_text("{not json")
    monkeypatch.setattr(disk_cache, "_MEMORY", {})
    with pytest.raises(AssertionError, match="searched again"):
        design_for_config(config, model, make_law)


def test_the_step_flop_count_is_kept_per_config(tmp_path, monkeypatch):
    """A zoh run's flop count (metrics.json's control_step_cost) is counted
    once per config and read back from its file; another config counts
    anew, and a cached count is the one counting gives."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(disk_cache, "_MEMORY", {})
    config = load_config(data="variant: zoh\nduration: 0.2\n")
    critic = build_diagram(config).controller.systems["critic"]
    first = simulation.cached_step_flops(config, critic)
    assert first == step_flops(critic)
    assert first["flops_per_step"] > first["flops_per_step_without_learner"]
    assert len(list((tmp_path / "step_flops").glob("*.json"))) == 1

    def no_count(controller):
        raise AssertionError("counted again")

    monkeypatch.setattr(disk_cache, "_MEMORY", {})
    monkeypatch.setattr(simulation, "step_flops", no_count)
    assert simulation.cached_step_flops(config, critic) == first
    other = load_config(data="variant: zoh\nduration: 0.2\n"
                             "choc: {learning: off}\n")
    with pytest.raises(AssertionError, match="counted again"):
        simulation.cached_step_flops(other, critic)


def test_the_design_plant_period_stops_at_an_overflow():
    """A nearly singular inertia makes the design's RK4 period overflow:
    the state becomes NaN, and the model (whose MultibodyPlant rejects a
    non-finite velocity by ending the process) is not called with it."""
    from chop_drake.controllers.sampled.plant_period import _plant_period

    class Model:
        n, calls = 1, 0

        def forward_dynamics(self, q, v, tau):
            Model.calls += 1
            assert np.all(np.isfinite(q)) and np.all(np.isfinite(v))
            return 1e200 * v * v  # overflows within the first substeps

    with np.errstate(over="ignore", invalid="ignore"):
        x = _plant_period(Model(), np.array([0.0, 1.0]), np.zeros(1), 0.01)
    assert np.all(np.isnan(x))
    assert 0 < Model.calls < 4 * 8


class _StiffJoint:
    """One joint of inertia m behind a viscous damper d, no gravity:
    q_ddot = (tau - d v) / m, a mode of d / m = 2,500 /s (a random
    7-joint arm's wrist)."""

    n, m, d = 1, 4.0e-4, 1.0

    def forward_dynamics(self, q, v, tau):
        return (tau - self.d * v) / self.m


def test_the_design_plant_period_follows_a_stiff_joint():
    """The one-period map of the stiff joint against its exact solution
    (A = [[1, (1 - e) / lam], [0, e]], e = exp(-lam T), B = [(T - (1 - e)
    / lam) / d, (1 - e) / d]): the substeps follow the mode (8 RK4
    substeps of 10 ms grow it 53-fold per period), and the
    linearization is the exact map's."""
    joint, period = _StiffJoint(), 0.01
    lam = joint.d / joint.m
    e = np.exp(-lam * period)
    k = plant_period.plant_substeps(joint, np.zeros(1), np.zeros(1),
                                    np.zeros(1), period)
    assert k >= lam * period / plant_period.PLANT_STEP_RHO
    x0 = np.array([0.0, 1.0])
    fixed = plant_period._plant_period(joint, x0, np.zeros(1), period)
    assert abs(fixed[1]) > 10.0
    A, B = plant_period.plant_linearization(joint, np.zeros(1), np.ones(1),
                                            np.ones(1), period)
    np.testing.assert_allclose(A, [[1.0, (1 - e) / lam], [0.0, e]],
                               rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(
        B, [[(period - (1 - e) / lam) / joint.d], [(1 - e) / joint.d]],
        rtol=1e-5, atol=1e-9)


def test_a_design_that_meets_no_target_warns_and_runs_softest(monkeypatch):
    """No Theta scale reaches the damping: the design says so and keeps
    the smallest scale; one that does is found without a warning."""
    monkeypatch.setattr(sd, "loop_damping", lambda s, *a: -0.5 + 0.1 * s)
    with pytest.warns(sd.SampledDesignWarning, match="no Theta scale"):
        d = sd.theta_scale(lambda s: s, [None], [None], False, [0.0], 0.1)
    assert d.theta_scale == sd.S_MIN and d.damping < 0.1
    monkeypatch.setattr(sd, "loop_damping", lambda s, *a: 0.3 - 0.4 * s)
    d = sd.theta_scale(lambda s: s, [None], [None], False, [0.0], 0.1)
    assert 0.4 < d.theta_scale <= 0.5 and d.damping >= 0.1


def test_the_design_linearizes_each_plant_once(scorbot, monkeypatch):
    """Across a design's Theta scales the plant's period map at a pose is
    the same: it is computed once, and the loop is the one computed
    without the memo."""
    config, model = scorbot
    q = make_law(config, model).q_critic
    v = sd.analysis_velocity(model)
    calls = []
    linearize = sd.plant_linearization
    monkeypatch.setattr(sd, "plant_linearization",
                        lambda *a: calls.append(1) or linearize(*a))
    seen = {}
    for s in (1.0, 0.5):
        ctrl = _controller(config, model, theta_scale=s)
        J = sd.loop_jacobian(ctrl, model, q, v, False, plants_seen=seen)
        np.testing.assert_array_equal(
            J, sd.loop_jacobian(ctrl, model, q, v, False))
    assert len(seen) == 1 and len(calls) == 3
