"""The adaptive CHOC's parameter estimator (issue 13): the models'
regressors against the equations of motion (finite differences along a
motion), the Gauss-Newton update against numpy's least squares, the
estimator alone (identification on a known motion, the box, the purge)
and short closed loops through a load change, continuous and zoh."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from chop_drake.configuration import load_config
from chop_drake.controllers.adaptation.config import AdaptationConfig
from chop_drake.controllers.adaptation.estimator import ParameterEstimator
from chop_drake.controllers.adaptation.kernels import (
    dominates,
    gauss_newton_rate,
    theta_rate,
)
from chop_drake.simulation import simulate
from chop_drake.systems.arms.registry import RobotConfig, make_model

RNG = np.random.default_rng(11)
ARMS = [("scorbot", "analytic"), ("scorbot", "multibody"),
        ("planar2", "multibody"), ("puma560", "multibody"),
        ("panda", "multibody")]


@pytest.mark.parametrize("name, kind", ARMS)
def test_regressor_is_the_equation_of_motion(name, kind):
    """H a + C v + G + F = d/dt(Yp theta) + Yr theta along q(t) with
    q_dot = v, v_dot = a (central differences), and Yp theta = H v."""
    model = make_model(RobotConfig(name=name), kind)
    n = model.n
    q, v, a = (RNG.uniform(-0.8, 0.8, n) for _ in range(3))
    theta = model.parameters
    Yp, Yr = model.regressor(q, v)
    np.testing.assert_allclose(Yp @ theta, model.mass_matrix(q) @ v,
                               atol=1e-12)
    h = 1e-5
    plus, _ = model.regressor(q + h * v, v + h * a)
    minus, _ = model.regressor(q - h * v, v - h * a)
    lhs = model.mass_matrix(q) @ a + model.bias(q, v) + model.friction(v)
    rhs = (plus - minus) @ theta / (2 * h) + Yr @ theta
    np.testing.assert_allclose(rhs, lhs, atol=1e-7 * np.abs(lhs).max())


@pytest.mark.parametrize("name, kind", ARMS)
def test_parameters_scale_the_dynamics(name, kind):
    """set_parameters(2 theta) gives the arm with the load doubled."""
    model = make_model(RobotConfig(name=name), kind)
    heavy = make_model(RobotConfig(name=name), kind).scaled(2.0)
    q, v = RNG.uniform(-1, 1, model.n), RNG.uniform(-1, 1, model.n)
    model.set_parameters(2.0 * model.parameters)
    np.testing.assert_allclose(model.mass_matrix(q), heavy.mass_matrix(q),
                               rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(model.dynamics(q, v)[1], heavy.dynamics(
        q, v)[1], rtol=1e-12, atol=1e-15)


def test_gauss_newton_rate_solves_the_regularized_least_squares():
    m, n, P = 5, 3, 4
    Y = RNG.normal(size=(P, n, m))
    t = RNG.normal(size=(P, n))
    scale = RNG.uniform(0.5, 2.0, m)
    theta = RNG.normal(size=m)
    Ys = Y * scale
    A = sum(y.T @ y for y in Ys)
    c = sum(y.T @ tj for y, tj in zip(Ys, t, strict=True))
    out = np.empty(m)
    gauss_newton_rate(np.zeros((n, m)), np.zeros(n), A, c, theta, scale,
                      theta / scale, False, 3.0, 1e-4, out)
    J = np.concatenate(Ys)
    res = np.concatenate(t) - np.concatenate(Y) @ theta
    mu = 1e-4 * np.trace(A) / m
    step = np.linalg.solve(J.T @ J + mu * np.eye(m), J.T @ res)
    np.testing.assert_allclose(out, 3.0 * scale * step, rtol=1e-10)


def test_load_factor_prior_moves_an_unexcited_parameter_with_the_rest():
    """A direction without data follows the factor the others show."""
    m = 3
    scale = np.ones(m)
    xi0 = np.ones(m)
    A = np.diag([1.0, 1.0, 0.0])  # parameter 3 unexcited
    theta = np.array([2.0, 2.0, 1.0])
    c = A @ theta  # residuals zero: 1 and 2 are right at 2 x nominal
    out = np.empty(m)
    gauss_newton_rate(np.zeros((1, m)), np.zeros(1), A, c, theta, scale,
                      xi0, True, 1.0, 1e-3, out)
    assert abs(out[0]) < 1e-9 and abs(out[1]) < 1e-9
    assert out[2] == pytest.approx(1.0, rel=1e-3)  # towards 2
    gauss_newton_rate(np.zeros((1, m)), np.zeros(1), A, c, theta, scale,
                      xi0, False, 1.0, 1e-3, out)
    assert np.abs(out).max() < 1e-9


def test_theta_rate_dead_zone_box_and_positive_definite_flag():
    """theta_rate: zero inside the dead zone, where the stack's residual
    sum_j |t_j - Y_j theta|^2 (formed here directly) is below dz^2 sum_j
    |t_j|^2, the Gauss-Newton rate outside it, a parameter on its bound
    held, and the flag that asks for H's check."""
    m, n, P = 4, 2, 6
    Y = RNG.normal(size=(P, n, m))
    scale = RNG.uniform(0.5, 2.0, m)
    true = RNG.uniform(0.5, 2.0, m)
    t = np.einsum("pnm,m->pn", Y, true)
    Ys = Y * scale
    A = np.einsum("pni,pnj->ij", Ys, Ys)
    c = np.einsum("pni,pn->i", Ys, t)
    tt = float(np.sum(t * t))
    lo, hi = np.full(m, 0.1), np.full(m, 10.0)
    zero_Y, zero_r = np.zeros((n, m)), np.zeros(n)

    def rate(theta, dz, psd=0, theta0=None, lo=lo):
        out = np.empty(m)
        flag = theta_rate(A, c, tt, dz, theta, scale, theta / scale, False,
                          2.0, 1e-3, lo, hi, psd,
                          np.ones(m) if theta0 is None else theta0, 0.05,
                          out)
        return out, flag

    theta = true * 1.01
    residual = np.sum((t - np.einsum("pnm,m->pn", Y, theta)) ** 2)
    ratio = np.sqrt(residual / tt)
    inside, flag = rate(theta, 1.01 * ratio)
    assert not inside.any() and not flag  # a zero update: nothing to check
    outside, flag = rate(theta, 0.99 * ratio)
    expected = np.empty(m)
    gauss_newton_rate(zero_Y, zero_r, A, c, theta, scale, theta / scale,
                      False, 2.0, 1e-3, expected)
    np.testing.assert_array_equal(outside, expected)
    assert flag and np.all(np.sign(outside) == np.sign(true - theta))
    # Above its true value, on its lower bound and pushed down: held; the
    # rest move.
    high = theta.copy()
    high[0] = 1.5 * true[0]
    floor = lo.copy()
    floor[0] = high[0]
    assert rate(high, 0.0)[0][0] < 0.0
    held, _ = rate(high, 0.0, lo=floor)
    assert held[0] == 0.0 and np.all(held[1:] != 0.0)
    # The first two parameters scale PSD terms of H: no check while both
    # are above 0.05 times their nominal, a check when one is not.
    assert not rate(theta, 0.0, psd=2)[1]
    assert rate(theta, 0.0, psd=2, theta0=theta / 0.04)[1]


