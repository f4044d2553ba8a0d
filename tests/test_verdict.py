"""The verdict of a run (status lost_tracking, the CLI's exit code 1 and its
line, stop_on_lost_tracking), the metric windows derived from the scenario,
and the config errors that name the user's own field.

The dead actuator: the Scorbot on a faster circle of its own (angular
frequency 1 rad/s, so that the shoulder needs more than a twentieth of its
torque) with ``actuator_fault: {joint: 1, capacity: 0.05}`` at 1.5 s; a
4 s run (about 2 s of wall time) judged from ``settling_time: 1.2``; and the
paper's circle with the default verdict start (10 s)."""

import contextlib
import io
import json
import re

import numpy as np
import pytest

from chop_drake.analysis.metrics import window_claims
from chop_drake.analysis.windows import metric_windows, scenario_changes
from chop_drake.cli import load_with_duration, main
from chop_drake.configuration import ConfigError, load_config
from chop_drake.simulation import simulate
from chop_drake.studies.campaign.results import claims_met

HEALTHY = """
duration: 4.0
parameter_change: null
trajectory: {angular_frequency: 1.0}
settling_time: 1.2
"""
DEAD = HEALTHY + "actuator_fault: {joint: 1, time: 1.5, capacity: 0.05}\n"


def _error(log):
    return np.abs(log["delta"] - log["delta_ref"])


@pytest.fixture(scope="module")
def dead_run(tmp_path_factory):
    """``chop-drake simulate`` of DEAD: (exit code, stdout, stderr,
    metrics.json, log.npz)."""
    folder = tmp_path_factory.mktemp("dead")
    config = folder / "dead.yaml"
    config.write_text(DEAD)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["simulate", str(config), "--out", str(folder / "run"),
                     "--quiet"])
    metrics = json.loads((folder / "run" / "metrics.json").read_text())
    log = dict(np.load(folder / "run" / "log.npz"))
    return code, out.getvalue(), err.getvalue(), metrics, log


def test_dead_actuator_loses_its_joint_exit_1_with_one_line(dead_run):
    code, stdout, stderr, metrics, log = dead_run
    assert code == 1
    assert metrics["status"] == "lost_tracking"
    lost = metrics["tracking"]["lost"]
    assert (lost["joint"], lost["name"]) == (1, "shoulder")
    # The shoulder, capped at 0.05 of its torque from 1.5 s, falls 0.1 rad
    # behind about 1.1 s later; the run goes on to its end.
    assert 2.3 < lost["time_s"] < 2.9
    assert 0.1 < lost["error_rad"] < 0.105
    assert metrics["t_stop"] == 4.0
    # The same crossing read back from the log (10 ms samples).
    err = _error(log)
    t = log["t"]
    judged = metrics["tracking"]["judged_from_s"]
    assert judged == 1.2
    k = np.nonzero((t >= judged) & (err.max(axis=1) > 0.1))[0][0]
    assert abs(t[k] - lost["time_s"]) <= 0.011
    assert int(np.argmax(err[k])) == 1
    lines = stderr.strip().splitlines()
    assert len(lines) == 1
    assert re.fullmatch(
        r"chop-drake: lost tracking: joint 1 \(shoulder\) \|delta - "
        r"delta_ref\| = 0\.10\d* rad > max_tracking_error = 0\.1 rad at "
        rf"t = {lost['time_s']:.4f} s", lines[0]), lines[0]
    assert "status: lost_tracking" in stdout
    assert f"lost tracking: joint 1 (shoulder), {lost['error_rad']:.4g} " \
           f"rad at t = {lost['time_s']:.4f} s" in stdout


def test_the_same_run_without_the_fault_is_ok():
    result = simulate(load_config(data=HEALTHY))
    assert result.status == "ok", result.reason
    tracking = result.metrics["tracking"]
    assert tracking["lost"] is None and tracking["judged_from_s"] == 1.2
    # The start transient (0.83 rad at t = 0) is over by 1.2 s.
    t, err = result.log["t"], _error(result.log)
    assert err[t >= 1.2].max() <= 0.1
    assert err[t >= 1.5].max() < 1e-6
    assert err[t <= 0.4].max() > 0.3


