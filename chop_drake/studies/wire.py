"""CHOC on the wire, measured: ``chop-drake station`` and ``chop-drake
serve`` as two processes over LCM's UDP multicast on the loopback
interface, at real time, beside the single-process ``simulate`` of the
same config.

``python -m chop_drake.studies.wire --out DIR`` runs the cases of
:data:`CASES` (``--cases`` picks some, ``--duration`` shortens them),
writes each run folder (``DIR/<case>/station``, ``serve``, ``simulate``)
and ``DIR/wire.json``, and prints the table of the docs' wire page: per
case the tracking error of the station's log (the plant's true state)
and of the single-process run over the settled window, the status-to-
command latency that serve measured (its own: from the status handed to
it to the command sent), the station's round trip (from publishing the
status to receiving the command, which a command waiting in serve's
socket also pays), the station's own work per tick, and the missed
deadlines (the station's count: commands that came after the tick that
was to apply them, or never).
"""

import argparse
import json
import os
import platform
import random
import re
import subprocess
import sys
import time
from pathlib import Path

from chop_drake.atomic import atomic_write
from chop_drake.configuration import load_config
from chop_drake.simulation import simulate

_DELAYED = "hardware: {delay_samples: 1, delay_compensation: true}\n"
_SCORBOT = "variant: zoh\nduration: 20\nparameter_change: null\n"
_PANDA = ("robot: {name: panda}\nvariant: zoh\nsample_period: 0.001\n"
          "duration: 60\n")
# name -> (config text, station arguments).
CASES = {
    "scorbot_100hz_lockstep": (_SCORBOT, ()),
    "scorbot_100hz_delay_unaware": (_SCORBOT, ("--timing", "realtime")),
    "scorbot_100hz_realtime": (_SCORBOT + _DELAYED, ()),
    "panda_1khz_realtime": (_PANDA + _DELAYED, ()),
    # The station as fast as the commands come, waiting for each: the two
    # processes never compute at once, so serve's latency is its own.
    "panda_1khz_lockstep_unpaced": (_PANDA, ("--timing", "lockstep",
                                             "--realtime-rate", "0")),
}


def _cli(command, config, out, url, extra):
    return subprocess.Popen(
        [sys.executable, "-W", "ignore", "-m", "chop_drake.cli", command,
         str(config), "--lcm", url, "--out", str(out), "--force",
         "--quiet", "--wait", "120", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _metrics(folder):
    return json.loads((Path(folder) / "metrics.json").read_text())


def _settled(metrics):
    """The max joint error of the last window (the settled one)."""
    errors = [w["max_abs_joint_error_rad"] for w in metrics["windows"]
              if w["max_abs_joint_error_rad"] is not None]
    return max(errors[-1]) if errors else None


def run_case(name, out, duration=None):
    """Runs one case into ``out``; returns its row."""
    text, station_args = CASES[name]
    if duration is not None:
        text = re.sub(r"^duration: .*$", f"duration: {duration:g}", text,
                      flags=re.M)
    out.mkdir(parents=True, exist_ok=True)
    config = out / "config.yaml"
    config.write_text(text)
    url = f"udpm://239.255.76.67:{random.randint(7700, 7999)}?ttl=0"
    start = time.perf_counter()
    station = _cli("station", config, out / "station", url, station_args)
    serve = _cli("serve", config, out / "serve", url, ())
    codes = []
    for proc in (station, serve):
        _, err = proc.communicate(timeout=3600)
        codes.append((proc.returncode, err.strip().splitlines()[-1:]))
    wall = time.perf_counter() - start
    single = simulate(load_config(data=text))
    st, sv = _metrics(out / "station"), _metrics(out / "serve")
    d = st["deadlines"]
    return {
        "case": name, "exit_codes": [c for c, _ in codes],
        "messages": [m for _, m in codes], "wall_s": wall,
        "timing": st["timing"], "station_status": st["status"],
        "serve_status": sv["status"],
        "error_wire_rad": _settled(st),
        "error_single_process_rad": _settled(single.metrics),
        "serve_latency_us": sv["latency"], "serve_phases_us": sv["phases"],
        "round_trip_us": st["round_trip"],
        "tick_work_us": st["tick_work"], "samples": d["samples"],
        "missed": d["missed"],
        "missed_fraction": d["missed"] / max(d["samples"], 1),
        "late_ticks": st["late_statuses"], "events": st["events"],
    }


def table(rows):
    """The docs' table (Markdown)."""
    def us(x):
        return "–" if x is None else f"{x:,.0f}"

    lines = ["| case | timing | error, two processes (rad) | error, one "
             "process (rad) | serve latency median / p99 (µs) | round trip "
             "median / p99 (µs) | station tick median / p99 (µs) | missed "
             "deadlines |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lat, rt, tw = (r["serve_latency_us"], r["round_trip_us"],
                       r["tick_work_us"])
        # In lockstep a tick also waits for the command (and sleeps in the
        # Simulator when paced): not the station's own work.
        tick = ("–" if r["timing"] == "lockstep" else
                f"{us(tw['median_us'])} / {us(tw['p99_us'])}")
        lines.append(
            f"| {r['case']} | {r['timing']} | {r['error_wire_rad']:.2e} | "
            f"{r['error_single_process_rad']:.2e} | "
            f"{us(lat['median_us'])} / {us(lat['p99_us'])} | "
            f"{us(rt['median_us'])} / {us(rt['p99_us'])} | "
            f"{tick} | "
            f"{r['missed']} of {r['samples']} "
            f"({100 * r['missed_fraction']:.2f} %) |")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(
        prog="python -m chop_drake.studies.wire", description=__doc__)
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--cases", nargs="*", default=None,
                        choices=sorted(CASES), help="default: all")
    parser.add_argument("--duration", type=float, default=None,
                        help="override every case's duration (s)")
    args = parser.parse_args(argv)
    out = Path(args.out)
    rows = []
    for name in args.cases or CASES:
        rows.append(run_case(name, out / name, args.duration))
        print(f"{name}: done in {rows[-1]['wall_s']:.0f} s", file=sys.stderr)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "wire.json", json.dumps(rows, indent=2, default=float))
    print(table(rows))
    print(f"(median of each run; this machine: {_machine()})")
    return 0


def _machine():
    return (f"{os.cpu_count()} cores, {platform.machine()}, Python "
            f"{platform.python_version()}")


if __name__ == "__main__":
    sys.exit(main())

__all__ = ["CASES", "run_case", "table"]