def test_dominates_is_a_positive_definite_margin():
    H0 = np.diag([2.0, 1.0])
    assert dominates(np.diag([1.2, 0.6]), H0, 0.5)
    assert not dominates(np.diag([1.0, 0.4]), H0, 0.5)


@pytest.mark.parametrize("name", ["planar2", "puma560", "panda"])
def test_inertia_scales_above_the_margin_keep_h_dominant(name):
    """The estimator skips H(q, theta) where every lumped inertia scale is
    above pd_margin times its nominal: checked by Cholesky of H - margin
    H0 at random poses, scales just above the margin and others spread
    over the box, and a scale below the margin that loses it."""
    model = make_model(RobotConfig(name=name))
    theta0 = model.parameters
    k = model.lumped.inertia_scales
    H0s = [(q, model.initial_mass_matrix(q))
           for q in RNG.uniform(-2.0, 2.0, (20, model.n))]
    margin = 0.05
    for trial in range(20):
        theta = theta0.copy()
        theta[:k] *= RNG.uniform(margin, 10.0, k)
        theta[:k][trial % k] = 1.001 * margin * theta0[trial % k]
        model.set_parameters(theta)
        for q, H0 in H0s:
            assert dominates(model.mass_matrix(q), H0, margin)
    # One link far lighter than the margin: the bound is not vacuous.
    theta = theta0.copy()
    theta[:k] *= margin
    theta[k - 1] = 0.0
    model.set_parameters(theta)
    assert not all(dominates(model.mass_matrix(q), H0, 1.001 * margin)
                   for q, H0 in H0s)


