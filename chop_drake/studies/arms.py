"""``chop-drake arms --out DIR``: every shipped arm's default scenario and
variations, CHOC against RAC and Drake's computed torque, as a campaign.

For each arm (the Scorbot, the planar two-link arm, the PUMA 560; its
default scenario is what ``robot: {name: NAME}`` alone selects) and each
scenario (the default, with its load doubled at 60 s; no change; the zoh
variant at 10 ms; a random disturbance of 2.5 % of the bounds), the
controllers: CHOC with the nominal model, the adaptive CHOC, RAC and
``inverse_dynamics``. Claims: joint error <= 1.2e-3 rad after 10 s, and
the torques inside the arm's bounds in every sample (the diagram's clip
guarantees the latter for the applied torque; the table also says whether
the command stayed inside).

Writes the campaign and ``arms.md``.
"""

import json
from pathlib import Path

from chop_drake.analysis import metrics
from chop_drake.atomic import atomic_write
from chop_drake.configuration import load_config

ARMS = ("scorbot", "planar2", "puma560")
CONTROLLERS = {
    "choc": "",
    "choc_adaptive": "adaptation: {kind: concurrent_learning}\n",
    "rac": "controller: rac\n",
    "inverse_dynamics": "controller: inverse_dynamics\n",
}
SCENARIOS = {
    "default (x2 at 60 s)": "",
    "no change": "parameter_change: null\n",
    "zoh 10 ms (x2 at 60 s)": "variant: zoh\n",
    "random disturbance, no change": (
        "parameter_change: null\ndisturbance: {kind: random, seed: 1}\n"),
}
FIELDS = ["arm", "scenario", "controller"]
WINDOWS = "windows: [[10.0, 60.0], [60.0, 70.0], [70.0, 120.0]]\n"


def arm_config(arm, scenario, controller):
    """The Config of one run (validated)."""
    extra = CONTROLLERS[controller]
    if controller == "rac":
        # RAC's tanh default is fast under error control on the Scorbot;
        # on the faster arms its boundary layer is stiff: a fixed step.
        extra += ("simulator: {integration_scheme: runge_kutta2, "
                  "use_error_control: false, max_step_size: 0.001}\n")
    return load_config(data=(
        f"robot: {{name: {arm}}}\n" + WINDOWS + SCENARIOS[scenario] + extra
    ))


def arms_design(arms=ARMS, scenarios=None, controllers=None):
    from chop_drake.studies.campaign.design import design_from_configs

    entries = [
        ({"arm": a, "scenario": s, "controller": c}, arm_config(a, s, c))
        for a in arms for s in scenarios or SCENARIOS
        for c in controllers or CONTROLLERS
    ]
    return design_from_configs(FIELDS, entries, {"study": "arms"})


def arms_table(rows, out):
    lines = ["| arm | scenario | controller | 10-60 s | 60-70 s | 70-120 s "
             "| after 10 s <= 1.2e-3 | command inside bounds | wall (s) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        path = Path(out) / "runs" / r["run"] / "metrics.json"
        value = metrics.run_command_inside(
            json.loads(path.read_text())) if path.is_file() else None
        inside = "-" if value is None else ("yes" if value else "no")
        errs = [r.get(f"window{k}_max_joint_error_rad") for k in (1, 2, 3)]
        ok = r["status"] == "ok" and all(e is not None and e <= 1.2e-3
                                         for e in errs)
        wall = r.get("wall_time_s")
        lines.append(
            f"| {r['arm']} | {r['scenario']} | {r['controller']} | "
            + " | ".join("-" if e is None else f"{e:.2e}" for e in errs)
            + f" | {'yes' if ok else 'no'} | {inside} | "
            + ("-" if wall is None else f"{wall:.1f}") + " |")
    return "\n".join(lines) + "\n"


def main(args):
    """``chop-drake arms``."""
    from chop_drake.studies.campaign.cli import campaign_options, report
    from chop_drake.studies.campaign.engine import run_campaign

    result = run_campaign(arms_design(), args.out,
                          **campaign_options(args))
    table = arms_table(result.rows, args.out)
    atomic_write(Path(args.out) / "arms.md",
                 "# The shipped arms: CHOC against RAC and computed torque"
                 "\n\nMax joint error (rad) per window.\n\n" + table)
    print(table)
    return report(result)
