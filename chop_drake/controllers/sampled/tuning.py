"""The sampled design ``choc.sampled_design: damping`` of a sampled CHOC:
the Theta scale its
:class:`~chop_drake.controllers.sampled.discrete.DiscreteChoc` loop needs at
the sample period (the search is
:func:`chop_drake.controllers.sampled.design.theta_scale`).

:func:`tune_theta` is what
:class:`~chop_drake.controllers.choc_controller.ChocController` runs for a
``sample_period``; :func:`design_for_config` runs it for a config's
reference (its poses along one period) and keeps the result on disk.
"""

import dataclasses

import numpy as np

from chop_drake.controllers.choc.loop_rate import fixed_input_weights
from chop_drake.controllers.limits.saturation import tau_a_band
from chop_drake.controllers.sampled.design import (
    REFERENCE_SAMPLES,
    analysis_velocity,
    design_observer_gains,
    design_poses,
    loop_damping,
    theta_scale,
)
from chop_drake.controllers.sampled.design_cache import cached
from chop_drake.controllers.sampled.discrete import DiscreteChoc
from chop_drake.systems.arms.registry import model_files
from chop_drake.systems.reference import check_reference


def controller_factory(make_law, model, period, torque_limits, hardware):
    """s -> the DiscreteChoc that the sampled design analyses: the law of
    Theta times s, at the linearized game's weights, with the hardware's
    delay, compensation and observer (see :func:`tune_theta`)."""
    hw = hardware
    q_critic = make_law(1.0).q_critic
    gains = (design_observer_gains(model, q_critic, period,
                                   hw.observer_bandwidth)
             if hw.velocity_observer else None)

    def make_controller(s):
        law = make_law(s)
        try:
            w = law.riccati_weights(law.q_critic)
        except ValueError as e:
            raise ValueError(
                f"choc.sampled_design = 'damping' analyses the loop with "
                f"the linearized game's weights, and {e}; use "
                f"choc.sampled_design: hold") from None
        return DiscreteChoc(
            law, w, period, delay_samples=hw.delay_samples,
            torque_limits=torque_limits,
            delay_compensation=hw.delay_compensation, observer_gains=gains,
        )

    return make_controller


def _finite_difference(hw):
    return hw.finite_difference_velocity and not hw.velocity_observer


def tune_theta(make_law, model, period, poses, torque_limits, hardware,
               target, loads=(1.0,)):
    """The :class:`SampledDesign` of a sampled CHOC.

    Args:
        make_law: s -> the ChocLaw with Theta times s (learning off).
        model: the nominal RobotModel.
        period: the sample period T (s).
        poses: the design poses (see ``sampled_design.design_poses``).
        torque_limits: (lo, hi, chi1, chi2): the tau_a band and the clip.
        hardware: the HardwareConfig (delay, compensation, observer,
            finite differences).
        target: the damping ratio to reach (``choc.sampled_damping``).
        loads: the load factors of the plants on which to reach it
            (``choc.sampled_design_loads``; 1: the nominal model).
    """
    make_controller = controller_factory(make_law, model, period,
                                         torque_limits, hardware)
    plants = [model if f == 1.0 else model.scaled(f) for f in loads]
    return theta_scale(make_controller, plants, poses,
                       _finite_difference(hardware),
                       analysis_velocity(model), target)


def reference_poses(config, model):
    """REFERENCE_SAMPLES poses along one whole period of the config's
    reference, whatever the run's duration (the design must not depend on
    it); along the run's own span if the rest of the period leaves the
    arm's reach or limits."""
    try:
        _, qs = check_reference(config.trajectory, model, np.inf)
    except ValueError:
        _, qs = check_reference(config.trajectory, model, config.duration)
    step = max(len(qs) // REFERENCE_SAMPLES, 1)
    return qs[::step]


def _design_inputs(config, model, make_law):
    """(law_with, poses, torque_limits) of a zoh CHOC config's design."""
    c = config.choc
    # The unscaled law's loop-rate limit, kept at every Theta scale (as
    # ChocController keeps it).
    law = make_law(config, model, np.float64)
    base = fixed_input_weights(c, law)
    poses = design_poses(model, reference_poses(config, model), law.q_critic)

    def law_with(s):
        choc = dataclasses.replace(
            base, theta=[s * x for x in base.theta], learning="off")
        return make_law(dataclasses.replace(config, choc=choc), model,
                        np.float64)

    chi1 = np.asarray(config.chi1, float)
    chi2 = np.asarray(config.chi2, float)
    lo, hi = tau_a_band(chi1, chi2, c.nu1, c.nu2, c.tau_a_band)
    return law_with, poses, (lo, hi, chi1, chi2)


def design_for_config(config, model, make_law):
    """The SampledDesign of a zoh CHOC ``config`` (choc.sampled_design
    damping) on the nominal ``model``; ``make_law(config, model,
    dtype)`` builds a law (chop_drake.diagram.make_law). Cached per
    config, in this process and on disk."""
    c, hw, T = config.choc, config.hardware, config.sample_period
    key = repr((c, hw, T, config.robot, config.trajectory, config.plant,
                config.chi1, config.chi2))

    def compute():
        law_with, poses, limits = _design_inputs(config, model, make_law)
        return tune_theta(law_with, model, T, poses, limits, hw,
                          c.sampled_damping, c.sampled_design_loads)

    return cached(key, compute, model_files(config.robot))


def load_damping(config, model, make_law, factors):
    """{factor: the smallest equivalent damping of the designed sampled
    loop (:func:`design_for_config`) on the plant whose load is times
    factor}, at the design's poses: < 0 where the loop is linearly
    unstable on that plant."""
    design = design_for_config(config, model, make_law)
    law_with, _, limits = _design_inputs(config, model, make_law)
    ctrl = controller_factory(law_with, model, config.sample_period, limits,
                              config.hardware)(design.theta_scale)
    velocity = analysis_velocity(model)
    fd = _finite_difference(config.hardware)
    return {float(f): loop_damping(ctrl, model.scaled(f), design.poses, fd,
                                   velocity) for f in factors}


__all__ = ["controller_factory", "design_for_config", "load_damping",
           "reference_poses", "tune_theta"]
