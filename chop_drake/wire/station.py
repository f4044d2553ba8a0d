"""``station``: the simulated arm as a driver process.

The plant of the config (:func:`~chop_drake.wire.station_diagram.
build_station`) keeps the driver's clock: at each tick t_k = k T it
publishes the status (the measured q, v and the torque applied), the
:class:`~chop_drake.wire.gate.CommandGate` chooses the torque of
[t_k, t_k+1), and the plant advances to t_k+1 with it. ``timing``:

- ``realtime`` (the default, a real driver's): the torque of
  [t_k, t_k+1) is the command answering the status of t_k-1, if it came
  before the tick t_k (else the newest held, or zero with the brakes on
  after the command timeout); the plant advances while the controller
  computes, and the station then waits on the LCM socket until the wall
  clock reaches t_k+1, timing each command's arrival. A one-sample
  transport delay, as ``hardware.delay_samples: 1`` in one process.
- ``lockstep``: the station waits for the command answering the status
  of t_k (up to the deadline) and applies it over [t_k, t_k+1), as the
  single-process zoh run does; the Simulator keeps real time
  (``set_target_realtime_rate``) while controller and plant together fit
  in a period.

Before the first tick it publishes the status of t = 0 every period until
a command answers it (or ``wait`` s pass); after the last it publishes the
status of t = duration, which ends a controller.
"""

import dataclasses
import time

import numpy as np
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from chop_drake.analysis.windows import load_schedule
from chop_drake.configuration import ConfigError
from chop_drake.tracking import TrackingVerdict
from chop_drake.wire.gate import CommandGate
from chop_drake.wire.records import latency_stats
from chop_drake.wire.station_diagram import build_station

