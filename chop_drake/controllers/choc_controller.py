"""``ChocController``: CHOC as a Drake controller block, built from a
``MultibodyPlant`` (or a :class:`~chop_drake.systems.arms.base.RobotModel`)
and its torque bounds, like Drake's ``InverseDynamicsController``.

Continuous (``sample_period`` None on a continuous plant)::

    estimated_state, desired_state --> ChocCritic --mu_star--> [psi*; tau*]
    ... --> Feedforward --tau_a--> tau_a_band --+ tau* --> clip --> actuation

Sampled (``sample_period`` T, or a discrete plant's time step):
DiscreteChoc holds tau_a and tau* between samples (the period-aware
design of ``options.sampled_design`` included) and feeds the same band,
sum and clip. With ``adaptation`` the block holds its ParameterEstimator,
fed by its own ``actuation``.
"""

import dataclasses

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Demultiplexer

from chop_drake.controllers.adaptation.config import ZOH_DEAD_ZONE
from chop_drake.controllers.adaptation.estimator import ParameterEstimator
from chop_drake.controllers.block_ports import (
    ControllerPortsMixin,
    add_desired_split,
    add_output_stage,
    export_ports,
)
from chop_drake.controllers.choc.config import ChocConfig
from chop_drake.controllers.choc.critic import ChocCritic
from chop_drake.controllers.choc.feedforward import Feedforward
from chop_drake.controllers.choc.law import ChocLaw
from chop_drake.controllers.choc.loop_rate import fixed_input_weights
from chop_drake.controllers.choc.sizing import (
    SAMPLED_FRICTION_BAND,
    complete_options,
)
from chop_drake.controllers.limits.saturation import (
    add_choc_torque_path,
    step_band,
    tau_a_band,
)
from chop_drake.controllers.plant_model import (
    controller_model,
    default_period,
)
from chop_drake.controllers.sampled.design import design_observer_gains
from chop_drake.controllers.sampled.design import (
    design_poses as pick_design_poses,
)
from chop_drake.controllers.sampled.discrete import DiscreteChoc
from chop_drake.controllers.sampled.friction_band import (
    sampled_friction_band,
)
from chop_drake.controllers.sampled.step import StepHardware
from chop_drake.controllers.sampled.tuning import tune_theta
from chop_drake.systems.arms.scorbot import ScorbotModel
from chop_drake.systems.hardware import HardwareConfig