def test_stack_info_follows_the_stack_between_and_at_records():
    """In zoh every sample's update marks the stack changed to Drake; the
    stack's normal equations stand until a record changes it. At times
    just after records (every 0.1 s) and between them, the smallest
    singular value on the port and A = sum (Y_j S)^T (Y_j S) are those
    formed here from the stack itself."""
    from chop_drake.controllers.adaptation.kernels import sigma_min
    from chop_drake.diagram import build_diagram
    from chop_drake.simulation import make_simulator

    config = load_config(data=(
        "duration: 1.0\nvariant: zoh\n"
        "adaptation: {kind: concurrent_learning}"))
    handles = build_diagram(config)
    est = handles.controller.systems["estimator"]
    simulator = make_simulator(handles, config)
    simulator.Initialize()
    root = simulator.get_mutable_context()
    seen = set()
    for t in (0.105, 0.155, 0.205, 0.405, 0.455, 0.905):
        simulator.AdvanceTo(t)
        context = est.GetMyContextFromRoot(root)
        count, _, Y, _ = est._unpack_stack(context)
        seen.add(count)
        S = est._scale
        A = sum((y * S).T @ (y * S) for y in Y)
        np.testing.assert_allclose(est._info.Eval(context)[0], A,
                                   rtol=1e-12, atol=1e-300)
        assert est.GetOutputPort("stack_sigma_min").Eval(context)[0] == (
            sigma_min(Y, S))
    assert len(seen) >= 4  # the stack grew over the run


def _closed_loop(variant, factor=2.0, change=1.0, duration=6.0):
    config = load_config(data=(
        f"duration: {duration}\nvariant: {variant}\n"
        f"parameter_change: {{time: {change}, factor: {factor}}}\n"
        f"windows: [[{change + 3.0}, {duration}]]\n"
        "adaptation: {kind: concurrent_learning, dead_zone: 0.0}"
    ))
    return config, simulate(config)


@pytest.mark.parametrize("variant", ["continuous", "zoh"])
def test_closed_loop_identifies_a_doubled_load(variant):
    """Through the paper's change (every sigma doubled, here at 1 s), the
    identifiable sigmas (gravity and friction) reach 2 x nominal within a
    few seconds; the box holds the rest; the tracking after the change
    is far better than without the estimator. No dead zone: zoh's
    default (3 %) stops the estimate about 10 % short."""
    config, result = _closed_loop(variant)
    assert result.status == "ok", result.reason
    m = result.metrics
    seg = m["parameter_segments"]
    assert [s["load_factor"] for s in seg] == [1.0, 2.0]
    assert seg[0]["parameter_error"] < 0.05
    per = np.array(seg[1]["parameter_error_per_parameter"])
    identifiable = [0, 1, 7, 8, 9, 10, 11, 12]  # sigma_1, 2, 8..13
    assert np.all(per[identifiable] < 0.05), per
    th = result.log["theta_hat"]
    nominal = th[0]
    assert np.all(th >= 0.1 * nominal - 1e-15)
    assert np.all(th <= 10.0 * nominal + 1e-15)
    off = load_config(data=(
        f"duration: 6.0\nvariant: {variant}\n"
        "parameter_change: {time: 1.0, factor: 2.0}\n"
        "windows: [[4.0, 6.0]]"
    ))
    err = max(m["windows"][0]["max_abs_joint_error_rad"])
    err_off = max(simulate(off).metrics["windows"][0][
        "max_abs_joint_error_rad"])
    assert err < 0.5 * err_off, (err, err_off)


def test_estimator_ports_and_purge_on_a_change():
    """The block alone, on an arm held still by its gravity torque: its
    ports; the stack fills, is purged when the residual jumps (the torque
    doubled), skips the next five filter time constants, then fills
    again."""
    model = make_model(RobotConfig())
    config = AdaptationConfig(kind="concurrent_learning",
                              record_period=0.05, stack_size=5)
    est = ParameterEstimator(config, model)
    assert est.GetOutputPort("theta_hat").size() == 13
    assert est.GetOutputPort("residual").size() == 3
    builder = DiagramBuilder()
    block = builder.AddSystem(est)
    x = np.array([0.1, 0.8, -0.3, 0.0, 0.0, 0.0])  # held still
    state = builder.AddSystem(ConstantVectorSource(x))
    builder.Connect(state.get_output_port(), block.GetInputPort("state"))
    tau = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
    builder.Connect(tau.get_output_port(), block.GetInputPort("tau"))
    diagram = builder.Build()
    from pydrake.systems.analysis import Simulator

    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    H, h = model.dynamics(x[:3], x[3:])
    tau_ctx = tau.GetMyMutableContextFromRoot(ctx)
    tau.get_mutable_source_value(tau_ctx).SetFromVector(h)
    sim.AdvanceTo(0.5)
    block_ctx = block.GetMyContextFromRoot(ctx)
    assert block._unpack_stack(block_ctx)[0] == 5
    tau.get_mutable_source_value(tau_ctx).SetFromVector(2.0 * h)
    sim.AdvanceTo(0.56)
    assert block._unpack_stack(block_ctx)[0] == 0  # purged
    sim.AdvanceTo(1.5)
    assert block._unpack_stack(block_ctx)[0] == 5


