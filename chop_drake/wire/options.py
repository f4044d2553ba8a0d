"""The ``serve`` and ``station`` command lines (no Drake import: the
``chop-drake`` parser is built without loading the processes)."""

# LCM's default URL: UDP multicast, not beyond this host (ttl=0).
DEFAULT_URL = "udpm://239.255.76.67:7667?ttl=0"


def add_wire_parsers(sub, func):
    """The ``serve`` and ``station`` subcommands' arguments."""
    for name, help in (
            ("serve", "CHOC as a controller process on Drake's LCM robot "
             "protocol"),
            ("station", "the config's simulated arm as a driver process on "
             "Drake's LCM robot protocol, at real time")):
        p = sub.add_parser(name, help=help)
        p.add_argument("config", help="YAML config file")
        p.add_argument("--lcm", default=DEFAULT_URL,
                       help=f"LCM URL (default {DEFAULT_URL})")
        p.add_argument("--out", required=True, help="run folder to write")
        p.add_argument("--force", action="store_true",
                       help="replace a non-empty output folder")
        p.add_argument("--duration", type=float, default=None,
                       help="override the config's duration (s)")
        p.add_argument("--wait", type=float, default=10.0,
                       help="seconds to wait for the other process "
                       "(default 10)")
        p.add_argument("--deadline", type=float, default=None,
                       help="a command's deadline after its status (s; "
                       "default: the status period)")
        p.add_argument("--cpu", type=int, default=None, metavar="N",
                       help="run on core N only (Linux sched_setaffinity; "
                       "default: any core)")
        p.add_argument("--quiet", action="store_true", help="no summary")
        p.set_defaults(func=func, wire=name)
        if name == "serve":
            p.add_argument("--max-velocity", type=float, default=None,
                           help="stop (no command sent) on a status with a "
                           "joint speed above this (rad/s; default: none)")
        if name == "station":
            p.add_argument("--command-timeout", type=float, default=0.05,
                           help="no valid command for this long engages "
                           "the brakes (s; default 0.05)")
            p.add_argument("--timing",
                           choices=("auto", "realtime", "lockstep"),
                           default="auto",
                           help="realtime: the command answering a status "
                           "is applied from the next tick, if it came by "
                           "then (a one-sample transport delay); lockstep: "
                           "the plant waits for it and applies it at once; "
                           "auto (default): realtime if the config has "
                           "hardware.delay_samples: 1, else lockstep")
            p.add_argument("--realtime-rate", type=float, default=1.0,
                           help="simulated seconds per wall second "
                           "(default 1)")
            p.add_argument("--drop-commands", type=float, nargs=2,
                           default=None, metavar=("T0", "COUNT"),
                           help="drop the first COUNT commands received "
                           "after T0 s (a lossy link, for tests)")
