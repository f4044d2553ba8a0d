"""The station's diagram: the config's plant with its disturbance, load
change, encoder and driver effects, the reference (for the log and the
verdict only), and Drake's status sender on an LcmPublisherSystem::

    tau (the command gate's) --> [pwm] --> [actuator fault] --> plant
    disturbance --tau_d--> plant --state--> [encoder] --> status sender
"""

import dataclasses

from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.lcm import LcmPublisherSystem
from pydrake.systems.primitives import Demultiplexer

from chop_drake.diagram import make_plant
from chop_drake.systems.arms.registry import make_model
from chop_drake.systems.disturbance import make_disturbance_source
from chop_drake.systems.hardware import ActuatorFault, Encoder, PwmQuantizer
from chop_drake.systems.reference import make_reference_source
from chop_drake.wire.protocol import NEVER


@dataclasses.dataclass
class StationHandles:
    """The station's diagram and its parts (TrackingVerdict reads
    ``plant``, ``trajectory``, ``model`` and ``n``)."""

    diagram: object
    plant: object
    trajectory: object
    measured: object  # the status's [q; v] output port
    tau: object  # the diagram's torque input port
    model: object
    n: int
    publisher: object  # the status's LcmPublisherSystem


def build_station(config, protocol, lcm):
    """The station diagram of ``config`` (a completed, validated Config)
    publishing ``protocol``'s status on ``lcm``."""
    builder = DiagramBuilder()
    model = make_model(config.robot)
    n = model.n
    plant = builder.AddNamedSystem("plant", make_plant(config))
    traj = builder.AddNamedSystem("trajectory", make_reference_source(
        config.trajectory, model, config.duration))
    hw = config.hardware
    applied = None
    if config.variant == "zoh" and hw.pwm_bits > 0:
        pwm = builder.AddNamedSystem(
            "pwm", PwmQuantizer(hw.pwm_bits, config.chi1, config.chi2))
        applied = pwm.GetOutputPort("tau")
        tau_in = pwm.GetInputPort("tau_in")
    if config.actuator_fault is not None:
        fault = builder.AddNamedSystem("actuator_fault", ActuatorFault(
            config.actuator_fault, config.chi1, config.chi2))
        if applied is None:
            tau_in = fault.GetInputPort("tau_in")
        else:
            builder.Connect(applied, fault.GetInputPort("tau_in"))
        applied = fault.GetOutputPort("tau")
    if applied is None:
        tau_in = plant.GetInputPort("tau")
    else:
        builder.Connect(applied, plant.GetInputPort("tau"))
    tau = builder.ExportInput(tau_in, "tau")
    tau_d = make_disturbance_source(builder, config.disturbance, n)
    if tau_d is not None:
        builder.Connect(tau_d, plant.GetInputPort("tau_d"))
    measured = plant.GetOutputPort("state")
    if config.variant == "zoh" and hw.any_sensor_effect:
        encoder = builder.AddNamedSystem("encoder", Encoder(
            hw, config.sample_period, config.plant.initial_state))
        builder.Connect(measured, encoder.GetInputPort("state"))
        measured = encoder.GetOutputPort("measured_state")
    publisher = _add_status_publisher(builder, protocol, lcm, measured,
                                      tau_in)
    diagram = builder.Build()
    diagram.set_name("chop_drake_station")
    return StationHandles(diagram=diagram, plant=plant, trajectory=traj,
                          measured=measured,
                          tau=diagram.get_input_port(tau), model=model, n=n,
                          publisher=publisher)


def _add_status_publisher(builder, protocol, lcm, measured, tau):
    """[q; v] and the torque input into Drake's status sender and an
    LcmPublisherSystem that publishes when forced (at each sample)."""
    n = protocol.n
    split = builder.AddNamedSystem("measured_split", Demultiplexer([n, n]))
    builder.Connect(measured, split.get_input_port(0))
    sender = builder.AddNamedSystem("status_sender", protocol.status_sender())
    inputs = {"position_measured": split.get_output_port(0),
              "position_commanded": split.get_output_port(0),
              "velocity_measured": split.get_output_port(1),
              "velocity_estimated": split.get_output_port(1),
              "velocity_commanded": split.get_output_port(1)}
    for name, port in inputs.items():
        if sender.HasInputPort(name):
            builder.Connect(port, sender.GetInputPort(name))
    builder.ConnectToSame(tau, sender.GetInputPort("torque_commanded"))
    builder.ConnectToSame(tau, sender.GetInputPort("torque_measured"))
    publisher = builder.AddNamedSystem("status", LcmPublisherSystem.Make(
        channel=protocol.status_channel, lcm_type=protocol.status_type,
        lcm=lcm, publish_period=NEVER, publish_offset=NEVER,
        use_cpp_serializer=True))
    builder.Connect(sender.get_output_port(), publisher.get_input_port())
    return publisher


__all__ = ["StationHandles", "build_station"]
