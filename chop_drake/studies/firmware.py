"""``chop-drake firmware --out DIR``: the generated C step on a Cortex-M4F.

1. Record: the scenario (default: the paper scenario, variant zoh, the
   stm32 preset) runs ``--steps`` samples with the Python step; each
   sample's step state, input and output are recorded.
2. Generate the C of that configuration's step (:mod:`chop_drake.codegen`)
   into DIR/build, build it with the machine's cc (ctypes) and
   cross-compile it with the QEMU harness (:mod:`chop_drake.embedded`).
3. Replay the recorded inputs from the recorded initial state on the host
   build and under QEMU (netduinoplus2, -icount shift=0: one instruction
   per ns of TIM2), compare the outputs, and compare the host build with
   the Python step, one step at a time from the Python step's states.
4. Write DIR/target.json (and DIR/instructions.csv, one count per step).

The count is of instructions, not cycles: flash wait states (5 at 168 MHz
without the ART accelerator's hits), the cache, pipeline refills on
branches, multi-cycle loads and stores and FPU latencies (VDIV, VSQRT: 14
cycles) are not in it, so instructions / 168 MHz is a lower bound on the
step's time.
"""

import json
import sys
import time
from pathlib import Path

import numpy as np

from chop_drake.configuration import ConfigError, load_config
from chop_drake.configuration.validation import validate_config
from chop_drake.studies.firmware_compare import (  # noqa: F401
    GROUPS,
    group_max,
    host_vs_target,
    python_vs_c,
    update_rel,
)

DEFAULT_SCENARIO = "variant: zoh\nhardware: {preset: stm32}\n"
CLOCK_HZ = 168e6
COUNT_EXCLUDES = (
    "instructions, not cycles: flash wait states, the ART cache, pipeline "
    "refills on taken branches, multi-cycle loads/stores and FPU latencies "
    "(VDIV.F32 and VSQRT.F32 take 14 cycles) are not counted; "
    "instructions / 168 MHz is a lower bound on the time of the step")


def firmware_config(path=None, steps=200):
    """The scenario of ``path`` for ``steps`` samples, with the Python
    step.

    Args:
        path: a YAML config with hardware.float32 (None: the paper
            scenario with the stm32 preset).
        steps: the samples to record.
    """
    config = (load_config(path=path, validate=False) if path else
              load_config(data=DEFAULT_SCENARIO, validate=False))
    if not config.hardware.float32:
        raise ConfigError(f"{path}: hardware.float32 = False: the C step is "
                          "float32 (set hardware: {preset: stm32} or "
                          "float32: true)")
    config.hardware.implementation = "python"
    config.duration = steps * config.sample_period
    validate_config(config)
    return config


def record(config, steps):
    """(handles, SampledStep, [(state, input, output)] of ``steps``
    samples) of a run of ``config`` with the Python step.

    Args:
        config: from :func:`firmware_config`.
        steps: the samples to keep (from t = 0).
    """
    from chop_drake.simulation import build_checked, simulate

    handles = build_checked(config, "firmware")
    step = handles.controller.systems["critic"].sampled_step
    if step is None or not step.fused:
        raise ConfigError("firmware: the step kernel does not run this "
                          "config (the analytic Scorbot's CHOC, variant zoh)")
    step.recording = []
    result = simulate(config, handles=handles)
    records, step.recording = step.recording[:steps], None
    if result.status != "ok" or len(records) < steps:
        raise ConfigError(f"firmware: the recording run stopped "
                          f"({result.status}: {result.reason}) after "
                          f"{len(records)} of {steps} samples")
    return handles, step, records


