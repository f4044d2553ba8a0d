"""``chop-drake load-map --out DIR``: the robustness map of the defaults, as
a campaign.

Each shipped arm runs its own default scenario (``robot: {name: ...}``
alone) from the default start, with its load multiplied at a change time
by each factor, in each variant (continuous, zoh at 10 ms, zoh with the
STM32 preset) and with and without the adaptive CHOC. The metric windows
are derived from the scenario (10 s to the change, the 10 s after it, the
rest), and each cell is judged by the goals of the defaults:

- every run ends ``ok`` (no joint lost: ``max_tracking_error``);
- from 10 s after the change on, the joint error is at most
  NOMINAL_GOAL_RAD (2e-3 rad) for factors 0.5-2 without adaptation and at
  most ADAPTIVE_GOAL_RAD (1.2e-3 rad) for every factor with it; the other
  cells need only stay bounded;
- the command before the final clip (``tau_cmd``) never leaves the bounds.

Writes the campaign (results.csv, summary.md, runs/), ``load_map.md`` (the
table), ``load_map_misses.md`` (the cells that miss, by name, and why),
``load_map_chatter.md`` (the cells whose torque chatters after the
change, a limit cycle that a small error can hide),
``load_map_damping.md`` (each zoh design's linearized loop damping on the
plant of each load factor: where it is negative the cell cannot hold),
``load_map_need.md`` (the load factors the torque bounds allow, and those
the tau* band absorbs),
``load_map.json`` and ``load_map.png`` (the heat map: the error from 10 s
after the change, per cell).
"""

import json
import math
from pathlib import Path

import numpy as np

from chop_drake.analysis.metrics import (
    CHATTER_ALTERNATION,
    CHATTER_STEP_FRACTION,
    run_command_inside,
    window_chatter,
)
from chop_drake.atomic import atomic_write
from chop_drake.configuration import ConfigError, load_config
from chop_drake.studies.campaign.load_map_report import (
    chatter_table,
    map_table,
    misses,
    plot_map,
)
from chop_drake.systems.reference import reference_torque

ARMS = ("scorbot", "planar2", "puma560")
VARIANTS = {
    "continuous": "",
    "zoh": "variant: zoh\n",
    "stm32": "variant: zoh\nhardware: {preset: stm32}\n",
}
ADAPTATION = ("none", "concurrent_learning")
FACTORS = (0.25, 0.5, 0.75, 1.5, 2.0, 3.0, 4.0)
CHANGE_TIMES = (20.0, 30.0)
# The time from the change to the end of a run (s): 10 s to re-settle and
# 20 s of steady tracking.
AFTER_CHANGE_S = 30.0
NOMINAL_GOAL_RAD = 2.0e-3
NOMINAL_FACTORS = (0.5, 2.0)
ADAPTIVE_GOAL_RAD = 1.2e-3
FIELDS = ["arm", "variant", "adaptation", "change_time", "load_factor"]
# A few cells for the test suite: the load halved at zoh, tripled without
# adaptation, doubled with it at zoh, on a short horizon (the change at
# 12 s).
REDUCED = (
    ("scorbot", "zoh", "none", 0.5),
    ("scorbot", "continuous", "none", 3.0),
    ("scorbot", "zoh", "concurrent_learning", 2.0),
)


def map_config(arm, variant, adaptation, factor, change_time, extra=""):
    """The Config of one cell (validated); ``extra``: YAML appended."""
    data = (
        f"robot: {{name: {arm}}}\n{VARIANTS[variant]}"
        f"duration: {change_time + AFTER_CHANGE_S!r}\n"
        f"parameter_change: {{time: {change_time!r}, "
        f"factor: {float(factor)!r}}}\n"
        f"adaptation: {{kind: {adaptation}}}\n{extra}"
    )
    return load_config(data=data)


def map_design(arms=ARMS, variants=tuple(VARIANTS), adaptation=ADAPTATION,
               factors=FACTORS, change_times=CHANGE_TIMES, cells=None,
               extra=""):
    """The campaign design (columns FIELDS): the product of the axes, or
    the given ``cells`` (arm, variant, adaptation, factor) at each change
    time."""
    from chop_drake.studies.campaign.design import design_from_configs

    if cells is None:
        cells = [(a, v, k, f) for a in arms for v in variants
                 for k in adaptation for f in factors]
    entries = [
        (dict(zip(FIELDS, (a, v, k, tc, f), strict=True)),
         map_config(a, v, k, f, tc, extra))
        for a, v, k, f in cells for tc in change_times
    ]
    spec = {"study": "load-map", "extra": extra,
            "change_times": list(change_times)}
    return design_from_configs(FIELDS, entries, spec)


