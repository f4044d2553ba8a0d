"""The feedforward's headroom on the reference (choc.nu_from_reference):
nu narrowed by hand, the reference's torque against independent
computations, and the loader's nu and warning on arms whose reference
needs more than chi - nu."""

import warnings

import numpy as np
import pytest

from chop_drake.configuration import load_config
from chop_drake.controllers.choc.headroom import (
    FeedforwardBandWarning,
    headroom_report,
    nu_for_reference,
)
from chop_drake.systems.arms.registry import make_model
from chop_drake.systems.reference import reference_torque
from chop_drake.systems.scorbot_circle import joint_reference
from chop_drake.systems.trajectory import make_circle


def test_nu_for_reference_by_hand():
    # chi = [-2, 2] per joint, nu = 0.4 chi: the feedforward has [-1.2, 1.2].
    tau = np.array([[1.0, 1.5, -1.3], [-0.5, 0.2, 0.1]])
    chi1, chi2 = [-2.0] * 3, [2.0] * 3
    nu1, nu2 = nu_for_reference(tau, chi1, chi2, [-0.8] * 3, [0.8] * 3)
    # Joint 0 fits: kept. Joint 1 needs 1.5 > 1.2: 2 - 1.25 * 1.5 = 0.125,
    # below 0.1 chi2 = 0.2, so 0.2. Joint 2 needs -1.3: -2 + 1.625.
    np.testing.assert_allclose(nu2, [0.8, 0.2, 0.8])
    np.testing.assert_allclose(nu1, [-0.8, -0.8, -0.375])
    report, text = headroom_report(tau, [0.0, 1.0], -2.0 - np.array(nu1),
                                   2.0 - np.array(nu2))
    # Joint 1 needs 1.5 of its 1.8: no warning.
    np.testing.assert_allclose(report["band_used"], [1.0 / 1.2, 1.5 / 1.8,
                                                     1.3 / 1.625])
    assert text is None
    report, text = headroom_report(tau, [0.0, 1.0], [-1.2] * 3, [1.2] * 3)
    assert "joint 1 at t = 0 s" in text and "1.5 N*m" in text


def test_the_reference_torque_of_a_joint_sine_is_drakes():
    """planar2's chain kernels against MultibodyPlant's own calls."""
    config = load_config(data="robot: {name: planar2}\nduration: 8.0")
    model = make_model(config.robot)
    times, tau = reference_torque(config.trajectory, model)
    _, drake = reference_torque(config.trajectory, model.without_chain())
    assert times[-1] == pytest.approx(120.0)  # whatever the duration
    assert tau.shape == (len(times), 2)
    np.testing.assert_allclose(tau, drake, rtol=1e-9,
                               atol=1e-9 * np.abs(tau).max())


def test_the_reference_torque_of_a_circle_uses_its_acceleration():
    """The Scorbot's circle: the knots' central-difference acceleration
    against the analytic IK's own delta_ddot."""
    config = load_config(data="{}")
    model = make_model(config.robot)
    times, tau = reference_torque(config.trajectory, model)
    circle = make_circle(config.trajectory)
    exact = []
    for t in times:
        q, qd, qdd, _ = joint_reference(circle, t)
        H, h = model.dynamics(np.asarray(q), np.asarray(qd))
        exact.append(H @ np.asarray(qdd) + h)
    np.testing.assert_allclose(tau, exact, atol=1e-3 * np.abs(exact).max())


@pytest.mark.parametrize("arm", ["planar2", "puma560", "panda"])
def test_the_shipped_arms_keep_their_nu(arm):
    """Their references need at most 40 % of their bounds (the bounds are
    sized for the doubled load), inside the feedforward's 0.6 chi: nu
    stays 0.4 chi, and no warning."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", FeedforwardBandWarning)
        config = load_config(data=f"robot: {{name: {arm}}}")
    np.testing.assert_allclose(config.choc.nu1, 0.4 * np.array(config.chi1))
    np.testing.assert_allclose(config.choc.nu2, 0.4 * np.array(config.chi2))
    _, tau = reference_torque(config.trajectory, make_model(config.robot))
    share = np.where(tau >= 0, tau / np.array(config.chi2),
                     tau / np.array(config.chi1))
    assert 0.3 < share.max() < 0.41


def _planar2(bounds, extra=""):
    return ("robot: {name: planar2}\nduration: 8.0\n"
            f"chi1: {[-x for x in bounds]}\nchi2: {bounds}\n{extra}")


def test_the_loader_narrows_nu_where_the_reference_needs_it():
    """planar2's reference needs about 35 % of its bounds: halved bounds
    leave the feedforward (0.6 chi) too little on some joint, and the
    loader narrows that joint's nu to chi - 1.25 need; the full bounds
    keep 0.4 chi, and nu_from_reference: false keeps it too."""
    full = load_config(data="robot: {name: planar2}\nduration: 8.0")
    model = make_model(full.robot)
    _, tau = reference_torque(full.trajectory, model)
    hi, lo = tau.max(axis=0), -tau.min(axis=0)
    B = 1.5 * np.maximum(hi, lo)   # the larger side needs 0.67 chi
    bounds = [float(x) for x in B]
    with warnings.catch_warnings():
        warnings.simplefilter("error", FeedforwardBandWarning)
        narrow = load_config(data=_planar2(bounds))
    for need, nu in ((hi, narrow.choc.nu2), (lo, np.abs(narrow.choc.nu1))):
        want = np.where(need > 0.6 * B, B - 1.25 * need, 0.4 * B)
        np.testing.assert_allclose(nu, want, rtol=1e-9)
    assert np.any(np.abs(narrow.choc.nu2) < 0.4 * B - 1e-9) or np.any(
        np.abs(narrow.choc.nu1) < 0.4 * B - 1e-9)
    with pytest.warns(FeedforwardBandWarning, match="joint"):
        old = load_config(data=_planar2(
            bounds, "choc: {nu_from_reference: false}"))
    np.testing.assert_allclose(old.choc.nu2, 0.4 * np.array(bounds))


def test_a_reference_beyond_the_bounds_warns_and_names_the_joint():
    """Bounds below the reference's need: no nu leaves the feedforward
    enough, and the loader says which joint, when and how much."""
    full = load_config(data="robot: {name: planar2}\nduration: 8.0")
    _, tau = reference_torque(full.trajectory, make_model(full.robot))
    bounds = [float(x) for x in 0.8 * np.abs(tau).max(axis=0)]
    with pytest.warns(FeedforwardBandWarning,
                      match=r"needs .* N\*m on joint \d at t = "):
        config = load_config(data=_planar2(bounds))
    np.testing.assert_allclose(config.choc.nu2, 0.1 * np.array(bounds))


def test_nu_does_not_follow_a_duration_set_later():
    """The need is sampled over 120 s whatever the run's duration, so a
    duration changed after loading (--duration, a sweep) keeps the nu it
    was loaded with: the same as loading it with that duration."""
    sine = ("robot: {name: planar2}\ntrajectory: {kind: joint_sine, "
            "center: [0.0, 1.5], amplitude: [1.0, 1.0], "
            "frequency: [0.5, 0.185]}\nduration: %s\n")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FeedforwardBandWarning)
        short, long = (load_config(data=sine % d) for d in ("0.1", "30.0"))
    assert short.choc.nu1 == long.choc.nu1
    assert short.choc.nu2 == long.choc.nu2
    assert short.choc.nu2 != (0.4 * np.array(short.chi2)).tolist()
