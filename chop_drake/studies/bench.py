"""``chop-drake bench``: wall time, integrator work and per-system cost.

Each closed-loop case runs ``--repeat`` times (the diagram is rebuilt each
time, outside the timed region); the table gives the median, min and max of
the wall time of ``Simulator.AdvanceTo`` (what
``SimulationResult.wall_time_s`` measures) and of the process CPU time of the
same run, the real-time factor (simulated s per wall s, from the median),
integrator steps, derivative evaluations and wall us per derivative
evaluation. Then:

- the law's cost per evaluation against the number of joints (n = 2, 3,
  6, 7, 12), the loop rates of each shipped arm with Bryson's weights and
  with ``choc.max_loop_rate`` (:mod:`loop_rates`), and the whole command
  ``chop-drake simulate`` of the paper scenario, start-up included;
- per-system microbenchmarks: us per CalcTimeDerivatives / output Eval of
  the plant, feedforward, critic, RAC and trajectory source, each in its own
  CreateDefaultContext with FixValue'd inputs (the state or the time is
  changed every call so no cache entry is reused);
- scaling with duration (30/60/120/240 s), with the logging period and with
  the concurrent-learning stack size P = 0, 7, 14, 21 of the paper learner
  (eq 39; frozen and recomputed points);
- the default (spline) reference source: build time and its largest
  deviation from the Python IK source;
- accuracy of the default integrator against a tight run (runge_kutta5,
  accuracy 1e-9) of the 120 s paper scenario, continuous and zoh: max
  |state difference| over the log and the change of the per-window max
  joint errors;
- peak RSS (resource.getrusage) and the machine (CPU model, cores, load).

``--adaptive`` runs only the adaptive CHOC against the nominal one, per
shipped arm, continuous and zoh, the two simulators advanced in turn
(:mod:`bench_adaptive`).
``--step-timing`` runs only the sampled step timed per sample
(:mod:`step_timing`: the Panda at 1 ms, ``--step-duration`` s).
``--quick`` runs short scenarios only (well under a minute). ``--out FILE``
writes everything as JSON. ``--baseline DIR`` runs only the paper scenario
side by side with another checkout (:mod:`bench_baseline`).
"""

import json
import sys

from chop_drake.studies import bench_adaptive, step_timing
from chop_drake.studies import bench_parts as parts
from chop_drake.studies.bench_baseline import print_side_by_side, side_by_side
from chop_drake.studies.bench_runs import (
    CASES,
    PAPER,
    STACK_SIZES,
    TIGHT,
    bench_case,
    machine_info,
    peak_rss_mb,
    run_peak_rss_mb,
)
from chop_drake.studies.loop_rates import loop_rate_rows
from chop_drake.studies.loop_rates import print_rows as print_loop_rates


def _print_table(cases):
    head = (
        f"{'case':26s} {'sim s':>6s} {'wall med':>9s} {'min':>7s} "
        f"{'max':>7s} {'cpu med':>8s} {'RTF':>6s} {'steps':>8s} "
        f"{'evals':>8s} {'us/eval':>8s}"
    )
    print(head)
    print("-" * len(head))
    for c in cases:
        print(
            f"{c['case']:26s} {c['duration_s']:6g} "
            f"{c['wall_s']['median']:9.3f} {c['wall_s']['min']:7.3f} "
            f"{c['wall_s']['max']:7.3f} {c['cpu_s']['median']:8.3f} "
            f"{c['real_time_factor']:6.1f} {c['integrator_steps']:8d} "
            f"{c['derivative_evaluations']:8d} "
            f"{c['us_per_derivative_evaluation']:8.1f}"
        )


