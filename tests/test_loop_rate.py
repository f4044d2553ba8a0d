"""The loop-rate limit of Bryson's weights (``choc.max_loop_rate``):
a first-order loop by hand, the shipped arms that it leaves alone, the
Panda whose wrist it slows, and its bad values."""

import numpy as np
import pytest

from chop_drake.configuration import ConfigError, load_config
from chop_drake.controllers.choc.loop_rate import limit_loop_rate, lq_rates
from chop_drake.controllers.choc.riccati import (
    RhoBelowGammaStarWarning,
    game_riccati,
)
from chop_drake.diagram import make_law
from chop_drake.systems.arms.registry import make_model


def test_a_first_order_loop_by_hand():
    """x_dot = b u, cost theta x^2 + r u^2: the LQ pole is
    b sqrt(theta / r) (the Riccati solution of the 1 x 1 loop, by
    lq_rates), so the limit L needs r = b^2 theta / L^2; a weight already
    above it keeps its bits."""
    b, theta, r, limit = 40.0, 100.0, 0.01, 250.0
    (lam, _, _), = lq_rates(np.zeros((1, 1)), np.array([[b]]),
                            [np.array([[b]])], [theta], [r])
    assert abs(lam[0]) == pytest.approx(b * np.sqrt(theta / r))
    # One joint: r = [psi* weight, tau* weight]; cb = 1, h = b.
    ratio = np.ones(2)
    r1, fastest = limit_loop_rate([b], [1.0], [theta], [5.0, r], ratio,
                                  limit)
    assert r1[1] == pytest.approx(b * b * theta / limit**2)
    assert r1[0] == 5.0 and fastest == pytest.approx(limit)
    (lam, _, _), = lq_rates(np.zeros((1, 1)), np.array([[b]]),
                            [np.array([[b]])], [theta], [r1[1]])
    assert abs(lam[0]) == pytest.approx(limit)
    # The recentred cost's curvature (r_eff = ratio r) is what is limited.
    r2, _ = limit_loop_rate([b], [1.0], [theta], [5.0, r],
                            np.array([1.0, 4.0]), limit)
    assert 4.0 * r2[1] == pytest.approx(r1[1])
    slow, fastest = limit_loop_rate([b], [1.0], [theta], [5.0, r], ratio,
                                    5000.0)
    assert slow[1] == r and fastest == pytest.approx(4000.0)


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


def test_the_pandas_wrist_is_slowed_and_its_big_joints_are_not():
    """Bryson's weights close a loop of about 1,200 rad/s at the Panda's
    start. The limit raises the tau* weights of the joints whose own loop
    is too fast (the wrist, and joints 3-4 through their (H^-1)_jj) by a
    few times, leaves the shoulder's bits alone, and the game's coupled
    loop slows (its off-diagonal H^-1 keeps it above the limit)."""
    bryson = _law("robot: {name: panda}\nchoc: {max_loop_rate: null}")
    limited = _law("robot: {name: panda}\nchoc: {loop_rate_modes: joint}")
    n = limited.n
    assert _game_rate(bryson, bryson.q_init) > 1000.0
    assert np.array_equal(limited.r[:n + 2], bryson.r[:n + 2])
    scale = limited.r[n:] / bryson.r[n:]
    assert np.all(scale >= 1.0) and np.all(scale[2:] > 2.0)
    assert np.all(scale < 10.0)
    # Each raised joint's decoupled loop is at the limit, by hand.
    hinv = np.max([np.diag(np.linalg.inv(limited.model.mass_matrix(q)))
                   for q in (limited.q_init, limited.q_critic)], axis=0)
    rate = limited.cb * hinv * np.sqrt(limited.theta[n:] / limited.r_eff[n:])
    assert np.allclose(rate[2:], 250.0) and np.all(rate[:2] < 250.0)
    assert limited.loop_rate == 250.0
    assert _game_rate(limited, limited.q_init) < 0.7 * _game_rate(
        bryson, bryson.q_init)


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


