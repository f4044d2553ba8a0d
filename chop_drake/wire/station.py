"""``station``: the simulated arm as a driver process.

The station's diagram is the plant of the config with its disturbance,
load change, encoder and driver effects, and the reference (for the log
and the verdict only)::

    tau (the command gate's) --> [pwm] --> [actuator fault] --> plant
    disturbance --tau_d--> plant --state--> [encoder] --> status

It runs at real time (``Simulator.set_target_realtime_rate(1)``). At each
sample t_k = k T it publishes the status (the measured q, v and the torque
applied), waits for the command of sample k until its deadline (T after
the status by default), lets the :class:`~chop_drake.wire.gate.CommandGate`
choose the torque (the command, the newest one held, or zero torque with
the brakes on after the command timeout: the joints held where they are),
and advances the plant to t_{k+1} with it. Before the first sample it
publishes the status of t = 0 every period until a command answers it
(or ``wait`` s pass); after the last it publishes the status of t =
duration, which ends a controller.
"""

import dataclasses
import time

import numpy as np
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.lcm import LcmPublisherSystem
from pydrake.systems.primitives import Demultiplexer

from chop_drake.analysis.windows import load_schedule
from chop_drake.diagram import make_plant
from chop_drake.systems.arms.registry import make_model
from chop_drake.systems.disturbance import make_disturbance_source
from chop_drake.systems.hardware import ActuatorFault, Encoder, PwmQuantizer
from chop_drake.systems.reference import make_reference_source
from chop_drake.tracking import TrackingVerdict
from chop_drake.wire.controller_loop import NEVER
from chop_drake.wire.gate import CommandGate
from chop_drake.wire.records import latency_stats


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


@dataclasses.dataclass
class StationOptions:
    """How the station waits, and its watchdog."""

    # The LCM URL.
    url: str
    # Seconds to wait for the first command.
    wait: float = 10.0
    # A command's deadline after its status (s; None: the period).
    deadline: float = None
    # The command timeout (s): no valid command for this long engages the
    # brakes (zero torque, joints held).
    command_timeout: float = 0.05
    # The real-time rate (1: real time).
    realtime_rate: float = 1.0
    # Commands dropped on purpose, as a lossy link would: [t0, count]
    # (the first ``count`` commands received after t0 s), or None.
    drop_commands: tuple = None


