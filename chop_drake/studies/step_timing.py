"""The sampled CHOC's step timed like a real-time loop (issue: can CHOC sit
in a robot's 1 kHz torque callback?).

:func:`step_timing` runs a zoh config closed loop with the step recording
its samples (state, input, output), then replays every recorded sample
through the same step and times each call (``perf_counter_ns``): what a
torque callback would pay for the controller, without the simulated plant
and the diagram around it. The replay is paced by the loop's own clock:
sample k starts at k T, as a robot's driver hands the callback its
status, and the learner's thread (``choc.learning_thread``) works between
the samples as it would on the robot. Each replayed output is compared
with the recorded one (bit for bit), so the timed computation is the one
that ran. ``chop-drake bench --step-timing`` prints it for the Panda at
1 ms (``robot: {name: panda}``, ``variant: zoh``, ``sample_period:
0.001``) with the default learner schedule (``learning_period: null``:
every 10 ms, so every 10th sample) and with the learner at every sample,
with and without its thread.
"""

import time

import numpy as np

from chop_drake.configuration import ConfigError, load_config
from chop_drake.controllers.sampled.step_layout import (
    SC_SAMPLE,
    state_offsets,
)
from chop_drake.controllers.sampled.step_stages import learner_runs
from chop_drake.simulation import build_checked, simulate

PANDA_1KHZ = "robot: {name: panda}\nvariant: zoh\nsample_period: 0.001\n"
# The learner schedules compared (choc.learning_period; None: the default,
# every 10 ms).
LEARNING_PERIODS = (None, 1)


def step_timing(config, paced=True):
    """{samples, budget_us, median_us, p99_us, max_us, over_budget,
    mismatches, status, sim_wall_s, learner_ahead} of ``config``'s sampled
    step (a zoh config; its duration sets the number of samples).

    Args:
        config: a zoh Config.
        paced: start sample k of the replay at k T after the first (else
            back to back, which leaves the learner's thread no time).
    """
    handles = build_checked(config, "step timing")
    critic = handles.controller.systems["critic"]
    step = getattr(critic, "sampled_step", None)
    if step is None:
        raise ConfigError("step timing: needs variant: zoh")
    step.recording = []
    result = simulate(config, handles=handles)
    # The run's samples: the k-th record is sample k (t = kT; the event at
    # the run's final time is not taken). simulate's own step-cost
    # estimate (analysis.flops) records more after them, from sample 1.
    index = state_offsets(step.n, step.law.num_weights)[7] + SC_SAMPLE
    records, step.recording = step.recording, None
    samples = next((k for k, r in enumerate(records) if r[0][index] != k),
                   len(records))
    records = records[:samples]
    times = np.empty(len(records))
    mismatches = 0
    ahead = step.prefetch
    hits = None if ahead is None else ahead.hits
    clock = time.perf_counter_ns
    period_ns = int(round(config.sample_period * 1e9)) if paced else 0
    start = clock() + period_ns
    for k, (state, inp, out) in enumerate(records):
        # Sleep (releasing the GIL to the learner's thread, as a loop
        # blocked on its driver would) until the sample's time.
        time.sleep(max(start + k * period_ns - clock(), 0) * 1e-9)
        t0 = clock()
        _, replayed = step.run(state, inp)
        times[k] = (clock() - t0) * 1e-3
        mismatches += not np.array_equal(replayed, out)
    budget = 1e6 * config.sample_period
    hw, hflags = step.constants[-2:]
    nw = step.law.num_weights
    learner = np.array([learner_runs(r[0], hw, hflags, step.n, nw) != 0
                        for r in records], dtype=bool)

    def quantiles(times):
        if not len(times):
            return None, None
        return float(np.median(times)), float(np.percentile(times, 99))

    return {
        "samples": len(records),
        "budget_us": budget,
        "median_us": float(np.median(times)) if len(times) else None,
        "p99_us": float(np.percentile(times, 99)) if len(times) else None,
        "max_us": float(times.max()) if len(times) else None,
        "over_budget": int((times > budget).sum()),
        "mismatches": int(mismatches),
        # The learner samples' and the others' (median, p99) (us; None
        # where there are none).
        "learner_samples": int(learner.sum()),
        "learner_us": quantiles(times[learner]),
        "other_us": quantiles(times[~learner]),
        "paced": bool(paced),
        # Learner samples of the replay that took the thread's step (None:
        # no thread).
        "learner_ahead": None if ahead is None else ahead.hits - hits,
        # The learner's period in samples, and whether one call ran the
        # sample (step_chain).
        "learning_every": step.learning_period,
        "one_call": bool(step.chain or step.fused),
        "status": result.status,
        "sim_wall_s": float(result.wall_time_s),
        "duration_s": float(config.duration),
    }


def panda_1khz(duration, periods=LEARNING_PERIODS):
    """[row] of :func:`step_timing` for the Panda at 1 ms, ``duration`` s,
    per learner period (``choc.learning_period``), with the learner's
    thread and without it."""
    rows = []
    for period in periods:
        for thread in (True, False):
            config = load_config(data=PANDA_1KHZ + (
                f"duration: {duration}\nchoc: {{learning_period: "
                f"{'null' if period is None else period}, "
                f"learning_thread: {str(thread).lower()}}}\n"))
            rows.append({"learning_period": period, "learning_thread": thread,
                         **step_timing(config)})
    return rows


def print_rows(rows):
    print("| learning_period | learning_thread | samples | median (us) "
          "| p99 (us) | max (us) | over the 1 ms budget | learner samples: "
          "median / p99 (us) | the others | computed ahead "
          "| replay mismatches | run |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        ahead = "-" if r["learner_ahead"] is None else r["learner_ahead"]
        split = ["-" if m is None else f"{m:.0f} / {p:.0f}"
                 for m, p in (r["learner_us"], r["other_us"])]
        period = ("null" if r["learning_period"] is None
                  else r["learning_period"])
        print(f"| {period} (every {r['learning_every']}) | "
              f"{str(r['learning_thread']).lower()} | {r['samples']} | "
              f"{r['median_us']:.0f} | {r['p99_us']:.0f} | "
              f"{r['max_us']:.0f} | {r['over_budget']} | {split[0]} | "
              f"{split[1]} | {ahead} | "
              f"{r['mismatches']} | {r['status']}, {r['duration_s']:g} s "
              f"in {r['sim_wall_s']:.1f} s |")
