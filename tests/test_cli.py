"""Fuzzing the config loader and the CLI: every input is either a valid run
or a ConfigError / a clean message with exit code 2, never a traceback; a
document that loads is the config it says, its defaults filled as
documented."""

import dataclasses
import functools
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from chop_drake.cli import main
from chop_drake.configuration import ConfigError, load_config
from chop_drake.controllers.sampled.friction_band import (
    sampled_friction_band,
)
from chop_drake.systems.arms.registry import make_model
from chop_drake.systems.hardware import ActuatorFaultConfig, hardware_preset

REPO = Path(__file__).resolve().parents[1]


def _load(text):
    """load_config on ``text``: returns the Config or the ConfigError; any
    other exception fails the test. A Config must be what the document
    says (:func:`_check_became`)."""
    try:
        config = load_config(data=text)
    except ConfigError as e:
        assert str(e)
        return e
    _check_became(yaml.safe_load(text) or {}, config)
    return config


def _flat(value, path=()):
    """{path: value} of a document (its mappings) or a Config (its
    dataclasses and SimulatorConfig), down to the scalars and lists."""
    if isinstance(value, dict):
        items = value.items()
    elif dataclasses.is_dataclass(value):
        items = ((f.name, getattr(value, f.name))
                 for f in dataclasses.fields(value))
    elif hasattr(type(value), "__fields__"):  # Drake's SimulatorConfig
        items = ((f.name, getattr(value, f.name))
                 for f in type(value).__fields__)
    else:
        return {path: value}
    out = {}
    for key, item in items:
        out.update(_flat(item, path + (key,)))
    return out


# The Scorbot's defaults that follow another field, as documented
# (schema.py DEFAULT_ACCURACY, configuration/defaults.py): the integrator
# accuracy, adaptation.dead_zone and choc.friction_band follow the variant
# (friction_band: .inf in the paper preset; in zoh 0.05, or with
# friction_band_per_arm the arm's band at the start for its sample period:
# test_friction_band checks that rule by hand).
ACCURACY = {"continuous": 1e-4, "zoh": 1e-3}
DEAD_ZONE = {"continuous": 0.0, "zoh": 0.02}


def _documented_default(path, config, empty):
    """The default of the field at ``path`` of ``config`` when its document
    leaves it out or writes null: the empty document's (test_config checks
    those against the paper), except where it follows another field."""
    if path == ("simulator", "accuracy"):
        return ACCURACY[config.variant]
    if path == ("adaptation", "dead_zone"):
        return DEAD_ZONE[config.variant]
    if path == ("choc", "friction_band"):
        if config.choc.preset == "paper" or config.variant != "zoh":
            return math.inf
        if not config.choc.friction_band_per_arm:
            return 0.05
        model = make_model(config.robot)
        return sampled_friction_band(
            model, config.plant.initial_state[:model.n],
            config.sample_period)
    if path == ("choc", "loop_rate_poses"):
        # Along the reference where the limited loop (max_loop_rate) is
        # already beyond the sample period: 250 rad/s * T >= 1.
        rate = config.choc.max_loop_rate
        return ("reference" if config.variant == "zoh" and rate is not None
                and rate * config.sample_period >= 1.0 else "start")
    if path == ("disturbance", "amplitude"):
        # 2.5 % of the smaller bound magnitude, per joint.
        return [0.025 * min(-a, b) for a, b in zip(config.chi1, config.chi2,
                                                  strict=True)]
    if path in (("choc", "psi_nu1"), ("choc", "psi_nu2")):
        # The paper bounds psi* and tau* by the same nu.
        return getattr(config.choc, "nu" + path[1][-1])
    if path[0] == "hardware" and config.hardware.preset != "none":
        return _flat(hardware_preset(config.hardware.preset),
                     ("hardware",))[path]
    if path[0] == "actuator_fault" and len(path) > 1:  # default: null
        return _flat(ActuatorFaultConfig(), ("actuator_fault",))[path]
    return empty.get(path)  # None: a block written null


@functools.cache
def _empty():
    return _flat(load_config(data=""))


