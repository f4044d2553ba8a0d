"""``chop-drake robustness --out DIR``: CHOC against RAC, as a campaign.

The paper's circle on a compressed timeline (default 60 s, the load change
at half of it), over load factors 0.25-4 (sigma_1..13 multiplied at the
change) and random-disturbance levels (the standard deviation per joint,
``disturbance: {kind: random}``, one seed for all). The paper's three
joint-error claims are checked over the same pattern of windows: settled
before the change (10 s to the change), the 10 s after it, and the rest.

CHOC runs with its defaults. RAC runs as in ``reproduce``: its
``switching: sign`` makes error-controlled steps crawl, so it uses
``switching: tanh`` and a fixed 1 ms runge_kutta2 step.

Writes the campaign (results.csv, summary.md, runs/) and
``robustness.png``: for each controller, the worst joint error after the
change over load factor x disturbance, marked where the claims hold.
"""

import json
import math
from pathlib import Path

import numpy as np

from chop_drake.atomic import atomic_write
from chop_drake.configuration import load_config
from chop_drake.studies.campaign.results import factor_table

LOAD_FACTORS = (0.25, 0.5, 1.0, 2.0, 4.0)
DISTURBANCE_STD_NM = (0.0, 0.01, 0.03, 0.1)
CONTROLLERS = ("choc", "rac")
FIELDS = ["controller", "load_factor", "disturbance_std_Nm"]
RAC_YAML = """
controller: rac
rac: {switching: tanh}
simulator: {integration_scheme: runge_kutta2, use_error_control: false,
            max_step_size: 0.001}
"""


def robustness_config(controller, factor, std, duration=60.0, seed=0):
    """The Config of one robustness run (validated)."""
    tc = duration / 2.0
    data = (
        f"duration: {duration!r}\n"
        f"parameter_change: {{time: {tc!r}, factor: {float(factor)!r}}}\n"
        f"windows: [[{min(10.0, tc / 2)!r}, {tc!r}], "
        f"[{tc!r}, {min(tc + 10.0, duration)!r}], "
        f"[{min(tc + 10.0, duration)!r}, {duration!r}]]\n"
        f"disturbance: {{kind: random, amplitude: [{std!r}, {std!r}, "
        f"{std!r}], seed: {seed}}}\n"
    )
    if controller == "rac":
        data += RAC_YAML
    return load_config(data=data)


def robustness_design(duration=60.0, factors=LOAD_FACTORS,
                      stds=DISTURBANCE_STD_NM, controllers=CONTROLLERS):
    """The campaign design (columns FIELDS)."""
    from chop_drake.studies.campaign.design import design_from_configs

    entries = [
        ({"controller": c, "load_factor": f, "disturbance_std_Nm": s},
         robustness_config(c, f, s, duration))
        for c in controllers for f in factors for s in stds
    ]
    spec = {"study": "robustness", "duration": duration,
            "factors": list(factors), "stds": list(stds)}
    return design_from_configs(FIELDS, entries, spec)


def after_change_error(row):
    """The worst of windows 2 and 3 (after the change); inf when the run
    is not ok (stopped early, lost tracking, failed)."""
    if row["status"] != "ok":
        return math.inf
    errs = [row.get(f"window{k}_max_joint_error_rad") for k in (2, 3)]
    errs = [e for e in errs if e is not None]
    return max(errs) if errs else math.nan


def plot_robustness(rows, path):
    """One panel per controller: after-change error over factor x std."""
    from matplotlib.colors import LogNorm
    from matplotlib.figure import Figure

    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    factors = sorted({r["load_factor"] for r in rows})
    stds = sorted({r["disturbance_std_Nm"] for r in rows})
    fig = Figure(figsize=(5.2 * len(controllers), 4.2))
    axes = fig.subplots(1, len(controllers), squeeze=False)[0]
    finite = [e for r in rows if np.isfinite(e := after_change_error(r))
              and e > 0]
    norm = LogNorm(vmin=min(finite, default=1e-4),
                   vmax=max(finite, default=1e-1))
    image = None
    for ax, name in zip(axes, controllers, strict=True):
        grid = np.full((len(stds), len(factors)), np.nan)
        for r in rows:
            if r["controller"] != name:
                continue
            i = stds.index(r["disturbance_std_Nm"])
            j = factors.index(r["load_factor"])
            e = after_change_error(r)
            grid[i, j] = e if np.isfinite(e) else np.nan
            mark = r["status"] if not np.isfinite(e) else (
                f"{e:.1e}\n" + ("met" if r["claims_met"] else "missed"))
            dark = np.isfinite(e) and e > 0 and norm(e) > 0.6
            ax.text(j, i, mark, ha="center", va="center", fontsize=7,
                    color="white" if dark else "black")
        image = ax.imshow(grid, cmap="viridis_r", norm=norm, origin="lower",
                          aspect="auto")
        ax.set_xticks(range(len(factors)), [f"{f:g}" for f in factors])
        ax.set_yticks(range(len(stds)), [f"{s:g}" for s in stds])
        ax.set_xlabel("load factor at the change (sigma x)")
        if ax is axes[0]:
            ax.set_ylabel("disturbance std per joint (N*m)")
        ax.set_title(f"{name.upper()}: max |joint error| after the change")
    fig.colorbar(image, ax=list(axes), label="rad")
    fig.savefig(path, dpi=110, bbox_inches="tight")


def robustness_table(rows):
    """Markdown: after-change error per controller and cell."""

    def text(r):
        e = after_change_error(r)
        return (r["status"] if not np.isfinite(e) else f"{e:.2e}") + (
            " ✓" if r["claims_met"] else "")

    return factor_table(rows, ("controller", "disturbance_std_Nm"),
                        ("controller", "disturbance std (N*m)"), text)


def main(args):
    """``chop-drake robustness``."""
    from chop_drake.studies.campaign.cli import campaign_options, report
    from chop_drake.studies.campaign.engine import run_campaign

    duration = 60.0 if args.duration is None else args.duration
    design = robustness_design(duration)
    result = run_campaign(design, args.out, **campaign_options(args))
    out = Path(args.out)
    plot_robustness(result.rows, out / "robustness.png")
    table = robustness_table(result.rows)
    atomic_write(out / "robustness.md",
                 f"# CHOC vs RAC ({duration:g} s, load change at "
                 f"{duration / 2:g} s)\n\nMax joint error after the change "
                 f"(rad); ✓: the three claims met.\n\n{table}")
    atomic_write(out / "robustness.json", json.dumps(
        [{k: r[k] for k in (*FIELDS, "status", "claims_met")}
         | {"after_change_error_rad": after_change_error(r)}
         for r in result.rows], indent=1))
    print(table)
    return report(result)
