"""The loop-rate limit of Bryson's weights (``choc.max_loop_rate``):
a first-order loop by hand, the shipped arms that it leaves alone, the
Panda whose wrist it slows, and its bad values."""

import numpy as np
import pytest

from chop_drake.configuration import ConfigError, load_config
from chop_drake.controllers.choc.loop_rate import limit_loop_rate
from chop_drake.controllers.choc.riccati import (
    RhoBelowGammaStarWarning,
    game_riccati,
)
from chop_drake.diagram import make_law
from chop_drake.systems.arms.registry import make_model


def test_a_first_order_loop_by_hand():
    """x_dot = b u, cost theta x^2 + r u^2: the LQ loop's rate is
    b sqrt(theta / r), so the limit L needs r = b^2 theta / L^2, reached
    in one update."""
    b, theta, r, limit = 40.0, 100.0, 0.01, 250.0
    A, B = np.zeros((1, 1)), np.array([[b]])
    assert b * np.sqrt(theta / r) == pytest.approx(4000.0)
    r1, fastest, iterations = limit_loop_rate(
        A, B, [B], [theta], [r], lambda r: r, [0], limit)
    assert r1[0] == pytest.approx(b * b * theta / limit**2)
    assert fastest == pytest.approx(limit)
    assert iterations == 1
    # A loop already slower than the limit keeps its weight.
    r2, fastest, iterations = limit_loop_rate(
        A, B, [B], [theta], [r], lambda r: r, [0], 5000.0)
    assert (r2[0], iterations) == (r, 0)


def _law(data):
    config = load_config(data=data)
    return make_law(config, make_model(config.robot))


@pytest.mark.parametrize("arm", ["scorbot", "planar2", "puma560"])
def test_the_shipped_arms_keep_brysons_weights(arm):
    limited = _law(f"robot: {{name: {arm}}}")
    bryson = _law(f"robot: {{name: {arm}}}\nchoc: {{max_loop_rate: null}}")
    assert np.array_equal(limited.r, bryson.r)
    assert np.array_equal(limited.r_eff, bryson.r_eff)
    assert limited.loop_rate < 250.0


def _game_rate(law, q):
    """The fastest closed-loop mode of the game's policy (rho = 2 gamma*,
    P at delta(0)) acting through H(q)^-1."""
    A, B0, D = law.linearization(law.q_init)
    P = game_riccati(A, B0, D, law.theta, law.r_eff, law.rho)
    _, B, D = law.linearization(q)
    G = B @ np.diag(1.0 / law.r_eff) @ B.T - D @ D.T / law.rho**2
    return np.abs(np.linalg.eigvals(A - G @ P)).max()


def test_the_pandas_wrist_is_slowed_to_the_limit():
    """Bryson's weights close a loop of about 1,200 rad/s at the Panda's
    start; the limit raises the tau* weights of the joints behind it, and
    the game's own loop (with its disturbance player) is then near the
    limit, not far above it."""
    bryson = _law("robot: {name: panda}\nchoc: {max_loop_rate: null}")
    limited = _law("robot: {name: panda}")
    n = limited.n
    assert _game_rate(bryson, bryson.q_init) > 1000.0
    assert np.array_equal(limited.r[:n], bryson.r[:n])
    assert np.all(limited.r[n:] >= bryson.r[n:])
    assert limited.loop_rate <= 250.0 * 1.001
    assert _game_rate(limited, limited.q_init) < 1.2 * 250.0


@pytest.mark.parametrize("value", ["0", "-1.0", ".nan", ".inf"])
def test_bad_limits_name_the_field(value):
    with pytest.raises(ConfigError, match=r"^choc\.max_loop_rate = "):
        load_config(data=f"choc: {{max_loop_rate: {value}}}")


def test_a_scaled_theta_keeps_the_limited_weights():
    """The sampled design scales Theta to slow its loop: the law it
    makes keeps the unscaled law's limited R (a softer Theta would
    otherwise be limited again, back up to the limit)."""
    import dataclasses

    from chop_drake.controllers.choc.law import ChocLaw
    from chop_drake.controllers.choc.loop_rate import fixed_input_weights

    config = load_config(data="robot: {name: panda}")
    law = make_law(config, make_model(config.robot))
    fixed = fixed_input_weights(config.choc, law)
    assert fixed.R == law.r.tolist() and fixed.max_loop_rate is None
    soft = ChocLaw(dataclasses.replace(
        fixed, theta=[0.1 * x for x in fixed.theta]), law.model,
        law.q_init, q_critic=law.q_critic)
    assert np.array_equal(soft.r, law.r)
    assert soft.loop_rate is None
    assert _game_rate(soft, soft.q_init) < _game_rate(law, law.q_init)
    # An explicit R (the paper preset's) is never limited.
    with pytest.warns(RhoBelowGammaStarWarning):
        paper = _law("choc: {preset: paper}")
    assert paper.loop_rate is None
    assert fixed_input_weights(paper.c, paper) is paper.c
