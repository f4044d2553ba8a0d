"""The sampled CHOC's step timed like a real-time loop (issue: can CHOC sit
in a robot's 1 kHz torque callback?).

:func:`step_timing` runs a zoh config closed loop with the step recording
its samples (state, input, output), then replays every recorded sample
through the same step alone and times each call (``perf_counter_ns``):
what a torque callback would pay for the controller, without the
simulated plant and the diagram around it. Each replayed output is
compared with the recorded one (bit for bit), so the timed computation
is the one that ran. ``chop-drake bench --step-timing`` prints it for the
Panda at 1 ms (``robot: {name: panda}``, ``variant: zoh``,
``sample_period: 0.001``) with the learner at every sample and every 10th.
"""

import time

import numpy as np

from chop_drake.configuration import ConfigError, load_config
from chop_drake.simulation import build_checked, simulate

PANDA_1KHZ = "robot: {name: panda}\nvariant: zoh\nsample_period: 0.001\n"
# The learner schedules compared (choc.learning_period, samples).
LEARNING_PERIODS = (1, 10)


def step_timing(config):
    """{samples, budget_us, median_us, p99_us, max_us, over_budget,
    mismatches, status, sim_wall_s} of ``config``'s sampled step (a zoh
    config; its duration sets the number of samples)."""
    handles = build_checked(config, "step timing")
    critic = handles.controller.systems["critic"]
    step = getattr(critic, "sampled_step", None)
    if step is None:
        raise ConfigError("step timing: needs variant: zoh")
    step.recording = []
    result = simulate(config, handles=handles)
    # The run's samples (at t = 0, T, ...); simulate's own step-cost
    # estimate (analysis.flops) replays a few more after the run.
    samples = int(round(result.t_stop / config.sample_period)) + 1
    records, step.recording = step.recording[:samples], None
    times = np.empty(len(records))
    mismatches = 0
    clock = time.perf_counter_ns
    for k, (state, inp, out) in enumerate(records):
        t0 = clock()
        _, replayed = step.run(state, inp)
        times[k] = (clock() - t0) * 1e-3
        mismatches += not np.array_equal(replayed, out)
    budget = 1e6 * config.sample_period
    return {
        "samples": len(records),
        "budget_us": budget,
        "median_us": float(np.median(times)) if len(times) else None,
        "p99_us": float(np.percentile(times, 99)) if len(times) else None,
        "max_us": float(times.max()) if len(times) else None,
        "over_budget": int((times > budget).sum()),
        "mismatches": int(mismatches),
        "status": result.status,
        "sim_wall_s": float(result.wall_time_s),
        "duration_s": float(config.duration),
    }


def panda_1khz(duration, periods=LEARNING_PERIODS):
    """[row] of :func:`step_timing` for the Panda at 1 ms, ``duration`` s,
    per learner period (``choc.learning_period``)."""
    rows = []
    for period in periods:
        config = load_config(data=PANDA_1KHZ + (
            f"duration: {duration}\nchoc: {{learning_period: {period}}}\n"))
        rows.append({"learning_period": period, **step_timing(config)})
    return rows


def print_rows(rows):
    print("| learning_period | samples | median (us) | p99 (us) | max (us) "
          "| over the 1 ms budget | replay mismatches | run |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['learning_period']} | {r['samples']} | "
              f"{r['median_us']:.0f} | {r['p99_us']:.0f} | "
              f"{r['max_us']:.0f} | {r['over_budget']} | "
              f"{r['mismatches']} | {r['status']}, {r['duration_s']:g} s "
              f"in {r['sim_wall_s']:.1f} s |")
