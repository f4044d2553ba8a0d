"""The counterparts of the paper's Figs. 4-13, from logged runs."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

JOINTS = ("1", "2", "3")


def _mark_change(ax, change_time):
    lo, hi = ax.get_xlim()
    if change_time is not None and change_time <= hi:
        ax.axvline(change_time, color="k", ls=":", lw=0.8,
                   label="load change")


def _per_joint(runs, key, ylabel, title, path, change_time, ref=None,
               transform=None, logy=False):
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for j, ax in enumerate(axes):
        if ref is not None:
            name0 = next(iter(runs))
            log = runs[name0]
            ax.plot(log["t"], log[ref][:, j], "k--", lw=1, label="reference")
        for name, log in runs.items():
            y = log[key][:, j] if transform is None else transform(log)[:, j]
            if logy:
                ax.semilogy(log["t"], np.abs(y) + 1e-12, lw=0.9, label=name)
            else:
                ax.plot(log["t"], y, lw=0.9, label=name)
        _mark_change(ax, change_time)
        ax.set_ylabel(f"{ylabel} {JOINTS[j]}")
        ax.grid(alpha=0.3)
    axes[0].set_title(title)
    axes[0].legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _joint_error(log):
    return log["delta"] - log["delta_ref"]


def _velocity_error(log):
    return log["psi"] - log["delta_ref_dot"]


def _workspace(log):
    return log["p"]


def _workspace_error(log):
    return log["p"] - log["p_desired"]


def write_figures(runs, out, change_time=None, choc_name=None):
    """Writes fig04..fig13 PNGs into ``out``; returns the file names.

    Args:
        runs: {label: log dict} (labels appear in legends).
        out: a pathlib.Path folder.
        change_time: the load-change time to mark (s), or None.
        choc_name: the label of the CHOC run used for Figs. 4 and 12.
    """
    names = []
    out.mkdir(parents=True, exist_ok=True)
    prefix = "" if out.name != "variants" else "variants/"

    def save(name):
        names.append(prefix + name)
        return out / name

    choc = runs[choc_name] if choc_name else None
    if choc is not None and "weights" in choc:
        fig, ax = plt.subplots(figsize=(8, 4))
        ax.plot(choc["t"], choc["weights"], lw=0.8)
        ax.set_yscale("symlog", linthresh=1e-2)
        _mark_change(ax, change_time)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("critic weight w_k (symlog)")
        ax.set_title(f"Fig. 4: critic weights ({choc_name})")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(save("fig04_weights.png"), dpi=110)
        plt.close(fig)
    _per_joint(runs, "delta", "delta (rad)", "Fig. 5: joint positions",
               save("fig05_joint_positions.png"), change_time,
               ref="delta_ref")
    _per_joint(runs, "psi", "psi (rad/s)", "Fig. 6: joint velocities",
               save("fig06_joint_velocities.png"), change_time,
               ref="delta_ref_dot")
    _per_joint(runs, None, "|e_delta| (rad)",
               "Fig. 7: joint position errors (log scale)",
               save("fig07_joint_errors.png"), change_time,
               transform=_joint_error, logy=True)
    _per_joint(runs, None, "|e_psi| (rad/s)",
               "Fig. 8: joint velocity errors (log scale)",
               save("fig08_velocity_errors.png"), change_time,
               transform=_velocity_error, logy=True)
    _per_joint(runs, None, "P (m)", "Fig. 9: workspace position x, y, z",
               save("fig09_workspace.png"), change_time, ref="p_desired",
               transform=_workspace)
    _per_joint(runs, None, "|e_P| (m)",
               "Fig. 10: workspace errors x, y, z (log scale)",
               save("fig10_workspace_errors.png"), change_time,
               transform=_workspace_error, logy=True)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    for ax, (t0, t1, label) in zip(
        axes, [(0.0, 10.0, "during learning (0-10 s)"),
               (10.0, np.inf, "after convergence (t > 10 s)")], strict=False
    ):
        first = next(iter(runs.values()))
        m = (first["t"] >= t0) & (first["t"] <= t1)
        ax.plot(first["p_desired"][m, 0], first["p_desired"][m, 1], "k--",
                lw=1, label="desired")
        for name, log in runs.items():
            m = (log["t"] >= t0) & (log["t"] <= t1)
            p = _workspace(log)[m]
            ax.plot(p[:, 0], p[:, 1], lw=0.9, label=name)
        ax.set_title(f"Fig. 11: point P {label}")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.axis("equal")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(save("fig11_path_xy.png"), dpi=110)
    plt.close(fig)
    with_star = {k: v for k, v in runs.items() if "tau_star" in v}
    if with_star:
        _per_joint(with_star, "tau_star", "tau* (N*m)",
                   "Fig. 12: optimal control inputs tau*",
                   save("fig12_tau_star.png"), change_time)
    _per_joint(runs, "tau", "tau (N*m)",
               "Fig. 13: applied torques (after the [chi1, chi2] clip)",
               save("fig13_torques.png"), change_time)
    return names


def write_learning_curves(curves, path, change_time=None):
    """Bellman error, weight norm and distance to the Riccati weights.

    Args:
        curves: {label: dict(t, bellman, weight_norm, riccati_distance)}.
    """
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for name, c in curves.items():
        axes[0].semilogy(c["t"], np.abs(c["bellman"]) + 1e-16, lw=0.9,
                         label=name)
        axes[1].plot(c["t"], c["weight_norm"], lw=0.9, label=name)
        axes[2].semilogy(c["t"], c["riccati_distance"] + 1e-16, lw=0.9,
                         label=name)
    axes[0].set_ylabel("rms Bellman error\n(normalized)")
    axes[1].set_ylabel("||w~|| (balanced)")
    axes[2].set_ylabel("||w~ - w~_ric||\n/ ||w~_ric||")
    for ax in axes:
        _mark_change(ax, change_time)
        ax.grid(alpha=0.3)
    axes[0].set_title("Learning curves: zero vs Riccati start")
    axes[0].legend(fontsize=7)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_parameter_figure(runs, path, schedule=()):
    """The estimate theta_hat of each parameter over its start (the
    nominal model) against the true load factor through the change.

    Args:
        runs: {label: log} of adaptive runs (logs with t, theta_hat).
        schedule: [(time, factor)] the plant's load changes.
    """
    fig, axes = plt.subplots(len(runs), 1, figsize=(8, 3.2 * len(runs)),
                             sharex=True, squeeze=False)
    for ax, (name, log) in zip(axes[:, 0], runs.items(), strict=True):
        t, th = log["t"], log["theta_hat"]
        nominal = th[0]
        keep = np.abs(nominal) > 1e-12
        ratio = th[:, keep] / nominal[keep]
        for i, k in enumerate(np.flatnonzero(keep)):
            ax.plot(t, ratio[:, i], lw=0.8, label=f"theta_{k + 1}")
        truth = np.ones_like(t)
        for s, f in schedule:
            truth[t >= s] = f
        ax.plot(t, truth, "k--", lw=1.5, label="true factor")
        for s, _ in schedule:
            _mark_change(ax, s)
        ax.set_ylabel("theta_hat / theta_nominal")
        ax.set_title(name, fontsize=9)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=6, ncol=5, loc="upper left")
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
