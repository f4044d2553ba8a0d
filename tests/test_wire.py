"""The LCM protocol pieces alone: the arm's protocol, the station's command
gate, and the serve loop in one process (LCM's in-memory ``memq://``
transport), fed statuses built with Drake's own message classes."""

import numpy as np
import pytest
from drake import lcmt_iiwa_command, lcmt_iiwa_status, lcmt_panda_status

from chop_drake.configuration import ConfigError, load_config
from chop_drake.wire.controller_loop import ControllerProcess, ServeOptions
from chop_drake.wire.gate import CommandGate
from chop_drake.wire.protocol import message_utime, protocol_for
from chop_drake.wire.records import SampleLog

SCORBOT_ZOH = "variant: zoh\nduration: 1.0\n"


def test_protocol_per_arm():
    panda = protocol_for(load_config(data="robot: {name: panda}\n"
                                     "variant: zoh\nsample_period: 0.001\n"))
    assert (panda.kind, panda.n, panda.period) == ("panda", 7, 0.001)
    assert (panda.status_channel, panda.command_channel) == (
        "PANDA_STATUS", "PANDA_COMMAND")
    assert panda.status_type is lcmt_panda_status
    scorbot = protocol_for(load_config(data=SCORBOT_ZOH))
    assert (scorbot.kind, scorbot.n, scorbot.period) == ("iiwa", 3, 0.01)
    assert scorbot.status_channel == "IIWA_STATUS"


def test_protocol_rejects_a_sample_period_off_the_drivers_rate():
    with pytest.raises(ConfigError, match="sample_period: 0.001"):
        protocol_for(load_config(data="robot: {name: panda}\nvariant: zoh\n"
                                 "sample_period: 0.002\n"))


def test_message_utime_reads_the_encoded_field():
    m = lcmt_iiwa_status()
    m.utime = 123456789
    m.num_joints = 0
    assert message_utime(m.encode()) == 123456789


def _gate(timeout=0.03):
    return CommandGate([-1.0, -2.0], [1.0, 2.0], period=0.01,
                       timeout=timeout)


def test_gate_applies_an_on_time_command_and_rejects_bad_ones():
    gate = _gate()
    assert gate.offer(0, [0.5, -0.5], 0, on_time=True) == "on_time"
    assert gate.offer(0, [np.nan, 0.0], 0, on_time=True) == "rejected_nan"
    assert gate.offer(0, [1.5, 0.0], 0, on_time=True) == "rejected_bounds"
    assert gate.offer(0, [0.0], 0, on_time=True) == "rejected_malformed"
    assert gate.offer(20000, [0.0, 0.0], 0, on_time=True) == "future"
    tau, source = gate.decide(0, 0.0)
    assert source == "command" and list(tau) == [0.5, -0.5]
    assert gate.counts["rejected_nan"] == gate.counts["rejected_bounds"] == 1


def test_gate_holds_the_newest_then_brakes_after_the_timeout():
    gate = _gate(timeout=0.03)  # 3 samples of 10 ms
    gate.offer(0, [0.5, 0.5], 0, on_time=True)
    gate.decide(0, 0.0)
    # Samples 1 and 2 miss: the newest command is held.
    for k in (1, 2):
        tau, source = gate.decide(k, 0.01 * k)
        assert source == "held" and list(tau) == [0.5, 0.5]
    # Sample 3: three samples since the last command -> zero, brakes on.
    tau, source = gate.decide(3, 0.03)
    assert source == "timeout" and not tau.any() and gate.braked
    assert gate.events == [{"t": 0.03, "event": "timeout",
                            "last_command_t": 0.0}]
    # A late command does not release the brakes; an on-time one does.
    assert gate.offer(3 * 10000, [0.1, 0.1], 4, on_time=True) == "late"
    assert gate.decide(4, 0.04)[1] == "timeout"
    gate.offer(5 * 10000, [0.2, 0.2], 5, on_time=True)
    tau, source = gate.decide(5, 0.05)
    assert source == "command" and not gate.braked
    assert gate.events[-1] == {"t": 0.05, "event": "resumed"}
    assert gate.counts["held"] == 2 and gate.counts["timeout_samples"] == 2


