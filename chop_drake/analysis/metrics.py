"""Tracking metrics of a logged run, as reported in ``metrics.json``."""

import numpy as np

# Weights count as settled when they stay within this fraction of their
# final value (final = last sample of the segment).
SETTLE_FRACTION = 0.05
# A torque change counts in the alternation measure when it exceeds this
# fraction of the joint's torque range chi2 - chi1 (1.7e-3 N*m on the
# Scorbot: four 12-bit PWM steps, so PWM dither alone does not count).
ALTERNATION_FRACTION = 1.0e-3
# The alternation threshold (N*m) when the torque range is not given.
ALTERNATION_DEFAULT_NM = 1.0e-3
# A window's torque chatters (window_chatter) when, on some joint, more
# than CHATTER_ALTERNATION of its samples reverse the torque's change and
# its rms change per sample exceeds CHATTER_STEP_FRACTION of the joint's
# torque range chi2 - chi1: the period-2 limit cycle of an unstable
# sampled loop, which the tanh bounds and a small tracking error can hide.
# On the load map's cells (2026-12-21) the smooth ones reversed at 9 % of
# their samples or fewer; the limit cycles of a lighter load at zoh at
# 13-31 %, with rms steps of 1-46 % of the range.
CHATTER_ALTERNATION = 0.1
CHATTER_STEP_FRACTION = 0.01
# Round-off allowed when a torque is checked against its bounds (N*m):
# CHOC's command clip(tau_a, chi1 - nu1, chi2 - nu2) + tau*, with tau* in
# [nu1, nu2], can pass a bound by a few ulps of it (1.4e-14 at 100 N*m).
BOUND_TOLERANCE_NM = 1.0e-12


def torque_variation(tau, mask, threshold):
    """(rms, alternation) per joint of the torque samples ``tau[mask]``
    (consecutive log samples; None when the window has fewer than 2 or 3).

    rms: the rms of tau(t_k+1) - tau(t_k). alternation: the fraction of
    samples k at which the change reverses sign, (tau_k+1 - tau_k)
    (tau_k - tau_k-1) < 0, with both changes larger than ``threshold``
    (per joint): 1 for a torque that flips every sample (a period-2 limit
    cycle), 0 for a smooth one."""
    idx = np.nonzero(mask)[0]
    if idx.size < 2:
        return None, None
    d = np.diff(tau[idx], axis=0)
    # Only changes between consecutive log samples (the mask may have gaps).
    d = d[np.diff(idx) == 1] if np.any(np.diff(idx) != 1) else d
    rms = np.sqrt(np.mean(d**2, axis=0)).tolist() if len(d) else None
    if len(d) < 2:
        return rms, None
    big = np.abs(d) > np.asarray(threshold)
    flips = (d[1:] * d[:-1] < 0) & big[1:] & big[:-1]
    return rms, flips.mean(axis=0).tolist()


def settle_time(t, w, t0, t1, fraction=SETTLE_FRACTION):
    """First time in [t0, t1] after which w stays near its value at t1.

    "Near" is ||w(t) - w(t1)|| <= fraction * max(||w(t1)||, 1e-12). Returns
    the time relative to t0, or None when the segment is empty.
    """
    mask = (t >= t0) & (t <= t1)
    if not mask.any():
        return None
    ts, ws = t[mask], w[mask]
    final = ws[-1]
    tol = fraction * max(np.linalg.norm(final), 1e-12)
    far = np.linalg.norm(ws - final, axis=1) > tol
    if not far.any():
        return 0.0
    last_far = np.nonzero(far)[0][-1]
    if last_far + 1 >= len(ts):
        return float(ts[-1] - t0)
    return float(ts[last_far + 1] - t0)


def window_chatter(rms, alternation, torque_range):
    """The joint whose torque chatters in a window, as {joint,
    alternation, step_rms_nm, step_fraction_of_range} (the one with the
    largest rms step relative to its range), or None when none does or the
    window has too few samples (see CHATTER_ALTERNATION).

    Args:
        rms, alternation: the window's torque_variation_rms and
            torque_alternation (per joint, or None).
        torque_range: chi2 - chi1 per joint.
    """
    if rms is None or alternation is None:
        return None
    fraction = np.asarray(rms, float) / np.asarray(torque_range, float)
    chatters = ((np.asarray(alternation, float) > CHATTER_ALTERNATION)
                & (fraction > CHATTER_STEP_FRACTION))
    if not chatters.any():
        return None
    j = int(np.argmax(np.where(chatters, fraction, -np.inf)))
    return {"joint": j, "alternation": float(alternation[j]),
            "step_rms_nm": float(rms[j]),
            "step_fraction_of_range": float(fraction[j])}