class ChocController(ControllerPortsMixin, Diagram):
    """CHOC (the paper's Fig. 1 controller) as one Drake block.

    .. pydrake_system::

        name: ChocController
        input_ports:
        - estimated_state
        - desired_state
        - desired_acceleration
        output_ports:
        - actuation
        - generalized_force
        - command
        - tau_star
        - psi_star
        - tau_a
        - weights
        - bellman_error
        - theta_hat (with adaptation)

    ``estimated_state`` is [q; v] (2n) of the controlled joints in the
    plant's order (``plant.get_state_output_port(model_instance)``),
    ``desired_state`` [q_d; v_d] (2n), ``desired_acceleration`` (n).
    ``actuation`` (for ``plant.get_actuation_input_port(model_instance)``)
    and ``generalized_force`` (velocity order) are the torque clipped to
    [torque_lower, torque_upper]; ``command`` is the law's tau_a + tau*
    (eq 9) before that clip. ``tau_star``, ``psi_star`` (eq 35), ``tau_a``
    (eq 10 in the Remark 3 band's input), ``weights`` (the critic, eq 39),
    ``bellman_error`` ([residual at Z, stack rms]) and ``theta_hat`` (the
    estimate, with ``adaptation``) are diagnostics.

    Args:
        plant_or_model: a finalized MultibodyPlant (continuous or
            discrete), or a RobotModel (the analytic Scorbot). The plant's
            joint damping and reflected rotor inertia are in the nominal
            model.
        model_instance: the controlled instance of the plant (None: every
            joint of the plant).
        torque_lower, torque_upper: the asymmetric bounds chi1 < 0 < chi2
            (N*m, eq 4), n numbers or one.
        friction: the joint friction the law assumes: a FrictionConfig or
            a :class:`~chop_drake.systems.friction.JointFriction` (None:
            none besides the joint damping).
        options: a ChocConfig (None: ``ChocConfig()``, the repaired CHOC;
            ``choc_config.preset("paper")`` for the printed algorithm).
            Its nulls are sized from the arm (``choc_sizing``; a sampled
            CHOC's ``friction_band`` 0.05, or at ``design_pose`` with
            ``friction_band_per_arm``, by ``sampled.friction_band``).
        sample_period: None for the continuous CHOC (or the plant's time
            step if the plant is discrete), T > 0 for the sampled one.
        adaptation: None, or an AdaptationConfig (the adaptive CHOC).
        initial_weights: zero | riccati | nw numbers (the critic's start).
        design_pose: the pose of gamma*, rho and the Riccati start (default:
            the plant's default positions; zeros for a RobotModel).
        critic_pose: the learner's fixed pose (default: design_pose).
        design_poses: poses along the reference (n each; default: the
            design and critic poses): the loop-rate limit holds at each
            (``options.loop_rate_poses: reference``), and the sampled
            design checks those of the largest H^-1.
        sampled_design: a SampledDesign computed elsewhere (the config
            route's, on its reference), or None to design here.
        hardware: the sampled step's HardwareConfig (None: ideal).
        feedthrough: (sampled) whether the torque of sample t_k is the step
            of the inputs at t_k (samples at 0, T, 2T, ...), as a discrete
            plant stepping at T or a loop driven by status messages reads
            it; False: the torque held since the last sample (the zoh of a
            continuous plant). None: True on a discrete plant stepping at
            ``sample_period``, else False.
        transport_delay: (sampled, with ``hardware.delay_samples: 1``)
            the one-sample delay is the transport's: a driver applies each
            command at its next tick. The block then outputs each torque
            as it is computed (feedthrough), and its delay compensation
            predicts for the transport's delay.
    """

    def __init__(self, plant_or_model, model_instance=None, *, torque_lower,
                 torque_upper, friction=None, options=None,
                 sample_period=None, adaptation=None, initial_weights="zero",
                 design_pose=None, critic_pose=None, design_poses=None,
                 sampled_design=None, hardware=None, feedthrough=None,
                 transport_delay=False):
        super().__init__()
        model, lower, upper = controller_model(
            plant_or_model, model_instance, torque_lower, torque_upper,
            friction)
        n = model.n
        period = default_period(plant_or_model, sample_period)
        hw = HardwareConfig() if hardware is None else hardware
        opts = complete_options(ChocConfig() if options is None else options,
                                n, lower, upper,
                                scorbot=isinstance(model, ScorbotModel),
                                sample_period=period or None)
        q0 = np.asarray(_default_pose(model) if design_pose is None
                        else design_pose, dtype=float)
        qc = q0 if critic_pose is None else np.asarray(critic_pose, float)
        if period and opts.friction_band is None:
            opts.friction_band = (
                sampled_friction_band(model, q0, period)
                if opts.friction_band_per_arm else SAMPLED_FRICTION_BAND)
        lo, hi = tau_a_band(lower, upper, opts.nu1, opts.nu2, opts.tau_a_band)
        limits = (lo, hi, lower, upper)
        law = _law(model, opts, q0, qc, period, hw, limits, sampled_design,
                   design_poses)
        lo, hi = step_band(lo, hi, lower, upper, law)
        limits = (lo, hi, lower, upper)
        self.model, self.law, self.options = model, law, law.c
        self.sample_period = period
        builder = DiagramBuilder()
        self.estimator = estimator = _add_estimator(builder, model,
                                                    adaptation, period)
        m = 0 if estimator is None else estimator.GetOutputPort(
            "theta_hat").size()
        w0 = law.initial_weights(initial_weights)
        if period:
            core = builder.AddNamedSystem("critic", DiscreteChoc(
                law, w0, period, delay_samples=hw.delay_samples,
                num_parameters=m, hardware=_step_hardware(hw, lower, upper),
                torque_limits=limits,
                delay_compensation=bool(hw.delay_compensation),
                observer_gains=(design_observer_gains(
                    model, law.q_critic, period, hw.observer_bandwidth)
                    if hw.velocity_observer else None),
                feedthrough=(_discrete_at(plant_or_model, period)
                             if feedthrough is None and not transport_delay
                             else bool(feedthrough or transport_delay)),
                emit_computed=bool(transport_delay),
            ))
            self.feedforward = None
            systems = [core]
            tau_a, tau_star = (core.GetOutputPort("tau_a"),
                               core.GetOutputPort("tau_star"))
            outputs = {"psi_star": core.GetOutputPort("psi_star")}
        else:
            core, ff, tau_a, tau_star, outputs = _add_continuous(
                builder, law, w0, m)
            self.feedforward = ff
            systems = [core, ff]
        self.critic = core
        inputs = _connect_inputs(builder, systems, estimator, n)
        command = add_choc_torque_path(builder, tau_a, tau_star, lo, hi)
        tau, actuation = add_output_stage(
            builder, command, lower, upper,
            getattr(model, "actuation_matrix", None))
        if estimator is not None:
            builder.Connect(tau, estimator.GetInputPort("tau"))
            for name in ("theta_hat", "residual", "stack_sigma_min"):
                outputs[name] = estimator.GetOutputPort(name)
        outputs.update(
            actuation=actuation, generalized_force=tau, command=command,
            tau_star=tau_star, tau_a=tau_a,
            weights=core.GetOutputPort("weights"),
            bellman_error=core.GetOutputPort("bellman_error"))
        export_ports(builder, inputs, outputs)
        builder.BuildInto(self)

    def get_weights(self, context):
        """The critic weights in ``context`` (this block's)."""
        return self.critic.get_weights(
            self.GetSubsystemContext(self.critic, context))