def _check_became(doc, config):
    """What a loaded document became: every value the document writes is
    the config's (:func:`_same`), and every field it leaves out or writes
    null is its documented default (:func:`_documented_default`)."""
    written = _flat(doc)
    loaded = _flat(config)
    empty = _empty()
    for path, value in written.items():
        assert path in loaded or (value in (None, {}) and path[0] in (
            "parameter_change", "actuator_fault")), (path, value)
        if value is not None and path in loaded:
            assert _same(value, loaded[path]), (path, value, loaded[path])
    for path, value in loaded.items():
        if written.get(path) is None:
            default = _documented_default(path, config, empty)
            if path == ("disturbance", "amplitude"):
                np.testing.assert_allclose(value, default, rtol=1e-15)
            else:
                assert _same(default, value), (path, default, value)


def _same(written, loaded):
    """Whether ``loaded`` is what ``written`` says: a number as that number
    (an integer as a float, a string such as "1e3" read as a number), one
    number for a per-joint list as that number for every joint, YAML 1.1's
    unquoted off/on (booleans) for a string as "off"/"on", "true"/"false"
    for a boolean as the boolean; lists item by item."""
    if isinstance(loaded, list):
        if not isinstance(written, list):
            written = [written]
        if len(written) == 1 and len(loaded) > 1:
            written = written * len(loaded)
        return len(written) == len(loaded) and all(
            map(_same, written, loaded))
    if isinstance(loaded, str):
        if isinstance(written, bool):
            written = "on" if written else "off"
        return loaded == written
    if isinstance(loaded, bool):
        return loaded == (written if isinstance(written, bool)
                          else written == "true")
    if isinstance(loaded, (int, float)):
        w = float(written)
        return float(loaded) == w or (math.isnan(w) and math.isnan(loaded))
    return loaded == written


NASTY = [
    "",
    "# only a comment\n",
    "\x00\x01\x02\xff\xfe",
    "\ufeffduration: 1",
    "- 1\n- 2\n",
    "[" * 200 + "]" * 200,
    "a:\n" + "".join("  " * i + f"k{i}:\n" for i in range(1, 60)),
    "duration: " + "9" * 400,
    "duration: 1e400",
    "duration: .nan",
    "duration: .inf",
    "duration: -.inf",
    "duration: -1",
    "duration: 0",
    "duration: 1e300",
    "duration: [1, 2]",
    "duration: {a: 1}",
    "duration: !!binary aGVsbG8=",
    "duration: null",
    "a: &a [*a]",
    "? [1, 2]\n: 3",
    "1: 2",
    "chi1: .nan",
    "chi2: .inf",
    "windows: [[.nan, 1]]",
    "windows: [[0, 1, 2]]",
    "windows: 5",
    "log_period: 1000",
    "log_period: 1e-300",
    "variant: zoh\nsample_period: 1e-300",
    "choc: {stack_size: 99999999999999999999999}",
    "choc: {K1: [.nan, 1, 1]}",
    "choc: {gn_regularization: .inf}",
    "choc: null",
    "choc: {preset: nope}",
    "disturbance: {kind: random, seed: -1}",
    "disturbance: {kind: random, seed: 99999999999999999999999}",
    "disturbance: {kind: step, step_time: .nan}",
    "actuator_fault: {time: .inf}",
    "actuator_fault: {joint: 1.5}",
    "hardware: {encoder_dropout: {time: .nan}}",
    "simulator: {start_time: 5}",
    "simulator: {start_time: .nan}",
    "simulator: {target_realtime_rate: .nan}",
    "simulator: {integration_scheme: nope}",
    "simulator: {use_error_control: false, max_step_size: 1e-300}",
    "variant: zoh\nsimulator: {use_error_control: false, max_step_size: "
    "0.003}",
    "trajectory: {angular_frequency: 1e300}",
    "initial_weights: [" + ", ".join(["1e400"] * 21) + "]",
    "initial_weights: 5",
]


@pytest.mark.parametrize("text", NASTY)
def test_nasty_documents_load_or_raise_config_error(text):
    _load(text)