def _scaling():
    rows = []
    for duration in (30.0, 60.0, 120.0, 240.0):
        rows.append(bench_case(f"duration {duration:g}", PAPER, duration, 1,
                               "windows: [[10.0, 30.0]]\n"))
    for period in (0.01, 0.02, 0.05, 0.1):
        rows.append(bench_case(
            f"log {period:g}", PAPER, 30.0, 1,
            f"log_period: {period}\nwindows: [[10.0, 30.0]]\n"))
    # The concurrent-learning sum of eq 39 (the paper learner, whose stack
    # holds up to P recorded points): frozen points (the paper preset: a
    # sum over stored Psi_i) and recomputed ones (the law re-evaluated at
    # each recorded state).
    for points in ("frozen", "recomputed"):
        for size in STACK_SIZES:
            rows.append(bench_case(
                f"stack P={size} {points}", PAPER, 30.0, 1,
                f"choc: {{preset: paper, stack_size: {size}, "
                f"stack_points: {points}}}\nwindows: [[10.0, 30.0]]\n"))
    return rows


def _accuracy(report, quick):
    report["accuracy_default_vs_tight"] = {}
    for variant in ("continuous", "zoh"):
        yaml = PAPER + f"variant: {variant}\n"
        acc = (parts.accuracy(3.0, "windows: [[1.0, 3.0]]\n", yaml) if quick
               else parts.accuracy(120.0, "", yaml))
        report["accuracy_default_vs_tight"][variant] = acc
        print(
            f"\naccuracy of the default integrator vs tight ({TIGHT.strip()})"
            f", {variant}, {acc['duration_s']:g} s: max |delta diff| "
            f"{acc['max_abs_delta_diff_rad']:.2e} rad, max |delta_dot diff| "
            f"{acc['max_abs_delta_dot_diff_rad_s']:.2e} rad/s"
        )
        for row in acc["metric_windows"]:
            print(
                f"  window {row['window']}: max joint-error metric diff "
                f"{row['max_abs_diff_rad']:.2e} rad "
                f"({100 * row['max_rel_diff']:.2f} % of the tight "
                f"{max(row['tight_rad']):.2e} rad)"
            )


