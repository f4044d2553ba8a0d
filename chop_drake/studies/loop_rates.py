"""The loop rates that ``choc.max_loop_rate`` limits, per arm: the fastest
mode of the linearized LQ loop (P at delta(0), the policy through H(q)^-1)
at delta(0) and along one period of the reference, with Bryson's weights
and with the limit, and gamma* of each.

``chop-drake bench`` prints it for the shipped arms;
``python -m chop_drake.studies.loop_rates [CONFIG.yaml ...]`` for the
arms of the configs given (the shipped arms when none is).
"""

import dataclasses
import sys

import numpy as np

from chop_drake.configuration import load_config
from chop_drake.controllers.choc.loop_rate import lq_rates
from chop_drake.controllers.sampled.tuning import reference_poses
from chop_drake.diagram import make_law
from chop_drake.systems.arms.registry import SHIPPED_ARMS, make_model


def _fastest(law, poses):
    A, B0, _ = law.linearization(law.q_init)
    loops = lq_rates(A, B0, [law.linearization(q)[1] for q in poses],
                     law.theta, law.r_eff)
    return [float(np.abs(lam).max()) for lam, _, _ in loops]


def loop_rate_row(config, name):
    """One arm's row (a dict) for ``config`` (its own max_loop_rate)."""
    model = make_model(config.robot)
    bryson = dataclasses.replace(config, choc=dataclasses.replace(
        config.choc, max_loop_rate=None))
    poses = reference_poses(config, model)
    rows = {}
    for key, cfg in (("bryson", bryson), ("limited", config)):
        law = make_law(cfg, model)
        at_start, *along = _fastest(law, [law.q_init, *poses])
        rows[key] = {"at_start": at_start, "along_reference": max(along),
                     "gamma_star": float(law.gamma_star)}
    return {"arm": name, "n": model.n,
            "max_loop_rate": config.choc.max_loop_rate, **rows}


def loop_rate_rows(paths=()):
    """Rows for the configs at ``paths``, or for every shipped arm."""
    if paths:
        return [loop_rate_row(load_config(path=p), p) for p in paths]
    return [loop_rate_row(load_config(data=f"robot: {{name: {a}}}"), a)
            for a in SHIPPED_ARMS]


def print_rows(rows, file=sys.stdout):
    """The rows as a Markdown table."""
    print("| arm | n | fastest mode, Bryson's weights: at delta(0) / along "
          "the reference (rad/s) | with max_loop_rate | gamma*: Bryson / "
          "limited |", file=file)
    print("|---|---|---|---|---|", file=file)
    for r in rows:
        b, li = r["bryson"], r["limited"]
        print(f"| {r['arm']} | {r['n']} | {b['at_start']:,.0f} / "
              f"{b['along_reference']:,.0f} | {li['at_start']:,.0f} / "
              f"{li['along_reference']:,.0f} ({r['max_loop_rate']}) | "
              f"{b['gamma_star']:.3g} / {li['gamma_star']:.3g} |",
              file=file)


if __name__ == "__main__":
    print_rows(loop_rate_rows(sys.argv[1:]))
