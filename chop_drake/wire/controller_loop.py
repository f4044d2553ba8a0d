"""``serve``: CHOC as a process that answers every status with a torque.

The loop is a Drake diagram driven by the status messages, as Drake's
C++ ``LcmDrivenLoop``::

    LcmSubscriberSystem --> {Iiwa,Panda}StatusReceiver --[q; v]-->
        ChocController (estimated_state; desired from the reference source)
        --actuation--> {Iiwa,Panda}CommandSender --> LcmPublisherSystem

For each status: its sample index k (its utime on the driver's period
grid) sets the diagram's time t_k = k T, ``Simulator.AdvanceTo(t_k)``
copies the status into the subscriber's state, the publisher is forced
to publish the command computed from it (the sampled CHOC's step of
that status, the block in feedthrough: the torque of sample k is a
function of sample k's inputs; the continuous CHOC evaluated at t_k),
and the pending sample update is then stored. A status older than the
last one answered is dropped (``out_of_order``), and so is a repeat of
it (``duplicates``: its command was sent); statuses that
arrive together are answered for the newest (``superseded``); a gap in
the indices (``gaps``) is crossed by stepping the controller through the
missing samples with the states interpolated between the statuses on its
two sides (:mod:`~chop_drake.wire.gap_bridge`; a ``PortSwitch`` in front
of the block selects them), no command sent for them.
"""

import dataclasses
import time

import numpy as np
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.lcm import LcmPublisherSystem, LcmSubscriberSystem
from pydrake.systems.primitives import Multiplexer, PortSwitch

from chop_drake.configuration import ConfigError
from chop_drake.diagram import add_choc_controller
from chop_drake.systems.arms.registry import make_model
from chop_drake.systems.reference import make_reference_source
from chop_drake.wire.gap_bridge import hermite_bridge
from chop_drake.wire.protocol import NEVER, message_utime
from chop_drake.wire.records import latency_stats

# Where a sample's time goes: the Simulator's advance to t_k (the status
# into the diagram), the step and the command sent (the log's
# ``phases_us`` columns), and the log and the sample's update stored
# after it.
PHASES = ("advance", "step_and_send", "update")


@dataclasses.dataclass
class ControllerLoop:
    """The controller diagram and the parts the loop reads."""

    diagram: object
    simulator: object
    publisher: object
    ports: dict  # name -> (system, output port) logged per sample
    model: object
    # The switch in front of the block: its status and bridge inputs
    # (the bridge and the selector exported as the diagram's inputs).
    switch: object


def build_controller_loop(config, protocol, lcm):
    """The message-driven controller diagram of ``config`` on ``lcm``."""
    if config.controller != "choc":
        raise ConfigError(f"serve runs CHOC; controller is "
                          f"{config.controller!r}")
    n = protocol.n
    builder = DiagramBuilder()
    model = make_model(config.robot)
    status = builder.AddNamedSystem("status", LcmSubscriberSystem.Make(
        channel=protocol.status_channel, lcm_type=protocol.status_type,
        lcm=lcm, use_cpp_serializer=True))
    receiver, q, v = protocol.status_receiver()
    builder.AddNamedSystem("status_receiver", receiver)
    builder.Connect(status.get_output_port(), receiver.get_input_port())
    state = builder.AddNamedSystem("estimated_state", Multiplexer([n, n]))
    builder.Connect(q, state.get_input_port(0))
    builder.Connect(v, state.get_input_port(1))
    switch = builder.AddNamedSystem("status_or_bridge", PortSwitch(2 * n))
    builder.Connect(state.get_output_port(0),
                    switch.DeclareInputPort("status"))
    builder.ExportInput(switch.DeclareInputPort("bridge"), "bridge")
    builder.ExportInput(switch.get_port_selector_input_port(), "selector")
    traj = builder.AddNamedSystem("trajectory", make_reference_source(
        config.trajectory, model, config.duration))
    reference = {name: traj.GetOutputPort(name) for name in (
        "delta_ref", "delta_ref_dot", "delta_ref_ddot")}
    # With hardware.delay_samples 1 the delay is the transport's (the
    # driver applies each command at its next tick): the command leaves
    # as computed.
    ctrl = add_choc_controller(
        builder, config, model, switch.get_output_port(), reference,
        feedthrough=True,
        transport_delay=(config.variant == "zoh"
                         and config.hardware.delay_samples == 1))
    block = ctrl.systems["block"]
    sender = builder.AddNamedSystem("command_sender",
                                    protocol.command_sender())
    builder.Connect(block.GetOutputPort("actuation"),
                    sender.GetInputPort("torque"))
    publisher = builder.AddNamedSystem("command", LcmPublisherSystem.Make(
        channel=protocol.command_channel, lcm_type=protocol.command_type,
        lcm=lcm, publish_period=NEVER, publish_offset=NEVER,
        use_cpp_serializer=True))
    builder.Connect(sender.get_output_port(), publisher.get_input_port())
    diagram = builder.Build()
    diagram.set_name("chop_drake_serve")
    ports = {"state": (state, state.get_output_port(0)),
             "delta_ref": (traj, reference["delta_ref"]),
             "tau_cmd": (block, block.GetOutputPort("command")),
             "tau": (block, block.GetOutputPort("actuation")),
             "weights": (block, block.GetOutputPort("weights"))}
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.GetInputPort("bridge").FixValue(context, np.zeros(2 * n))
    diagram.GetInputPort("selector").FixValue(
        context, switch.GetInputPort("status").get_index())
    return ControllerLoop(diagram=diagram, simulator=simulator,
                          publisher=publisher, ports=ports, model=model,
                          switch=switch)


