"""``chop-drake sweep``: the zoh CHOC over sample periods.

For each period T the paper scenario runs with ``variant: zoh`` and
``sample_period: T``; a run counts as unstable when it is not ok (it
stopped early, or lost tracking) or its error after 10 s exceeds
``UNSTABLE_RAD``. The periods
run as a campaign (chop_drake.studies.campaign): in parallel, one folder
per run under ``DIR/runs``, resumable.
"""

import contextlib
import dataclasses
import json
import tempfile
from pathlib import Path

import numpy as np

from chop_drake.analysis.metrics import JOINT_ERROR_CLAIMS_RAD, window_claims
from chop_drake.atomic import atomic_write
from chop_drake.configuration import ConfigError, load_config, sampled_at
from chop_drake.studies.campaign.results import window_errors, window_spans
from chop_drake.studies.campaign.store import CampaignStore

DEFAULT_PERIODS_MS = (1, 2, 5, 10, 20, 50)
UNSTABLE_RAD = 0.1


def sweep_design(periods_ms=DEFAULT_PERIODS_MS, duration=None, config=None):
    """The campaign design: one run per period, column ``period_ms``."""
    from chop_drake.configuration import validate_config
    from chop_drake.studies.campaign.design import design_from_configs

    base = config if config is not None else load_config(
        data="variant: zoh"
    )
    if duration is not None:
        base = dataclasses.replace(base, duration=duration)
    entries = []
    for ms in periods_ms:
        config = sampled_at(base, ms / 1000.0)
        try:
            validate_config(config)
        except ConfigError as e:
            raise ConfigError(f"--periods {ms:g}: {e}") from None
        entries.append(({"period_ms": ms}, config))
    return design_from_configs(["period_ms"], entries,
                               {"study": "sweep"})


def sweep_row(values, metrics):
    """The sweep's row of a campaign run's metrics."""
    errs = window_errors(metrics)
    finite = [e for e in errs if e is not None]
    worst = max(finite) if finite else np.inf
    if metrics["status"] == "failed":
        verdict = "failed"
    elif metrics["status"] != "ok" or worst > UNSTABLE_RAD:
        verdict = "unstable"
    elif all(e is None or c is None or e <= c for e, c in zip(
            errs, window_claims(metrics["windows"]), strict=True)):
        verdict = "meets claims"
    else:
        verdict = "degraded"
    steady = metrics.get("steady_windows") or []
    design = metrics.get("sampled_design") or {}
    return {
        "period_ms": values["period_ms"], "status": metrics["status"],
        "t_stop": metrics["t_stop"], "windows": window_spans(metrics),
        "window_max_joint_error_rad": errs,
        "tau_min": metrics.get("tau_min"), "tau_max": metrics.get("tau_max"),
        # The worst joint's rms torque change per sample over each steady
        # window (metrics.json steady_windows), and the design's Theta
        # scale (sampled_design; 1 for the hold design).
        "steady_torque_variation_rms": [
            None if w["torque_variation_rms"] is None
            else max(w["torque_variation_rms"]) for w in steady],
        "theta_scale": design.get("theta_scale", 1.0),
        "wall_time_s": metrics["wall_time_s"], "verdict": verdict,
    }


def run_sweep(periods_ms=DEFAULT_PERIODS_MS, duration=None, config=None,
              quiet=False, out=None, **options):
    """Rows {period_ms, status, window errors, tau range, verdict}.

    The periods run as a campaign (in parallel, resumable) into ``out``
    (a temporary folder when None); ``options`` go to run_campaign
    (workers, scheduler, force, logs, retry_failed).
    """
    from chop_drake.studies.campaign.engine import run_campaign

    design = sweep_design(periods_ms, duration, config)
    with contextlib.ExitStack() as stack:
        if out is None:
            out = stack.enter_context(tempfile.TemporaryDirectory())
            options.setdefault("logs", False)
        run_campaign(design, out, progress=not quiet, summary=False,
                     **options)
        store = CampaignStore(out)
        done = store.finished()
        return [sweep_row(r.values, done[r.run_id]) for r in design.runs]


def format_table(rows, windows, steady_windows=()):
    head = " | ".join(f"{a:g}-{b:g} s" for a, b in windows)
    tv = "".join(f" dtau rms {a:g}-{b:g} s (N*m) |" for a, b in steady_windows)
    lines = [f"| T (ms) | {head} |{tv} Theta scale | tau range (N*m) | "
             "verdict |",
             "|---" * (len(windows) + len(steady_windows) + 4) + "|"]
    for r in rows:
        cells = " | ".join("n/a" if e is None else f"{e:.2e}"
                           for e in r["window_max_joint_error_rad"])
        steady = r.get("steady_torque_variation_rms") or []
        tvs = "".join(
            " n/a |" if k >= len(steady) or steady[k] is None
            else f" {steady[k]:.2e} |" for k in range(len(steady_windows)))
        tau = ("-" if r["tau_min"] is None else
               f"[{r['tau_min']:.3f}, {r['tau_max']:.3f}]")
        lines.append(
            f"| {r['period_ms']:g} | {cells} |{tvs} "
            f"{r.get('theta_scale', 1.0):.3g} | {tau} | {r['verdict']} |"
        )
    return "\n".join(lines)


def main(args):
    """``chop-drake sweep``: a campaign into ``--out`` (resumable: rerun to
    finish an interrupted sweep), then sweep.json, sweep.md, sweep.png."""
    from chop_drake.studies.campaign.cli import campaign_options

    periods = args.periods or DEFAULT_PERIODS_MS
    base = load_config(path=args.config) if args.config else load_config(
        data="variant: zoh"
    )
    options = campaign_options(args)
    quiet = not options.pop("progress")
    rows = run_sweep(periods, args.duration, base, quiet, args.out,
                     **options)
    out = Path(args.out)
    table = format_table(rows, rows[0]["windows"], base.steady_windows)
    atomic_write(out / "sweep.json", json.dumps(rows, indent=2))
    atomic_write(out / "sweep.md", table + "\n")
    _plot(rows, out / "sweep.png")
    print(table)
    return 0


def _plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    T = [r["period_ms"] for r in rows]
    n = len(rows[0]["window_max_joint_error_rad"])
    for k in range(n):
        e = [r["window_max_joint_error_rad"][k] or np.nan for r in rows]
        ax.loglog(T, e, "o-", label=f"window {k + 1}")
    for c in sorted(set(JOINT_ERROR_CLAIMS_RAD)):
        ax.axhline(c, color="k", ls=":", lw=0.8)
    ax.set_xlabel("sample period T (ms)")
    ax.set_ylabel("max |joint error| (rad)")
    ax.set_title("zoh CHOC: tracking vs sample period")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