def test_gate_rejects_a_timeout_shorter_than_a_period():
    with pytest.raises(ValueError, match="shorter than the period"):
        _gate(timeout=0.005)


class _FakeDriver:
    """Publishes Scorbot statuses on memq:// and collects the commands."""

    def __init__(self, process):
        self.process, self.commands = process, []
        process.lcm.Subscribe("IIWA_COMMAND", self._on_command)

    def _on_command(self, data):
        m = lcmt_iiwa_command.decode(data)
        self.commands.append((m.utime, list(m.joint_torque)))

    def status(self, k, q=(0.0, 0.5, -0.5), v=(0.0, 0.0, 0.0)):
        m = lcmt_iiwa_status()
        m.utime = k * 10000
        m.num_joints = 3
        m.joint_position_measured = list(q)
        m.joint_velocity_estimated = list(v)
        for name in ("joint_position_commanded", "joint_position_ipo",
                     "joint_torque_measured", "joint_torque_commanded",
                     "joint_torque_external"):
            setattr(m, name, [0.0] * 3)
        self.process.lcm.Publish("IIWA_STATUS", m.encode())
        self.process.lcm.HandleSubscriptions(0)
        t = self.process.answer(self.log)
        self.process.lcm.HandleSubscriptions(0)
        return t


@pytest.fixture(scope="module")
def scorbot_config():
    return load_config(data=SCORBOT_ZOH)


def _serve(config, **options):
    process = ControllerProcess(config, protocol_for(config),
                                ServeOptions(url="memq://", **options))
    driver = _FakeDriver(process)
    driver.log = SampleLog()
    return process, driver


def test_serve_answers_each_status_with_its_utime(scorbot_config):
    process, driver = _serve(scorbot_config)
    for k in range(5):
        assert driver.status(k) == pytest.approx(0.01 * k)
    assert [round(u / 10000) for u, _ in driver.commands] == list(range(5))
    tau = np.array([t for _, t in driver.commands])
    assert np.all(tau >= np.array(scorbot_config.chi1) - 1e-12)
    assert np.all(tau <= np.array(scorbot_config.chi2) + 1e-12)
    # The torques sent are the block's actuation, logged per sample.
    np.testing.assert_array_equal(driver.log.arrays()["tau"], tau)
    assert process.counts["answered"] == 5


def test_serve_repeats_drops_old_and_crosses_gaps(scorbot_config):
    process, driver = _serve(scorbot_config)
    for k in (0, 1, 1, 0, 4, 5):
        driver.status(k)
    c = process.counts
    assert (c["duplicates"], c["out_of_order"], c["gaps"],
            c["skipped_samples"], c["answered"]) == (1, 1, 1, 2, 4)
    utimes = [round(u / 10000) for u, _ in driver.commands]
    # One command per sample: not a second one for the repeat of status 1.
    assert utimes == [0, 1, 4, 5]


def test_serve_stops_on_a_non_finite_status(scorbot_config):
    process, driver = _serve(scorbot_config)
    driver.status(0)
    driver.status(1, q=(0.0, np.nan, 0.0))
    assert process.status == "bad_status"
    assert "t = 0.0100 s is not finite" in process.reason
    assert len(driver.commands) == 1  # nothing sent for the bad status


def test_serve_stops_beyond_its_velocity_limit(scorbot_config):
    process, driver = _serve(scorbot_config, max_velocity=2.0)
    driver.status(0)
    driver.status(1, v=(0.0, -2.5, 0.0))
    assert process.status == "velocity_limit"
    assert "joint 1 moves at -2.5 rad/s" in process.reason
    assert len(driver.commands) == 1


class _FakeController:
    """Answers the station's statuses on memq:// from a script: per sample
    k, the torques to send (None: no answer)."""

    def __init__(self, station, script):
        self.station, self.script = station, script
        station.lcm.Subscribe("IIWA_STATUS", self._on_status)

    def _on_status(self, data):
        k = round(message_utime(data) / 10000)
        tau = self.script(k)
        if tau is None:
            return
        m = lcmt_iiwa_command()
        m.utime = k * 10000
        m.num_joints = 0
        m.joint_position = []
        m.num_torques = len(tau)
        m.joint_torque = list(tau)
        self.station.lcm.Publish("IIWA_COMMAND", m.encode())


