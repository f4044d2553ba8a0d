"""The continuous critic's held learner (``choc.learning_interval``): the
learner runs in a periodic event and its w_dot is held between events.

First the critic alone (its derivatives are the held rate, and the event
stores exactly the learner's w_dot at that instant), then a short closed
loop near the game's solution, where a held learner at 2 ms follows the
learner at every evaluation."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from chop_drake.configuration import ConfigError, load_config
from chop_drake.controllers.choc.config import ChocConfig
from chop_drake.controllers.choc.critic import ChocCritic
from chop_drake.controllers.choc.law import ChocLaw
from chop_drake.systems.arms.registry import RobotConfig, make_model


def _critic(interval, rest=0.0):
    model = make_model(RobotConfig(name="planar2"))
    q0 = np.array([0.1, 1.5])
    c = dataclasses.replace(
        ChocConfig(), nu1=[-4.0, -2.0], nu2=[4.5, 2.3], psi_nu1=[-0.1] * 2,
        psi_nu2=[0.15] * 2, learning_interval=interval,
        learning_rest_rate=rest)
    law = ChocLaw(c, model, q0)
    critic = ChocCritic(law, law.initial_weights("riccati"))
    ctx = critic.CreateDefaultContext()
    x = np.array([0.102, 1.497, 0.03, -0.02])
    critic.GetInputPort("state").FixValue(ctx, x)
    critic.GetInputPort("delta_ref").FixValue(ctx, q0)
    critic.GetInputPort("delta_ref_dot").FixValue(ctx, np.zeros(2))
    return law, critic, ctx, x, q0


def test_held_learner_holds_the_rate_of_its_last_event():
    law, critic, ctx, x, q0 = _critic(0.005)
    # Before any event the held rate is zero: the weights do not move.
    np.testing.assert_array_equal(
        critic.EvalTimeDerivatives(ctx).CopyToVector(), 0.0)
    w = critic.get_weights(ctx)
    # The first event is at t = 0, from the initial weights.
    Simulator(critic, ctx).AdvanceTo(1e-9)
    step = law.evaluate(x[:2], x[2:], q0, np.zeros(2), w, learn=True)
    assert np.abs(step.wdot).max() > 0
    np.testing.assert_array_equal(
        critic.EvalTimeDerivatives(ctx).CopyToVector(), step.wdot)
    bellman = critic.GetOutputPort("bellman_error").Eval(ctx)
    assert bellman[1] == step.bellman[1] > 0
    # The law's own outputs are those of an evaluation without the learner
    # (at the weights that have moved along the held rate since).
    w1 = critic.get_weights(ctx)
    np.testing.assert_allclose(w1, w + 1e-9 * step.wdot, rtol=1e-12)
    now = law.evaluate(x[:2], x[2:], q0, np.zeros(2), w1, learn=False)
    np.testing.assert_array_equal(
        critic.GetOutputPort("mu_star").Eval(ctx), now.mu)


def test_zero_interval_is_the_learner_at_every_evaluation():
    law, critic, ctx, x, q0 = _critic(0.0)
    assert ctx.num_discrete_state_groups() == 0
    step = law.evaluate(x[:2], x[2:], q0, np.zeros(2),
                        critic.get_weights(ctx), learn=True)
    np.testing.assert_array_equal(
        critic.EvalTimeDerivatives(ctx).CopyToVector(), step.wdot)


def test_held_learner_follows_the_continuous_one_near_the_solution():
    from chop_drake.simulation import simulate

    runs = {}
    for interval in (0.0, 0.002):
        config = load_config(data=(
            "robot: {name: planar2}\nduration: 2.0\n"
            "parameter_change: null\ninitial_weights: riccati\n"
            f"choc: {{learning_interval: {interval}}}\n"
        ))
        result = simulate(config)
        assert result.status == "ok", result.reason
        runs[interval] = result.log
    a, b = runs[0.0], runs[0.002]
    # Same reference, same start (0.01 rad off): the trajectories agree to
    # 1e-5 rad (measured 5.7e-7) and the weights to 1e-4 of their size
    # (measured 1.1e-6).
    assert np.abs(a["delta"] - b["delta"]).max() < 1e-5
    scale = np.abs(a["weights"]).max()
    assert np.abs(a["weights"] - b["weights"]).max() < 1e-4 * scale
    # The held learner reports its residual: it falls as the critic learns.
    assert b["bellman_error"][-1, 1] < b["bellman_error"][1, 1]


@pytest.mark.parametrize("value", ["-0.01", ".nan"])
def test_bad_interval_names_the_field(value):
    with pytest.raises(ConfigError, match="choc.learning_interval"):
        load_config(data=f"choc: {{learning_interval: {value}}}")


def test_interval_is_for_the_continuous_critic():
    with pytest.raises(ConfigError, match="choc.learning_interval"):
        load_config(data="variant: zoh\nchoc: {learning_interval: 0.01}")
