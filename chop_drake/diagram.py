"""Diagram assembly: ``build_diagram(config)``.

The block diagram (Fig. 1 of the paper)::

    reference source --delta_ref...--> controller --tau_cmd--> torque_limits
          ^                                  ^                      |
          |                                  |                     tau
          |                                state                    v
          |                                  +------------------ plant
    disturbance -----------------------------tau_d------------------^

The arm (``robot``) sets n and the nominal model of the controllers; the
plant is its analytic model (the Scorbot) or its MultibodyPlant; the
reference is a circle (analytic IK on the Scorbot, Drake's
InverseKinematics elsewhere) or a joint sine; the controller slot holds
CHOC (feedforward + critic + Remark 3 band), RAC or Drake's computed-torque
InverseDynamicsController, in the continuous or the zoh variant. This
module unpacks the config: each block gets only its own config.
"""

import dataclasses

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Multiplexer

from chop_drake.controllers.baselines.inverse_dynamics import (
    add_inverse_dynamics,
)
from chop_drake.controllers.baselines.rac import RacController
from chop_drake.controllers.choc.law import ChocLaw
from chop_drake.controllers.choc_controller import ChocController
from chop_drake.controllers.limits.saturation import make_physical_saturation
from chop_drake.controllers.sampled.tuning import (
    design_for_config,
    reference_poses,
)
from chop_drake.ports import ControllerPorts
from chop_drake.systems.arm_description import arm_for_config
from chop_drake.systems.arms.registry import (
    arm_spec,
    coordinates,
    make_model,
)
from chop_drake.systems.arms.scorbot_params import PAPER_PARAMS
from chop_drake.systems.disturbance import make_disturbance_source
from chop_drake.systems.hardware import ActuatorFault, Encoder, PwmQuantizer
from chop_drake.systems.multibody_plant import MultibodyArmPlant
from chop_drake.systems.plant import ScorbotPlant
from chop_drake.systems.reference import (
    make_reference_source,
    reference_start,
)
from chop_drake.systems.visualization import add_meshcat_visualizer


@dataclasses.dataclass
class DiagramHandles:
    """The diagram and the named parts a caller may need."""

    diagram: object
    plant: object
    trajectory: object
    controller: object  # ControllerPorts
    disturbance: object
    # Logged signal name -> its columns in the logger's vector.
    loggers: dict
    # The VectorLogSink of every logged signal (one Multiplexer ahead).
    logger: object
    # The controllers' nominal RobotModel (also the metrics' kinematics).
    model: object = None
    # The number of joints.
    n: int = 3
    # The live Meshcat view (build_diagram's meshcat), else None.
    visualization: object = None


def make_plant(config):
    """The plant named by ``config.plant.model`` for ``config.robot``."""
    p = config.plant
    if p.model == "analytic":
        return ScorbotPlant(
            params=PAPER_PARAMS, coulomb_epsilon=p.coulomb_epsilon,
            initial_state=p.initial_state,
        )
    spec = arm_spec(config.robot)
    friction = dataclasses.replace(
        spec.friction, coulomb_epsilon=p.coulomb_epsilon
    )
    return MultibodyArmPlant(
        spec.urdf, friction, coordinates=coordinates(config.robot),
        initial_state=p.initial_state,
        base_link=config.robot.base_link or None,
    )


def make_law(config, model, dtype=np.float64):
    """The ChocLaw of ``config`` on the nominal ``model``: rho and the
    Riccati start at delta(0), the critic's fixed pose (critic_pose
    "reference") at delta_ref(0), the loop-rate limit also along one period
    of the reference (loop_rate_poses "reference")."""
    n = model.n
    q0 = np.asarray(config.plant.initial_state[:n], dtype=float)
    q_ref0, _ = reference_start(config.trajectory, model)
    along = config.choc.loop_rate_poses == "reference"
    return ChocLaw(config.choc, model, q0, q_critic=q_ref0, dtype=dtype,
                   rate_poses=reference_poses(config, model) if along
                   else ())


