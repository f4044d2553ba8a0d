"""The station's command gate: what a driver does with the commands it
receives.

Each command is classified when it arrives, against the sample k whose
status is awaiting its answer (the command's own sample is its utime on
the period grid):

- ``rejected_malformed``: not this arm's command (the wrong joint count);
- ``rejected_nan``: a torque that is NaN or infinite;
- ``rejected_bounds``: a torque beyond the bounds [lower, upper] (by more
  than 1e-9 of the range): the driver does not clip a command it cannot
  trust, it refuses it;
- ``future``: a sample not yet published (a foreign clock), refused;
- ``on_time``: sample k's, before the deadline;
- ``late``: an earlier sample's, or sample k's after the deadline; it is
  still the newest valid command when it is newer than the one held.

At each sample the station applies sample k's command if it came on time;
else the newest valid command (``held``: a missed deadline); and once the
newest valid command is ``timeout`` seconds old or more, zero torque with
the brakes on (``timeout``, an event in the log) until an on-time command
releases them (``resumed``).
"""

import math

import numpy as np

KINDS = ("on_time", "late", "future", "rejected_nan", "rejected_bounds",
         "rejected_malformed")


class CommandGate:
    """Classifies commands and decides each sample's torque.

    Args:
        lower, upper: the torque bounds (n each).
        period: the status period T (s).
        timeout: the command timeout (s, >= T).
    """

    def __init__(self, lower, upper, period, timeout):
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        if not timeout >= period:
            raise ValueError(f"command timeout {timeout:g} s is shorter "
                             f"than the period {period:g} s")
        self.period = float(period)
        self.period_us = int(round(period * 1e6))
        self.timeout_samples = int(math.ceil(timeout / period - 1e-9))
        self._tol = 1e-9 * (self.upper - self.lower)
        self.counts = dict.fromkeys(KINDS, 0)
        self.counts.update(applied=0, held=0, timeout_samples=0)
        self.events = []
        self.braked = False
        self._newest = None  # (sample, torques) of the newest valid one
        self._current = None  # sample k's on-time torques

    def sample_of(self, utime):
        return int(round(utime / self.period_us))

    def offer(self, utime, tau, k, on_time):
        """Classifies a command (``on_time``: it arrived before sample k's
        deadline); returns its kind."""
        kind = self._classify(utime, tau, k, on_time)
        self.counts[kind] += 1
        if kind in ("on_time", "late"):
            j = self.sample_of(utime)
            if self._newest is None or j > self._newest[0]:
                self._newest = (j, np.asarray(tau, dtype=float))
            if kind == "on_time":
                self._current = np.asarray(tau, dtype=float)
        return kind

    def _classify(self, utime, tau, k, on_time):
        tau = np.asarray(tau, dtype=float)
        if tau.shape != self.lower.shape:
            return "rejected_malformed"
        if not np.isfinite(tau).all():
            return "rejected_nan"
        if np.any(tau < self.lower - self._tol) or np.any(
                tau > self.upper + self._tol):
            return "rejected_bounds"
        j = self.sample_of(utime)
        if j > k:
            return "future"
        return "on_time" if j == k and on_time else "late"

    def has_current(self):
        """Whether sample k's command came on time."""
        return self._current is not None

    def decide(self, k, t):
        """The torque for sample k (at time t) and its source: "command",
        "held" or "timeout"; starts the next sample."""
        current, self._current = self._current, None
        if current is not None:
            if self.braked:
                self.braked = False
                self.events.append({"t": round(t, 9), "event": "resumed"})
            self.counts["applied"] += 1
            return current, "command"
        newest = self._newest
        if newest is not None and not self.braked and (
                k - newest[0] < self.timeout_samples):
            self.counts["held"] += 1
            return newest[1], "held"
        if not self.braked:
            self.braked = True
            self.events.append({
                "t": round(t, 9), "event": "timeout",
                "last_command_t": None if newest is None
                else round(newest[0] * self.period, 9)})
        self.counts["timeout_samples"] += 1
        return np.zeros_like(self.lower), "timeout"


__all__ = ["CommandGate", "KINDS"]