def measure(config, out_dir, steps=200, timeout=120.0):
    """Records, builds, runs and compares; returns target.json's dict.

    Args:
        config: from :func:`firmware_config`.
        out_dir: the output folder (its build/ holds the generated C and
            the builds).
        steps: samples recorded and replayed.
        timeout: seconds before QEMU is killed.
    """
    from chop_drake.analysis.flops import step_cost
    from chop_drake.codegen import write_replay, write_step
    from chop_drake.embedded import HostStep, build_host_library, run_on_target
    from chop_drake.embedded._common import tool_version

    build = Path(out_dir) / "build"
    handles, step, records = record(config, steps)
    start = time.perf_counter()
    sources, includes = write_step(step, build)
    generate_s = time.perf_counter() - start
    start = time.perf_counter()
    host = HostStep(build_host_library(sources, includes, build))
    host_build_s = time.perf_counter() - start
    state0 = records[0][0]
    inputs = np.array([r[1] for r in records])
    host_out, host_final = host.run(state0, inputs)
    target = run_on_target(sources, includes, state0, inputs, build, timeout)
    fw = target.firmware
    one = host_vs_target(step, host, records, write_replay(step, sources),
                         build, timeout)
    counts = target.instructions
    cost = step_cost(handles.controller.systems["critic"])
    (Path(out_dir) / "instructions.csv").write_text(
        "step,instructions,stack_bytes\n" + "".join(
            f"{k},{c},{s}\n" for k, (c, s) in enumerate(zip(
                counts, target.stack_bytes_per_step, strict=True))))
    median = float(np.median(counts))
    return {
        "cortex_m4_instructions": int(round(median)),
        "cortex_m4_instructions_stats": {
            "median": median, "min": int(counts.min()),
            "max": int(counts.max()), "first_step": int(counts[0]),
            "steps": len(counts)},
        "time_at_168mhz_us": {"median": median / CLOCK_HZ * 1e6,
                              "max": float(counts.max()) / CLOCK_HZ * 1e6},
        "count_excludes": COUNT_EXCLUDES,
        "text_bytes": fw.text_bytes, "data_bytes": fw.data_bytes,
        "bss_bytes": fw.bss_bytes, "stack_bytes": target.stack_bytes,
        "chop_step_text_bytes": fw.step_text_bytes,
        "step_code_bytes": sum(fw.step_symbols.values()),
        "host_target_max_output_difference": one["max_abs"],
        "host_target": {**one, "free_run_max_abs": group_max(
            np.abs(target.outputs - host_out), step.n),
            "free_run_bit_identical_outputs": float(
                np.mean(target.outputs == host_out))},
        "python_c": python_vs_c(step, host, records),
        "flops": cost,
        "build_seconds": {
            "generate": generate_s, "host_cc": host_build_s,
            "cross_compile_and_link": fw.compile_seconds,
            "qemu_run": target.run_seconds},
        "step": {
            "state_size": step.state_size, "input_size": step.input_size,
            "output_size": step.output_size, "n": step.n,
            "weights": step.law.num_weights,
            "sample_period_s": step.period, "learning": step.law.c.learning,
            "delay_samples": step.delay,
            "delay_compensation": step.compensate,
            "velocity_observer": step.gains is not None,
            "learning_period": step.learning_period,
            "encoder_counts": step.hardware.encoder_counts,
            "finite_difference": step.hardware.finite_difference,
            "pwm_bits": step.hardware.pwm_bits,
            "sources": [str(s) for s in sources]},
        "tools": {"cc": tool_version("cc"),
                  "arm-none-eabi-gcc": tool_version("arm-none-eabi-gcc"),
                  "qemu-system-arm": tool_version("qemu-system-arm")},
    }


def main(args):
    """The ``chop-drake firmware`` command.

    Args:
        args: argparse namespace with out, force, config, steps, timeout,
            quiet.

    Returns:
        The exit code: 0, or 1 when a tool is missing or the build or the
        run fails.
    """
    from chop_drake.analysis.results import AtomicDir
    from chop_drake.embedded import EmbeddedError

    config = firmware_config(args.config, args.steps)
    try:
        with AtomicDir(args.out, force=args.force) as tmp:
            report = measure(config, tmp, args.steps, args.timeout)
            (tmp / "target.json").write_text(json.dumps(report, indent=2))
    except EmbeddedError as e:
        print(f"chop-drake firmware: {e}", file=sys.stderr)
        return 1
    if not args.quiet:
        s = report["cortex_m4_instructions_stats"]
        t = report["time_at_168mhz_us"]
        print(f"one step on the Cortex-M4F: {s['median']:.0f} instructions "
              f"(min {s['min']}, max {s['max']}; >= {t['median']:.0f} us at "
              f"168 MHz); text {report['text_bytes']} B, data "
              f"{report['data_bytes']} B, bss {report['bss_bytes']} B, "
              f"stack {report['stack_bytes']} B; host/target difference "
              f"{report['host_target_max_output_difference']:.3g}; wrote "
              f"{args.out}/target.json")
    return 0