def main(args):
    """Runs the benchmark; ``args`` has repeat, out, quick."""
    repeat = max(int(getattr(args, "repeat", 3) or 1), 1)
    quick = bool(getattr(args, "quick", False))
    out_path = getattr(args, "out", None)
    report = {"machine": machine_info(), "quick": quick, "repeat": repeat}
    if getattr(args, "step_timing", False):
        duration = float(getattr(args, "step_duration", 120.0))
        report["step_timing"] = step_timing.panda_1khz(duration)
        print(f"the Panda's sampled step at 1 ms, each of its samples "
              f"replayed at the loop's clock ({duration:g} s):")
        step_timing.print_rows(report["step_timing"])
        report["machine_after"] = machine_info()
        return _write(report, out_path)
    if getattr(args, "adaptive", False):
        duration = 20.0 if quick else 120.0
        report["adaptive_ratio"] = [
            {"variant": variant, **bench_adaptive.adaptive_ratio(
                arm, duration, extra=f"variant: {variant}\n")}
            for variant in bench_adaptive.VARIANTS
            for arm in bench_adaptive.ARMS]
        print("the adaptive CHOC's wall time against the nominal one's "
              "(default scenarios, interleaved):")
        bench_adaptive.print_rows(report["adaptive_ratio"])
        report["estimator_us"] = {
            arm: bench_adaptive.estimator_us(arm, 300 if quick else 2000)
            for arm in (*bench_adaptive.ARMS, "panda")}
        print("the estimator's CalcTimeDerivatives alone (us, best of 5): "
              + ", ".join(f"{arm} {us:.1f}" for arm, us in
                          report["estimator_us"].items()))
        report["machine_after"] = machine_info()
        return _write(report, out_path)
    baseline = getattr(args, "baseline", None)
    if baseline:
        report["baseline"] = str(baseline)
        report["side_by_side"] = side_by_side(
            baseline, repeat, 5.0 if quick else 120.0)
        print_side_by_side(report["side_by_side"], baseline)
        report["machine_after"] = machine_info()
        return _write(report, out_path)
    report["law"] = parts.jit_info()
    m = report["machine"]
    print(f"numba {report['law']['numba']} (first law evaluation "
          f"{report['law']['first_law_evaluation_s']:.2f} s); machine: "
          f"{m['cpu_model']}, {m['cores']} cores, load {m['load_average']}")
    cases = []
    for name, (yaml, full, short) in CASES.items():
        duration = short if quick else full
        if duration is not None:
            cases.append(bench_case(name, yaml, duration, repeat))
            print(f"  {name}: done", file=sys.stderr)
    report["cases"] = cases
    _print_table(cases)
    rows, exponents = parts.law_cost_by_joints(300 if quick else 2000)
    report["law_cost_by_joints"] = rows
    report["law_cost_exponent"] = exponents
    print("\nthe law's cost against the number of joints (us per "
          "evaluation, best of 5):")
    for r in rows:
        print(f"  {r['arm']:8s} n = {r['n']:2d}: {r['weights']:3d} weights,"
              f" {r['extrapolation_states']:4d} extrapolation states, "
              f"{r['us_per_law_evaluation']:9.1f} with the learner, "
              f"{r['us_per_law_evaluation_without_learner']:7.1f} without,"
              f" {r['us_per_model_dynamics']:6.1f} per model dynamics"
              + ("" if r["us_per_plant_dynamics"] is None else
                 f" ({r['us_per_plant_dynamics']:.1f} by the plant's "
                 "calls)"))
        one, seq = r["us_per_sample_one_call"], r["us_per_sample_sequenced"]
        print("             a 1 ms sample without the learner: "
              + ("-" if one is None else f"{one:.1f}") + " in one call, "
              + ("-" if seq is None else f"{seq:.1f}")
              + " sequenced from Python")
    print(f"  fitted cost ~ n^p: p = {exponents['with_learner']:.2f} with "
          f"the learner, {exponents['without_learner']:.2f} without")
    report["loop_rates"] = loop_rate_rows()
    print("\nthe loop rates of Bryson's weights and of choc.max_loop_rate "
          "(the LQ loop's fastest mode):")
    print_loop_rates(report["loop_rates"])
    report["command_s"] = parts.command_times(
        1 if quick else repeat, 5.0 if quick else 120.0)
    print("\nthe whole command chop-drake simulate (paper scenario, start-up"
          " included): " + ", ".join(
              f"{k} {v['median']:.2f} s ({v['min']:.2f}-{v['max']:.2f})"
              for k, v in report["command_s"].items()))
    micro = parts.microbenchmarks(100 if quick else 300)
    report["microbenchmarks_us"] = micro
    print("\nper-system microbenchmarks (us per evaluation, best of 5):")
    for k, v in micro.items():
        print(f"  {k:55s} {v:8.1f}")
    if not quick:
        report["scaling"] = _scaling()
        print("\nscaling (choc continuous):")
        _print_table(report["scaling"])
    ref = parts.reference_source_info(20.0 if quick else 120.0)
    report["reference_source"] = ref
    print(
        f"\nreference source (spline, {ref['duration_s']:g} s): built in "
        f"{ref['build_s']:.3f} s; max |spline - IK|: "
        + ", ".join(f"{k} {v:.1e}" for k, v in
                    ref["max_abs_diff_vs_ik"].items())
    )
    _accuracy(report, quick)
    report["peak_rss_mb"] = peak_rss_mb()
    duration = 5.0 if quick else 120.0
    report["paper_run_peak_rss_mb"] = {
        variant: run_peak_rss_mb(PAPER + f"variant: {variant}\n", duration)
        for variant in ("continuous", "zoh")
    }
    print(
        f"\npeak RSS of one {duration:g} s paper-scenario run (fresh "
        "process): " + ", ".join(
            f"{k} {v:.0f} MB"
            for k, v in report["paper_run_peak_rss_mb"].items()
        ) + f"; of this benchmark process: {report['peak_rss_mb']:.0f} MB"
    )
    return _write(report, out_path)


def _write(report, out_path):
    if out_path:
        with open(out_path, "w") as f:
            json.dump(report, f, indent=2)
        print(f"wrote {out_path}")
    return 0
