"""The reference source of a run: which trajectory, on which arm.

:func:`make_reference_source` builds the Drake system (ports
``delta_ref``, ``delta_ref_dot``, ``delta_ref_ddot``, and ``p_desired`` for
circles) for a :class:`~chop_drake.systems.trajectory.TrajectoryConfig` on
a :class:`~chop_drake.systems.arms.base.RobotModel`; :func:`reference_start`
gives the reference's state at t = 0; :func:`check_reference` samples the
whole reference and raises a clear error where it leaves the arm's reach or
its joint limits.
"""

import math

import numpy as np

from chop_drake.systems.arms.scorbot import ScorbotModel
from chop_drake.systems.arms.scorbot_params import PAPER_PARAMS
from chop_drake.systems.arms.scorbot_urdf import T as SCORBOT_T
from chop_drake.systems.scorbot_circle import (
    IKTrajectorySource,
    joint_reference,
    scorbot_circle_knots,
)
from chop_drake.systems.trajectory import (
    UnreachableTargetError,
    circle_knots_ik,
    joint_sine_at,
    knot_times,
    make_circle,
    make_joint_sine_source,
    spline_source,
)


def _analytic(model):
    """The Scorbot, analytic or its URDF twin: its circles by the analytic
    IK (the twin's geometry is eq 52's). Drake's InverseKinematics from the
    default seed (q = 0, the stretched arm) finds another branch of the
    twin (yaw ~ 3.3 rad, reaching backwards), not the paper's."""
    return isinstance(model, ScorbotModel) or (
        model.name == "scorbot" and model.n == 3
        and np.array_equal(getattr(model, "T", None), SCORBOT_T)
    )


def _params(model):
    """The ScorbotParams of the analytic IK (the twin: the paper's
    geometry; the load factor changes no length)."""
    return getattr(model, "params", PAPER_PARAMS)


def circle_knots(trajectory_config, model, times, seed=None):
    """(q, qd, P, Pd) of the circle at ``times`` on ``model``: the analytic
    IK on the Scorbot, Drake's InverseKinematics on a MultibodyModel.

    A circle longer than its period is solved over one period and repeated
    when the knots divide the period evenly (they do for the paper's 25 s
    circle at 10 ms)."""
    c = trajectory_config
    circle = make_circle(c)
    if _analytic(model):
        return scorbot_circle_knots(circle, times, _params(model),
                                    elbow=c.elbow)
    step = times[1] - times[0] if len(times) > 1 else 1.0
    per_period = 2.0 * math.pi / c.angular_frequency / step
    count = int(round(per_period))
    seed = np.zeros(model.n) if seed is None else seed
    if (abs(per_period - count) < 1e-6 * per_period
            and count + 1 < len(times)):
        q, qd, P, Pd = circle_knots_ik(model, circle, times[:count], seed)
        index = np.arange(len(times)) % count
        P2, Pd2, _ = circle.sample(times)
        return q[index], qd[index], P2, Pd2
    return circle_knots_ik(model, circle, times, seed)


def make_reference_source(trajectory_config, model, duration, seed=None):
    """The reference source system for ``duration`` seconds.

    Args:
        trajectory_config: a TrajectoryConfig.
        model: the arm's (nominal) RobotModel; for circles on arms other
            than the analytic Scorbot a MultibodyModel (for the IK).
        duration: the run's length (s); the spline covers [0, duration].
        seed: the IK's starting pose for the first knot (n), or None.
    """
    c = trajectory_config
    if c.kind == "joint_sine":
        return make_joint_sine_source(c)
    if c.source == "ik":
        return IKTrajectorySource(make_circle(c), _params(model),
                                  elbow=c.elbow)
    times = knot_times(duration, c.spline_step)
    return spline_source(times, *circle_knots(c, model, times, seed))


