"""The ``chop-drake`` command line.

- ``chop-drake simulate CONFIG.yaml --out DIR``: one run, writes
  ``DIR/metrics.json`` and ``DIR/log.npz``.
- ``chop-drake simulate CONFIG.yaml --out DIR --meshcat``: the same, shown
  live in Meshcat (on localhost) while it runs.
- ``chop-drake animate RUN_DIR --out FILE.html``: a run replayed in
  Meshcat, saved as one self-contained page that plays by itself.
- ``chop-drake reproduce --out DIR``: the paper scenario for the default
  CHOC, the printed (``paper``) preset and RAC, with figures and a report.
- ``chop-drake sweep --out DIR``: the zoh CHOC over sample periods.
- ``chop-drake ablate --out DIR``: each repair turned off, one at a time.
- ``chop-drake bench``: the speed benchmark.
- ``chop-drake firmware --out DIR``: the generated C step cross-compiled
  for the Cortex-M4F, run under QEMU on a recording; ``DIR/target.json``.
- ``chop-drake campaign SPEC.yaml --out DIR``: many runs on a Dask cluster
  (``studies/campaign``); ``chop-drake robustness --out DIR``: CHOC
  against RAC over load factors and disturbances, as a campaign;
  ``chop-drake load-map --out DIR``: the defaults over load factor x change
  time x variant x adaptation x arm, with a heat map.
- ``chop-drake faults --out DIR``: CHOC under each fault scenario.
- ``chop-drake soak --out DIR``: a long zoh run with a random disturbance
  and a load change every 100 s.
- ``chop-drake drop-in --out DIR``: ChocController in a user's own diagram
  against the config route (``studies/drop_in``).

Exit codes: 0 ok; 1 the run stopped early (diverged, integrator failure)
or lost tracking (status lost_tracking: a joint error beyond
``max_tracking_error`` from ``settling_time``, else 10 s, on, or beyond
its initial error + ``max_tracking_error`` before; one line on stderr
names the joint and the time); 2 bad input (config, arguments,
output folder); 130 interrupted (SIGINT or SIGTERM). A run that stops
early (1, 130) still writes its results: they are the complete record of
the run up to ``t_stop``.
"""

import argparse
import os
import select
import signal
import sys

from chop_drake.analysis.results import (
    AtomicDir,
    OutputExistsError,
    check_output_dir,
    write_run,
)
from chop_drake.configuration import ConfigError, load_config
from chop_drake.study_commands import (  # noqa: F401 (the commands)
    add_campaign_options,
    cmd_ablate,
    cmd_adaptation,
    cmd_arms,
    cmd_bench,
    cmd_campaign,
    cmd_drop_in,
    cmd_faults,
    cmd_firmware,
    cmd_hinf,
    cmd_load_map,
    cmd_reproduce,
    cmd_robustness,
    cmd_soak,
    cmd_sweep,
)
from chop_drake.wire.options import add_wire_parsers

EXIT_OK = 0
EXIT_STOPPED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
EXIT_PIPE = 141  # 128 + SIGPIPE, as a shell reports a closed pipe


def _exit_code(status):
    if status == "ok":
        return EXIT_OK
    if status == "interrupted":
        return EXIT_INTERRUPTED
    return EXIT_STOPPED


def load_with_duration(path, duration):
    """load_config(path), with ``duration`` (if not None) overriding the
    file's before the config is validated."""
    from chop_drake.configuration.validation import validate_config

    if duration is None:
        return load_config(path=path)
    config = load_config(path=path, validate=False)
    config.duration = duration
    try:
        validate_config(config)
    except ConfigError as e:
        raise ConfigError(
            f"{path} (with --duration {duration:g}): {e}"
        ) from None
    return config