def test_the_default_verdict_starts_at_10_s():
    """The paper's circle, the shoulder at 0.05 of its torque from 1.5 s:
    its error grows by about 0.01 rad/s and passes 0.1 rad after 10 s."""
    result = simulate(load_config(data=(
        "duration: 12.0\nparameter_change: null\n"
        "actuator_fault: {joint: 1, time: 1.5, capacity: 0.05}")))
    assert result.status == "lost_tracking"
    tracking = result.metrics["tracking"]
    assert tracking["judged_from_s"] == 10.0
    lost = tracking["lost"]
    assert lost["joint"] == 1 and 10.0 < lost["time_s"] < 10.6
    t, err = result.log["t"], _error(result.log)
    # Within the bound until 10 s, but already losing the joint.
    assert 0.08 < err[(t >= 9.0) & (t <= 10.0), 1].max() <= 0.1


def test_stop_on_lost_tracking_stops_there_and_writes_the_run(dead_run,
                                                              tmp_path):
    lost = dead_run[3]["tracking"]["lost"]
    config = tmp_path / "stop.yaml"
    config.write_text(DEAD + "stop_on_lost_tracking: true\n")
    assert main(["simulate", str(config), "--out", str(tmp_path / "run"),
                 "--quiet"]) == 1
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    log = np.load(tmp_path / "run" / "log.npz")
    assert metrics["status"] == "lost_tracking"
    # It stops at the step where the full run lost the joint.
    assert metrics["tracking"]["lost"] == lost
    assert metrics["t_stop"] == lost["time_s"]
    assert "stopped there (stop_on_lost_tracking)" in metrics["reason"]
    assert lost["time_s"] - 0.011 < log["t"][-1] <= lost["time_s"]
    # The windows past the stop have no data.
    spans = [(w["t0"], w["t1"], w["max_abs_joint_error_rad"] is None)
             for w in metrics["windows"]]
    assert spans == [(1.2, 1.5, False), (1.5, 4.0, False)]


def test_a_short_run_in_its_start_transient_meets_only_the_start_bound():
    """1 s: the error is above 0.1 rad after 0.1 s (the windows' settling
    time) until about 0.94 s; unless settling_time is set, a run shorter
    than 10 s is judged only by the start bound, which a transient that
    closes its initial error meets."""
    data = "duration: 1.0\nparameter_change: null\n"
    result = simulate(load_config(data=data + "log_period: 0.05\n"))
    assert result.status == "ok"
    assert result.metrics["tracking"]["judged_from_s"] is None
    assert result.metrics["windows"][0]["t0"] == 0.1
    assert max(result.metrics["windows"][0]["max_abs_joint_error_rad"]) > 0.3
    strict = simulate(load_config(
        data=data + "log_period: 0.05\nsettling_time: 0.5\n"))
    assert strict.status == "lost_tracking"
    lost = strict.metrics["tracking"]["lost"]
    assert lost["time_s"] == pytest.approx(0.5, abs=0.011)
    assert lost["error_rad"] > 0.3


PLANAR_START = ("robot: {name: planar2}\nduration: 2.0\n"
                "parameter_change: null\n")


def test_the_start_bound_catches_a_joint_thrown_before_settling():
    """planar2 starts 0.01 rad off; its shoulder at 0.01 of its torque from
    0.5 s falls away long before the settled verdict (10 s) would look:
    the start bound (initial error + max_tracking_error) calls it lost, in
    a run of 2 s. Without the fault the same run stays ok."""
    healthy = simulate(load_config(data=PLANAR_START))
    assert healthy.status == "ok", healthy.reason
    e0 = _error(healthy.log)[0]
    tracking = healthy.metrics["tracking"]
    assert tracking["judged_from_s"] is None
    assert tracking["initial_error_rad"] == pytest.approx(e0, abs=1e-12)
    dead = simulate(load_config(data=PLANAR_START + (
        "actuator_fault: {joint: 0, time: 0.5, capacity: 0.01}\n")))
    assert dead.status == "lost_tracking"
    lost = dead.metrics["tracking"]["lost"]
    assert (lost["joint"], lost["phase"]) == (0, "start")
    assert lost["bound_rad"] == pytest.approx(e0[0] + 0.1)
    assert lost["error_rad"] > lost["bound_rad"]
    # The same crossing read back from the log (10 ms samples).
    t, err = dead.log["t"], _error(dead.log)
    k = np.nonzero(err[:, 0] > e0[0] + 0.1)[0][0]
    assert abs(t[k] - lost["time_s"]) <= 0.011
    assert "(the start bound, before t = 10 s)" in dead.reason