def reference_start(trajectory_config, model, seed=None):
    """(delta_ref(0), delta_ref_dot(0)) of the reference."""
    c = trajectory_config
    if c.kind == "joint_sine":
        q, qd, _ = joint_sine_at(c, 0.0)
        return q, qd
    if _analytic(model):
        q, qd, _, _ = joint_reference(make_circle(c), 0.0, _params(model),
                                      elbow=c.elbow)
        return q, qd
    q, qd, _, _ = circle_knots(c, model, np.array([0.0]), seed)
    return q[0], qd[0]


def check_reference(trajectory_config, model, duration, seed=None):
    """Samples the reference over [0, min(duration, one period)] and raises
    UnreachableTargetError where a circle leaves the arm's reach, or
    ValueError (naming the joint, the time and the value) where the
    reference leaves the joint limits."""
    c = trajectory_config
    if c.kind == "joint_sine":
        f = np.asarray(c.frequency, dtype=float)
        period = 1.0 / f[f > 0].min() if np.any(f > 0) else 1.0
        t1 = min(duration, period)
        times = np.linspace(0.0, t1, 401)
        q = np.array([joint_sine_at(c, t)[0] for t in times])
    else:
        period = 2.0 * math.pi / c.angular_frequency
        t1 = min(duration, period)
        count = 400 if _analytic(model) else 50
        times = np.linspace(0.0, t1, count + 1)
        q = circle_knots(c, model, times, seed)[0]
    lo, hi = model.position_lower, model.position_upper
    for i in range(model.n):
        bad = (q[:, i] < lo[i]) | (q[:, i] > hi[i])
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(
                f"joint {i} ({model.joint_names[i]}) reaches "
                f"{q[k, i]:.4g} rad at t = {times[k]:.4g} s, outside its "
                f"limits [{lo[i]:.4g}, {hi[i]:.4g}] rad"
            )
    return times, q


# reference_torque: a joint sine is sampled over NEED_HORIZON s whatever
# the run's duration (its joints' periods need not divide each other, so
# its pattern need not repeat within one; and a duration set after the
# config is read, by --duration or a sweep, must see the same need), every
# NEED_STEP s or 1 / (NEED_PER_PERIOD f_max); a circle over one period at
# CIRCLE_NEED_KNOTS knots (the analytic IK) or CIRCLE_NEED_KNOTS_IK
# (Drake's InverseKinematics, 1.1 s for 200 knots on the Panda).
NEED_STEP = 0.02
NEED_HORIZON = 120.0
NEED_PER_PERIOD = 20
CIRCLE_NEED_KNOTS = 200
CIRCLE_NEED_KNOTS_IK = 50


def reference_torque(trajectory_config, model, seed=None):
    """(times, tau): the nominal torque the reference needs, H(q_r) qdd_r
    + C(q_r, qd_r) qd_r + G(q_r) + F(qd_r) on ``model`` (samples x n). A
    circle's qdd_r is the central difference of its IK knots' qd_r (one
    period, periodic: 1.6e-4 of it at 200 knots, 2.6e-3 at 50)."""
    c = trajectory_config
    if c.kind == "joint_sine":
        f = np.abs(np.asarray(c.frequency, dtype=float))
        step = min(NEED_STEP, 1.0 / (NEED_PER_PERIOD * max(f.max(), 1e-9)))
        times = np.arange(0.0, NEED_HORIZON + 0.5 * step, step)
        q, qd, qdd = joint_sine_at(c, times[:, None])
    else:
        period = 2.0 * math.pi / c.angular_frequency
        knots = (CIRCLE_NEED_KNOTS if _analytic(model)
                 else CIRCLE_NEED_KNOTS_IK)
        times = np.arange(knots) * (period / knots)
        q, qd = circle_knots(c, model, times, seed)[:2]
        step = times[1] - times[0]
        qdd = (np.roll(qd, -1, axis=0) - np.roll(qd, 1, axis=0)) / (2 * step)
    tau = np.empty((len(times), model.n))
    for k in range(len(times)):
        H, h = model.dynamics(q[k], qd[k])
        tau[k] = H @ qdd[k] + h
    return times, tau


__all__ = [
    "UnreachableTargetError",
    "check_reference",
    "circle_knots",
    "make_reference_source",
    "reference_start",
    "reference_torque",
]
