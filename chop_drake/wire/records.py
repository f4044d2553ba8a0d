"""What ``serve`` and ``station`` record: a log row per sample, latency
statistics, and the run folder (``metrics.json`` + ``log.npz``, as
``simulate`` writes them), written atomically on every exit."""

import signal

import numpy as np

from chop_drake.analysis.metrics import compute_metrics
from chop_drake.analysis.results import AtomicDir, write_run
from chop_drake.analysis.windows import metric_windows
from chop_drake.simulation import SimulationResult


class SampleLog:
    """Rows of named vectors, one per sample, in preallocated arrays that
    double when full (no object per sample: a 1 kHz loop's garbage
    collector never has to walk the log)."""

    def __init__(self, capacity=1024):
        self._columns = {}
        self._size = 0
        self._capacity = int(capacity)

    def append(self, **row):
        if self._size == self._capacity:
            self._capacity *= 2
            for name, column in self._columns.items():
                grown = np.empty((self._capacity,) + column.shape[1:])
                grown[:self._size] = column[:self._size]
                self._columns[name] = grown
        k = self._size
        for name, value in row.items():
            column = self._columns.get(name)
            if column is None:
                column = self._columns[name] = np.full(
                    (self._capacity,) + np.shape(value), np.nan)
            column[k] = value
        self._size += 1

    def __len__(self):
        return self._size

    def arrays(self):
        return {name: column[:self._size].copy()
                for name, column in self._columns.items()}


def latency_stats(seconds):
    """{median_us, p99_us, max_us, samples} of latencies in seconds (None
    values without samples)."""
    us = np.asarray(seconds, dtype=float) * 1e6
    if us.size == 0:
        return {"median_us": None, "p99_us": None, "max_us": None,
                "samples": 0}
    return {"median_us": float(np.median(us)),
            "p99_us": float(np.percentile(us, 99)),
            "max_us": float(us.max()), "samples": int(us.size)}


def log_metrics(log, config, model):
    """compute_metrics of a wire log (``t``, ``delta``, ``delta_ref``,
    ``tau``, ``tau_cmd``): the config's metric windows, the end-effector
    paths from the nominal forward kinematics."""
    if len(log.get("t", ())) == 0:
        return {"windows": []}
    log["p"] = model.forward_kinematics_rows(log["delta"])
    log["p_desired"] = model.forward_kinematics_rows(log["delta_ref"])
    change = config.parameter_change
    metrics = compute_metrics(
        log, metric_windows(config), None if change is None else change.time,
        torque_range=np.subtract(config.chi2, config.chi1),
        steady_windows=config.steady_windows)
    metrics["torque_bounds"] = {"lower": list(map(float, config.chi1)),
                                "upper": list(map(float, config.chi2))}
    metrics["robot"] = {"name": model.name, "n": model.n}
    return metrics


def write_wire_run(out, force, config, model, log, status, reason, t_stop,
                   wall_s, extra):
    """Writes the run folder ``out`` (replacing it with ``force``);
    returns the metrics dict."""
    arrays = log.arrays()
    metrics = log_metrics(arrays, config, model)
    result = SimulationResult(status=status, t_stop=float(t_stop),
                              reason=reason, log=arrays, metrics=metrics,
                              wall_time_s=float(wall_s), stats={})
    with AtomicDir(out, force=force) as tmp:
        return write_run(tmp, result, config, extra=extra)


class StopSignals:
    """Context manager: SIGINT and SIGTERM set ``self.received`` (the
    loop then stops cleanly and writes its folder) instead of raising."""

    def __init__(self):
        self.received = None
        self._previous = {}

    def __enter__(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                self._previous[sig] = signal.signal(sig, self._handle)
            except ValueError:  # Not the main thread.
                pass
        return self

    def _handle(self, signum, frame):
        self.received = signal.Signals(signum).name

    def __exit__(self, *exc):
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        return False


__all__ = ["SampleLog", "StopSignals", "latency_stats", "log_metrics",
           "write_wire_run"]