def test_a_campaign_carries_lost_tracking(dead_run, tmp_path):
    """results.csv, summary.md and the campaign's report: the lost run is
    not ok, misses the claims and heads the worst runs; it is a result
    (exit 0), like a diverged run."""
    from chop_drake.studies.campaign.cli import report
    from chop_drake.studies.campaign.design import design_from_configs
    from chop_drake.studies.campaign.engine import run_campaign
    from chop_drake.studies.campaign.results import read_results

    design = design_from_configs(["capacity"], [
        ({"capacity": 1.0}, load_config(data=HEALTHY)),
        ({"capacity": 0.05}, load_config(data=DEAD))])
    result = run_campaign(design, tmp_path / "c", workers=1, logs=False,
                          progress=False)
    rows = read_results(tmp_path / "c" / "results.csv")
    assert [r["status"] for r in rows] == ["ok", "lost_tracking"]
    assert rows[1]["reason"] == dead_run[3]["reason"]
    assert rows[1]["claims_met"] == "False"
    summary = (tmp_path / "c" / "summary.md").read_text()
    assert "2 of 2 runs finished: 1 lost_tracking, 1 ok." in summary
    assert "1 runs lost tracking" in summary
    worst = [line for line in summary.splitlines() if line.startswith("| [")]
    assert "lost_tracking (lost tracking: joint 1 (shoulder)" in worst[0]
    stream = io.StringIO()
    assert report(result, stream) == 0
    assert "(1 lost_tracking, 1 ok)" in stream.getvalue()


# -- windows ------------------------------------------------------------------
def _spans(windows):
    return [[w["t0"], w["t1"]] for w in windows]


def test_paper_scenario_windows_are_the_papers():
    windows = metric_windows(load_config(data=""))
    assert _spans(windows) == [[10.0, 60.0], [60.0, 70.0], [70.0, 120.0]]
    assert [w["kind"] for w in windows] == ["steady", "after_change",
                                            "steady"]
    assert window_claims(windows) == [1.2e-3, 4e-3, 1.2e-3]


def test_a_60_s_run_with_its_change_at_30_s():
    config = load_config(
        data="duration: 60.0\nparameter_change: {time: 30.0, factor: 0.5}")
    windows = metric_windows(config)
    assert _spans(windows) == [[10.0, 30.0], [30.0, 40.0], [40.0, 60.0]]
    assert windows[0]["derived_from"] == (
        "the settled start: from 10 s (the start's settling time) to "
        "parameter_change (load x0.5) at 30 s")
    assert windows[1]["derived_from"] == (
        "the 10 s after parameter_change (load x0.5) at 30 s")


def test_no_window_straddles_a_change():
    config = load_config(data=(
        "duration: 60.0\nparameter_change: {time: 30.0}\n"
        "actuator_fault: {time: 35.0, capacity: 0.5}\n"
        "disturbance: {kind: step, step_time: 5.0}"))
    changes = [t for t, _ in scenario_changes(config)]
    assert changes == [5.0, 30.0, 35.0]
    spans = _spans(metric_windows(config))
    # The step at 5 s falls in the start's settling: its 10 s window starts
    # at 10 s; the 10 s after the load change are cut by the fault at 35 s.
    assert spans == [[10.0, 15.0], [15.0, 30.0], [30.0, 35.0], [35.0, 45.0],
                     [45.0, 60.0]]
    for t0, t1 in spans:
        assert not any(t0 < c < t1 for c in changes)


def test_windows_of_a_short_run_and_windows_as_given():
    config = load_config(data="duration: 6.0\nparameter_change: {time: 3}")
    assert _spans(metric_windows(config)) == [[0.6, 3.0], [3.0, 6.0]]
    given = load_config(data="windows: [[1, 2], [5, 9]]")
    windows = metric_windows(given)
    assert _spans(windows) == [[1.0, 2.0], [5.0, 9.0]]
    assert windows[1]["derived_from"] == "windows[1] of the config"
    assert window_claims(windows) == [1.2e-3, 4e-3]


