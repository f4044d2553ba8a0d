"""Per-arm defaults: what a config that names only ``robot`` gets.

:func:`arm_trajectory` is the arm's default reference (the Scorbot's
circle of eq 57; the joint_sine scenario of ``models/<name>.yaml`` for the
other shipped arms), which the loader uses as the base that a YAML
``trajectory`` block overrides. :func:`complete` then fills every field
left null and widens every one-number per-joint field to the arm's n
joints, so the config that runs (and that ``metrics.json`` echoes) says
what ran:

- ``chi1``, ``chi2``: the arm's torque bounds;
- the ``choc`` block's arm-dependent defaults (nu, the psi* bounds, the
  stack size, the gains widened): by
  :func:`chop_drake.controllers.choc.sizing.complete_options`, the same
  code the drop-in ChocController runs;
- ``plant.initial_state``: the paper's on the Scorbot; else the
  reference's start plus 0.01 rad per joint (the trajectory's own fields
  are checked first, so that an error names them);
- ``disturbance.amplitude``: 2.5 % of the smaller bound magnitude per
  joint (0.02 N*m on the Scorbot);
- ``robot.model``, ``plant.model``, ``plant.coulomb_epsilon``: the arm's;
- ``adaptation.dead_zone``: 0 continuous, 0.02 in zoh;
- ``choc.nu1``, ``choc.nu2`` (null, not the Scorbot): narrowed where the
  reference needs more torque than chi - nu leaves the feedforward
  (``choc.nu_from_reference``,
  :mod:`chop_drake.controllers.choc.headroom`); a FeedforwardBandWarning
  when it still does;
- ``choc.friction_band``: inf continuous; 0.05 rad/s in zoh, or with
  ``choc.friction_band_per_arm`` the arm's at the start
  (:func:`chop_drake.controllers.sampled.friction_band.sampled_friction_band`).
"""

import copy
import warnings

import numpy as np

from chop_drake.configuration.scenario_checks import (
    validate_trajectory_fields,
)
from chop_drake.configuration.schema import ConfigError, with_variant
from chop_drake.controllers.adaptation.config import ZOH_DEAD_ZONE
from chop_drake.controllers.choc.config import preset
from chop_drake.controllers.choc.headroom import (
    FeedforwardBandWarning,
    headroom_report,
    nu_for_reference,
)
from chop_drake.controllers.choc.sizing import (
    SAMPLED_FRICTION_BAND,
    complete_options,
    loop_rate_poses,
    widen,
)
from chop_drake.controllers.limits.saturation import BANDS, tau_a_band
from chop_drake.controllers.sampled.friction_band import (
    sampled_friction_band,
)
from chop_drake.systems.arms.registry import (
    arm_spec,
    is_scorbot,
    make_model,
    model_kind,
)
from chop_drake.systems.plant import PAPER_INITIAL_STATE
from chop_drake.systems.reference import (
    UnreachableTargetError,
    reference_start,
    reference_torque,
)
from chop_drake.systems.trajectory import TrajectoryConfig

INITIAL_OFFSET = 0.01
DISTURBANCE_FRACTION = 0.025


def arm_trajectory(robot):
    """The default TrajectoryConfig of the arm of ``robot``."""
    if is_scorbot(robot) or robot.urdf:
        return TrajectoryConfig()
    s = arm_spec(robot).scenario
    if s is None:
        return TrajectoryConfig()
    return TrajectoryConfig(
        kind=s.kind, center=list(s.center), amplitude=list(s.amplitude),
        frequency=list(s.frequency),
        phase=list(s.phase) or [0.0] * len(s.center),
    )