def _law(model, opts, q0, qc, period, hw, limits, design, poses):
    """The ChocLaw of the block: Theta scaled by the sampled design (given,
    or searched here for ``options.sampled_design: damping``), float32 for
    the STM32's arithmetic (``hardware.float32``)."""

    # The loop-rate limit is the unscaled law's: the sampled design's
    # Theta scale then slows the limited loop further.
    base = fixed_input_weights(opts, ChocLaw(
        opts, model, q0, q_critic=qc, rate_poses=() if poses is None
        else poses))

    def law_with(s, learning=None, dtype=np.float64):
        o = dataclasses.replace(
            base, theta=[s * x for x in base.theta],
            learning=opts.learning if learning is None else learning)
        return ChocLaw(o, model, q0, q_critic=qc, dtype=dtype)

    if period and opts.sampled_design == "damping" and design is None:
        poses = pick_design_poses(model, [q0] if poses is None else poses, qc)
        design = tune_theta(lambda s: law_with(s, "off"), model, period,
                            poses, limits, hw, opts.sampled_damping,
                            opts.sampled_design_loads)
    law = law_with(1.0 if design is None else design.theta_scale,
                   dtype=np.float32 if (hw.float32 and period)
                   else np.float64)
    law.sampled_design = design
    return law


def _add_estimator(builder, model, adaptation, period):
    """The adaptive CHOC's ParameterEstimator (on its own copy of the
    model), or None."""
    if adaptation is None or adaptation.kind == "none":
        return None
    if adaptation.dead_zone is None:
        adaptation = dataclasses.replace(
            adaptation, dead_zone=ZOH_DEAD_ZONE if period else 0.0)
    return builder.AddNamedSystem("estimator", ParameterEstimator(
        adaptation, model.scaled(1.0), sample_period=period))


def _add_continuous(builder, law, w0, m):
    """The continuous critic and feedforward; returns (critic, feedforward,
    tau_a, tau*, {diagnostic name: port})."""
    n = law.n
    critic = builder.AddNamedSystem("critic", ChocCritic(
        law, w0, num_parameters=m))
    ff = builder.AddNamedSystem("feedforward", Feedforward(
        law, num_parameters=m))
    for name in ("mu_star", "z", "psi_star_dot"):
        builder.Connect(critic.GetOutputPort(name), ff.GetInputPort(name))
    mu = builder.AddNamedSystem("mu_split", Demultiplexer([n, n]))
    builder.Connect(critic.GetOutputPort("mu_star"), mu.get_input_port(0))
    return critic, ff, ff.GetOutputPort("tau_a"), mu.get_output_port(1), {
        "psi_star": mu.get_output_port(0),
        "d_hat": critic.GetOutputPort("d_hat"),
        "z": critic.GetOutputPort("z"),
        "psi_ref": ff.GetOutputPort("psi_ref"),
    }


def _connect_inputs(builder, systems, estimator, n):
    """The desired state's split and the law's systems' inputs; returns
    {block input name: [the ports it feeds]}."""
    ref = add_desired_split(builder, n)
    inputs = {"estimated_state": [], "desired_state": [ref.get_input_port(0)],
              "desired_acceleration": []}
    for sys in systems:
        inputs["estimated_state"].append(sys.GetInputPort("state"))
        builder.Connect(ref.get_output_port(0), sys.GetInputPort("delta_ref"))
        builder.Connect(ref.get_output_port(1),
                        sys.GetInputPort("delta_ref_dot"))
        if sys.HasInputPort("delta_ref_ddot"):
            inputs["desired_acceleration"].append(
                sys.GetInputPort("delta_ref_ddot"))
        if estimator is not None:
            builder.Connect(estimator.GetOutputPort("theta_hat"),
                            sys.GetInputPort("theta"))
    if estimator is not None:
        inputs["estimated_state"].append(estimator.GetInputPort("state"))
    return inputs


def _discrete_at(plant, period):
    """Whether ``plant`` is a discrete MultibodyPlant stepping at
    ``period``: its update at t_k then reads the torque of the sample at
    t_k (DiscreteChoc's feedthrough), not the one held from t_k-1."""
    step = getattr(plant, "time_step", lambda: 0.0)()
    return step > 0 and abs(step - period) <= 1e-12 * period


def _default_pose(model):
    if hasattr(model, "default_positions"):
        return model.default_positions()
    return np.zeros(model.n)


def _step_hardware(hw, lower, upper):
    return StepHardware(
        chi1=tuple(lower), chi2=tuple(upper),
        encoder_counts=hw.encoder_counts, gear_ratio=hw.gear_ratio,
        finite_difference=hw.finite_difference_velocity,
        pwm_bits=hw.pwm_bits, implementation=hw.implementation,
    )


__all__ = ["ChocController"]