@pytest.mark.parametrize(
    "text, field",
    [
        ("disturbance: {kind: random, seed: -1}", "disturbance.seed"),
        ("chi2: .inf", "chi2"),
        ("log_period: 1000", "log_period"),
        ("log_period: 1e-300", "log_period"),
        ("duration: 1e300", "log_period"),
        ("variant: zoh\nsample_period: 1e-300", "sample_period"),
        ("simulator: {start_time: 5}", "simulator.start_time"),
        ("simulator: {start_time: .nan}", "simulator.start_time"),
        ("simulator: {target_realtime_rate: .nan}",
         "simulator.target_realtime_rate"),
        ("simulator: {use_error_control: false, max_step_size: 1e-300}",
         "simulator.max_step_size"),
        ("actuator_fault: {time: .inf}", "actuator_fault.time"),
        ("choc: {gn_regularization: .inf}", "choc.gn_regularization"),
        ("trajectory: {angular_frequency: 1e300}",
         "trajectory.angular_frequency"),
        ("hardware: {encoder_dropout: {time: .inf}}",
         "hardware.encoder_dropout.time"),
    ],
)
def test_holes_found_by_the_fuzzer_are_rules(text, field):
    result = _load(text)
    assert isinstance(result, ConfigError), text
    assert field in str(result)


@pytest.mark.parametrize(
    "step, ok",
    [(0.01, True), (0.005, True), (0.001, True), (0.0025, True),
     (0.003, False), (0.02, False), (0.0099999, False)],
)
def test_zoh_sample_period_must_be_a_multiple_of_a_fixed_step(step, ok):
    text = (
        "variant: zoh\nsample_period: 0.01\nsimulator: {use_error_control: "
        f"false, max_step_size: {step}}}"
    )
    result = _load(text)
    assert isinstance(result, ConfigError) != ok, result
    if not ok:
        assert "multiple of max_step_size" in str(result)
    # With error control the integrator lands on the samples by itself.
    assert not isinstance(_load(text.replace("false", "true")), ConfigError)


# -- random text and random structure --------------------------------------
@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.text(max_size=200))
def test_random_text(text):
    _load(text)


KEYS = {
    "": ["duration", "controller", "variant", "sample_period", "chi1",
         "chi2", "log_period", "windows", "max_weight_norm",
         "initial_weights", "bogus"],
    "choc": ["K1", "R", "theta", "nu1", "nu2", "alpha", "rho", "learning",
             "stack_size", "tau_a_band", "bogus"],
    "plant": ["model", "coulomb_epsilon", "initial_state"],
    "disturbance": ["kind", "amplitude", "seed", "step_time", "bandwidth"],
    "simulator": ["integration_scheme", "max_step_size", "accuracy",
                  "use_error_control", "start_time"],
    "hardware": ["preset", "encoder_counts", "pwm_bits", "delay_samples"],
    "actuator_fault": ["joint", "time", "capacity"],
    "parameter_change": ["time", "factor"],
}
numbers = st.one_of(
    st.integers(-10**30, 10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e-300, 1e300, 0.5, 21, 22]),
)
scalars = st.one_of(
    numbers, st.booleans(), st.none(),
    st.sampled_from(["choc", "rac", "zoh", "paper", "random", "x", "",
                     "stm32", "runge_kutta3", "riccati", "1e3"]),
)
values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=7)
    | st.dictionaries(st.sampled_from(["a", "time", "kind"]), inner,
                      max_size=3),
    max_leaves=12,
)


@st.composite
def documents(draw):
    doc = {}
    for section, keys in KEYS.items():
        chosen = draw(st.lists(st.sampled_from(keys), max_size=3,
                               unique=True))
        if not chosen:
            continue
        block = {k: draw(values) for k in chosen}
        if section:
            doc[section] = block if draw(st.booleans()) else draw(values)
        else:
            doc.update(block)
    return doc


def _dump(doc):
    """YAML text of ``doc`` (PyYAML writes nan/inf as .nan/.inf)."""
    return yaml.safe_dump(doc, default_flow_style=True, width=10**6)


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(documents())
def test_random_structured_documents(doc):
    _load(_dump(doc))


# Values each key accepts on its own (the Scorbot: 3 joints, 21 weights),
# in the forms the loader reads: one number for a per-joint list, n
# numbers, integers for floats, YAML booleans for off, nulls.
def _joints(lo, hi, n=3):
    one = st.floats(lo, hi)
    return st.one_of(one, st.lists(one, min_size=1, max_size=1),
                     st.lists(one, min_size=n, max_size=n))


