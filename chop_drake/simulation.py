"""``simulate(config)``: run the diagram under a Drake integrator.

A run ends with one of these statuses:

- ``ok``: reached ``config.duration``;
- ``diverged``: a non-finite state, or a critic-weight norm above
  ``config.max_weight_norm``; the run stops at that step (or at
  ``Initialize``, for the initial weights). A non-finite state derivative
  that makes the error-controlled integrator stall (it keeps shrinking the
  step, the state stays finite) counts as a non-finite state;
- ``integrator_failure``: Drake's integrator raised (e.g. step size below
  its minimum), or it stalled (simulated time not advancing over
  ``STALL_STEPS`` consecutive steps, while the dynamics stay finite);
- ``interrupted``: SIGINT (Ctrl-C) during the run, or another of
  ``stop_signals`` (``chop-drake simulate`` adds SIGTERM: ``kill``,
  ``timeout``, a batch system);
- ``lost_tracking``: a joint error beyond ``config.max_tracking_error``
  from the verdict's start on (``settling_time``, else 10 s:
  :mod:`chop_drake.tracking`; the first joint and time in ``reason`` and
  in metrics.json's ``tracking``). The run
  goes on to the end, or stops there with ``stop_on_lost_tracking``; a
  status above wins when the run also stops for it.

In every case the log up to ``t_stop`` is kept. The metric windows are
``config.windows``, or derived from the scenario
(:mod:`chop_drake.analysis.windows`).
"""

import dataclasses
import math
import signal
import sys
import time

import numpy as np
from pydrake.systems.analysis import (
    ApplySimulatorConfig,
    Simulator,
    SimulatorStatus,
)
from pydrake.systems.framework import EventStatus

from chop_drake.analysis.flops import step_cost, step_flops
from chop_drake.analysis.metrics import compute_metrics, parameter_metrics
from chop_drake.analysis.windows import load_schedule, metric_windows
from chop_drake.configuration import ConfigError
from chop_drake.diagram import build_diagram, collect_log
from chop_drake.disk_cache import cached
from chop_drake.embedded import EmbeddedError
from chop_drake.systems.arms.registry import model_files
from chop_drake.tracking import TrackingVerdict

# Consecutive steps without any progress of the simulated time after which
# the run is declared stalled (Drake's error-controlled integrators can keep
# rejecting steps whose error estimate is NaN without ever throwing).
STALL_STEPS = 200


@dataclasses.dataclass
class SimulationResult:
    """What one run produced."""

    # "ok" | "diverged" | "integrator_failure" | "interrupted" |
    # "lost_tracking".
    status: str
    # Simulated time at which the run ended (s).
    t_stop: float
    # Human-readable cause for a status other than ok.
    reason: str
    # Logged signals, time along the first axis.
    log: dict
    # compute_metrics(...) of the log.
    metrics: dict
    # Wall time of the simulation itself (s).
    wall_time_s: float
    # Integrator statistics.
    stats: dict


