"""``chop-drake serve`` and ``chop-drake station``: run a process, write
its run folder on every exit, return the CLI's exit code."""

import gc
import math
import os
import sys
import time

from chop_drake.analysis.results import check_output_dir
from chop_drake.configuration import ConfigError
from chop_drake.wire.controller_loop import ControllerProcess, ServeOptions
from chop_drake.wire.protocol import protocol_for
from chop_drake.wire.records import SampleLog, StopSignals, write_wire_run
from chop_drake.wire.station import StationOptions, StationProcess

EXIT_CODES = {"ok": 0, "interrupted": 130}


def _pin(cpu):
    """Runs the process on core ``cpu`` only (None: any)."""
    if cpu is None:
        return
    try:
        os.sched_setaffinity(0, {int(cpu)})
    except (OSError, ValueError, AttributeError) as e:
        raise ConfigError(f"--cpu {cpu}: {e}") from None


def _run(process, config, args, name, t_stop, model):
    log = SampleLog()
    _pin(args.cpu)
    # What was built stays out of the garbage collector's way: a 1 kHz
    # loop then never waits for a full collection of it.
    gc.collect()
    gc.freeze()
    start = time.perf_counter()
    with StopSignals() as signals:
        try:
            process.run(log, stop=lambda: signals.received is not None)
        except Exception as e:  # noqa: BLE001 (recorded, then reported)
            # Drake raised (an integrator failure), or a bug: the log so
            # far is still written, with the cause.
            process.status = "error"
            process.reason = f"{type(e).__name__}: {e}".splitlines()[0]
    finish = getattr(process, "finish_status", None)
    if finish is not None:
        finish()
    wall = time.perf_counter() - start
    metrics = write_wire_run(args.out, args.force, config, model, log,
                             process.status, process.reason, t_stop(),
                             wall, process.record())
    if not args.quiet:
        _summary(name, metrics)
    if process.status != "ok":
        print(f"chop-drake {name}: {process.status}: {process.reason}",
              file=sys.stderr)
    return EXIT_CODES.get(process.status, 1)


def _summary(name, metrics):
    label = "latency" if "latency" in metrics else "round trip"
    lat = metrics.get("latency") or metrics.get("round_trip")
    d = metrics["deadlines"]
    print(f"{name}: status {metrics['status']}, t_stop "
          f"{metrics['t_stop']:.3f} s, wall {metrics['wall_time_s']:.1f} s")
    if lat["samples"]:
        print(f"  {label} median {lat['median_us']:.0f} us, p99 "
              f"{lat['p99_us']:.0f} us, max {lat['max_us']:.0f} us; missed "
              f"deadlines {d['missed']} of {d['samples']}")
    for w in metrics["windows"]:
        err = w["max_abs_joint_error_rad"]
        if err is not None:
            print(f"  {w['t0']:6.1f}-{w['t1']:6.1f} s: max |joint error| = "
                  f"{max(err):.3e} rad")


def _check_args(args, names):
    """Each of ``names`` (argparse dests) None or a finite number > 0;
    else ConfigError naming the option (exit 2)."""
    for name in names:
        value = getattr(args, name, None)
        if value is not None and not (math.isfinite(value) and value > 0):
            option = "--" + name.replace("_", "-")
            raise ConfigError(f"{option} must be a finite number > 0, got "
                              f"{value:g}")


def serve_main(config, args):
    """``chop-drake serve``."""
    _check_args(args, ("wait", "deadline", "max_velocity"))
    check_output_dir(args.out, args.force)
    protocol = protocol_for(config)
    process = ControllerProcess(config, protocol, ServeOptions(
        url=args.lcm, wait=args.wait, deadline=args.deadline,
        max_velocity=args.max_velocity))
    if not args.quiet:
        print(f"serve: answering {protocol.status_channel} on {args.lcm}",
              file=sys.stderr)
    return _run(process, config, args, "serve",
                lambda: process.t_last or 0.0, process.loop.model)


def station_main(config, args):
    """``chop-drake station``."""
    _check_args(args, ("wait", "deadline", "command_timeout"))
    if args.command_timeout < protocol_for(config).period:
        raise ConfigError(f"--command-timeout {args.command_timeout:g} s is "
                          f"shorter than the status period "
                          f"{protocol_for(config).period:g} s")
    check_output_dir(args.out, args.force)
    protocol = protocol_for(config)
    process = StationProcess(config, protocol, StationOptions(
        url=args.lcm, wait=args.wait, deadline=args.deadline,
        command_timeout=args.command_timeout,
        realtime_rate=args.realtime_rate, timing=args.timing,
        drop_commands=args.drop_commands))
    if not args.quiet:
        print(f"station: publishing {protocol.status_channel} every "
              f"{protocol.period * 1e3:g} ms on {args.lcm}", file=sys.stderr)
    return _run(process, config, args, "station", lambda: process.t,
                process.handles.model)