def add_choc_controller(builder, config, model, sensed, reference,
                        feedthrough=None, transport_delay=False):
    """The config's CHOC as a :class:`ChocController` (the same block a
    user adds to a diagram of their own), connected to the sensed state and
    the reference; returns ControllerPorts (``feedthrough``,
    ``transport_delay``: the block's, for a loop driven by status
    messages)."""
    period = config.sample_period if config.variant == "zoh" else None
    n = model.n
    q0 = np.asarray(config.plant.initial_state[:n], dtype=float)
    q_ref0, _ = reference_start(config.trajectory, model)
    design = None
    if period and config.choc.sampled_design == "damping":
        design = design_for_config(config, model, make_law)
    adaptation = config.adaptation
    ctrl = builder.AddNamedSystem("choc", ChocController(
        model, torque_lower=config.chi1, torque_upper=config.chi2,
        options=config.choc, sample_period=period,
        adaptation=None if adaptation.kind == "none" else adaptation,
        initial_weights=config.initial_weights, design_pose=q0,
        critic_pose=q_ref0, design_poses=reference_poses(config, model),
        sampled_design=design,
        hardware=config.hardware if period else None,
        feedthrough=feedthrough, transport_delay=transport_delay,
    ))
    _connect_reference(builder, ctrl, n, sensed, reference)
    logs = {}
    for name in ("tau_star", "psi_star", "weights", "bellman_error", "d_hat",
                 "z", "tau_a", "psi_ref", "theta_hat", "residual",
                 "stack_sigma_min"):
        if ctrl.HasOutputPort(name):
            logs[name] = ctrl.GetOutputPort(name)
    systems = {"critic": ctrl.critic, "law": ctrl.law, "block": ctrl}
    if ctrl.feedforward is not None:
        systems["feedforward"] = ctrl.feedforward
    if ctrl.estimator is not None:
        systems["estimator"] = ctrl.estimator
    return ControllerPorts(tau_cmd=ctrl.GetOutputPort("command"), logs=logs,
                           systems=systems)


def add_rac_controller(builder, config, model, sensed, reference):
    """The config's RAC as a :class:`RacController`; returns
    ControllerPorts."""
    period = config.sample_period if config.variant == "zoh" else None
    rac = builder.AddNamedSystem("rac", RacController(
        model, torque_lower=config.chi1, torque_upper=config.chi2,
        options=config.rac, sample_period=period))
    _connect_reference(builder, rac, model.n, sensed, reference)
    return ControllerPorts(
        tau_cmd=rac.GetOutputPort("command"),
        logs={"weights": rac.GetOutputPort("weights")},
        systems={"rac": rac.rac, "block": rac})


def _connect_reference(builder, ctrl, n, sensed, reference):
    """The sensed state and the reference source into a controller block's
    estimated_state, desired_state ([q_d; v_d]) and desired_acceleration."""
    desired = builder.AddNamedSystem("desired_state", Multiplexer([n, n]))
    builder.Connect(reference["delta_ref"], desired.get_input_port(0))
    builder.Connect(reference["delta_ref_dot"], desired.get_input_port(1))
    builder.Connect(desired.get_output_port(0),
                    ctrl.get_input_port_desired_state())
    builder.Connect(reference["delta_ref_ddot"],
                    ctrl.get_input_port_desired_acceleration())
    builder.Connect(sensed, ctrl.get_input_port_estimated_state())


def _add_controller(builder, config, model, sensed, reference):
    period = config.sample_period if config.variant == "zoh" else None
    if config.controller == "choc":
        return add_choc_controller(builder, config, model, sensed, reference)
    if config.controller == "rac":
        return add_rac_controller(builder, config, model, sensed, reference)
    if config.controller == "inverse_dynamics":
        nominal = model if hasattr(model, "plant") else make_model(
            config.robot, "multibody"
        )
        return add_inverse_dynamics(builder, config.inverse_dynamics,
                                    nominal, sensed, reference,
                                    sample_period=period)
    raise ValueError(
        f"controller must be choc, rac or inverse_dynamics, got "
        f"{config.controller!r}"
    )