def compute_metrics(log, windows, change_time=None, weight_scale=None,
                    torque_range=None, steady_windows=()):
    """Per-window errors, torque ranges and weight settling of a log.

    Args:
        log: dict from :func:`chop_drake.diagram.collect_log` (needs t,
            delta, delta_ref, p, p_desired, tau, tau_cmd; optional
            tau_star, weights).
        windows: [{t0, t1, ...}, ...] (s; analysis.windows.metric_windows):
            each window's entry in metrics.json starts with its keys.
        change_time: the load-change time (s), or None.
        weight_scale: per-weight scale (21) applied before the settle test;
            CHOC passes s_i s_j (Z = S xi, S = Theta^-1/2), the balanced
            coordinates in which the 21 weights are commensurate.
        torque_range: chi2 - chi1 per joint (n), for the alternation
            threshold (ALTERNATION_FRACTION of it), or None
            (ALTERNATION_DEFAULT_NM).
        steady_windows: [[t0, t1], ...] (s) of steady tracking, where the
            torque variation and alternation are judged
            (``steady_windows`` of metrics.json).
    """
    t = log["t"]
    joint_err = log["delta"] - log["delta_ref"]
    ws_err = log["p"] - log["p_desired"]
    tau = log["tau"]
    threshold = (ALTERNATION_DEFAULT_NM if torque_range is None else
                 ALTERNATION_FRACTION * np.asarray(torque_range, float))
    out = {"windows": []}
    for window in windows:
        t0, t1 = window["t0"], window["t1"]
        mask = (t >= t0) & (t <= t1)
        entry = dict(window, t0=float(t0), t1=float(t1))
        if mask.any():
            entry["max_abs_joint_error_rad"] = (
                np.abs(joint_err[mask]).max(axis=0).tolist()
            )
            entry["max_abs_workspace_error_m"] = (
                np.abs(ws_err[mask]).max(axis=0).tolist()
            )
        else:
            entry["max_abs_joint_error_rad"] = None
            entry["max_abs_workspace_error_m"] = None
        # The rms change of the applied torque from one log sample to the
        # next (per joint), and how often it flips: chatter that a small
        # tracking error can hide.
        (entry["torque_variation_rms"],
         entry["torque_alternation"]) = torque_variation(tau, mask, threshold)
        entry["torque_chatter"] = (None if torque_range is None else
                                   window_chatter(
                                       entry["torque_variation_rms"],
                                       entry["torque_alternation"],
                                       torque_range))
        out["windows"].append(entry)
    out["steady_windows"] = []
    for t0, t1 in steady_windows:
        mask = (t >= t0) & (t <= t1)
        rms, alt = torque_variation(tau, mask, threshold)
        out["steady_windows"].append({
            "t0": float(t0), "t1": float(t1),
            "max_abs_joint_error_rad": (
                np.abs(joint_err[mask]).max(axis=0).tolist()
                if mask.any() else None),
            "torque_variation_rms": rms, "torque_alternation": alt,
        })
    out["torque_variation_definition"] = (
        "rms over the window of tau(t_k+1) - tau(t_k), per joint, with t_k "
        "the log samples (log_period; one per control sample in zoh at the "
        "default log period)"
    )
    out["torque_alternation_definition"] = (
        "fraction of the window's log samples t_k at which the torque "
        "change reverses sign, (tau_k+1 - tau_k)(tau_k - tau_k-1) < 0, with "
        "both changes above the threshold; per joint; 1 = the torque flips "
        "every sample, 0 = smooth"
    )
    out["torque_chatter_definition"] = (
        f"a window's torque_chatter names the joint (the largest rms step "
        f"against its range) whose torque_alternation exceeds "
        f"{CHATTER_ALTERNATION:g} with an rms step above "
        f"{CHATTER_STEP_FRACTION:g} of its range chi2 - chi1; null: smooth"
    )
    out["torque_alternation_threshold_nm"] = np.broadcast_to(
        threshold, (tau.shape[1],)).tolist()
    out["max_abs_joint_error_rad_overall"] = (
        np.abs(joint_err).max(axis=0).tolist()
    )
    out["initial_joint_error_rad"] = np.abs(joint_err[0]).tolist()
    out["tau_min"] = float(log["tau"].min())
    out["tau_max"] = float(log["tau"].max())
    out["tau_min_per_joint"] = log["tau"].min(axis=0).tolist()
    out["tau_max_per_joint"] = log["tau"].max(axis=0).tolist()
    out["tau_cmd_min"] = float(log["tau_cmd"].min())
    out["tau_cmd_max"] = float(log["tau_cmd"].max())
    out["tau_cmd_min_per_joint"] = log["tau_cmd"].min(axis=0).tolist()
    out["tau_cmd_max_per_joint"] = log["tau_cmd"].max(axis=0).tolist()
    if "tau_star" in log:
        out["tau_star_min"] = float(log["tau_star"].min())
        out["tau_star_max"] = float(log["tau_star"].max())
        out["tau_star_min_per_joint"] = log["tau_star"].min(axis=0).tolist()
        out["tau_star_max_per_joint"] = log["tau_star"].max(axis=0).tolist()
    if "weights" in log:
        w = log["weights"]
        if weight_scale is not None:
            w = w * weight_scale
        end = change_time if change_time is not None else t[-1]
        out["weights_settle_time_s"] = settle_time(t, w, t[0], end)
        out["weights_settle_definition"] = (
            f"first time after which ||W(t) - W(t_end)|| <= "
            f"{SETTLE_FRACTION:g} ||W(t_end)|| up to t_end (the load-change "
            "time, or the end of the run); W in balanced coordinates "
            "(w_k s_i s_j) for CHOC"
        )
        if change_time is not None and t[-1] > change_time:
            out["weights_resettle_time_s"] = settle_time(
                t, w, change_time, t[-1]
            )
        out["final_weights"] = w[-1].tolist()
    return out