class _Motion(LeafSystem):
    """q = q0 + v t at a constant v, and the torque that moves the model
    so (its C v + G + F: v_dot = 0)."""

    def __init__(self, model, q0, v):
        super().__init__()
        self._model, self._q0, self._v = model, q0, v
        n = model.n
        self.DeclareVectorOutputPort("state", 2 * n, self.CalcState)
        self.DeclareVectorOutputPort("tau", n, self.CalcTau)

    def _q(self, context):
        return self._q0 + self._v * context.get_time()

    def CalcState(self, context, output):
        output.SetFromVector(np.concatenate([self._q(context), self._v]))

    def CalcTau(self, context, output):
        output.SetFromVector(self._model.dynamics(self._q(context),
                                                  self._v)[1])


def test_filters_in_torque_units_keep_the_filtered_identity():
    """On the PUMA 560 (torque scales 1.2-150 N m) the continuous filters
    are state in units of each joint's torque scale; read back, they
    satisfy tau_f = Y_f theta along a known motion (the residual port,
    every term filtered: tau_f and the regressor filter W), and tau_f is
    the torque through 1/(lambda s + 1)."""
    model = make_model(RobotConfig(name="puma560"))
    config = AdaptationConfig(kind="concurrent_learning")
    est = ParameterEstimator(config, model)
    builder = DiagramBuilder()
    block = builder.AddSystem(est)
    q0, v = np.array([0.1, -0.6, 0.4, 0.2, -0.3, 0.5]), np.full(6, 0.3)
    motion = builder.AddSystem(_Motion(model, q0, v))
    for name in ("state", "tau"):
        builder.Connect(motion.GetOutputPort(name), block.GetInputPort(name))
    from pydrake.systems.analysis import Simulator

    sim = Simulator(builder.Build())
    sim.get_mutable_integrator().set_target_accuracy(1e-9)
    sim.AdvanceTo(0.3)
    ctx = block.GetMyContextFromRoot(sim.get_context())
    unit = np.maximum(1.0, np.maximum(-model.torque_lower,
                                      model.torque_upper))
    assert unit.max() > 100.0
    stored = ctx.get_continuous_state_vector().CopyToVector()[:6]
    tau = model.dynamics(q0 + 0.3 * v, v)[1]
    # tau_f of a torque that moved slowly: about tau (1 - e^-6) late.
    np.testing.assert_allclose(stored * unit, tau, rtol=0.05, atol=1e-3)
    residual = block.GetOutputPort("residual").Eval(ctx)
    assert np.abs(residual).max() < 1e-6 * np.abs(tau).max()
    np.testing.assert_allclose(block.GetOutputPort("theta_hat").Eval(ctx),
                               model.parameters, rtol=1e-9)


@pytest.mark.parametrize("dead_zone, moves", [(0.3, False), (0.1, True)])
def test_dead_zone_holds_the_estimate_below_its_residual(dead_zone, moves):
    """The arm held still with 1.2 x its gravity torque: with the nominal
    parameters the stack's residual is 0.2/1.2 = 17 % of its torque, so
    theta_hat holds with a 30 % dead zone and moves with a 10 % one."""
    model = make_model(RobotConfig())
    config = AdaptationConfig(kind="concurrent_learning", record_period=0.05,
                              stack_size=5, dead_zone=dead_zone)
    est = ParameterEstimator(config, model)
    builder = DiagramBuilder()
    block = builder.AddSystem(est)
    x = np.array([0.1, 0.8, -0.3, 0.0, 0.0, 0.0])
    _, h = model.dynamics(x[:3], x[3:])
    for value, port in ((x, "state"), (1.2 * h, "tau")):
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(), block.GetInputPort(port))
    from pydrake.systems.analysis import Simulator

    sim = Simulator(builder.Build())
    sim.AdvanceTo(1.0)
    ctx = block.GetMyContextFromRoot(sim.get_context())
    theta = block.GetOutputPort("theta_hat").Eval(ctx)
    change = np.abs(theta / block.nominal - 1.0).max()
    assert (change > 1e-3) == moves, change


@pytest.mark.slow
@pytest.mark.parametrize("dead_zone, settles", [(None, True), (0.03, False)])
def test_adaptive_zoh_re_settles_within_10_s_on_the_paper_scenario(
        dead_zone, settles):
    """The paper scenario at zoh with the estimator: the critic's weights
    re-settle within 10 s of the 60 s change with the default zoh dead
    zone (0.02), and do not with the former 0.03 (10.2 s), which slowed
    theta_hat; the 70-120 s error keeps the claim either way."""
    extra = "" if dead_zone is None else f", dead_zone: {dead_zone}"
    result = simulate(load_config(data=(
        f"variant: zoh\nadaptation: {{kind: concurrent_learning{extra}}}\n")))
    m = result.metrics
    assert result.status == "ok"
    assert (m["weights_resettle_time_s"] <= 10.0) is settles, (
        m["weights_resettle_time_s"])
    assert max(m["windows"][2]["max_abs_joint_error_rad"]) <= 1.2e-3