def build_diagram(config, meshcat=None):
    """Builds the closed loop of ``config`` (a completed, validated Config:
    ``load_config`` gives one); returns DiagramHandles.

    With a ``meshcat``, the diagram also shows the arm (a ghost for the
    reference, the end-effector trace and the desired path) live in it.
    """
    builder = DiagramBuilder()
    model = make_model(config.robot)
    n = model.n
    plant = builder.AddNamedSystem("plant", make_plant(config))
    traj = builder.AddNamedSystem("trajectory", make_reference_source(
        config.trajectory, model, config.duration
    ))
    reference = {name: traj.GetOutputPort(name) for name in (
        "delta_ref", "delta_ref_dot", "delta_ref_ddot")}
    state_port = plant.GetOutputPort("state")
    sensed = state_port
    hw = config.hardware
    if config.variant == "zoh" and hw.any_sensor_effect:
        encoder = builder.AddNamedSystem("encoder", Encoder(
            hw, config.sample_period, config.plant.initial_state
        ))
        builder.Connect(state_port, encoder.GetInputPort("state"))
        sensed = encoder.GetOutputPort("measured_state")
    ctrl = _add_controller(builder, config, model, sensed, reference)
    limits = make_physical_saturation(builder, config.chi1, config.chi2)
    builder.Connect(ctrl.tau_cmd, limits.get_input_port(0))
    applied = limits.get_output_port(0)
    if config.variant == "zoh" and hw.pwm_bits > 0:
        pwm = builder.AddNamedSystem(
            "pwm", PwmQuantizer(hw.pwm_bits, config.chi1, config.chi2)
        )
        builder.Connect(applied, pwm.GetInputPort("tau_in"))
        applied = pwm.GetOutputPort("tau")
    if config.actuator_fault is not None:
        fault = builder.AddNamedSystem("actuator_fault", ActuatorFault(
            config.actuator_fault, config.chi1, config.chi2
        ))
        builder.Connect(applied, fault.GetInputPort("tau_in"))
        applied = fault.GetOutputPort("tau")
    builder.Connect(applied, plant.GetInputPort("tau"))
    tau_d = make_disturbance_source(builder, config.disturbance, n)
    if tau_d is not None:
        builder.Connect(tau_d, plant.GetInputPort("tau_d"))
    logs = {
        "state": state_port,
        "delta_ref": reference["delta_ref"],
        "delta_ref_dot": reference["delta_ref_dot"],
        "tau": applied,
        "tau_cmd": ctrl.tau_cmd,
    }
    if traj.HasOutputPort("p_desired"):
        logs["p_desired"] = traj.GetOutputPort("p_desired")
    if tau_d is not None:
        logs["tau_d"] = tau_d
    logs.update(ctrl.logs)
    # One C++ Multiplexer and one logger for every signal: a logger per
    # signal costs a periodic event and a cache check each per step.
    sizes = [port.size() for port in logs.values()]
    mux = builder.AddNamedSystem("log_mux", Multiplexer(sizes))
    layout, start = {}, 0
    for i, (name, port) in enumerate(logs.items()):
        builder.Connect(port, mux.get_input_port(i))
        layout[name] = slice(start, start + sizes[i])
        start += sizes[i]
    logger = LogVectorOutput(mux.get_output_port(0), builder,
                             config.log_period)
    logger.set_name("log")
    visualization = None
    if meshcat is not None:
        visualization = add_meshcat_visualizer(
            builder, state_port, arm_for_config(config), meshcat,
            reference_port=reference["delta_ref"],
            desired_port=(traj.GetOutputPort("p_desired")
                          if traj.HasOutputPort("p_desired") else None),
        )
    diagram = builder.Build()
    diagram.set_name("chop_drake")
    return DiagramHandles(
        diagram=diagram, plant=plant, trajectory=traj, controller=ctrl,
        disturbance=tau_d, loggers=layout, logger=logger, model=model, n=n,
        visualization=visualization,
    )


def collect_log(handles, context):
    """The logged signals as arrays with time along the first axis; the
    desired end-effector path ``p_desired`` from the nominal forward
    kinematics of delta_ref when the source has no such port."""
    log = handles.logger.FindLog(context)
    data = np.array(log.data()).T
    out = {
        name: np.ascontiguousarray(data[:, sl])
        for name, sl in handles.loggers.items()
    }
    out["t"] = np.array(log.sample_times())
    state = out.pop("state")
    n = handles.n
    out["delta"] = state[:, :n]
    out["psi"] = state[:, n:]
    if "p_desired" not in out:
        out["p_desired"] = handles.model.forward_kinematics_rows(
            out["delta_ref"]
        )
    out["p"] = handles.model.forward_kinematics_rows(out["delta"])
    return out


__all__ = ["DiagramHandles", "build_diagram", "collect_log", "make_law",
           "make_plant"]