class _Monitor:
    def __init__(self, handles, config, progress):
        self.handles = handles
        self.config = config
        self.progress = progress
        self.reason = ""
        self.status = "ok"
        self.interrupted = False
        self._next_report = 0.0
        self._critic = handles.controller.systems.get("critic")
        self._critic_context = None
        self._last_t = -np.inf
        self._stalled = 0
        # Continuous critic weights are part of the root continuous state.
        self._weights_continuous = (
            self._critic is not None
            and self._critic.num_continuous_states() > 0
        )
        self._norm2 = config.max_weight_norm ** 2
        # Discrete critic weights change only at samples: check them once
        # per sample period.
        period = getattr(self._critic, "sample_period", None)
        self._inv_period = 1.0 / period if period else None
        self._checked_sample = None
        # Returned by every successful check (the C++ side copies it).
        self._succeeded = EventStatus.Succeeded()
        self.tracking = TrackingVerdict(handles, config)

    def __call__(self, root_context):
        t = root_context.get_time()
        x = root_context.get_continuous_state_vector().CopyToVector()
        if self.interrupted:
            self.status = "interrupted"
            self.reason = f"{self.interrupted} received at t = {t:.4f} s"
            return EventStatus.ReachedTermination(None, self.reason)
        # One dot product screens the whole continuous state (it holds the
        # plant state and, for the continuous critic, its weights): finite
        # and below max_weight_norm^2 clears both checks at once.
        ss = float(x.dot(x))
        if not math.isfinite(ss) and not np.all(np.isfinite(x)):
            self.status = "diverged"
            self.reason = f"non-finite state at t = {t:.4f} s"
            return EventStatus.ReachedTermination(None, self.reason)
        if t > self._last_t:
            self._stalled = 0
            self._last_t = t
        else:
            self._stalled += 1
            if self._stalled >= STALL_STEPS:
                return self._stall(root_context, t)
        if self._critic is None:
            check = False
        elif self._weights_continuous:
            check = not ss <= self._norm2
        else:
            sample = (t if self._inv_period is None
                      else int(t * self._inv_period + 1e-9))
            check = sample != self._checked_sample
            self._checked_sample = sample
        if check:
            if self._critic_context is None:
                self._critic_context = self._critic.GetMyContextFromRoot(
                    root_context
                )
            w = self._critic.get_weights(self._critic_context)
            norm = math.sqrt(float(w.dot(w)))
            if not math.isfinite(norm) or norm > self.config.max_weight_norm:
                self.status = "diverged"
                self.reason = (
                    f"critic weight norm {norm:.3g} exceeds max_weight_norm "
                    f"= {self.config.max_weight_norm:g} at t = {t:.4f} s"
                )
                return EventStatus.ReachedTermination(None, self.reason)
        if self.tracking.check(root_context, t) and self.tracking.stop:
            self.status = "lost_tracking"
            self.reason = self.tracking.reason()
            return EventStatus.ReachedTermination(None, self.reason)
        if self.progress and t >= self._next_report:
            tty = sys.stderr.isatty()
            sys.stderr.write(
                f"{chr(13) if tty else ''}  t = {t:7.2f} / "
                f"{self.config.duration:g} s{'' if tty else chr(10)}"
            )
            sys.stderr.flush()
            steps = 50 if tty else 10
            self._next_report = t + max(self.config.duration / steps, 0.1)
        return self._succeeded

    def _stall(self, root_context, t):
        try:
            xdot = self.handles.diagram.EvalTimeDerivatives(
                root_context
            ).CopyToVector()
        except RuntimeError:
            xdot = np.array([np.nan])
        if not np.all(np.isfinite(xdot)):
            self.status = "diverged"
            self.reason = (
                f"non-finite state derivative at t = {t:.4f} s (the "
                f"integrator stalled there)"
            )
        else:
            self.status = "integrator_failure"
            self.reason = (
                f"integrator stalled at t = {t:.4f} s: no progress in "
                f"{STALL_STEPS} steps"
            )
        return EventStatus.ReachedTermination(None, self.reason)


_TERMINATED = SimulatorStatus.ReturnReason.kReachedTerminationCondition


def _segments(duration, schedule):
    """[(t_end, load factor to set at the segment's start or None)]."""
    segments, factor = [], None
    for t, f in sorted(schedule):
        if t < duration:
            segments.append((t, factor))
            factor = f
    segments.append((duration, factor))
    return segments


def cached_step_flops(config, critic):
    """step_flops(critic), kept per config (chop_drake.disk_cache): the
    count runs the kernels as instrumented Python, about 0.2 s of every
    zoh run's start-up otherwise. The whole config is the key, since the
    controller is built from it."""
    return cached("step_flops", repr(config), lambda: step_flops(critic),
                  model_files(config.robot))


def make_simulator(handles, config):
    """A Simulator of the diagram with ``config.simulator`` applied."""
    simulator = Simulator(handles.diagram)
    ApplySimulatorConfig(config.simulator, simulator)
    return simulator


def build_checked(config, where, meshcat=None):
    """build_diagram(config, meshcat); a config that passes validation but
    that the diagram cannot be built from (e.g. no stabilizing Riccati
    solution for initial_weights: riccati, or no C compiler for
    hardware.implementation: c) raises ConfigError naming ``where``."""
    try:
        return build_diagram(config, meshcat=meshcat)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError,
            EmbeddedError) as e:
        raise ConfigError(
            f"{where}: cannot build the diagram: {type(e).__name__}: {e}"
        ) from None