def after_change_error(row):
    """The max joint error from 10 s after the change to the end (window
    3 of the derived windows); inf when the run is not ok."""
    if row["status"] != "ok":
        return math.inf
    e = row.get("window3_max_joint_error_rad")
    return math.nan if e in (None, "") else float(e)


def goal(row):
    """The cell's error goal (rad), or None where it only has to stay
    bounded."""
    if row["adaptation"] != "none":
        return ADAPTIVE_GOAL_RAD
    lo, hi = NOMINAL_FACTORS
    return NOMINAL_GOAL_RAD if lo <= row["load_factor"] <= hi else None


def verdict(row, command_inside=True):
    """(holds, why) of one cell."""
    e = after_change_error(row)
    if math.isnan(e):
        return False, "no samples from 10 s after the change"
    if not np.isfinite(e):
        return False, row["status"]
    if not command_inside:
        return False, "command outside the bounds"
    g = goal(row)
    if g is not None and not e <= g:
        return False, f"{e:.2e} rad > {g:g}"
    return True, ""


def load_cells(out, rows):
    """Each row with its verdict and the command check, read from its
    run's ``runs/<run>/metrics.json`` (None when the run wrote none)."""
    cells = []
    for r in rows:
        path = Path(out) / "runs" / str(r["run"]) / "metrics.json"
        metrics = json.loads(path.read_text()) if path.exists() else {}
        inside = run_command_inside(metrics) if metrics else None
        holds, why = verdict(r, inside is not False)
        cells.append(r | {"after_change_error_rad": after_change_error(r),
                          "holds": holds, "why": why,
                          "command_inside_bounds": inside,
                          "torque_chatter": after_change_chatter(metrics)})
    return cells


def after_change_chatter(metrics):
    """The torque chatter (analysis.metrics.window_chatter) of window 3,
    from 10 s after the change to the end, from the run's metrics (its
    torque variation and bounds, so that runs written before
    metrics.json named the chatter are judged too), or None (smooth, or
    no such window)."""
    windows = metrics.get("windows") or []
    bounds = metrics.get("torque_bounds")
    if len(windows) < 3 or bounds is None:
        return None
    w = windows[2]
    return window_chatter(w.get("torque_variation_rms"),
                          w.get("torque_alternation"),
                          np.subtract(bounds["upper"], bounds["lower"]))


def design_damping(cells, extra=""):
    """Markdown: per arm and sampled variant, the smallest equivalent
    damping of its designed sampled loop (linearized, at the design poses)
    on the plant of each load factor: < 0 where the loop is unstable on
    that plant, whatever the learner does."""
    from chop_drake.controllers.sampled.tuning import (
        design_for_config,
        load_damping,
    )
    from chop_drake.diagram import make_law
    from chop_drake.systems.arms.registry import make_model

    factors = sorted({c["load_factor"] for c in cells} | {1.0})
    pairs = list(dict.fromkeys((c["arm"], c["variant"]) for c in cells
                               if c["variant"] != "continuous"))
    lines = ["| arm | variant | Theta scale | "
             + " | ".join(f"x{f:g}" for f in factors) + " |",
             "|---|---|---" + "|---" * len(factors) + "|"]
    for arm, variant in pairs:
        config = map_config(arm, variant, "none", 1.0, CHANGE_TIMES[0],
                            extra)
        model = make_model(config.robot)
        if config.choc.sampled_design != "damping":
            continue
        scale = design_for_config(config, model, make_law).theta_scale
        zeta = load_damping(config, model, make_law, factors)
        lines.append(f"| {arm} | {variant} | {scale:.3f} | " + " | ".join(
            f"{zeta[f]:+.2f}" for f in factors) + " |")
    return "\n".join(lines) + "\n"


def _worst(tau, lower, upper):
    """max over samples and joints of tau / the bound it pushes against."""
    return float(np.where(tau > 0, tau / upper, tau / lower).max())


def load_limits(config, model):
    """What bounds the load factors a cell can hold, from the reference's
    nominal torque tau over the run
    (:func:`chop_drake.systems.reference.reference_torque`); every inertial and
    friction parameter times f makes it f tau:

    - ``bounds``: the largest f with f tau inside [chi1, chi2]: beyond it
      no controller can follow the reference;
    - ``band``: [f_lo, f_hi], the factors whose missing torque (f - 1) tau
      fits the tau* band [nu1, nu2] of Remark 3: beyond them the nominal
      CHOC (whose feedforward keeps the nominal model) cannot make it up.
    """
    tau = reference_torque(config.trajectory, model)[1]
    c = config.choc
    chi1, chi2 = (np.asarray(x, float) for x in (config.chi1, config.chi2))
    nu1, nu2 = (np.asarray(x, float) for x in (c.nu1, c.nu2))
    return {"bounds": 1.0 / _worst(tau, chi1, chi2),
            "band": (1.0 - 1.0 / _worst(-tau, nu1, nu2),
                     1.0 + 1.0 / _worst(tau, nu1, nu2))}