def complete(config):
    """``config`` with every null field filled and every one-number
    per-joint list widened for its arm (see the module docstring). A field
    already set is kept, right or wrong: validation judges it."""
    c = copy.deepcopy(config)
    robot = c.robot
    spec = arm_spec(robot)
    robot.model = model_kind(robot) if robot.model is None else robot.model
    n = len(spec.joints) if spec.joints else None
    model = None
    if n is None or c.plant.initial_state is None:
        model = make_model(robot, spec=spec)
        n = model.n
    bounds = spec.torque_bounds
    c.chi1 = widen(c.chi1, n) if c.chi1 is not None else list(bounds.lower)
    c.chi2 = widen(c.chi2, n) if c.chi2 is not None else list(bounds.upper)
    if c.plant.model is None:
        c.plant.model = "analytic" if is_scorbot(robot) else "multibody"
    if c.plant.coulomb_epsilon is None:
        c.plant.coulomb_epsilon = float(spec.friction.coulomb_epsilon)
    nu_null = (c.choc.nu1 is None, c.choc.nu2 is None)
    c.choc = complete_options(c.choc, n, c.chi1, c.chi2,
                              scorbot=is_scorbot(robot),
                              sample_period=(c.sample_period
                                             if c.variant == "zoh" else None))
    chi1, chi2 = np.asarray(c.chi1, float), np.asarray(c.chi2, float)
    d = c.disturbance
    if d.amplitude is None:
        scale = np.minimum(np.abs(chi1), np.abs(chi2)) if (
            chi1.size == chi2.size == n) else np.full(n, 1.0)
        d.amplitude = (DISTURBANCE_FRACTION * scale).tolist()
    d.amplitude = widen(d.amplitude, n)
    d.frequency, d.phase = widen(d.frequency, n), widen(d.phase, n)
    r = c.rac
    r.K5, r.K6 = widen(r.K5, n), widen(r.K6, n)
    idc = c.inverse_dynamics
    idc.kp, idc.kd, idc.ki = (widen(x, n) for x in (idc.kp, idc.kd, idc.ki))
    t = c.trajectory
    if t.kind == "joint_sine" and not t.phase:
        t.phase = [0.0] * len(t.center)
    if c.plant.initial_state is None:
        c.plant.initial_state = _initial_state(c, model)
    if c.controller == "choc":
        if model is None:
            model = make_model(robot, spec=spec)
        _feedforward_headroom(c, model, nu_null)
    if c.variant == "zoh" and c.choc.friction_band is None:
        if model is None and c.choc.friction_band_per_arm:
            model = make_model(robot, spec=spec)
        c.choc.friction_band = _friction_band(c, model)
    if c.adaptation.dead_zone is None:
        c.adaptation.dead_zone = ZOH_DEAD_ZONE if c.variant == "zoh" else 0.0
    return c


def sampled_at(config, period):
    """``config`` (complete) as the zoh CHOC sampled every ``period`` s:
    what the loader makes of its document with ``variant: zoh`` and
    ``sample_period: period``. The defaults that follow the variant or the
    period (the integrator accuracy, ``adaptation.dead_zone``,
    ``choc.loop_rate_poses``, ``choc.friction_band``) move to the new ones
    where they held the old ones; a value set to another is kept."""
    old_period = config.sample_period if config.variant == "zoh" else None
    c = copy.deepcopy(with_variant(config, "zoh"))
    c.sample_period = float(period)
    if c.adaptation.dead_zone == (ZOH_DEAD_ZONE if old_period else 0.0):
        c.adaptation.dead_zone = ZOH_DEAD_ZONE
    choc = c.choc
    if choc.loop_rate_poses == loop_rate_poses(choc.max_loop_rate,
                                               old_period):
        choc.loop_rate_poses = loop_rate_poses(choc.max_loop_rate, period)
    if preset(choc.preset).friction_band is None:  # not the preset's own
        model = make_model(c.robot) if choc.friction_band_per_arm else None
        old_band = (_friction_band(config, model) if old_period
                    else float("inf"))
        if choc.friction_band == old_band:
            choc.friction_band = _friction_band(c, model)
    return c