class StatusArrivals:
    """The utime, arrival time and bytes of each status (an LCM handler
    beside the subscriber system's)."""

    def __init__(self, lcm, channel):
        self.pending = []
        lcm.Subscribe(channel, self._on_message)

    def _on_message(self, data):
        self.pending.append((message_utime(data), time.perf_counter(),
                             data))

    def take(self):
        """The newest (utime, arrival, data) and how many came with
        it."""
        newest = self.pending[-1]
        count = len(self.pending)
        self.pending.clear()
        return newest, count


@dataclasses.dataclass
class ServeOptions:
    """How ``serve`` waits and what it counts as late."""

    # The LCM URL.
    url: str
    # Seconds to wait for the first status, and for the next one after a
    # status has stopped.
    wait: float = 10.0
    # The deadline of a command after its status arrived (s; None: the
    # driver's period).
    deadline: float = None
    # A status with a joint speed above this (rad/s) stops the loop, the
    # command unsent (None: no limit).
    max_velocity: float = None


class ControllerProcess:
    """The serve loop: :meth:`run` answers statuses until the driver's
    time reaches the config's duration, the statuses stop for
    ``options.wait``, or a signal; the record is then in :meth:`record`."""

    def __init__(self, config, protocol, options):
        self.config, self.protocol, self.options = config, protocol, options
        self.lcm = DrakeLcm(options.url)
        self.loop = build_controller_loop(config, protocol, self.lcm)
        self.arrivals = StatusArrivals(self.lcm, protocol.status_channel)
        self.period_us = int(round(protocol.period * 1e6))
        self.deadline = (protocol.period if options.deadline is None
                         else options.deadline)
        self.counts = dict(received=0, answered=0, duplicates=0,
                           out_of_order=0, superseded=0, gaps=0,
                           skipped_samples=0, missed_deadlines=0)
        self.latencies = []
        self.phases = {name: [] for name in PHASES}
        self.status, self.reason = "ok", ""
        self.t_last = None
        self._k = None
        self._x = None  # the state [q; v] of the status answered last
        self._contexts = {}

    def _context_of(self, system):
        """``system``'s context in the simulator's (which keeps its root
        context for the whole run)."""
        context = self._contexts.get(id(system))
        if context is None:
            context = self._contexts[id(system)] = system.GetMyContextFromRoot(
                self.loop.simulator.get_context())
        return context

    def wait_for_status(self, timeout, stop):
        """Handles LCM until a status arrives (True), ``timeout`` s pass
        or ``stop()`` (False)."""
        end = time.perf_counter() + timeout
        while not self.arrivals.pending:
            if stop() or time.perf_counter() >= end:
                return False
            self.lcm.HandleSubscriptions(100)
        return True

    def answer(self, log):
        """Answers the newest pending status; returns its time t_k."""
        (utime, arrival, data), count = self.arrivals.take()
        start = time.perf_counter()
        c = self.counts
        c["received"] += count
        c["superseded"] += count - 1
        k = int(round(utime / self.period_us))
        period = self.protocol.period
        sim = self.loop.simulator
        if self._k is None:
            if k * period >= self.config.duration:
                # The driver's utime is serve's clock: a wall-clock stamp
                # would start the reference past its end.
                self._stop("bad_clock", (
                    f"the first status is stamped t = {utime * 1e-6:.6g} s, "
                    f"beyond the run's duration {self.config.duration:g} s: "
                    f"serve takes the driver's utime (from its start) as "
                    f"its clock; no command sent"))
                return None
            sim.get_mutable_context().SetTime(k * period)
            sim.Initialize()
        elif k < self._k:
            c["out_of_order"] += 1
            return self.t_last
        elif k == self._k:
            # Answered already: its command is on the wire. (Publishing
            # again would evaluate the block after the sample's update
            # was stored: a second step, not the same command.)
            c["duplicates"] += 1
            return self.t_last
        else:
            if k > self._k + 1:
                c["gaps"] += 1
                c["skipped_samples"] += k - self._k - 1
                self._bridge(k, data)
            sim.AdvanceTo(k * period)
        advanced = time.perf_counter()
        if not self._finite(k * period):
            return None
        self.loop.publisher.ForcedPublish(
            self._context_of(self.loop.publisher))
        sent = time.perf_counter()
        latency = sent - arrival
        self.latencies.append(latency)
        c["answered"] += 1
        if latency > self.deadline:
            c["missed_deadlines"] += 1
        self._k = k
        self.t_last = k * period
        # Logged before the update: after it, the block's outputs would be
        # a step of the updated state.
        self._log(log, latency, (advanced - start, sent - advanced))
        # The sample's update (stored from the same cached step), off the
        # status-to-command path.
        sim.AdvancePendingEvents()
        phases = (advanced - start, sent - advanced,
                  time.perf_counter() - sent)
        for name, value in zip(PHASES, phases, strict=True):
            self.phases[name].append(value)
        return self.t_last

    def _bridge(self, k, data):
        """Steps the controller through the samples between the last one
        answered and k, on the states bridged between their statuses (a
        far side that is not finite, or not this arm's, is left to the
        checks of sample k)."""
        try:
            x1 = self.protocol.decode_state(data)
        except (ValueError, IndexError):
            return
        if not np.isfinite(x1).all():
            return
        sim, period, k0 = self.loop.simulator, self.protocol.period, self._k
        diagram, context = self.loop.diagram, sim.get_mutable_context()
        bridge = diagram.GetInputPort("bridge")
        selector = diagram.GetInputPort("selector")
        switch = self.loop.switch
        selector.FixValue(context, switch.GetInputPort("bridge").get_index())
        for j in range(k0 + 1, k):
            bridge.FixValue(context, hermite_bridge(
                self._x, x1, self.protocol.n, (k - k0) * period,
                (j - k0) * period))
            sim.AdvanceTo(j * period)
            sim.AdvancePendingEvents()
        selector.FixValue(context, switch.GetInputPort("status").get_index())

    def _finite(self, t):
        """Whether the status is finite and within the velocity limit, and
        the torque computed from it finite (else the loop stops, the
        command unsent: the driver's watchdog then stops the arm)."""
        system, port = self.loop.ports["state"]
        x = port.Eval(self._context_of(system))
        n, limit = self.protocol.n, self.options.max_velocity
        if not np.isfinite(x).all():
            return self._stop("bad_status", f"the status at t = {t:.4f} s "
                              f"is not finite; no command sent")
        self._x = np.array(x)
        if limit is not None and np.abs(x[n:]).max() > limit:
            j = int(np.argmax(np.abs(x[n:])))
            return self._stop("velocity_limit", (
                f"joint {j} moves at {x[n + j]:.4g} rad/s at t = {t:.4f} s, "
                f"beyond --max-velocity {limit:g}; no command sent"))
        system, port = self.loop.ports["tau_cmd"]
        if not np.isfinite(port.Eval(self._context_of(system))).all():
            return self._stop("diverged", f"the torque computed at t = "
                              f"{t:.4f} s is not finite; no command sent")
        return True

    def _stop(self, status, reason):
        self.status, self.reason = status, reason
        return False

    def _log(self, log, latency, phases):
        x = {name: port.Eval(self._context_of(system))
             for name, (system, port) in self.loop.ports.items()}
        n = self.protocol.n
        log.append(t=self.t_last, delta=x["state"][:n], psi=x["state"][n:],
                   delta_ref=x["delta_ref"], tau_cmd=x["tau_cmd"],
                   tau=x["tau"], weights=x["weights"],
                   latency_us=latency * 1e6,
                   phases_us=np.multiply(phases, 1e6))

    def run(self, log, stop=lambda: False):
        """Answers statuses into ``log`` (a SampleLog)."""
        o, p = self.options, self.protocol
        if not self.wait_for_status(o.wait, stop):
            return self._end(stop, f"no status on {p.status_channel} at "
                             f"{o.url} within {o.wait:g} s")
        while True:
            if stop():  # a signal, while the statuses keep coming
                return self._end(stop, "")
            t = self.answer(log)
            if self.status != "ok":
                return
            if t is not None and t >= self.config.duration - 0.5 * p.period:
                return
            if not self.wait_for_status(o.wait, stop):
                return self._end(stop, f"the statuses on {p.status_channel} "
                                 f"stopped: none for {o.wait:g} s after "
                                 f"t = {self.t_last:.4f} s")

    def _end(self, stop, reason):
        if stop():
            self.status, self.reason = "interrupted", "signal received"
        else:
            self.status, self.reason = "lost_peer", reason

    def _prefetch_counts(self):
        """The learner thread's lookups: answered, and not computed in
        time (None without the thread)."""
        block = self.loop.ports["tau_cmd"][0]
        step = getattr(block.critic, "sampled_step", None)
        prefetch = getattr(step, "prefetch", None)
        if prefetch is None:
            return None
        return {"hits": prefetch.hits, "misses": prefetch.misses}

    def record(self):
        """metrics.json's serve entries."""
        return {
            "latency": latency_stats(self.latencies),
            "phases": {name: latency_stats(v)
                       for name, v in self.phases.items()},
            "deadlines": {"samples": self.counts["answered"],
                          "missed": self.counts["missed_deadlines"],
                          "deadline_us": self.deadline * 1e6},
            "statuses": dict(self.counts),
            "learner_thread": self._prefetch_counts(),
            "protocol": self.protocol.as_dict(self.options.url),
        }