# The log's ``source`` codes: the torque of each sample came from the
# awaited command, the newest one held, the timeout (zero, brakes on), or
# the start (zero: nothing can have come yet, with timing realtime).
SOURCES = ("command", "held", "timeout", "start")
# The poll interval (s) of the last millisecond before a tick or deadline.
POLL = 5e-5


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
    # The real-time rate (1: real time; 0: as fast as the commands come).
    realtime_rate: float = 1.0
    # realtime: the driver's clock; the command answering the status of
    # t_k is applied from the tick t_k+1 on, if it came by then (the plant
    # advances while the controller computes). lockstep: the plant waits
    # for it (up to the deadline) and applies it over [t_k, t_k+1), as the
    # single-process zoh run does; real time only while controller and
    # plant together fit in a period.
    # auto: realtime when the config has hardware.delay_samples: 1 (the
    # controller then expects the transport's delay), else lockstep.
    timing: str = "auto"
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
        if options.timing not in ("auto", "realtime", "lockstep"):
            raise ConfigError(f"station timing must be auto, realtime or "
                              f"lockstep, got {options.timing!r}")
        if options.timing == "auto":
            delayed = (config.variant == "zoh"
                       and config.hardware.delay_samples == 1)
            options = dataclasses.replace(
                options, timing="realtime" if delayed else "lockstep")
            self.options = options
        if not (np.isfinite(options.realtime_rate)
                and options.realtime_rate >= 0):
            raise ConfigError(f"--realtime-rate must be >= 0, got "
                              f"{options.realtime_rate:g}")
        # Lockstep paces itself with the Simulator; realtime waits on the
        # LCM socket until each tick (and so times each command's arrival).
        self.simulator.set_target_realtime_rate(
            options.realtime_rate if options.timing == "lockstep" else 0.0)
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
        # Each tick's own work (s): status, gate, log, the plant's advance.
        self.tick_work = []
        # Sample -> when its status was published (until answered).
        self._published = {}
        self._publisher_context = None
        self.late_statuses = 0
        self.dropped = 0
        self.status, self.reason = "ok", ""
        self.t = 0.0
        self.tracking = TrackingVerdict(h, config)
        self.lcm.Subscribe(protocol.command_channel, self._on_command)
        self._warm_up()

    def _warm_up(self):
        """Advances a copy of the plant by one period, so that the first
        tick does not pay for compiling or loading its kernels."""
        simulator = Simulator(self.handles.diagram)
        context = simulator.get_mutable_context()
        self.handles.tau.FixValue(context, np.zeros(self.handles.n))
        self.handles.plant.SetDeltaState(
            self.handles.plant.GetMyMutableContextFromRoot(context),
            self.config.plant.initial_state)
        simulator.AdvanceTo(self.protocol.period)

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
        t_pub = time.perf_counter()
        self._published[k] = t_pub
        self._published.pop(k - 1000, None)
        return t_pub, self._measured()

    def _collect(self, k, t_pub, due=None):
        """Offers the inbox's commands to the gate for sample k (on time:
        arrived by ``due``, else by the deadline after ``t_pub``)."""
        due = t_pub + self.deadline if due is None else due
        for utime, tau, arrival in self.inbox:
            kind = self.gate.offer(utime, tau, k, on_time=arrival <= due)
            if kind in ("on_time", "late"):
                # The first command answering each status, on time or not.
                sent = self._published.pop(self.gate.sample_of(utime), None)
                if sent is not None:
                    self.round_trips.append(arrival - sent)
        self.inbox.clear()

    def _wait_for_command(self, k, t_pub, until, due=None):
        while not self.gate.has_current():
            left = until - time.perf_counter()
            if left <= 0:
                return False
            self._handle(left)
            self._collect(k, t_pub, due)
        return True

    def handshake(self, stop):
        """Publishes the status of t = 0 every period until a command
        answers it; False after ``options.wait`` s or ``stop()``.

        The answer counts whenever it comes: no tick has run yet, and a
        controller answers each status once (its first step may compile
        or load kernels past a period; the repeats of t = 0 it has
        answered get no second answer)."""
        end = time.perf_counter() + self.options.wait
        zero = np.zeros(self.handles.n)
        while time.perf_counter() < end and not stop():
            t_pub, _ = self._publish_status(0, zero)
            self._t_pub0 = t_pub
            if self._wait_for_command(0, t_pub, t_pub + self.protocol.period,
                                      due=np.inf):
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
        lockstep = self.options.timing == "lockstep"
        rate = self.options.realtime_rate
        tau = np.zeros(h.n)
        self._wall0 = time.perf_counter()
        for k in range(steps):
            tick = time.perf_counter()
            self.t = t = k * p.period
            for t_change in [x for x in changes if x <= t + 1e-12]:
                h.plant.SetLoadFactor(self.plant_context,
                                      changes.pop(t_change))
            if k > 0:
                lag = time.perf_counter() - self._wall0 - (
                    t / rate if rate > 0 else 0.0)
                if rate > 0 and lag > 0.5 * p.period:
                    # A late tick slips the clock (no burst of statuses to
                    # catch up): counted.
                    self.late_statuses += 1
                    self._wall0 += lag
                t_pub, measured = self._publish_status(k, tau)
                if lockstep:
                    self._wait_for_command(k, t_pub, t_pub + self.deadline)
            else:
                t_pub, measured = self._t_pub0, self._measured()
            if lockstep:
                tau, source = self.gate.decide(k, t)
            elif k == 0:
                tau, source = np.zeros(h.n), "start"
            else:
                # The command of sample k - 1 had until this tick.
                tau, source = self.gate.decide(k - 1, t)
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
            self.tick_work.append(time.perf_counter() - tick)
            if not lockstep:
                self._wait_for_tick(k, t_pub, (k + 1) * p.period)
        self.t = steps * p.period
        self._publish_status(steps, tau)
        if self._check(self.t):
            return
        if self.gate.braked:
            last = self.gate.events[-1].get("last_command_t")
            self._end(stop, f"the controller stopped answering: no command "
                      f"since t = {last} s; the brakes are on")

    def _wait_for_tick(self, k, t_pub, t_next):
        """Real time: collects the commands that come until the wall
        clock reaches the tick of t_next (sample k's deadline)."""
        rate = self.options.realtime_rate
        # As fast as possible: until the command, or its deadline.
        tick = (self._wall0 + t_next / rate if rate > 0
                else t_pub + self.deadline)
        if time.perf_counter() >= tick:
            # The station's own tick ran past it (the simulated arm is
            # late, not the controller): what has come by now counts.
            while self.lcm.HandleSubscriptions(0) > 0:
                pass
            self._collect(k, t_pub, time.perf_counter())
            return
        while True:
            self._collect(k, t_pub, tick)
            left = tick - time.perf_counter()
            if left <= 0 or (rate <= 0 and self.gate.has_current()):
                return
            if self.gate.has_current():
                # Sample k's command is in: sleep to the tick (what comes
                # meanwhile is handled then).
                time.sleep(left)
                continue
            self._handle(left)

    def _handle(self, left):
        """Handles LCM for up to ``left`` s: HandleSubscriptions counts
        whole milliseconds, so below one it polls."""
        if left >= 1e-3:
            self.lcm.HandleSubscriptions(int(left * 1e3))
        elif self.lcm.HandleSubscriptions(0) == 0:
            time.sleep(min(left, POLL))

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
                   source=SOURCES.index(source))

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
            "tick_work": latency_stats(self.tick_work),
            "commands": dict(self.gate.counts, dropped_on_purpose=self.dropped),
            "deadlines": {"samples": self.gate.counts["applied"]
                          + self.gate.counts["held"]
                          + self.gate.counts["timeout_samples"],
                          "missed": self.gate.counts["held"]
                          + self.gate.counts["timeout_samples"],
                          "deadline_us": self.deadline * 1e6},
            "events": list(self.gate.events),
            "late_statuses": self.late_statuses,
            "timing": self.options.timing,
            "tracking": self.tracking.as_dict(),
            "protocol": self.protocol.as_dict(self.options.url),
        }