def simulate(config, progress=False, handles=None, schedule=None,
             stop_signals=(signal.SIGINT,)):
    """Simulates ``config``; returns a SimulationResult (never raises on
    divergence, integrator failure or SIGINT: see the module docstring).

    Args:
        config: a completed, validated Config.
        progress: report the simulated time on stderr.
        handles: a diagram built for ``config`` (build_diagram), or None.
        schedule: [(time, factor)] load changes of the plant (every
            inertial and friction parameter times factor from that time
            on), or None for config.parameter_change's. The derived
            metric windows follow it.
        stop_signals: the signals that end the run cleanly, as status
            ``interrupted`` (in the main thread only). ``chop-drake
            simulate`` adds SIGTERM; a loop of runs (a study) leaves it
            out, so that SIGTERM still ends the process and not only its
            current run.
    """
    windows = metric_windows(config, schedule)
    if schedule is None:
        schedule = load_schedule(config)
    if handles is None:
        handles = build_diagram(config)
    simulator = make_simulator(handles, config)
    monitor = _Monitor(handles, config, progress)
    simulator.set_monitor(monitor)
    context = simulator.get_mutable_context()

    def on_signal(signum, frame):
        monitor.interrupted = signal.Signals(signum).name

    previous = {}
    start = time.perf_counter()
    try:
        try:
            for sig in stop_signals:
                previous[sig] = signal.signal(sig, on_signal)
        except ValueError:  # Not the main thread.
            pass
        plant_context = handles.plant.GetMyMutableContextFromRoot(context)
        handles.plant.SetDeltaState(plant_context,
                                    config.plant.initial_state)
        start = time.perf_counter()
        try:
            status = simulator.Initialize()
            # The monitor also runs at Initialize (e.g. initial critic
            # weights above max_weight_norm): then stop at t = 0. The load
            # change is a segment boundary: at its time the plant's
            # parameters change in its context.
            for t_end, factor in _segments(config.duration, schedule):
                if status.reason() == _TERMINATED:
                    break
                if factor is not None:
                    handles.plant.SetLoadFactor(plant_context, factor)
                status = simulator.AdvanceTo(t_end)
        except RuntimeError as e:
            monitor.status = "integrator_failure"
            monitor.reason = f"{e}".splitlines()[0]
    finally:
        for sig, handler in previous.items():
            if handler is not None:  # None: installed from C, unknown
                signal.signal(sig, handler)
    wall = time.perf_counter() - start
    if monitor.status == "ok" and monitor.tracking.lost is not None:
        monitor.status = "lost_tracking"
        monitor.reason = monitor.tracking.reason()
    if progress and sys.stderr.isatty():
        sys.stderr.write("\n")
    t_stop = context.get_time()
    log = collect_log(handles, context)
    change = config.parameter_change
    law = handles.controller.systems.get("law")
    metrics = compute_metrics(
        log, windows, None if change is None else change.time,
        weight_scale=None if law is None else law.weight_scale,
        torque_range=np.subtract(config.chi2, config.chi1),
        steady_windows=config.steady_windows,
    )
    estimator = handles.controller.systems.get("estimator")
    if estimator is not None and "theta_hat" in log:
        metrics.update(parameter_metrics(log, estimator.nominal, schedule))
    metrics["robot"] = {"name": handles.model.name, "n": handles.n}
    metrics["tracking"] = monitor.tracking.as_dict()
    design = getattr(law, "sampled_design", None)
    if design is not None:
        metrics["sampled_design"] = design.as_dict()
    metrics["torque_bounds"] = {
        "lower": list(map(float, config.chi1)),
        "upper": list(map(float, config.chi2)),
    }
    integrator = simulator.get_integrator()
    stats = {
        "integrator_steps": int(integrator.get_num_steps_taken()),
        "derivative_evaluations": int(
            integrator.get_num_derivative_evaluations()
        ),
    }
    critic = handles.controller.systems.get("critic")
    if config.variant == "zoh" and critic is not None:
        cctx = critic.GetMyContextFromRoot(context)
        runs = critic.get_packed_state(cctx)[critic.slices["schedule"]][1]
        metrics["control_step_cost"] = step_cost(
            critic, flops=cached_step_flops(config, critic),
            learner_runs=runs,
            total_samples=max(int(np.ceil(
                t_stop / critic.sample_period - 1e-9)), 1))
    return SimulationResult(
        status=monitor.status, t_stop=float(t_stop), reason=monitor.reason,
        log=log, metrics=metrics, wall_time_s=wall, stats=stats,
    )