def _bounds(x):
    """A per-joint bound as text: one number when every joint shares it."""
    x = np.atleast_1d(np.asarray(x, dtype=float))
    return f"{x[0]:g}" if np.all(x == x[0]) else (
        "[" + ", ".join(f"{v:g}" for v in x) + "]"
    )


def inside_bounds(lo, hi, low, high):
    """Whether the per-joint range [lo, hi] is inside [low, high], to
    BOUND_TOLERANCE_NM."""
    return bool(
        np.all(np.asarray(lo) >= np.asarray(low) - BOUND_TOLERANCE_NM)
        and np.all(np.asarray(hi) <= np.asarray(high) + BOUND_TOLERANCE_NM))


def command_inside(tau_cmd, chi1, chi2):
    """Whether every sample of the commanded torque (samples x n, before
    the actuator clip) is inside [chi1, chi2] per joint, to
    BOUND_TOLERANCE_NM: the clip never acted."""
    tau_cmd = np.atleast_2d(np.asarray(tau_cmd, dtype=float))
    return inside_bounds(tau_cmd.min(axis=0), tau_cmd.max(axis=0), chi1, chi2)


def run_command_inside(metrics):
    """From a run's metrics (metrics.json): whether its command before the
    clip (tau_cmd) stayed inside its torque_bounds in every sample; None
    when the metrics have no command or no bounds."""
    bounds = metrics.get("torque_bounds")
    if bounds is None or "tau_cmd_min_per_joint" not in metrics:
        return None
    return inside_bounds(metrics["tau_cmd_min_per_joint"],
                         metrics["tau_cmd_max_per_joint"], bounds["lower"],
                         bounds["upper"])


# The paper's claims (Section IV-A): the max joint error (rad) over the
# three metric windows (10-60, 60-70, 70-120 s; by position for windows
# given in the config), and the workspace error (m, x y z) over the first.
JOINT_ERROR_CLAIMS_RAD = (1.2e-3, 4e-3, 1.2e-3)
WORKSPACE_ERROR_CLAIMS_M = (0.6e-3, 0.45e-3, 0.6e-3)
# The joint-error claims by the kind of a derived window
# (analysis/windows.py): steady (the settled start, the rest after a
# change) and the 10 s after a change.
CLAIM_BY_KIND = {"steady": JOINT_ERROR_CLAIMS_RAD[0],
                 "after_change": JOINT_ERROR_CLAIMS_RAD[1]}