def test_station_refuses_bad_commands_holds_and_brakes():
    from chop_drake.wire.station import SOURCES, StationOptions, StationProcess

    config = load_config(data=SCORBOT_ZOH + "parameter_change: null\n")
    config.duration = 0.5
    station = StationProcess(config, protocol_for(config), StationOptions(
        url="memq://", realtime_rate=0.0, timing="lockstep",
        command_timeout=0.05, deadline=0.002))
    good = [0.1, 0.2, -0.1]

    def script(k):
        if k == 5:
            return [np.nan, 0.0, 0.0]
        if k == 6:
            return [0.1, 5.0, 0.0]  # beyond chi2 = 0.9
        if k == 7:
            return [0.1, 0.2]  # the wrong joint count
        if 20 <= k < 30:
            return None  # the controller is silent for 10 samples
        return good

    _FakeController(station, script)
    log = SampleLog()
    station.run(log)
    station.finish_status()
    record = station.record()
    c = record["commands"]
    assert (c["rejected_nan"], c["rejected_bounds"],
            c["rejected_malformed"]) == (1, 1, 1)
    source = [SOURCES[int(s)] for s in log.arrays()["source"]]
    tau = log.arrays()["tau"]
    # The refused samples hold the newest valid command.
    assert source[5:8] == ["held"] * 3
    np.testing.assert_array_equal(tau[5:8], [good] * 3)
    # Silent from 20: held for 4 samples; at 24 the newest (19) is 5
    # samples (the 0.05 s timeout) old -> brakes (zero torque) until the
    # on-time command of sample 30.
    assert source[20:24] == ["held"] * 4
    assert source[24:30] == ["timeout"] * 6 and not tau[24:30].any()
    held = log.arrays()["delta"][24:30]
    assert np.abs(held - held[0]).max() < 1e-12  # the joints held
    assert source[30] == "command"
    assert [e["event"] for e in record["events"]] == ["timeout", "resumed"]
    assert record["events"][0]["t"] == pytest.approx(0.24)
    assert record["events"][0]["last_command_t"] == pytest.approx(0.19)
    assert station.status == "ok"


def test_serve_refuses_a_clock_beyond_the_run(scorbot_config):
    process, driver = _serve(scorbot_config)
    # A driver stamping wall-clock time (2026, in microseconds).
    driver.status(178_000_000_000)
    assert process.status == "bad_clock"
    assert "beyond the run's duration 1 s" in process.reason
    assert driver.commands == []



@pytest.mark.parametrize("argv,message", [
    (["station", "--command-timeout", "0.001"],
     "--command-timeout 0.001 s is shorter than the status period 0.01 s"),
    (["serve", "--wait", "-1"], "--wait must be a finite number > 0"),
    (["serve", "--deadline", "nan"], "--deadline must be a finite number"),
    (["serve", "--max-velocity", "0"], "--max-velocity must be a finite"),
])
def test_bad_options_exit_2_naming_the_option(tmp_path, capsys, argv,
                                              message):
    from chop_drake.cli import main

    config = tmp_path / "c.yaml"
    config.write_text(SCORBOT_ZOH)
    code = main([argv[0], str(config), "--out", str(tmp_path / "out"),
                 *argv[1:]])
    assert code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()  # nothing half-written


def test_a_station_behind_its_own_clock_still_takes_what_has_come():
    """A station whose own tick runs past the next one (its plant slower
    than real time: here a rate of 1000) applies the commands that came
    meanwhile, and counts its own lateness, not a missed command. A tick
    counts as late once the clock is half a period (5 ms) behind: 2 s of
    200 ticks get there at 25 us of work per tick (0.2 s needed 250 us,
    which a fast machine's tick does not take)."""
    from chop_drake.wire.station import SOURCES, StationOptions, StationProcess

    config = load_config(data=SCORBOT_ZOH + "parameter_change: null\n")
    config.duration = 2.0
    station = StationProcess(config, protocol_for(config), StationOptions(
        url="memq://", realtime_rate=1000.0, timing="realtime"))
    _FakeController(station, lambda k: [0.1, 0.2, -0.1])
    log = SampleLog()
    station.run(log)
    source = [SOURCES[int(s)] for s in log.arrays()["source"]]
    assert source[0] == "start" and set(source[1:]) == {"command"}
    assert station.record()["deadlines"]["missed"] == 0
    assert station.late_statuses > 0