class StationProcess:
    """The station loop: :meth:`run` simulates the config's duration."""

    def __init__(self, config, protocol, options):
        self.config, self.protocol, self.options = config, protocol, options
        self.lcm = DrakeLcm(options.url)
        self.handles = h = build_station(config, protocol, self.lcm)
        self.simulator = Simulator(h.diagram)
        ApplySimulatorConfig(config.simulator, self.simulator)
        self.simulator.set_target_realtime_rate(options.realtime_rate)
        self.context = self.simulator.get_mutable_context()
        self.plant_context = h.plant.GetMyMutableContextFromRoot(
            self.context)
        self.gate = CommandGate(config.chi1, config.chi2, protocol.period,
                                options.command_timeout)
        self.period_us = int(round(protocol.period * 1e6))
        self.deadline = (protocol.period if options.deadline is None
                         else options.deadline)
        self.inbox = []
        self.round_trips = []
        self._timed = None  # the sample whose round trip is recorded
        self._publisher_context = None
        self.late_statuses = 0
        self.dropped = 0
        self.status, self.reason = "ok", ""
        self.t = 0.0
        self.tracking = TrackingVerdict(h, config)
        self.lcm.Subscribe(protocol.command_channel, self._on_command)

    def _on_command(self, data):
        arrival = time.perf_counter()
        drop = self.options.drop_commands
        if drop is not None and self.t >= drop[0] and self.dropped < drop[1]:
            self.dropped += 1
            return
        try:
            utime, tau = self.protocol.decode_command(data)
        except (ValueError, IndexError, OSError):
            self.gate.counts["rejected_malformed"] += 1
            return
        self.inbox.append((utime, tau, arrival))

    def _publish_status(self, k, tau):
        """Publishes the status of sample k (the simulator is at t_k; the
        torque input still holds the torque applied up to t_k)."""
        publisher = self.handles.publisher
        if self._publisher_context is None:
            self._publisher_context = publisher.GetMyContextFromRoot(
                self.context)
        publisher.ForcedPublish(self._publisher_context)
        return time.perf_counter(), self._measured()

    def _collect(self, k, t_pub):
        """Offers the inbox's commands to the gate for sample k."""
        due = t_pub + self.deadline
        for utime, tau, arrival in self.inbox:
            kind = self.gate.offer(utime, tau, k, on_time=arrival <= due)
            if kind == "on_time" and self._timed != k:
                self._timed = k
                self.round_trips.append(arrival - t_pub)
        self.inbox.clear()

    def _wait_for_command(self, k, t_pub, until):
        while not self.gate.has_current():
            left = until - time.perf_counter()
            if left <= 0:
                return False
            self.lcm.HandleSubscriptions(max(1, int(np.ceil(left * 1e3))))
            self._collect(k, t_pub)
        return True

    def handshake(self, stop):
        """Publishes the status of t = 0 every period until a command
        answers it; False after ``options.wait`` s or ``stop()``."""
        end = time.perf_counter() + self.options.wait
        zero = np.zeros(self.handles.n)
        while time.perf_counter() < end and not stop():
            t_pub, _ = self._publish_status(0, zero)
            self.round_trips.clear()
            self._timed = None
            if self._wait_for_command(0, t_pub, t_pub + self.protocol.period):
                return True
        return False

    def run(self, log, stop=lambda: False):
        """Simulates the config's duration into ``log`` (a SampleLog)."""
        c, h, p = self.config, self.handles, self.protocol
        h.plant.SetDeltaState(self.plant_context, c.plant.initial_state)
        h.tau.FixValue(self.context, np.zeros(h.n))
        self.simulator.Initialize()
        if not self.handshake(stop):
            return self._end(stop, f"no command on {p.command_channel} at "
                             f"{self.options.url} within "
                             f"{self.options.wait:g} s")
        self.simulator.ResetStatistics()
        changes = dict(load_schedule(c))
        steps = int(round(c.duration / p.period))
        tau = np.zeros(h.n)
        wall0 = time.perf_counter()
        for k in range(steps):
            self.t = t = k * p.period
            for t_change in [x for x in changes if x <= t + 1e-12]:
                h.plant.SetLoadFactor(self.plant_context,
                                      changes.pop(t_change))
            if k > 0:
                now = time.perf_counter()
                if now - wall0 > t / self.options.realtime_rate + p.period:
                    self.late_statuses += 1
                t_pub, measured = self._publish_status(k, tau)
                self._wait_for_command(k, t_pub, t_pub + self.deadline)
            else:
                measured = self._measured()
            tau, source = self.gate.decide(k, t)
            self._log(log, t, measured, tau, source)
            if stop():
                return self._end(stop, "")
            if self._check(t):
                return
            h.tau.FixValue(self.context, tau)
            held = h.plant.GetOutputPort("state").Eval(
                self.plant_context).copy() if self.gate.braked else None
            self.simulator.AdvanceTo((k + 1) * p.period)
            if held is not None:
                held[h.n:] = 0.0
                h.plant.SetDeltaState(self.plant_context, held)
        self.t = steps * p.period
        self._publish_status(steps, tau)
        if self._check(self.t):
            return
        if self.gate.braked:
            last = self.gate.events[-1].get("last_command_t")
            self._end(stop, f"the controller stopped answering: no command "
                      f"since t = {last} s; the brakes are on")

    def _measured(self):
        system = self.handles.measured.get_system()
        return self.handles.measured.Eval(
            system.GetMyContextFromRoot(self.context))

    def _check(self, t):
        """The plant's state finite and the tracking verdict; True when
        the run stops here."""
        x = self.handles.plant.GetOutputPort("state").Eval(
            self.plant_context)
        if not np.isfinite(x).all():
            self.status = "diverged"
            self.reason = f"non-finite plant state at t = {t:.4f} s"
            return True
        if self.tracking.check(self.context, t) and self.tracking.stop:
            self.status, self.reason = "lost_tracking", self.tracking.reason()
            return True
        return False

    def _log(self, log, t, measured, tau, source):
        h = self.handles
        x = h.plant.GetOutputPort("state").Eval(self.plant_context)
        ref = h.trajectory.GetOutputPort("delta_ref").Eval(
            h.trajectory.GetMyContextFromRoot(self.context))
        log.append(t=t, delta=x[:h.n], psi=x[h.n:], delta_ref=ref,
                   measured=measured[:h.n], tau_cmd=tau, tau=tau,
                   source=["command", "held", "timeout"].index(source))

    def _end(self, stop, reason):
        if stop():
            self.status, self.reason = "interrupted", "signal received"
        else:
            self.status, self.reason = "lost_peer", reason

    def finish_status(self):
        """The final verdict: a lost joint wins over ok."""
        if self.status == "ok" and self.tracking.lost is not None:
            self.status, self.reason = "lost_tracking", self.tracking.reason()

    def record(self):
        """metrics.json's station entries."""
        return {
            "round_trip": latency_stats(self.round_trips),
            "commands": dict(self.gate.counts, dropped_on_purpose=self.dropped),
            "deadlines": {"samples": self.gate.counts["applied"]
                          + self.gate.counts["held"]
                          + self.gate.counts["timeout_samples"],
                          "missed": self.gate.counts["held"]
                          + self.gate.counts["timeout_samples"],
                          "deadline_us": self.deadline * 1e6},
            "events": list(self.gate.events),
            "late_statuses": self.late_statuses,
            "tracking": self.tracking.as_dict(),
            "protocol": {"kind": self.protocol.kind,
                         "status_channel": self.protocol.status_channel,
                         "command_channel": self.protocol.command_channel,
                         "period_s": self.protocol.period,
                         "url": self.options.url},
        }
