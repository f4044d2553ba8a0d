"""The ``chop-drake`` commands that run a study (``chop_drake/studies``):
each imports its study when it runs, so that ``chop-drake --help`` and
``chop-drake simulate`` do not load them; and the campaigns' shared
options."""


def cmd_reproduce(args):
    from chop_drake.studies.reproduce import reproduce

    return reproduce(
        args.out, force=args.force, duration=args.duration,
        quiet=args.quiet,
    )


def cmd_bench(args):
    from chop_drake.studies.bench import main as bench_main

    return bench_main(args)


def cmd_sweep(args):
    from chop_drake.studies.sweep import main as sweep_main

    return sweep_main(args)


def cmd_ablate(args):
    from chop_drake.studies.ablation import main as ablate_main

    return ablate_main(args)


def cmd_faults(args):
    from chop_drake.studies.soak import faults_main

    return faults_main(args)


def cmd_soak(args):
    from chop_drake.studies.soak import main as soak_main

    return soak_main(args)


def cmd_firmware(args):
    from chop_drake.studies.firmware import main as firmware_main

    return firmware_main(args)


# -- campaigns (chop_drake/studies/campaign) --------------------------------
def cmd_campaign(args):
    from chop_drake.studies.campaign.cli import campaign_main

    return campaign_main(args)


def cmd_robustness(args):
    from chop_drake.studies.campaign.robustness import main as robust_main

    return robust_main(args)


def cmd_load_map(args):
    from chop_drake.studies.campaign.load_map import main as load_map_main

    return load_map_main(args)


def cmd_adaptation(args):
    from chop_drake.studies.adaptation import main as adaptation_main

    return adaptation_main(args)


def cmd_arms(args):
    from chop_drake.studies.arms import main as arms_main

    return arms_main(args)


def cmd_drop_in(args):
    from chop_drake.studies.drop_in import main as drop_in_main

    return drop_in_main(args)


def cmd_hinf(args):
    from chop_drake.studies.hinf import main as hinf_main

    return hinf_main(args)


def add_campaign_options(p):
    """--workers, --scheduler, --no-logs, --retry-failed of a campaign."""
    p.add_argument("--workers", type=int, default=None,
                   help="local Dask worker processes (default: the number "
                   "of cores)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on this Dask scheduler (tcp://HOST:PORT) "
                   "instead of a local cluster")
    p.add_argument("--no-logs", action="store_true",
                   help="write no log.npz per run")
    p.add_argument("--retry-failed", action="store_true",
                   help="run again the runs recorded as failed")
