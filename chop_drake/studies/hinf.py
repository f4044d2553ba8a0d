"""``chop-drake hinf --out DIR``: the H-infinity claim (Definition 2)
measured.

Definition 2: with the critic's value V and Z(0) = 0, every disturbance
should satisfy int (Z^T Theta Z + F(mu*)) dt <= rho^2 int d^T d dt. Each
run starts on the reference, with the Riccati weights, no load change and a
sine disturbance (amplitude 0.02 N*m per joint); the ratio of the two
integrals over the run (:func:`chop_drake.analysis.l2.l2_gain`) is
compared with rho^2, for several rho (1.1, 2 and 4 times gamma*),
disturbance frequencies, and the readings that could break the
inequality: d/dt psi* in psi_ref_dot (computed from the disturbance-free
Z_dot), the critic's extrapolation pose, and the online parameter
estimate. Each run also measures the disturbance that eq 12 actually
receives (:func:`chop_drake.analysis.l2.entering_disturbance`, from a log
every 0.5 ms) and the gain against it: the inequality of the game
(12) itself.

Writes ``hinf.md`` and ``hinf.json``.
"""

import json
import math
import sys
from pathlib import Path

from chop_drake.analysis.l2 import entering_disturbance, l2_gain
from chop_drake.analysis.results import AtomicDir
from chop_drake.configuration import load_config
from chop_drake.diagram import make_law
from chop_drake.simulation import simulate
from chop_drake.systems.arms.registry import make_model
from chop_drake.systems.reference import reference_start

BASE = (
    "parameter_change: null\ninitial_weights: riccati\n"
    "disturbance: {kind: sine, amplitude: 0.02, frequency: %(f)r}\n"
)
# name -> extra YAML (rho as a multiple of gamma* is filled in later).
VARIANTS = {
    "default": "",
    "with d/dt psi*": "choc: {psi_star_dot: true}\n",
    "critic pose current": "choc: {critic_pose: current}\n",
    "learning off": "choc: {learning: \"off\"}\n",
    "adaptive": "adaptation: {kind: concurrent_learning}\n",
}
# Run at every rho and frequency; the other readings at 0.5 Hz, 2 gamma*.
GRID_VARIANTS = ("default", "with d/dt psi*")
RHO_MULTIPLES = (1.1, 2.0, 4.0)
# Z_dot by differences of the logged Z: 0.5 ms keeps their error (the
# e_delta rows' residual) near 1e-8.
LOG_PERIOD = 5.0e-4
FREQUENCIES_HZ = (0.1, 0.5, 2.0)


def hinf_config(variant, frequency, rho_multiple, duration):
    """The Config of one run: started on the reference."""
    config = load_config(data=(
        f"duration: {duration!r}\nwindows: [[0.0, {duration!r}]]\n"
        + BASE % {"f": float(frequency)} + VARIANTS[variant]
    ))
    model = make_model(config.robot)
    q, qd = reference_start(config.trajectory, model)
    config.plant.initial_state = list(q) + list(qd)
    gamma = make_law(config, model).gamma_star
    config.choc.rho = float(rho_multiple * gamma)
    config.log_period = LOG_PERIOD
    return config


def run_hinf(duration=30.0, variants=None, frequencies=FREQUENCIES_HZ,
             multiples=RHO_MULTIPLES, quiet=False):
    """Every run; returns rows (dicts)."""
    rows = []
    for name in variants or VARIANTS:
        for f in frequencies:
            for k in multiples:
                if name not in GRID_VARIANTS and (f, k) != (0.5, 2.0):
                    continue  # the other readings at one point only
                config = hinf_config(name, f, k, duration)
                model = make_model(config.robot)
                law = make_law(config, model)
                result = simulate(config)
                rows.append(_row(name, f, k, law, model, result))
                if not quiet:
                    r = rows[-1]
                    print(f"[hinf] {name}, {f:g} Hz, rho = {k:g} gamma*: "
                          f"{r['gain']:.4g} ({r['gain_entering']:.4g} vs "
                          f"the entering d) vs rho^2 {law.rho**2:.4g}",
                          file=sys.stderr, flush=True)
    return rows


def _row(name, f, k, law, model, result):
    nan = float("nan")
    row = {"variant": name, "frequency_hz": f, "rho_multiple": k,
           "rho": law.rho, "rho_squared": law.rho**2,
           "status": result.status}
    gain = gain_eff = amplification = residual = nan
    if result.status == "ok":
        log = result.log
        gain = l2_gain(log, law)
        d_eff, residual = entering_disturbance(log, law, model)
        gain_eff = l2_gain(log, law, disturbance=d_eff)
        amplification = math.sqrt(gain / gain_eff)
    rho2 = law.rho**2
    row.update({
        "gain": gain, "holds": bool(gain <= rho2),
        "ratio_to_rho_squared": gain / rho2,
        # |d_eff| / |tau_d| (rms), the gain against d_eff and whether the
        # game's inequality holds for it.
        "entering_amplification": amplification,
        "gain_entering": gain_eff, "holds_entering": bool(gain_eff <= rho2),
        "differentiation_residual": residual,
    })
    return row


def hinf_table(rows):
    lines = ["| reading | frequency (Hz) | rho / gamma* | rho^2 | gain vs "
             "tau_d | holds | d entering eq 12 / tau_d (rms) | gain vs d "
             "entering | holds |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['variant']} | {r['frequency_hz']:g} | "
            f"{r['rho_multiple']:g} | {r['rho_squared']:.4g} | "
            f"{r['gain']:.4g} | {'yes' if r['holds'] else 'no'} | "
            f"{r['entering_amplification']:.3f} | "
            f"{r['gain_entering']:.4g} | "
            f"{'yes' if r['holds_entering'] else 'no'} |")
    return "\n".join(lines) + "\n"


def main(args):
    """``chop-drake hinf``."""
    duration = 30.0 if args.duration is None else args.duration
    rows = run_hinf(duration, quiet=args.quiet)
    table = hinf_table(rows)
    with AtomicDir(args.out, force=args.force) as tmp:
        (Path(tmp) / "hinf.json").write_text(json.dumps(rows, indent=1))
        (Path(tmp) / "hinf.md").write_text(
            f"# The L2 gain of Definition 2 ({duration:g} s runs, started "
            "on the reference, sine disturbance 0.02 N*m)\n\n" + table)
    print(table)
    return 0