def cmd_simulate(args):
    from chop_drake.simulation import build_checked, simulate

    config = load_with_duration(args.config, args.duration)
    check_output_dir(args.out, args.force)
    meshcat = _live_meshcat() if args.meshcat else None
    if meshcat is False:
        return EXIT_BAD_INPUT
    handles = build_checked(config, args.config, meshcat=meshcat)
    if meshcat is not None:
        handles.visualization.visualizer.StartRecording()
    with AtomicDir(args.out, force=args.force) as tmp:
        result = simulate(config, progress=not args.quiet, handles=handles,
                          stop_signals=(signal.SIGINT, signal.SIGTERM))
        metrics = write_run(tmp, result, config)
    _print_summary(metrics)
    if meshcat is not None:
        _keep_meshcat_open(handles.visualization.visualizer)
    if result.status == "lost_tracking":
        print(f"chop-drake: {result.reason}", file=sys.stderr)
    elif result.status != "ok":
        print(
            f"chop-drake: run stopped: {result.status} at t = "
            f"{result.t_stop:.4f} s: {result.reason}",
            file=sys.stderr,
        )
    return _exit_code(result.status)


def cmd_wire(args):
    """``serve`` and ``station``."""
    from chop_drake.wire.commands import serve_main, station_main

    config = load_with_duration(args.config, args.duration)
    main = serve_main if args.wire == "serve" else station_main
    return main(config, args)


def _live_meshcat():
    """A Meshcat for ``simulate --meshcat`` (its URL printed), or False."""
    from chop_drake.systems.meshcat_drawing import (
        MeshcatUnavailableError,
        make_meshcat,
    )

    try:
        meshcat = make_meshcat(quiet=True)
    except MeshcatUnavailableError as e:
        print(f"chop-drake: error: {e}", file=sys.stderr)
        return False
    print(f"meshcat: open {meshcat.web_url()} to watch the run",
          file=sys.stderr)
    return meshcat


def _keep_meshcat_open(visualizer):
    """Publishes the run's recording (replayable in the open page) and, on
    a terminal, keeps Meshcat serving until Enter."""
    visualizer.StopRecording()
    visualizer.PublishRecording()
    if sys.stdin is not None and sys.stdin.isatty():
        try:
            input("meshcat: the run is replayable in the page; press Enter "
                  "to quit ")
        except EOFError:
            pass