def test_metrics_json_windows_follow_the_run(tmp_path):
    """A 3 s run with a load change at 2 s: two windows, each one's error
    the log's own over its span, and claims judged by kind."""
    config = tmp_path / "c.yaml"
    config.write_text("duration: 3.0\nparameter_change: {time: 2.0, "
                      "factor: 2.0}\n")
    assert main(["simulate", str(config), "--out", str(tmp_path / "run"),
                 "--quiet"]) == 0
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    log = np.load(tmp_path / "run" / "log.npz")
    assert metrics["config"]["windows"] is None
    assert [(w["t0"], w["t1"], w["kind"]) for w in metrics["windows"]] == [
        (0.3, 2.0, "steady"), (2.0, 3.0, "after_change")]
    err = _error(log)
    for w in metrics["windows"]:
        mask = (log["t"] >= w["t0"]) & (log["t"] <= w["t1"])
        assert w["max_abs_joint_error_rad"] == err[mask].max(axis=0).tolist()
    # The start transient is still in the first window (0.3 s): its claim
    # (1.2e-3 rad) is missed.
    assert claims_met(metrics) is False
    assert claims_met(dict(metrics, windows=metrics["windows"][1:])) is True
    assert claims_met(dict(metrics, windows=metrics["windows"][1:],
                           status="lost_tracking")) is False


# -- errors that name the user's field ----------------------------------------
P2 = "robot: {name: planar2}\n"
FIELD_ERRORS = [
    # The start (plant.initial_state) is derived from the trajectory.
    (P2 + "trajectory: {frequency: [.nan, 0.5]}",
     r"^trajectory\.frequency\[0\] = nan: must be finite \(trajectory\."
     r"frequency: 2 numbers, one per joint of planar2\)"),
    (P2 + "trajectory: {center: [0.0, .inf]}",
     r"^trajectory\.center\[1\] = inf: must be finite"),
    (P2 + "trajectory: {phase: [.nan, 0.0]}",
     r"^trajectory\.phase\[0\] = nan"),
    (P2 + "trajectory: {frequency: [1.0e308, 0.5]}",
     r"^trajectory\.amplitude\[0\], trajectory\.frequency\[0\] = "
     r"\(0\.5, 1e\+308\): the reference .* must be finite"),
    ("trajectory: {kind: joint_sine, center: [0, 0, 0], amplitude: [0.1, "
     "0.1, 0.1], frequency: [0.1, .nan, 0.1]}",
     r"^trajectory\.frequency\[1\] = nan"),
    # A NaN circle centre on the PUMA used to reach Drake's
    # InverseKinematics (which aborts the process) while deriving the start.
    ("robot: {name: puma560}\ntrajectory: {kind: circle, center: [.nan, "
     "0.0, 0.7]}", r"^trajectory\.center\[0\] = nan"),
    # The torque bounds before the nu bounds and the disturbance derived
    # from them.
    (P2 + "chi1: .nan", r"^chi1\[0\] = nan: must be finite"),
    (P2 + "chi2: [6.0, .inf]\ndisturbance: {kind: sine}",
     r"^chi2\[1\] = inf"),
    # The Scorbot's default nu against a narrower chi1: the message says
    # where nu comes from.
    ("chi1: -0.05", r"^choc\.nu1, choc\.nu2 = .*chi = \[-0\.05, 0\.9\].*"
     r"null nu1, nu2 are the arm's: -0\.1, 0\.15 on the Scorbot"),
    ("settling_time: 200", r"^settling_time = 200\.0: must be a time in "
     r"\[0, duration = 120\) s"),
    ("max_tracking_error: 0", r"^max_tracking_error = 0\.0: must be"),
    ("max_tracking_error: .nan", r"^max_tracking_error = nan: must be"),
]


@pytest.mark.parametrize("data, message", FIELD_ERRORS)
def test_errors_name_the_users_field(data, message):
    with pytest.raises(ConfigError, match=message) as info:
        load_config(data=data)
    assert "plant.initial_state" not in str(info.value)


def test_a_duration_override_names_the_settling_time(tmp_path):
    config = tmp_path / "c.yaml"
    config.write_text("settling_time: 10.0\n")
    with pytest.raises(ConfigError, match=r"\(with --duration 5\): "
                       r"settling_time = 10\.0: must be a time in \[0, "
                       r"duration = 5\) s"):
        load_with_duration(str(config), 5.0)