def _window():
    return st.tuples(st.floats(0.0, 50.0), st.floats(0.01, 50.0)).map(
        lambda w: [w[0], w[0] + w[1]])


VALID = {
    "": {
        "duration": st.one_of(st.floats(0.5, 200.0), st.integers(1, 200)),
        "controller": st.sampled_from(["choc", "rac", "inverse_dynamics"]),
        "variant": st.sampled_from(["continuous", "zoh"]),
        "sample_period": st.sampled_from([0.01, 0.005, 0.02]),
        "chi1": st.one_of(st.none(), _joints(-2.0, -0.5)),
        "chi2": st.one_of(st.none(), _joints(0.5, 2.0)),
        "log_period": st.sampled_from([0.01, 0.02, 0.1]),
        "windows": st.lists(_window(), max_size=3),
        "max_weight_norm": st.floats(1e3, 1e12),
        "initial_weights": st.one_of(
            st.sampled_from(["zero", "riccati"]),
            st.lists(st.floats(-10.0, 10.0), min_size=21, max_size=21)),
    },
    "choc": {
        "K1": _joints(0.1, 10.0), "K2": _joints(0.1, 50.0),
        "R": st.one_of(st.none(), _joints(0.1, 100.0, 6)),
        "theta": st.one_of(st.floats(0.1, 10.0),
                           st.lists(st.floats(0.1, 10.0), min_size=6,
                                    max_size=6)),
        "nu1": st.one_of(st.none(), _joints(-0.3, -0.05)),
        "nu2": st.one_of(st.none(), _joints(0.05, 0.3)),
        "alpha": st.floats(0.1, 10.0), "rho": st.floats(1.0, 100.0),
        "learning": st.sampled_from(["gauss_newton", "off", False]),
        "stack_size": st.one_of(st.none(), st.integers(0, 21)),
        "tau_a_band": st.sampled_from(["exact", "paper"]),
        "recenter": st.sampled_from([True, False, "true", "false"]),
    },
    "plant": {
        "coulomb_epsilon": st.one_of(st.none(), st.floats(0.0, 0.1)),
        "initial_state": st.lists(st.floats(-0.5, 0.5), min_size=6,
                                  max_size=6),
    },
    "disturbance": {
        "kind": st.sampled_from(["none", "sine", "random", "step"]),
        "amplitude": st.one_of(st.none(), _joints(0.0, 0.1)),
        "seed": st.integers(0, 2**40), "step_time": st.floats(0.0, 100.0),
        "bandwidth": st.floats(0.1, 10.0),
    },
    "simulator": {
        "integration_scheme": st.sampled_from(
            ["runge_kutta2", "runge_kutta3", "radau3"]),
        "accuracy": st.floats(1e-8, 1e-2), "use_error_control": st.just(True),
        "start_time": st.just(0.0),
    },
    "parameter_change": {"time": st.floats(0.0, 100.0),
                         "factor": st.floats(0.5, 3.0)},
    "actuator_fault": {"joint": st.integers(0, 2),
                       "time": st.floats(0.0, 100.0),
                       "capacity": st.floats(0.05, 1.0)},
}


@st.composite
def valid_documents(draw):
    doc = {}
    for section, keys in VALID.items():
        chosen = draw(st.lists(st.sampled_from(sorted(keys)), max_size=4,
                               unique=True))
        block = {k: draw(keys[k]) for k in chosen}
        if section:
            if chosen or draw(st.booleans()):
                doc[section] = block
        else:
            doc.update(block)
    if draw(st.booleans()) and "parameter_change" not in doc:
        doc["parameter_change"] = None
    return doc


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(valid_documents())
# Every reading of the loader at once: an integer for a float, one number
# (and a one-number list) for every joint, YAML's false for off, "false"
# for a boolean, null for the arm's bounds, a block whose default is null.
@example(doc={"duration": 30, "chi1": -1, "chi2": None, "choc": {
    "learning": False, "K1": [2.0], "K2": 20, "recenter": "false"},
    "disturbance": {"kind": "sine", "amplitude": 0.01},
    "actuator_fault": {"joint": 1}, "parameter_change": None})