def test_the_handshake_takes_a_first_answer_later_than_a_period():
    """A controller's first step can take longer than a period (compiling
    or loading its kernels), and it answers each status once: the repeats
    of t = 0 get no second answer. The station starts on that late first
    answer instead of waiting for an on-time one that never comes."""
    import time

    from chop_drake.wire.station import SOURCES, StationOptions, StationProcess

    config = load_config(data=SCORBOT_ZOH + "parameter_change: null\n")
    config.duration = 0.1
    station = StationProcess(config, protocol_for(config), StationOptions(
        url="memq://", realtime_rate=0.0, timing="lockstep", wait=1.0))
    answered = set()

    def script(k):
        if k in answered:
            return None  # a repeat: answered already
        answered.add(k)
        if k == 0:
            time.sleep(0.015)  # 1.5 periods
        return [0.1, 0.2, -0.1]

    _FakeController(station, script)
    log = SampleLog()
    station.run(log)
    assert station.status == "ok", station.reason
    source = [SOURCES[int(s)] for s in log.arrays()["source"]]
    assert source == ["command"] * 10


def _cubic_motion(k):
    """Sample k of a motion cubic in time (q, v): what the bridge across
    a gap reproduces exactly."""
    t = 0.01 * k
    a = np.array([0.02, -0.03, 0.04])
    q = np.array([0.0, 0.5, -0.5]) + a * t + 3 * a * t**2 - 5 * a * t**3
    v = a + 6 * a * t - 15 * a * t**2
    return q, v


def test_hermite_bridge_is_exact_for_a_cubic_and_meets_both_ends():
    from chop_drake.wire.gap_bridge import hermite_bridge

    x = [np.concatenate(_cubic_motion(k)) for k in range(8)]
    for j in range(3, 7):
        np.testing.assert_allclose(
            hermite_bridge(x[2], x[7], 3, 0.05, 0.01 * (j - 2)), x[j],
            rtol=0, atol=1e-14)
    np.testing.assert_array_equal(hermite_bridge(x[2], x[7], 3, 0.05, 0.0),
                                  x[2])
    with pytest.raises(ValueError, match="a gap of 0.0 s"):
        hermite_bridge(x[2], x[7], 3, 0.0, 0.0)


def test_serve_steps_through_a_gap_as_if_the_statuses_had_come():
    """Statuses 150 and 151 lost, with the delay compensated (the block
    remembers its commands): serve, fed the closed loop's own states from
    the single-process run, steps its controller through the gap on the
    bridged states, and its commands after the gap stay within 1e-4 N m
    of a serve that got every status (1.2e-5 measured). Crossing the gap
    on a status it did not get is off by 0.07 N m, which made a 2.8e-4
    rad transient on the arm."""
    from chop_drake.simulation import simulate

    text = ("variant: zoh\nduration: 1.7\nparameter_change: null\n"
            "hardware: {delay_samples: 1, delay_compensation: true}\n")
    log = simulate(load_config(data=text)).log
    assert np.allclose(log["t"][:171], 0.01 * np.arange(171), atol=1e-12)
    config = load_config(data=text)
    full, full_driver = _serve(config)
    gap, gap_driver = _serve(config)
    for k in range(160):
        status = log["delta"][k], log["psi"][k]
        full_driver.status(k, *status)
        if k not in (150, 151):
            gap_driver.status(k, *status)
    assert gap.counts["gaps"] == 1 and gap.counts["skipped_samples"] == 2
    sent = {round(u / 10000): tau for u, tau in gap_driver.commands}
    assert len(sent) == 158 and 150 not in sent and 151 not in sent
    after = np.array([tau for u, tau in full_driver.commands
                      if round(u / 10000) >= 152])
    np.testing.assert_allclose(
        [sent[k] for k in range(152, 160)], after, rtol=0, atol=1e-4)