def _friction_band(config, model):
    """The zoh CHOC's friction band: 0.05, or with
    ``choc.friction_band_per_arm`` the arm's at the start (a start that is
    not this arm's, or not finite, is left to the validation: 0.05)."""
    if not config.choc.friction_band_per_arm:
        return SAMPLED_FRICTION_BAND
    q0 = np.asarray(config.plant.initial_state, dtype=float)[:model.n]
    try:
        return sampled_friction_band(model, q0, config.sample_period)
    except (ValueError, TypeError, IndexError):
        return SAMPLED_FRICTION_BAND


def _feedforward_headroom(config, model, nu_null):
    """choc.nu_from_reference: the null nu (``nu_null``: nu1's, nu2's)
    narrowed where the reference needs more than chi - nu (not on the
    Scorbot, whose nu is the paper's); then a FeedforwardBandWarning if
    the reference still needs more than the feedforward's band. Bad
    bounds, nu or trajectory fields, and an unreachable circle, are left to
    the validation, which names the user's field (and the knot)."""
    c = config.choc
    if not _headroom_inputs_sane(config, model.n):
        return
    try:
        validate_trajectory_fields(config, model)
        times, tau = reference_torque(config.trajectory, model)
    except (ConfigError, UnreachableTargetError):
        return
    if c.nu_from_reference and any(nu_null) and not is_scorbot(config.robot):
        nu1, nu2 = nu_for_reference(tau, config.chi1, config.chi2, c.nu1,
                                    c.nu2)
        c.nu1 = nu1 if nu_null[0] else c.nu1
        c.nu2 = nu2 if nu_null[1] else c.nu2
    lo, hi = tau_a_band(config.chi1, config.chi2, c.nu1, c.nu2, c.tau_a_band)
    text = headroom_report(tau, times, lo, hi)[1]
    if text is not None:
        warnings.warn(f"{text} (choc.nu1, choc.nu2 = {c.nu1}, {c.nu2})",
                      FeedforwardBandWarning, stacklevel=4)


def _headroom_inputs_sane(config, n):
    """Whether the bounds, nu and tau_a_band are what the headroom needs
    (n finite values each, chi1 < nu1 < 0 < nu2 < chi2); anything else is
    left to the validation, which names the user's field."""
    c = config.choc
    try:
        chi1, chi2, nu1, nu2 = (np.asarray(x, dtype=float) for x in (
            config.chi1, config.chi2, c.nu1, c.nu2))
    except (TypeError, ValueError):
        return False
    if not all(x.shape == (n,) and np.all(np.isfinite(x))
               for x in (chi1, chi2, nu1, nu2)):
        return False
    return bool(np.all((chi1 < nu1) & (nu1 < 0) & (0 < nu2) & (nu2 < chi2))
                and c.tau_a_band in BANDS)


def _initial_state(config, model):
    """The paper's start on the Scorbot's circle; otherwise the
    reference's start plus INITIAL_OFFSET on every joint."""
    if is_scorbot(config.robot) and config.trajectory.kind == "circle":
        return list(PAPER_INITIAL_STATE)
    t = config.trajectory
    # The user's trajectory first: a bad value is reported under its own
    # name, not through the start derived from it (and a NaN never reaches
    # Drake's InverseKinematics).
    validate_trajectory_fields(config, model)
    try:
        q, qd = reference_start(t, model)
    except UnreachableTargetError as e:
        raise ConfigError(
            f"trajectory.center, trajectory.radius = {(t.center, t.radius)}: "
            f"the circle leaves the workspace of {model.name}: {e}"
        ) from None
    start = np.concatenate([np.asarray(q, float) + INITIAL_OFFSET,
                            np.asarray(qd, float)])
    if not np.all(np.isfinite(start)):
        raise ConfigError(
            f"trajectory = {t.kind!r}: its start (delta_ref(0); "
            f"delta_ref_dot(0)) = {start.tolist()} is not finite, and "
            f"plant.initial_state (null) is derived from it"
        )
    return start.tolist()


__all__ = ["arm_trajectory", "complete", "widen"]