def test_the_coupled_limit_slows_every_mode():
    """loop_rate_modes: coupled (the default) iterates on the coupled LQ
    loop: at the Panda's start no mode stays above the limit, at the
    price of raising the elbow's weight by far more than the per-joint
    rule does."""
    joint = _law("robot: {name: panda}\nchoc: {loop_rate_modes: joint}")
    coupled = _law("robot: {name: panda}")
    n = coupled.n
    A, B0, _ = coupled.linearization(coupled.q_init)
    (lam, _, _), = lq_rates(A, B0, [B0], coupled.theta, coupled.r_eff)
    assert np.abs(lam).max() <= 250.0 * 1.001
    assert coupled.loop_rate <= 250.0 * 1.001
    assert coupled.r[n + 3] > 30.0 * joint.r[n + 3]
    with pytest.raises(ConfigError, match=r"^choc\.loop_rate_modes"):
        load_config(data="choc: {loop_rate_modes: both}")


def test_the_coupled_limit_keeps_the_last_solvable_weights(monkeypatch):
    """When a raise leaves the Riccati equation's reach, the coupled
    limit returns the weights of the step before (whose loop it solved)
    rather than failing: a loop x_dot = b u whose second step needs no
    Riccati solution (lq_rates stubbed to fail after one)."""
    import chop_drake.controllers.choc.loop_rate as lr

    calls = []
    real = lr.lq_rates

    def flaky(*args):
        calls.append(args[-1].copy())
        return real(*args) if len(calls) == 1 else None

    b, theta, r = 40.0, 100.0, 0.01
    A, B = np.zeros((1, 1)), np.array([[b]])
    monkeypatch.setattr(lr, "lq_rates", flaky)
    r1, fastest, iterations = lr.limit_coupled_rate(
        A, B, [B], [theta], [r], lambda r: r, [0], 250.0)
    assert (r1[0], iterations) == (r, 1)
    assert fastest == pytest.approx(b * np.sqrt(theta / r))
    assert calls[1][0] > r  # the raise that could not be solved


def _fastest_along(law, poses):
    A, B0, _ = law.linearization(law.q_init)
    loops = lq_rates(A, B0, [law.linearization(q)[1] for q in poses],
                     law.theta, law.r_eff)
    return max(float(np.abs(lam).max()) for lam, _, _ in loops)


def test_the_limit_holds_along_the_reference():
    """loop_rate_poses: reference limits the loop at every pose along one
    period of the reference: the Panda's, limited at its start only, is
    over 2,000 rad/s where its wrist axes line up; the Scorbot's is below
    the limit everywhere and keeps its bits."""
    from chop_drake.controllers.sampled.tuning import reference_poses

    config = load_config(data="robot: {name: panda}")
    model = make_model(config.robot)
    poses = reference_poses(config, model)
    start = _law("robot: {name: panda}")
    along = _law("robot: {name: panda}\nchoc: {loop_rate_poses: reference}")
    assert start.c.loop_rate_poses == "start"
    assert _fastest_along(start, poses) > 2000.0
    assert _fastest_along(along, poses) <= 250.0 * 1.001
    assert np.all(along.r >= start.r)
    scorbot = _law("choc: {loop_rate_poses: reference}")
    assert np.array_equal(scorbot.r, _law("").r)


@pytest.mark.parametrize("data, poses", [
    ("", "start"), ("variant: zoh", "reference"),
    ("{variant: zoh, sample_period: 0.001}", "start"),
    ("{variant: zoh, choc: {loop_rate_poses: start}}", "start"),
    ("choc: {loop_rate_poses: reference}", "reference")])
def test_the_limits_poses_by_default(data, poses):
    """null: along the reference where max_loop_rate T >= 1 (250 rad/s at
    10 ms), at the start otherwise; a value given is kept."""
    assert load_config(data=data).choc.loop_rate_poses == poses
    with pytest.raises(ConfigError, match=r"^choc\.loop_rate_poses"):
        load_config(data="choc: {loop_rate_poses: everywhere}")