def window_claims(windows):
    """The paper's joint-error claim (rad) of each metrics window, or None:
    by kind for a derived window, by position (JOINT_ERROR_CLAIMS_RAD) for
    one given in the config."""
    return [CLAIM_BY_KIND.get(w["kind"]) if "kind" in w else (
        JOINT_ERROR_CLAIMS_RAD[k] if k < len(JOINT_ERROR_CLAIMS_RAD)
        else None) for k, w in enumerate(windows)]


def claims_check(metrics, nu1, nu2, chi1, chi2):
    """The paper's claims (Section IV-A) against the measured metrics;
    the bounds are per joint (n numbers, or one)."""
    ws_limits = WORKSPACE_ERROR_CLAIMS_M
    rows = []
    windows = metrics["windows"]
    for entry, limit in zip(windows, window_claims(windows), strict=True):
        err = entry["max_abs_joint_error_rad"]
        if err is None or limit is None:
            continue
        value = max(err)
        rows.append({
            "claim": (
                f"joint error <= {limit:g} rad over "
                f"{entry['t0']:g}-{entry['t1']:g} s"
            ),
            "value": value,
            "pass": bool(value <= limit),
        })
    first = windows[0] if windows else {"max_abs_workspace_error_m": None}
    if first["max_abs_workspace_error_m"] is not None:
        for axis, value, limit in zip(
            "xyz", first["max_abs_workspace_error_m"], ws_limits, strict=False
        ):
            rows.append({
                "claim": (
                    f"workspace {axis} error < {limit * 1e3:g} mm over "
                    f"{first['t0']:g}-{first['t1']:g} s"
                ),
                "value": value,
                "pass": bool(value < limit),
            })
    # The command before the actuator clip: the applied torque is inside
    # the bounds whatever the controller asks (the clip sees to it).
    rows.append({
        "claim": f"commanded torque inside [{_bounds(chi1)}, "
                 f"{_bounds(chi2)}] N*m (before the actuator clip)",
        "value": [metrics["tau_cmd_min"], metrics["tau_cmd_max"]],
        "pass": inside_bounds(metrics["tau_cmd_min_per_joint"],
                              metrics["tau_cmd_max_per_joint"], chi1, chi2),
    })
    if "tau_star_min" in metrics:
        rows.append({
            "claim": f"tau_star inside [{_bounds(nu1)}, {_bounds(nu2)}] N*m",
            "value": [metrics["tau_star_min"], metrics["tau_star_max"]],
            "pass": inside_bounds(metrics["tau_star_min_per_joint"],
                            metrics["tau_star_max_per_joint"], nu1, nu2),
        })
    if metrics.get("weights_settle_time_s") is not None:
        value = metrics["weights_settle_time_s"]
        rows.append({
            "claim": "critic weights settle within about 10 s",
            "value": value,
            "pass": bool(value <= 12.0),
        })
    return rows


def parameter_metrics(log, theta0, schedule):
    """The estimator's figures: at the end of each segment of known load
    (the nominal theta0 times the schedule's factor), the relative error
    |theta_hat - theta| / |theta| and the error per parameter; the stack's
    smallest singular value at the end of the run.

    Args:
        log: a run's log with t, theta_hat, stack_sigma_min.
        theta0: the nominal parameters (the estimator's start).
        schedule: [(time, factor)] load changes (every parameter times
            factor from that time on).
    """
    t, th = log["t"], log["theta_hat"]
    theta0 = np.asarray(theta0, dtype=float)
    edges = [t[0]] + [s for s, _ in schedule if t[0] < s < t[-1]] + [t[-1]]
    factors = [1.0] + [f for s, f in schedule if t[0] < s < t[-1]]
    segments = []
    for a, b, f in zip(edges[:-1], edges[1:], factors, strict=True):
        k = int(np.searchsorted(t, b, side="left")) - 1 if b < t[-1] else (
            len(t) - 1)
        true = f * theta0
        err = th[k] - true
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.where(true != 0, np.abs(err) / np.abs(true), np.nan)
        segments.append({
            "t0": float(a), "t1": float(b), "load_factor": float(f),
            "parameter_error": float(np.linalg.norm(err)
                                     / np.linalg.norm(true)),
            "parameter_error_per_parameter": [
                None if not np.isfinite(x) else float(x) for x in rel],
        })
    return {
        "parameter_segments": segments,
        "stack_sigma_min": float(log["stack_sigma_min"][-1, 0]),
        "parameter_error_definition": (
            "|theta_hat - theta| / |theta| at the last log sample of each "
            "segment, theta = the nominal parameters times the segment's "
            "load factor"
        ),
    }