def cmd_animate(args):
    import math

    from chop_drake.analysis.animation import RunFolderError, animate_run
    from chop_drake.systems.meshcat_drawing import MeshcatUnavailableError

    if not (math.isfinite(args.fps) and 0.0 < args.fps <= 240.0):
        print(f"chop-drake: error: --fps must be in (0, 240], got "
              f"{args.fps:g}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        info = animate_run(args.run, args.out, fps=args.fps,
                           ghost=not args.no_ghost, force=args.force)
    except (RunFolderError, FileExistsError, MeshcatUnavailableError) as e:
        print(f"chop-drake: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if not args.quiet:
        print(f"wrote {args.out}: {info['frames']} frames at "
              f"{info['fps']:g} fps ({info['duration_s']:.1f} s), "
              f"{info['html_bytes'] / 1e6:.1f} MB, {info['wall_s']:.1f} s")
    return EXIT_OK


def _print_summary(metrics):
    print(f"status: {metrics['status']}  t_stop: {metrics['t_stop']:.3f} s  "
          f"wall: {metrics['wall_time_s']:.2f} s")
    tracking = metrics.get("tracking") or {}
    lost = tracking.get("lost")
    if lost is not None:
        name = f" ({lost['name']})" if lost["name"] else ""
        print(f"  lost tracking: joint {lost['joint']}{name}, "
              f"{lost['error_rad']:.4g} rad at t = {lost['time_s']:.4f} s")
    elif tracking and tracking.get("judged_from_s") is None:
        print("  verdict: the start bound only (initial error + "
              "max_tracking_error); the run ended before settling_time")
    for w in metrics["windows"]:
        err = w["max_abs_joint_error_rad"]
        if err is None:
            continue
        print(f"  {w['t0']:6.1f}-{w['t1']:6.1f} s: max |joint error| = "
              f"{max(err):.3e} rad  ({w['derived_from']})")
        chatter = w.get("torque_chatter")
        if chatter is not None:
            print(f"      the torque chatters: joint {chatter['joint']} "
                  f"reverses at {chatter['alternation']:.0%} of the samples, "
                  f"rms step {chatter['step_rms_nm']:.3g} N·m "
                  f"({chatter['step_fraction_of_range']:.1%} of its range)")
    print(f"  tau in [{metrics['tau_min']:.4f}, {metrics['tau_max']:.4f}]")


def make_parser():
    parser = argparse.ArgumentParser(
        prog="chop-drake",
        description="CHOC on Drake: simulate, reproduce the paper, bench.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    def command(name, help, func, duration_help, duration=None,
                config=False):
        """A subcommand with the shared --out/--force/--duration/--quiet."""
        p = sub.add_parser(name, help=help)
        if config:
            p.add_argument("--config", default=None,
                           help="base YAML config (default: the paper "
                           "scenario)")
        p.add_argument("--out", required=True, help="output folder")
        p.add_argument("--force", action="store_true",
                       help="replace a non-empty output folder")
        p.add_argument("--duration", type=float, default=duration,
                       help=duration_help)
        p.add_argument("--quiet", action="store_true", help="no progress")
        p.set_defaults(func=func)
        return p

    sim = command("simulate", "run one config", cmd_simulate,
                  "override the config's duration (s)")
    sim.add_argument("config", help="YAML config file "
                     "(docs/user-guide/configuration.md)")
    sim.add_argument("--meshcat", action="store_true",
                     help="show the run live in Meshcat (localhost; pace it "
                     "with simulator: {target_realtime_rate: 1})")
    add_wire_parsers(sub, cmd_wire)
    anim = sub.add_parser("animate", help="replay a run in Meshcat as one "
                          "self-contained HTML page")
    anim.add_argument("run", help="run folder (from simulate --out)")
    anim.add_argument("--out", required=True, help="HTML file to write")
    anim.add_argument("--force", action="store_true",
                      help="replace an existing file")
    anim.add_argument("--fps", type=float, default=30.0,
                      help="frames per simulated second (default 30)")
    anim.add_argument("--no-ghost", action="store_true",
                      help="without the reference arm's ghost")
    anim.add_argument("--quiet", action="store_true", help="no summary")
    anim.set_defaults(func=cmd_animate)
    command("reproduce", "the paper's figures and claims", cmd_reproduce,
            "shorter horizon for a quick look (s)")
    sweep = command("sweep", "zoh CHOC over sample periods", cmd_sweep,
                    "override the duration (s)", config=True)
    sweep.add_argument("--periods", type=float, nargs="*", default=None,
                       help="sample periods in ms (default 1 2 5 10 20 50)")
    add_campaign_options(sweep)
    abl = command("ablate", "each repair turned off, one by one",
                  cmd_ablate, "override the duration (s)", config=True)
    abl.add_argument("--names", nargs="*", default=None,
                     help="ablations to run (default: all)")
    faults = command("faults", "CHOC under each fault scenario", cmd_faults,
                     "horizon of each run (s; default 120)")
    add_campaign_options(faults)
    command("soak", "long zoh run, load change every 100 s", cmd_soak,
            "simulated time (s; default 1000)", duration=1000.0)

    camp = command("campaign", "many runs on a Dask cluster, resumable",
                   cmd_campaign, "override the base config's duration (s)")
    camp.add_argument("spec", help="campaign spec YAML (base: + vary:)")
    add_campaign_options(camp)
    rob = command("robustness", "CHOC against RAC over load factors and "
                  "disturbances", cmd_robustness, "horizon (s; default 60)")
    add_campaign_options(rob)
    lmap = command("load-map", "the robustness map of the defaults: load "
                   "factor x change time x variant x adaptation x arm",
                   cmd_load_map, "(unused: 30 s after each change)")
    lmap.add_argument("--arms", nargs="*", default=None,
                      help="arms to map (default: scorbot planar2 puma560)")
    lmap.add_argument("--variants", nargs="*", default=None,
                      help="continuous zoh stm32 (default: all three)")
    lmap.add_argument("--adaptation", nargs="*", default=None,
                      help="none concurrent_learning (default: both)")
    lmap.add_argument("--factors", nargs="*", type=float, default=None,
                      help="load factors (default: 0.25 0.5 0.75 1.5 2 3 4)")
    lmap.add_argument("--change-times", nargs="*", type=float, default=None,
                      help="times of the change (s; default: 20 30)")
    lmap.add_argument("--reduced", action="store_true",
                      help="the test suite's few cells only")
    lmap.add_argument("--extra", default=None,
                      help="YAML appended to every cell's config (e.g. "
                      "'choc: {psi_star_dot: true}')")
    add_campaign_options(lmap)
    ada = command("adaptation", "the adaptive CHOC against the nominal one "
                  "and RAC, through load changes and faults",
                  cmd_adaptation, "(unused: each scenario has its own)")
    add_campaign_options(ada)
    command("hinf", "the L2 gain of Definition 2 against rho^2", cmd_hinf,
            "horizon of each run (s; default 30)")
    command("drop-in", "ChocController in a user's own diagram against the "
            "config route, on the shipped arms", cmd_drop_in,
            "horizon of each run (s; default 20)")
    arm = command("arms", "every shipped arm: CHOC, the adaptive CHOC, RAC "
                  "and computed torque", cmd_arms, "(unused)")
    add_campaign_options(arm)

    fw = sub.add_parser("firmware", help="the generated C step on an "
                        "emulated Cortex-M4F (QEMU): instructions, sizes")
    fw.add_argument("--out", required=True, help="output folder")
    fw.add_argument("--force", action="store_true",
                    help="replace a non-empty output folder")
    fw.add_argument("--config", default=None, help="YAML config with a "
                    "float32 step (default: the paper scenario, variant "
                    "zoh, hardware: {preset: stm32})")
    fw.add_argument("--steps", type=int, default=200,
                    help="samples recorded from t = 0 and replayed")
    fw.add_argument("--timeout", type=float, default=120.0,
                    help="seconds before QEMU is killed")
    fw.add_argument("--quiet", action="store_true", help="no summary")
    fw.set_defaults(func=cmd_firmware)
    bench = sub.add_parser("bench", help="speed benchmark")
    bench.add_argument("--repeat", type=int, default=3)
    bench.add_argument("--out", default=None, help="write JSON here")
    bench.add_argument("--quick", action="store_true",
                       help="short scenarios only")
    bench.add_argument("--baseline", default=None, metavar="DIR",
                       help="only: the paper scenario side by side with "
                       "the checkout DIR (its environment in DIR/.venv)")
    bench.add_argument("--adaptive", action="store_true",
                       help="only: the adaptive CHOC's wall time against "
                       "the nominal one's per shipped arm, interleaved")
    bench.add_argument("--step-timing", action="store_true",
                       help="only: the sampled step timed per sample, as "
                       "in a 1 kHz torque callback (the Panda at 1 ms)")
    bench.add_argument("--step-duration", type=float, default=120.0,
                       help="simulated seconds of --step-timing's runs")
    bench.set_defaults(func=cmd_bench)
    return parser


def main(argv=None):
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        code = args.func(args)
        # A pipe's buffered stdout is written here, inside the try, not
        # at the interpreter's exit (where a closed pipe cannot be caught).
        sys.stdout.flush()
        return code
    except (ConfigError, OutputExistsError) as e:
        print(f"chop-drake: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("chop-drake: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        if not _stdout_closed():
            raise  # another pipe than stdout: not ours to hide
        # stdout's reader went away (``chop-drake simulate ... | head``):
        # what the command wrote to disk stands. Python's own recipe: no
        # second error when the interpreter flushes stdout at exit.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_PIPE


def _stdout_closed():
    """Whether stdout is a pipe whose reader has gone (poll's POLLERR on
    its write end); True where that cannot be asked."""
    try:
        poll = select.poll()
        poll.register(sys.stdout.fileno(), select.POLLOUT)
        return any(ev & select.POLLERR for _, ev in poll.poll(0))
    except (AttributeError, OSError, ValueError):
        return True


if __name__ == "__main__":
    sys.exit(main())