# The Scorbot at 20 ms: its joint 3's damping acts within a sample (r =
# 1.73), so the per-arm zoh friction band narrows to 0.029.
@example(doc={"chi1": None, "chi2": None, "sample_period": 0.02,
              "variant": "zoh", "choc": {"friction_band_per_arm": True}})
def test_documents_of_valid_values_become_their_config(doc):
    """Documents of valid values (none breaks a rule that ties two
    fields): each loads, and is what it says, its defaults filled as
    documented (:func:`_check_became`)."""
    config = _load(_dump(doc))
    assert not isinstance(config, ConfigError), (doc, config)


# -- the CLI ----------------------------------------------------------------
def _simulate(tmp_path, text, capsys, duration="0.05"):
    cfg = tmp_path / "c.yaml"
    cfg.write_bytes(text.encode("utf-8", "surrogatepass")
                    if isinstance(text, str) else text)
    out = tmp_path / "out"
    rc = main(["simulate", str(cfg), "--out", str(out), "--quiet",
               "--force", "--duration", duration])
    err = capsys.readouterr().err
    return rc, err, out


CLI_CASES = NASTY[:30] + [
    # Valid for the loader, but the diagram cannot be built. (K1 = 1e6
    # builds, but its run is so stiff that 0.05 s does not finish: left
    # out, see the report.)
    "choc: {rho: 1.0e-300}",
    "choc: {rho: 1.0e300}",
    "controller: rac\nvariant: zoh",
    # Valid and runnable.
    "plant: {coulomb_epsilon: 0.01}",
    "variant: zoh\nhardware: {preset: stm32}",
]


@pytest.mark.parametrize("text", CLI_CASES)
def test_cli_is_a_run_or_a_clean_error(tmp_path, capsys, text):
    rc, err, out = _simulate(tmp_path, text, capsys)
    assert "Traceback" not in err
    if rc == 2:
        assert err.startswith("chop-drake: error: "), err
        assert not out.exists()
    else:
        assert rc in (0, 1), (rc, err)
        assert (out / "metrics.json").exists()


@pytest.mark.parametrize("duration", ["-1", "nan", "inf", "0", "1e300"])
def test_cli_duration_override_is_validated(tmp_path, capsys, duration):
    rc, err, out = _simulate(tmp_path, "", capsys, duration=duration)
    assert rc == 2
    assert "--duration" in err and "duration" in err
    assert not out.exists()


def test_cli_missing_file(tmp_path, capsys):
    rc = main(["simulate", str(tmp_path / "missing.yaml"), "--out",
               str(tmp_path / "out")])
    assert rc == 2
    assert "cannot read" in capsys.readouterr().err


def test_cli_stdout_closed_by_its_reader_keeps_the_run(tmp_path):
    """``chop-drake simulate ... | head -1``: the reader leaves before the
    summary is printed; the run is on disk, no traceback, exit 141. With
    stdout buffered, as in a shell (not PYTHONUNBUFFERED)."""
    cfg = tmp_path / "c.yaml"
    cfg.write_text("{}")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    proc = subprocess.Popen(
        [sys.executable, "-W", "ignore", "-m", "chop_drake.cli", "simulate",
         str(cfg), "--out", str(tmp_path / "out"), "--duration", "0.05",
         "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=dict(env, PYTHONPATH=str(REPO)),
    )
    proc.stdout.close()  # before the run prints a line
    err = proc.stderr.read()
    assert proc.wait(timeout=120) == 141, err
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    assert (tmp_path / "out" / "metrics.json").is_file()


@pytest.mark.parametrize("text", ["\x00\xff garbage", "- [1, 2]",
                                  "choc: {rho: 1.0e-300}"])
def test_cli_subprocess_exit_code_2_without_traceback(tmp_path, text):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(text)
    proc = subprocess.run(
        [sys.executable, "-W", "ignore", "-m", "chop_drake.cli", "simulate",
         str(cfg), "--out", str(tmp_path / "out"), "--duration", "0.05",
         "--quiet"],
        capture_output=True, text=True, timeout=120,
        env=dict(os.environ, PYTHONPATH=str(REPO)),
    )
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stderr.startswith("chop-drake: error: ")
