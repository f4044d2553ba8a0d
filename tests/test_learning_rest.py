"""The continuous critic's resting learner (``choc.learning_rest_rate``):
every 10 ms an event runs the Gauss-Newton learner, and while its rate
|w_dot| / |w| is below the option the weights hold and the evaluations
leave the learner out.

The critic alone first (what rests, and that a moved learner resumes),
then closed loops: the paper scenario's start is the same run up to the
rest, and after it the tracking is the never-resting run's to round-off
while the weights hold."""

import numpy as np
from pydrake.systems.analysis import Simulator
from test_learning_interval import _critic

from chop_drake.configuration import ConfigError, load_config
from chop_drake.controllers.choc.config import preset
from chop_drake.simulation import simulate


def _rate(law, x, q0, w):
    step = law.evaluate(x[:2], x[2:], q0, np.zeros(2), w, learn=True)
    return step, np.linalg.norm(step.wdot) / np.linalg.norm(w)


def test_a_learner_below_its_rest_rate_rests_and_resumes_when_moved():
    law, critic, ctx, x, q0 = _critic(0.0)
    w = critic.get_weights(ctx)
    moved = 3.0 * w
    (step, near), (_, far) = _rate(law, x, q0, w), _rate(law, x, q0, moved)
    assert 0.0 < 100.0 * near < far
    # A rest rate between the two: the riccati weights rest, 3 x them not.
    law, critic, ctx, x, q0 = _critic(0.0, rest=np.sqrt(near * far))
    # Before the first check (t = 0) the learner runs.
    np.testing.assert_array_equal(
        critic.EvalTimeDerivatives(ctx).CopyToVector(), step.wdot)
    Simulator(critic, ctx).AdvanceTo(1e-9)
    # Resting: the weights hold, the law's outputs are those without the
    # learner, and bellman_error[1] is the residual of the check.
    np.testing.assert_array_equal(
        critic.EvalTimeDerivatives(ctx).CopyToVector(), 0.0)
    np.testing.assert_array_equal(critic.get_weights(ctx), w)
    quiet = law.evaluate(x[:2], x[2:], q0, np.zeros(2), w, learn=False)
    np.testing.assert_array_equal(
        critic.GetOutputPort("mu_star").Eval(ctx), quiet.mu)
    assert (critic.GetOutputPort("bellman_error").Eval(ctx)[1]
            == step.bellman[1] > 0)
    # Weights moved away from the fixed point: the next check resumes.
    ctx.SetContinuousState(moved)
    Simulator(critic, ctx).AdvanceTo(0.01 + 1e-9)
    now, _ = _rate(law, x, q0, critic.get_weights(ctx))
    assert np.abs(now.wdot).max() > 0
    np.testing.assert_array_equal(
        critic.EvalTimeDerivatives(ctx).CopyToVector(), now.wdot)


def test_zero_rate_never_rests():
    _, _, ctx, _, _ = _critic(0.0, rest=0.0)
    assert ctx.num_discrete_state_groups() == 0
    assert preset("paper").learning_rest_rate == 0.0


def test_the_paper_start_rests_once_converged_with_its_numbers():
    """From zero weights the Scorbot's learner converges to round-off
    (|w_dot| / |w| from 1.4e-6 /s at 2.9 s to 4e-11 at 5 s) and rests;
    until then the run is the never-resting one bit for bit, after it the
    joints stay within 1e-9 rad of it and the weights hold."""
    logs = {}
    for rate in ("1.0e-9", "0.0"):
        config = load_config(data=(
            "duration: 8.0\nparameter_change: null\n"
            f"choc: {{learning_rest_rate: {rate}}}\n"))
        result = simulate(config)
        assert result.status == "ok", result.reason
        logs[rate] = result.log
    rest, run = logs["1.0e-9"], logs["0.0"]
    t = rest["t"]
    moving = np.abs(np.diff(rest["weights"], axis=0)).max(axis=1) > 0
    t_rest = t[1:][moving][-1]  # the weights' last move
    assert 2.5 < t_rest < 7.0, t_rest
    before = t <= t_rest - 0.02
    np.testing.assert_array_equal(rest["delta"][before], run["delta"][before])
    assert np.abs(rest["delta"] - run["delta"]).max() < 1e-9
    assert np.abs(run["weights"][-1] - rest["weights"][-1]).max() < (
        1e-8 * np.abs(run["weights"][-1]).max())


def test_a_negative_rest_rate_names_the_field():
    try:
        load_config(data="choc: {learning_rest_rate: -1.0}")
    except ConfigError as e:
        assert "choc.learning_rest_rate" in str(e)
    else:
        raise AssertionError("accepted a negative rate")


def test_a_resting_check_runs_the_learner_once_per_weights(monkeypatch):
    """A resting learner's weights hold, and its step depends on them (and
    G) alone: the 100 checks of 1 s run the learner kernel once, and
    decide what the full evaluation decides."""
    from chop_drake.controllers.choc import critic as critic_module

    law, critic, ctx, x, q0 = _critic(0.0)
    w = critic.get_weights(ctx)
    step, near = _rate(law, x, q0, w)
    law, critic, ctx, x, q0 = _critic(0.0, rest=10.0 * near)
    calls, original = [], critic_module.learner_rate

    def counted(*args):
        calls.append(args)
        return original(*args)

    monkeypatch.setattr(critic_module, "learner_rate", counted)
    Simulator(critic, ctx).AdvanceTo(1.0 + 1e-9)
    assert len(calls) == 1
    np.testing.assert_array_equal(critic.get_weights(ctx), w)
    assert (critic.GetOutputPort("bellman_error").Eval(ctx)[1]
            == step.bellman[1])
    np.testing.assert_array_equal(
        critic.EvalTimeDerivatives(ctx).CopyToVector(), 0.0)
