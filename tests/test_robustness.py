"""Issue 7: clean stops at run time, results never corrupted, determinism,
and CHOC under each fault scenario."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from chop_drake.analysis.metrics import command_inside
from chop_drake.cli import main
from chop_drake.configuration import load_config
from chop_drake.simulation import simulate
from chop_drake.systems import disturbance

REPO = Path(__file__).resolve().parents[1]
FAST = "plant: {coulomb_epsilon: 0.01}\n"


def _config(data):
    return load_config(data=data)


def _nan_after(monkeypatch, t_bad, exc=None):
    """DisturbanceSource.value turns NaN (or raises ``exc``) from t_bad."""
    orig = disturbance.DisturbanceSource.value

    def bad(self, t, on=1.0):
        v = orig(self, t, on)
        if t >= t_bad:
            if exc is not None:
                raise exc
            return v * np.nan
        return v

    monkeypatch.setattr(disturbance.DisturbanceSource, "value", bad)


SHORT = (
    "duration: 2.0\nparameter_change: null\nwindows: [[0.0, 2.0]]\n"
    "disturbance: {kind: random}\n" + FAST
)


def _log_kept_to(result):
    t = result.log["t"]
    assert t[-1] <= result.t_stop + 1e-12
    assert result.t_stop - t[-1] <= 0.01 + 1e-9  # one log period
    assert np.all(np.isfinite(result.log["delta"]))


# -- 1. clean stops --------------------------------------------------------
def test_non_finite_state_stops_diverged(monkeypatch):
    """A NaN in the dynamics from t = 0.5 s; with fixed steps the state
    turns NaN: status diverged at 0.5 s, log kept up to there."""
    _nan_after(monkeypatch, 0.5)
    config = _config(
        SHORT + "simulator: {use_error_control: false, max_step_size: "
        "0.001}\n"
    )
    result = simulate(config)
    assert result.status == "diverged"
    assert "non-finite state" in result.reason
    assert 0.49 <= result.t_stop <= 0.51 < config.duration
    _log_kept_to(result)


@pytest.mark.parametrize("variant", ["continuous", "zoh"])
def test_non_finite_dynamics_with_error_control_stops(monkeypatch, variant):
    """The same NaN under the error-controlled RK3: the integrator keeps
    rejecting steps without throwing and the simulated time stops at 0.5 s
    (this hung for ever before the stall check). It must stop cleanly."""
    _nan_after(monkeypatch, 0.5)
    config = _config(SHORT + f"variant: {variant}\n")
    start = time.perf_counter()
    result = simulate(config)
    assert time.perf_counter() - start < 30.0
    assert result.status in ("integrator_failure", "diverged")
    assert "stalled" in result.reason
    assert 0.49 <= result.t_stop <= 0.5
    _log_kept_to(result)


@pytest.mark.parametrize("variant", ["continuous", "zoh"])
def test_weight_norm_above_max_stops_at_t0(variant):
    config = _config(
        "duration: 2.0\nmax_weight_norm: 1.0e-3\ninitial_weights: riccati\n"
        f"parameter_change: null\nwindows: [[0.0, 2.0]]\nvariant: {variant}\n"
        + FAST
    )
    result = simulate(config)
    assert result.status == "diverged"
    assert result.t_stop == 0.0
    assert "max_weight_norm" in result.reason
    assert result.log["t"].tolist() == [0.0]


def test_integrator_failure_from_a_huge_learning_rate():
    config = _config(
        "duration: 2.0\nparameter_change: null\nwindows: [[0.0, 2.0]]\n"
        "choc: {learning: paper, alpha: 1.0e12}\n" + FAST
    )
    result = simulate(config)
    assert result.status == "integrator_failure"
    assert "step" in result.reason and "minimum" in result.reason
    assert result.t_stop < config.duration
    _log_kept_to(result)


def test_integrator_failure_from_a_raising_system(monkeypatch):
    _nan_after(monkeypatch, 0.3, exc=RuntimeError("boom in tau_d"))
    config = _config(SHORT)
    result = simulate(config)
    assert result.status == "integrator_failure"
    assert "boom in tau_d" in result.reason
    assert 0.29 <= result.t_stop <= 0.3
    _log_kept_to(result)


def _write_yaml(tmp_path, text, name="c.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _cli(args, **kw):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.Popen(
        [sys.executable, "-W", "ignore", "-m", "chop_drake.cli", *args],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        **kw,
    )


def _load_run(folder):
    metrics = json.loads((folder / "metrics.json").read_text())
    with np.load(folder / "log.npz") as log:
        t = log["t"]
    return metrics, t


LONG = (
    "duration: 120.0\nparameter_change: null\nwindows: [[0.0, 120.0]]\n"
    + FAST
)


def _wait_for_simulation(proc, timeout=120.0):
    """Reads stderr until the first progress line: the simulation runs.

    (Building the diagram can take seconds: a cold numba cache compiles the
    CHOC kernel first. A SIGINT before the run starts writes nothing.)
    """
    start = time.time()
    seen = []
    while time.time() - start < timeout:
        line = proc.stderr.readline()
        seen.append(line)
        if "t =" in line:
            return "".join(seen)
        assert line or proc.poll() is None, "".join(seen)
    raise AssertionError("no progress within the timeout: " + "".join(seen))


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_writes_the_interrupted_run(tmp_path, sig):
    """Ctrl-C, or the SIGTERM of kill, timeout or a batch system: the run
    stops at the next step and writes what it ran, naming the signal."""
    cfg = _write_yaml(tmp_path, LONG)
    out = tmp_path / "run"
    proc = _cli(["simulate", str(cfg), "--out", str(out)])
    early = _wait_for_simulation(proc)
    time.sleep(1.0)
    proc.send_signal(getattr(signal, sig))
    stdout, stderr = proc.communicate(timeout=60)
    stderr = early + stderr
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert "interrupted" in stderr
    metrics, t = _load_run(out)
    assert metrics["status"] == "interrupted"
    assert sig in metrics["reason"]
    assert 0.0 < metrics["t_stop"] < 120.0
    assert abs(t[-1] - metrics["t_stop"]) <= 0.01 + 1e-9
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


# -- 2. results never corrupted ----------------------------------------------
def _quick_run(tmp_path, out, *extra):
    cfg = _write_yaml(tmp_path, "duration: 0.05\nwindows: [[0.0, 0.05]]\n"
                      + FAST, "quick.yaml")
    return main(["simulate", str(cfg), "--out", str(out), "--quiet", *extra])


def test_non_empty_output_is_kept_without_force(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "precious.txt").write_text("keep me")
    assert _quick_run(tmp_path, out) == 2
    err = capsys.readouterr().err
    assert "not empty" in err and "--force" in err
    assert [p.name for p in out.iterdir()] == ["precious.txt"]
    assert (out / "precious.txt").read_text() == "keep me"


def test_force_replaces_the_output(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "precious.txt").write_text("old")
    assert _quick_run(tmp_path, out, "--force") == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "log.npz", "metrics.json"
    ]
    metrics, t = _load_run(out)
    assert metrics["status"] == "ok" and t[-1] == metrics["t_stop"]


def test_sigkill_leaves_the_previous_complete_run(tmp_path):
    out = tmp_path / "run"
    assert _quick_run(tmp_path, out) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    cfg = _write_yaml(tmp_path, LONG)
    proc = _cli(["simulate", str(cfg), "--out", str(out), "--force"])
    _wait_for_simulation(proc)
    proc.kill()
    proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    # The destination is the previous complete run, byte for byte; its two
    # files belong together.
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    metrics, t = _load_run(out)
    assert t[-1] == metrics["t_stop"] == 0.05
    # A killed run can leave only its hidden temporary sibling.
    for p in tmp_path.iterdir():
        assert p.name in ("run", "quick.yaml", "c.yaml") or p.name.startswith(
            ".run.tmp-"
        )


def test_sigkill_without_a_previous_run_leaves_no_destination(tmp_path):
    out = tmp_path / "run"
    cfg = _write_yaml(tmp_path, LONG)
    proc = _cli(["simulate", str(cfg), "--out", str(out)])
    _wait_for_simulation(proc)
    proc.kill()
    proc.communicate(timeout=30)
    assert not out.exists()


# -- 3. determinism ---------------------------------------------------------
TIMING_KEYS = ("wall_time_s",)


def test_same_config_and_seed_are_bit_identical(tmp_path):
    cfg = _write_yaml(tmp_path, (
        "duration: 1.0\nparameter_change: null\nwindows: [[0.0, 1.0]]\n"
        "disturbance: {kind: random, amplitude: [0.05, 0.05, 0.05], "
        "seed: 3}\n" + FAST
    ))
    runs = []
    for name in ("a", "b"):
        out = tmp_path / name
        assert main(["simulate", str(cfg), "--out", str(out),
                     "--quiet"]) == 0
        metrics = json.loads((out / "metrics.json").read_text())
        for key in TIMING_KEYS:
            metrics.pop(key)
        with np.load(out / "log.npz") as log:
            arrays = {k: log[k].tobytes() for k in log.files}
        runs.append((json.dumps(metrics, sort_keys=True), arrays))
    assert runs[0][0] == runs[1][0]
    assert runs[0][1] == runs[1][1]


# -- 4. fault scenarios -----------------------------------------------------
BASE = (
    "duration: 4.0\nplant: {coulomb_epsilon: 0.01}\n"
    "windows: [[1.0, 1.5], [1.5, 4.0], [3.0, 4.0]]\n"
)
# name -> (overrides, fault time, bound on max |e| over [3, 4] s). The
# bounds are ~5x the measured figures (docstring of each).
FAULT_CASES = {
    # Joint 1 at 30 % capacity from 0.5 s, while the start transient still
    # needs ~0.45 N*m there: measured 2.0e-8 rad in [3, 4] s.
    "actuator_fault": (
        "parameter_change: null\n"
        "actuator_fault: {joint: 1, time: 0.5, capacity: 0.3}\n", 0.5, 1e-6,
    ),
    # 10 samples (0.1 s) of held encoder position at 1.5 s (zoh): measured
    # 3.6e-3 rad in [3, 4] s (the zoh variant's own tracking floor).
    "encoder_dropout": (
        "parameter_change: null\nvariant: zoh\n"
        "hardware: {encoder_dropout: {time: 1.5, samples: 10}}\n", 1.5,
        2e-2,
    ),
    # sigma_1..13 x 1.5 at 1.5 s: measured 1.5e-4 rad in [3, 4] s.
    "payload_step": ("parameter_change: {time: 1.5, factor: 1.5}\n", 1.5,
                     1e-3),
    # A 0.05 N*m step on every joint at 1.5 s: measured 3.5e-4 rad.
    "disturbance_step": (
        "parameter_change: null\n"
        "disturbance: {kind: step, amplitude: [0.05, 0.05, 0.05], "
        "step_time: 1.5}\n", 1.5, 2e-3,
    ),
}


@pytest.mark.parametrize("name", list(FAULT_CASES))
def test_choc_stays_bounded_under_fault(name):
    overrides, t_fault, bound = FAULT_CASES[name]
    config = _config(BASE + overrides)
    result = simulate(config)
    assert result.status == "ok", result.reason
    log = result.log
    err = np.abs(log["delta"] - log["delta_ref"])
    assert np.all(np.isfinite(err))
    # Bounded: never worse than the start transient (0.83 rad, from the
    # 0.01 rad initial state to the circle), and back near the circle.
    assert err.max() < 1.0
    late = max(result.metrics["windows"][2]["max_abs_joint_error_rad"])
    assert late < bound, late
    # The command before the actuator clip (log["tau"] is after the clip
    # and the fault) stays inside [chi1, chi2], to BOUND_TOLERANCE_NM
    # (1e-12 N*m); measured, it comes no closer than 0.32 N*m to a bound.
    tau, cmd = log["tau"], log["tau_cmd"]
    assert command_inside(cmd, config.chi1, config.chi2), (
        cmd.min(0), cmd.max(0))
    f = config.actuator_fault
    if f is not None:
        # The log sample at the fault time itself precedes the fault's
        # discrete update (Drake publishes before updating).
        after = log["t"] > f.time
        j = f.joint
        lo, hi = config.chi1[j], config.chi2[j]
        # The faulted joint receives its command (before the fault) and
        # then its command clipped to the reduced capacity; the other
        # joints their command.
        np.testing.assert_array_equal(tau[~after, j], cmd[~after, j])
        np.testing.assert_array_equal(
            tau[after, j], np.clip(cmd[after, j], f.capacity * lo,
                                   f.capacity * hi))
        others = np.arange(tau.shape[1]) != j
        np.testing.assert_array_equal(tau[:, others], cmd[:, others])
        # The fault binds: the command asked for more than the capacity.
        assert cmd[after, j].max() > f.capacity * hi


def test_fault_report_table():
    from chop_drake.studies.soak import fault_config, fault_figures, fault_table

    config = fault_config("actuator_fault", 2.0, extra=FAST)
    assert config.actuator_fault.time == 1.0
    assert config.windows == [[0.5, 1.0], [1.0, 2.0]]
    result = simulate(config)
    row = fault_figures(config, result, "actuator_fault")
    table = fault_table([row])
    assert "| actuator_fault | ok |" in table
    assert row["faulted_joint_tau_after"] is not None


@pytest.mark.slow
def test_soak_200s():
    from chop_drake.studies.soak import run_soak

    result, summary = run_soak(200.0, change_period=100.0)
    assert summary["status"] == "ok", summary["reason"]
    assert summary["finite"] and summary["command_inside_bounds"]
    assert summary["changes"] == [(100.0, 2.0)]
    # After the start transient, every segment tracks within 5 mrad.
    for seg in summary["segments"]:
        assert seg["max_abs_joint_error_settled_rad"] < 5e-3, seg


def test_weight_norm_growing_past_max_stops_zoh():
    # The zoh weights are checked once per sample: learning from zero
    # crosses half the Riccati weights' norm after t = 0, and the run stops
    # at the first step after that sample.
    from chop_drake.diagram import make_law
    from chop_drake.systems.arms.registry import make_model

    probe = _config("variant: zoh\nparameter_change: null\n" + FAST)
    law = make_law(probe, make_model(probe.robot))
    w0 = float(np.linalg.norm(law.initial_weights("riccati")))
    config = _config(
        f"duration: 2.0\nvariant: zoh\nmax_weight_norm: {0.5 * w0!r}\n"
        "initial_weights: zero\nparameter_change: null\n"
        "windows: [[0.0, 2.0]]\n" + FAST
    )
    result = simulate(config)
    assert result.status == "diverged", result.reason
    assert "max_weight_norm" in result.reason
    assert 0.0 < result.t_stop < 2.0
    _log_kept_to(result)
