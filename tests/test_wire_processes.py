"""``chop-drake station`` and ``chop-drake serve`` as two processes over
LCM's UDP multicast on the loopback interface, at real time.

1. The Scorbot at 100 Hz: the station's log against the single-process
   zoh simulation of the same config, in lockstep (the torque of sample k
   over [t_k, t_k+1)) and in real time with the one-sample transport
   delay declared (``hardware.delay_samples: 1``: applied from t_k+1).
   With every command on time the runs agree to round-off; the tolerance
   is what one sample of delay changes (the single-process runs with
   ``delay_samples`` 1 and 0), halved: a missed deadline or two cannot
   fail the test, a station one sample off does.
2. (slow) The controller killed mid-run (SIGKILL) and restarted: the station
   engages the brakes (zero torque, joints held) within one command
   timeout, writes a log that says so, and tracks again after the restart.
"""

import json
import random
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm

from chop_drake.configuration import load_config
from chop_drake.simulation import simulate
from chop_drake.wire.protocol import message_utime


def _url():
    return f"udpm://239.255.76.67:{random.randint(7700, 7999)}?ttl=0"


def _start(command, config, out, url, *extra):
    return subprocess.Popen(
        [sys.executable, "-W", "ignore", "-m", "chop_drake.cli", command,
         str(config), "--lcm", url, "--out", str(out), "--quiet",
         "--wait", "60", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _finish(proc, timeout=120):
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    return proc.returncode, err


def _station_reaches(url, t, timeout):
    """Whether a status stamped t (s) or later appears on the bus within
    ``timeout`` s of wall time."""
    lcm, seen = DrakeLcm(url), []
    lcm.Subscribe("IIWA_STATUS", lambda data: seen.append(
        message_utime(data)))
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        lcm.HandleSubscriptions(50)
        if seen and max(seen) >= t * 1e6:
            return True
    return False


def _load(folder):
    metrics = json.loads((folder / "metrics.json").read_text())
    with np.load(folder / "log.npz") as data:
        log = {k: data[k] for k in data.files}
    return metrics, log


def _error(log, t0, t1):
    mask = (log["t"] >= t0 - 1e-9) & (log["t"] <= t1 + 1e-9)
    return np.abs(log["delta"][mask] - log["delta_ref"][mask]).max(axis=0)


SCORBOT = "variant: zoh\nduration: {duration}\nparameter_change: null\n"
# The one-sample transport delay declared: serve sends each command as
# computed, designed and compensated for the delay; the station (timing
# auto) applies it at the next tick.
DELAYED = "hardware: {delay_samples: 1, delay_compensation: true}\n"


@pytest.mark.parametrize("extra,timing", [("", "lockstep"),
                                          (DELAYED, "realtime")],
                         ids=["lockstep", "realtime"])
def test_two_processes_match_the_single_process_run(tmp_path, extra,
                                                     timing):
    text = SCORBOT.format(duration=4.0) + extra
    config = tmp_path / "scorbot.yaml"
    config.write_text(text)
    url = _url()
    station = _start("station", config, tmp_path / "station", url)
    serve = _start("serve", config, tmp_path / "serve", url)
    code_station, err_station = _finish(station)
    code_serve, err_serve = _finish(serve)
    assert (code_station, code_serve) == (0, 0), err_station + err_serve
    metrics, log = _load(tmp_path / "station")
    served, _ = _load(tmp_path / "serve")
    assert metrics["status"] == "ok" and served["status"] == "ok"
    assert metrics["timing"] == timing
    # Every sample was stepped: answered, or (a status lost or superseded
    # on a loaded machine: in a CI run twice as slow as usual, 1 and 4 of
    # the 401) bridged across the gap; the accuracy check below judges the
    # result. How fast serve answers is the bench's (chop-drake bench).
    statuses = served["statuses"]
    assert (served["deadlines"]["samples"] + statuses["skipped_samples"]
            >= 400), statuses
    assert served["deadlines"]["samples"] >= 360, statuses
    for key in ("median_us", "p99_us", "max_us"):
        assert served["latency"][key] > 0.0

    same = simulate(load_config(data=text)).log
    plain, delayed = (simulate(load_config(data=SCORBOT.format(
        duration=4.0) + f"hardware: {{delay_samples: {d}}}\n")).log
        for d in (0, 1))
    window = (1.0, 4.0)
    e_lcm, e_sim = _error(log, *window), _error(same, *window)
    # What one sample of delay does to the error, halved: a missed
    # deadline or two cannot fail the test, a station a sample off does.
    tolerance = 0.5 * np.abs(_error(delayed, *window)
                             - _error(plain, *window)).max()
    assert tolerance > 1e-6  # the delay is visible at all
    assert np.abs(e_lcm - e_sim).max() <= tolerance, (
        e_lcm, e_sim, metrics["deadlines"], metrics["commands"],
        metrics["late_statuses"])
    if metrics["deadlines"]["missed"] == 0:
        # Every command on time: the same torques, the same trajectory.
        idx = np.searchsorted(same["t"], log["t"] - 1e-9)
        np.testing.assert_allclose(log["delta"], same["delta"][idx],
                                   atol=1e-9)


@pytest.mark.slow
def test_station_brakes_when_the_controller_dies_and_resumes(tmp_path):
    config = tmp_path / "scorbot.yaml"
    config.write_text(SCORBOT.format(duration=12.0))
    url = _url()
    timeout = 0.05
    station = _start("station", config, tmp_path / "station", url,
                     "--command-timeout", str(timeout))
    first = _start("serve", config, tmp_path / "first", url)
    # The first controller starts, then answers until the station's
    # statuses (watched here) reach t = 2 s.
    assert _station_reaches(url, 2.0, timeout=90.0), "the station never ran"
    assert first.poll() is None and station.poll() is None
    first.send_signal(signal.SIGKILL)
    first.wait()
    second = _start("serve", config, tmp_path / "second", url)
    code_station, err = _finish(station)
    code_second, err2 = _finish(second)
    assert code_station == 0, err
    assert code_second == 0, err2
    metrics, log = _load(tmp_path / "station")
    events = metrics["events"]
    kinds = [e["event"] for e in events]
    assert kinds[:2] == ["timeout", "resumed"], events
    brake = events[0]
    # The brakes within one timeout (and a sample) of the last command.
    assert brake["t"] - brake["last_command_t"] <= timeout + 0.01 + 1e-9
    during = (log["t"] >= brake["t"]) & (log["t"] < events[1]["t"])
    assert during.sum() >= 10
    assert not log["tau"][during].any()  # zero torque
    assert np.all(log["source"][during] == 2)
    held = log["delta"][during]
    assert np.abs(held - held[0]).max() < 1e-9  # the joints held
    # Tracking again after the restart: the error shrinks to the end.
    t_resume = events[1]["t"]
    assert 12.0 - t_resume >= 3.0, "the restarted controller came too late"
    e_resume = _error(log, t_resume, t_resume + 0.2).max()
    e_end = _error(log, 11.0, 12.0).max()
    assert e_end < 0.25 * e_resume and e_end < 2e-2, (e_resume, e_end)


@pytest.mark.slow
def test_station_survives_a_burst_of_dropped_commands(tmp_path):
    config = tmp_path / "scorbot.yaml"
    config.write_text(SCORBOT.format(duration=4.0))
    url = _url()
    # 30 commands lost on the link from t = 2 s: 0.3 s at 100 Hz, beyond
    # the 0.05 s timeout.
    station = _start("station", config, tmp_path / "station", url,
                     "--drop-commands", "2.0", "30")
    serve = _start("serve", config, tmp_path / "serve", url)
    code_station, err = _finish(station)
    code_serve, err2 = _finish(serve)
    assert (code_station, code_serve) == (0, 0), err + err2
    metrics, log = _load(tmp_path / "station")
    assert metrics["commands"]["dropped_on_purpose"] == 30
    assert [e["event"] for e in metrics["events"]] == ["timeout", "resumed"]
    brake, resume = metrics["events"]
    assert 2.0 <= brake["t"] <= 2.0 + 0.05 + 0.02
    assert resume["t"] == pytest.approx(2.0 + 0.3, abs=0.03)
    assert metrics["status"] == "ok"