def limits_table(cells, extra=""):
    """Markdown: per arm, the load factors its bounds allow and those the
    tau* band absorbs (:func:`load_limits`)."""
    from chop_drake.systems.arms.registry import make_model

    lines = ["| arm | largest factor within the torque bounds | factors "
             "the tau* band absorbs |", "|---|---|---|"]
    for arm in dict.fromkeys(c["arm"] for c in cells):
        config = map_config(arm, "continuous", "none", 1.0,
                            CHANGE_TIMES[0], extra)
        lim = load_limits(config, make_model(config.robot))
        lo, hi = lim["band"]
        lines.append(f"| {arm} | x{lim['bounds']:.2f} | "
                     f"x{max(lo, 0.0):.2f} to x{hi:.2f} |")
    return "\n".join(lines) + "\n"


def write_map(out, rows, extra=""):
    """load_map.md, load_map_misses.md, load_map_damping.md,
    load_map.json and load_map.png from the campaign's rows; returns the
    cells."""
    out = Path(out)
    cells = load_cells(out, rows)
    plot_map(cells, out / "load_map.png")
    held = sum(c["holds"] for c in cells)
    atomic_write(out / "load_map.md", (
        f"# The robustness map of the defaults\n\n{held} of {len(cells)} "
        f"cells hold. Max joint error from 10 s after the change (rad); "
        f"✗: the cell misses its goal (load_map_misses.md says why); ~: "
        f"its torque chatters (load_map_chatter.md).\n\n"
        f"{map_table(cells)}"))
    atomic_write(out / "load_map_misses.md",
                 f"# The cells that miss\n\n{misses(cells)}")
    atomic_write(out / "load_map_chatter.md", (
        "# The cells whose torque chatters\n\nFrom 10 s after the change "
        "to the end: the joint whose torque reverses its change at more "
        f"than {CHATTER_ALTERNATION:.0%} of the samples with an rms step "
        f"above {CHATTER_STEP_FRACTION:.0%} of its range (a limit cycle; "
        "metrics.json's torque_chatter).\n\n" + chatter_table(cells)))
    atomic_write(out / "load_map_need.md", (
        "# What the bounds allow\n\nThe load factors each arm's torque "
        "bounds allow along its reference, and those the nominal CHOC's "
        "tau* band can make up for.\n\n" + limits_table(cells, extra)))
    atomic_write(out / "load_map_damping.md", (
        "# The sampled loop's damping by load\n\nThe smallest equivalent "
        "damping ratio of each zoh design's linearized loop on the plant "
        "of each load factor (< 0: unstable).\n\n"
        + design_damping(cells, extra)))
    atomic_write(out / "load_map.json", json.dumps(
        [{k: c[k] for k in (*FIELDS, "status", "after_change_error_rad",
                            "holds", "why", "command_inside_bounds",
                            "torque_chatter")}
         for c in cells], indent=1, default=float))
    return cells


def main(args):
    """``chop-drake load-map``."""
    from chop_drake.studies.campaign.cli import campaign_options, report
    from chop_drake.studies.campaign.engine import run_campaign

    if args.reduced:
        design = map_design(cells=REDUCED, change_times=(12.0,),
                            extra=args.extra or "")
    else:
        unknown = set(args.variants or ()) - set(VARIANTS)
        if unknown:
            raise ConfigError(f"load-map --variants: unknown {sorted(unknown)}"
                              f" (one of {list(VARIANTS)})")
        design = map_design(
            arms=tuple(args.arms or ARMS),
            variants=tuple(args.variants or VARIANTS),
            adaptation=tuple(args.adaptation or ADAPTATION),
            factors=tuple(args.factors or FACTORS),
            change_times=tuple(args.change_times or CHANGE_TIMES),
            extra=args.extra or "")
    result = run_campaign(design, args.out, **campaign_options(args))
    cells = write_map(args.out, result.rows, args.extra or "")
    print(map_table(cells))
    print(misses(cells))
    code = report(result)
    return code if code else (0 if all(c["holds"] for c in cells) else 1)
