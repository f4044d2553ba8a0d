"""load_config: defaults (the Scorbot's and every arm's), per-joint fields
(one number for every joint, n numbers), schema errors, the CHOC presets,
and the rules of chop_drake.configuration.validation with a message that
names its field, for 2-, 3- and 6-joint arms."""

import dataclasses
import math
import re

import numpy as np
import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st
from pydrake.common.yaml import yaml_dump_typed

from chop_drake.configuration import (
    Config,
    ConfigError,
    choc_checks,
    load_config,
)
from chop_drake.configuration.defaults import complete
from chop_drake.controllers.choc.config import ChocConfig, preset
from chop_drake.controllers.limits.saturation import BANDS, tau_a_band
from chop_drake.diagram import build_diagram
from chop_drake.systems.arms.scorbot_urdf import models_dir

P2 = "robot: {name: planar2}\n"
PUMA = "robot: {name: puma560}\n"


def _dump(config):
    return yaml_dump_typed(config, schema=Config)


def _spec(name):
    with open(models_dir() / f"{name}.yaml") as f:
        return yaml.safe_load(f)


# --- loading -----------------------------------------------------------------


@pytest.mark.parametrize("data", [None, "", "{}", "# only a comment\n"])
def test_empty_document_is_the_completed_defaults(data):
    assert _dump(load_config(data=data)) == _dump(complete(Config()))


def test_the_scorbots_defaults_are_the_papers():
    c = load_config(data="")
    assert (c.robot.name, c.robot.model, c.plant.model) == (
        "scorbot", "analytic", "analytic")
    assert c.chi1 == [-0.8] * 3 and c.chi2 == [0.9] * 3
    assert c.choc.nu1 == [-0.1] * 3 and c.choc.nu2 == [0.15] * 3
    # The paper bounds psi* and tau* by the same nu.
    assert c.choc.psi_nu1 == c.choc.nu1 and c.choc.psi_nu2 == c.choc.nu2
    assert c.plant.initial_state == [0.01, 0.01, 0.01, 0.0, 0.0, 0.0]
    assert c.plant.coulomb_epsilon == 0.01
    assert c.choc.stack_size == 21
    # 2.5 % of the smaller bound magnitude, 0.8 N*m.
    np.testing.assert_allclose(c.disturbance.amplitude, [0.02] * 3)
    assert c.trajectory.kind == "circle"
    assert c.trajectory.center == [0.36, 0.0, 0.4]


@pytest.mark.parametrize("name", ["planar2", "puma560"])
def test_a_config_naming_only_the_robot_gets_the_arms_defaults(name):
    """Every per-joint default sized from the arm and its spec
    (models/<name>.yaml): bounds, nu = 0.4 chi, psi_nu the paper's,
    the joint_sine scenario and the initial state at its start + 0.01."""
    spec = _spec(name)
    c = load_config(data=f"robot: {{name: {name}}}")
    n = len(spec["joints"])
    lo = np.array(spec["torque_bounds"]["lower"])
    hi = np.array(spec["torque_bounds"]["upper"])
    assert (c.robot.model, c.plant.model) == ("multibody", "multibody")
    assert c.chi1 == list(lo) and c.chi2 == list(hi)
    np.testing.assert_allclose(c.choc.nu1, 0.4 * lo)
    np.testing.assert_allclose(c.choc.nu2, 0.4 * hi)
    assert c.choc.psi_nu1 == [-0.1] * n and c.choc.psi_nu2 == [0.15] * n
    assert c.choc.stack_size == n * (2 * n + 1)
    for field in ("K1", "K2", "K3", "K4"):
        assert len(getattr(c.choc, field)) == n
    assert len(c.rac.K5) == len(c.rac.K6) == n
    assert len(c.inverse_dynamics.kp) == n
    assert c.plant.coulomb_epsilon == spec["friction"]["coulomb_epsilon"]
    sc = spec["scenario"]
    t = c.trajectory
    assert t.kind == "joint_sine" and t.center == sc["center"]
    assert t.amplitude == sc["amplitude"] and t.frequency == sc["frequency"]
    # delta(0) = center + 0.01; delta_dot(0) = a 2 pi f (phase 0).
    x0 = np.array(c.plant.initial_state)
    np.testing.assert_allclose(x0[:n], np.array(sc["center"]) + 0.01)
    np.testing.assert_allclose(
        x0[n:], 2 * np.pi * np.array(sc["amplitude"]) * sc["frequency"],
        rtol=1e-15,
    )
    np.testing.assert_allclose(
        c.disturbance.amplitude, 0.025 * np.minimum(-lo, hi), rtol=1e-15
    )
    assert c.disturbance.frequency == [0.5] * n
    # And it builds: the diagram has n-joint ports.
    handles = build_diagram(c)
    assert handles.n == n and handles.model.name == name
    assert handles.plant.GetInputPort("tau").size() == n


@pytest.mark.parametrize("data, n", [("chi1: -0.5\nchi2: 0.6", 3),
                                     (P2 + "chi1: -10\nchi2: 12", 2)])
def test_one_number_is_every_joints(data, n):
    c = load_config(data=data)
    lo, hi = c.chi1[0], c.chi2[0]
    assert c.chi1 == [lo] * n and c.chi2 == [hi] * n
    if n == 2:  # nu follows the overridden bounds (0.4 chi).
        np.testing.assert_allclose(c.choc.nu1, [0.4 * lo] * n)
        np.testing.assert_allclose(c.choc.nu2, [0.4 * hi] * n)
    c = load_config(data=data + "\nchoc: {K1: 3, nu1: -0.05}\nrac: {K5: 4}")
    assert c.choc.K1 == [3.0] * n and c.choc.nu1 == [-0.05] * n
    assert c.rac.K5 == [4.0] * n


def test_chi_lists_override_the_arms_bounds():
    c = load_config(data=PUMA + "chi1: [-50, -100, -30, -3, -3, -2]\n"
                                "chi2: [50, 100, 30, 3, 3, 2]")
    assert c.chi1 == [-50.0, -100.0, -30.0, -3.0, -3.0, -2.0]
    handles = build_diagram(c)
    assert handles.n == 6
    # The physical clip uses the config's bounds, not the model's.
    context = handles.diagram.CreateDefaultContext()
    sat = handles.diagram.GetSubsystemByName("torque_limits")
    sat_context = sat.GetMyContextFromRoot(context)
    sat.get_input_port(0).FixValue(sat_context, np.full(6, 1e3))
    np.testing.assert_array_equal(sat.get_output_port(0).Eval(sat_context),
                                  c.chi2)


def test_partial_yaml_keeps_defaults_elsewhere():
    config = load_config(
        data="duration: 5.0\n"
        "trajectory: {radius: 0.04}\n"
        "disturbance: {kind: sine, amplitude: [0.1, 0.2, 0.3]}\n"
        "simulator: {accuracy: 1.0e-6}\n"
    )
    expected = Config()
    expected.duration = 5.0
    expected.trajectory.radius = 0.04
    expected.disturbance.kind = "sine"
    expected.disturbance.amplitude = [0.1, 0.2, 0.3]
    expected.simulator.accuracy = 1.0e-6
    assert _dump(config) == _dump(complete(expected))
    assert config.trajectory.center == [0.36, 0.0, 0.4]
    assert config.disturbance.frequency == [0.5, 0.5, 0.5]
    assert config.simulator.integration_scheme == "runge_kutta3"


def test_the_completed_config_reloads_to_itself():
    """metrics.json echoes the completed config (yaml_dump_typed): it loads
    back to the same config, for every arm."""
    for data in ("", P2, PUMA + "controller: rac\nvariant: zoh"):
        config = load_config(data=data)
        text = _dump(config)
        assert _dump(load_config(data=text)) == text


def test_a_trajectory_block_of_another_kind_starts_from_that_kinds_defaults():
    c = load_config(data=P2 + "trajectory: {kind: circle, center: [0.5, 0.0, "
                              "0.35], radius: 0.05, angular_frequency: 0.5}")
    assert c.trajectory.kind == "circle"
    assert c.trajectory.amplitude == [] and c.trajectory.frequency == []
    c = load_config(data="trajectory: {kind: joint_sine, center: [0, 0.6, "
                         "-0.5], amplitude: [0.1, 0.1, 0.1], frequency: "
                         "[0.2, 0.2, 0.2]}")
    assert c.trajectory.phase == [0.0] * 3
    # The Scorbot off its circle: the initial state is the sine's start
    # plus 0.01, not the paper's.
    np.testing.assert_allclose(c.plant.initial_state[:3], [0.01, 0.61, -0.49])


def test_exponent_without_dot_is_a_float():
    # PyYAML reads 1e-3 as a string; it must still load as a number.
    config = load_config(data="simulator: {accuracy: 1e-3}\nduration: 2e1")
    assert config.simulator.accuracy == 1e-3
    assert config.duration == 20.0


def test_parameter_change_null():
    assert load_config(data="parameter_change: null").parameter_change is None
    change = load_config(data="parameter_change: {time: 5}").parameter_change
    assert (change.time, change.factor) == (5.0, 2.0)


def test_load_from_path(tmp_path):
    path = tmp_path / "run.yaml"
    path.write_text("duration: 3.0\ncontroller: rac\n")
    config = load_config(path=str(path))
    assert (config.duration, config.controller) == (3.0, "rac")


def test_missing_path_raises(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(path=str(tmp_path / "nope.yaml"))


def test_errors_from_a_file_name_the_file(tmp_path):
    path = tmp_path / "bad.yaml"
    for text in ("chi1: 0.5\n", "dureation: 5\n", P2 + "chi1: [-1, -1, -1]"):
        path.write_text(text)
        with pytest.raises(ConfigError, match=re.escape(str(path))):
            load_config(path=str(path))


def test_validate_false_skips_the_rules():
    config = load_config(data="chi1: 0.5", validate=False)
    assert config.chi1 == [0.5] * 3


@pytest.mark.parametrize(
    "data, key",
    [
        ("dureation: 5", "dureation"),
        ("choc: {K9: [1, 1, 1]}", "choc.K9"),
        ("trajectory: {centre: [0, 0, 0]}", "trajectory.centre"),
        ("simulator: {foo: 1}", "simulator.foo"),
        ("parameter_change: {when: 3}", "parameter_change.when"),
        ("rac: {K8: 1}", "rac.K8"),
        ("robot: {name: planar2, joints: 2}", "robot.joints"),
        ("robot: {friction: {static: [1]}}", "robot.friction.static"),
    ],
)
def test_unknown_key_raises_naming_it(data, key):
    with pytest.raises(ConfigError, match=re.escape(key) + ": unknown key"):
        load_config(data=data)


@pytest.mark.parametrize(
    "data, key",
    [
        ("duration: abc", "duration = "),
        ("duration: [1, 2]", "duration = "),
        ("chi1: true", "chi1 = "),
        ("controller: 3", "controller = "),
        ("choc: {K1: [1, a, 3]}", "choc.K1[1] = "),
        ("choc: {recenter: 1}", "choc.recenter = "),
        ("choc: {stack_size: 2.5}", "choc.stack_size = "),
        ("choc: null", "choc = "),
        ("trajectory: {radius: [1, 2]}", "trajectory.radius = "),
        ("disturbance: {seed: 1.5}", "disturbance.seed = "),
        ("simulator: {accuracy: x}", "simulator.accuracy = "),
        ("simulator: {use_error_control: 1}", "simulator.use_error_control = "),
        ("initial_weights: 5", "'initial_weights'"),
        ("parameter_change: 5", "parameter_change = "),
        ("windows: [[1, 2], 3]", "windows[1] = "),
        ("robot: {name: [scorbot]}", "robot.name = "),
        ("robot: {torque_bounds: {lower: x}}", "robot.torque_bounds.lower = "),
    ],
)
def test_wrong_type_raises_naming_the_key(data, key):
    with pytest.raises(ConfigError, match=re.escape(key)):
        load_config(data=data)


@pytest.mark.parametrize("data", ["[1, 2]", "7", "duration: ["])
def test_not_a_mapping_or_not_yaml_raises(data):
    with pytest.raises(ConfigError):
        load_config(data=data)


# --- presets -----------------------------------------------------------------


def _as_preset(loaded, base, n):
    """Each field of ``loaded`` is ``base``'s, a one-number list of base
    widened to n or 2n entries, or (for a None of base) the arm's."""
    for f in dataclasses.fields(ChocConfig):
        got, want = getattr(loaded, f.name), getattr(base, f.name)
        if want is None:
            continue
        if isinstance(want, list) and len(want) == 1 and len(got) != 1:
            assert len(got) in (n, 2 * n) and got == want * len(got), f.name
        else:
            assert got == want, f.name


def test_choc_paper_preset():
    config = load_config(data="choc: {preset: paper}")
    assert config.choc.preset == "paper"
    _as_preset(config.choc, preset("paper"), 3)
    assert config.choc.K1 == [10.0] * 3 and config.choc.rho == 0.5
    assert config.choc.learning == "paper" != ChocConfig().learning


def test_choc_paper_preset_with_overrides():
    config = load_config(
        data="choc: {preset: paper, rho: 2.0, K1: [1.0, 2.0, 3.0]}"
    )
    _as_preset(config.choc, dataclasses.replace(
        preset("paper"), rho=2.0, K1=[1.0, 2.0, 3.0]), 3)


def test_choc_default_preset_and_plain_overrides():
    _as_preset(load_config(data="choc: {preset: default}").choc,
               ChocConfig(), 3)
    _as_preset(load_config(data=P2 + "choc: {rho: 5.0}").choc,
               dataclasses.replace(ChocConfig(), rho=5.0), 2)


@pytest.mark.parametrize("name", ["foo", "Paper", 3])
def test_unknown_choc_preset_raises(name):
    with pytest.raises(ConfigError, match="choc.preset"):
        load_config(data=f"choc: {{preset: {name}}}")


# --- validation rules --------------------------------------------------------

_NW = ", ".join(["0"] * 21)
_UNREACHABLE_P2 = ("trajectory: {kind: circle, center: [0.8, 0.0, 0.35], "
                   "radius: 0.2, angular_frequency: 1.0}\nduration: 2.0")

# (YAML, a regular expression the message must contain). Each names the
# field; together they trigger every rule of validation.py and
# choc_checks.py.
RULES = [
    ("duration: 0", r"^duration = 0"),
    ("duration: -1", r"^duration = -1"),
    ("duration: .nan", r"^duration = nan"),
    ("controller: pid", r"^controller = 'pid'"),
    ("variant: discrete", r"^variant = 'discrete'"),
    ("sample_period: 0", r"^sample_period = 0"),
    (
        "{duration: 0.005, sample_period: 0.01}",
        r"^sample_period = 0.01: must be <= duration",
    ),
    ("variant: zoh\nsample_period: 1.0e-5", r"^sample_period = 1e-05: .*>="),
    ("log_period: 0", r"^log_period = 0"),
    ("log_period: 200", r"^log_period = 200.0: must be <= duration"),
    ("log_period: 1.0e-5", r"^log_period = 1e-05: .*log samples"),
    ("chi1: 0.1", r"^chi1, chi2 = \(\[0.1, 0.1, 0.1\], \[0.9, 0.9, 0.9\]\)"),
    ("chi2: [0.9, -0.1, 0.9]",
     r"^chi1, chi2 = .*need chi1 < 0 < chi2 on every joint \(joint 1: "),
    ("chi1: [-0.8, -0.8]", r"^chi1 = .*3 finite numbers .*of scorbot"),
    ("trajectory: {center: [0.36, 0.0]}", r"^trajectory.center = "),
    ("trajectory: {center: [0.36, .nan, 0.4]}",
     r"^trajectory.center\[1\] = nan: must be finite"),
    ("trajectory: {radius: 0}", r"^trajectory.radius = 0"),
    ("trajectory: {kind: spiral}", r"^trajectory.kind = 'spiral'"),
    (
        "trajectory: {angular_frequency: 0}",
        r"^trajectory.angular_frequency = 0",
    ),
    (
        "trajectory: {angular_frequency: 2000}",
        r"^trajectory.angular_frequency = 2000.0: must be <=",
    ),
    ("trajectory: {elbow: sideways}", r"^trajectory.elbow = 'sideways'"),
    (
        "trajectory: {center: [1.0, 0.0, 0.4]}",
        r"^trajectory.center, trajectory.radius = .*at t = 0 s",
    ),
    ("plant: {model: urdf}", r"^plant.model = 'urdf'"),
    ("plant: {coulomb_epsilon: -0.01}", r"^plant.coulomb_epsilon = -0.01"),
    ("plant: {initial_state: [0, 0, 0]}", r"^plant.initial_state = "),
    ("disturbance: {kind: gaussian}", r"^disturbance.kind = 'gaussian'"),
    (
        "disturbance: {kind: sine, amplitude: [0.1, 0.1]}",
        r"^disturbance.amplitude = ",
    ),
    (
        "disturbance: {kind: sine, frequency: [1, 1]}",
        r"^disturbance.frequency = ",
    ),
    (
        "disturbance: {kind: sine, frequency: [1, -1, 1]}",
        r"^disturbance.frequency = .*>= 0",
    ),
    ("disturbance: {kind: sine, phase: [0, 0]}", r"^disturbance.phase = "),
    (
        "disturbance: {kind: random, bandwidth: 0}",
        r"^disturbance.bandwidth = 0",
    ),
    (
        "disturbance: {kind: random, amplitude: [0.1, -0.1, 0.1]}",
        r"^disturbance.amplitude = .*standard deviation",
    ),
    (
        "disturbance: {kind: step, step_time: -1}",
        r"^disturbance.step_time = -1",
    ),
    ("parameter_change: {factor: 0}", r"^parameter_change.factor = 0"),
    ("parameter_change: {time: -1}", r"^parameter_change.time = -1"),
    ("choc: {nu1: -0.9}", r"^choc.nu1, choc.nu2 = .*need chi1 < nu1 .*"
                          r"joint 0: chi = \[-0.8, 0.9\], nu = \[-0.9, 0.15"),
    ("choc: {nu2: 1.0}", r"^choc.nu1, choc.nu2 = .*need chi1 < nu1"),
    ("choc: {nu1: 0.2, nu2: 0.1}", r"^choc.nu1, choc.nu2 = \(\[0.2, "),
    ("choc: {nu2: [0.15, 0.15, 0.0]}", r"^choc.nu1, choc.nu2 = .*joint 2"),
    ("choc: {nu1: [-0.1, -0.1]}", r"^choc.nu1 = .*3 finite numbers"),
    ("choc: {psi_nu1: 0.1}", r"^choc.psi_nu1, choc.psi_nu2 = .*joint 0"),
    ("choc: {tau_a_band: wide}", r"^choc.tau_a_band = 'wide'"),
    ("choc: {K1: [1, 0, 1]}", r"^choc.K1 = .*positive definite"),
    ("choc: {K2: [1, 1, -1]}", r"^choc.K2 = .*positive definite"),
    ("choc: {K3: [0, 1, 1]}", r"^choc.K3 = .*positive definite"),
    ("choc: {K4: [1, 1, 0]}", r"^choc.K4 = .*positive definite"),
    ("choc: {K1: [1, 1]}", r"^choc.K1 = .*3 finite numbers"),
    ("choc: {theta: [1, 1, 1, 1, 1, 0]}", r"^choc.theta = .*positive definite"),
    ("choc: {theta: [1, 1, 1]}", r"^choc.theta = .*must be 6 numbers"),
    ("choc: {R: [1, 1, 1, 1, 1, -1]}", r"^choc.R = .*positive definite"),
    ("choc: {R: [1, 1, 1, 1, 1, .inf]}",
     r"^choc.R\[5\] = inf: must be finite \(choc.R: 6 numbers\)"),
    ("choc: {rho: 0}", r"^choc.rho = 0"),
    ("choc: {alpha: -1}", r"^choc.alpha = -1"),
    ("choc: {fpsi: exact}", r"^choc.fpsi = 'exact'"),
    ("choc: {stack_size: 22}", r"^choc.stack_size = 22: must be in \[0, 21\]"),
    ("choc: {record_period: 0}", r"^choc.record_period = 0"),
    (
        "variant: zoh\nchoc: {preset: paper, record_period: 0.015}",
        r"^choc.record_period = 0.015: .*multiple of sample_period",
    ),
    ("choc: {gn_regularization: -1}", r"^choc.gn_regularization = -1"),
    (
        "choc: {preset: paper, tanh_gain: rho, rho: null}",
        r"^choc.rho = None: tanh_gain 'rho' needs an explicit rho",
    ),
    ("rac: {K5: [1, 1]}", r"^rac.K5 = .*3 finite numbers"),
    ("rac: {K6: 0}", r"^rac.K6 = .*positive definite"),
    ("rac: {switching: smooth}", r"^rac.switching = 'smooth'"),
    ("rac: {input_scale: [1, 1]}", r"^rac.input_scale = "),
    ("inverse_dynamics: {kp: [1, 2]}", r"^inverse_dynamics.kp = .*3 finite"),
    ("inverse_dynamics: {kd: -1}", r"^inverse_dynamics.kd = .*>= 0"),
    (
        "controller: inverse_dynamics\ninverse_dynamics: {kp: 0}",
        r"^inverse_dynamics.kp = \[0.0, 0.0, 0.0\]: must be > 0",
    ),
    ("hardware: {preset: stm32}", r"^hardware = 'stm32': .*variant: zoh"),
    ("variant: zoh\nhardware: {pwm_bits: 30}", r"^hardware.pwm_bits = 30"),
    (
        "variant: zoh\nhardware: {delay_samples: 2}",
        r"^hardware.delay_samples = 2",
    ),
    ("actuator_fault: {joint: 3}", r"^actuator_fault.joint = 3"),
    ("actuator_fault: {capacity: 0}", r"^actuator_fault.capacity = 0"),
    ("initial_weights: ones", r"^initial_weights = 'ones'"),
    ("initial_weights: [1, 2, 3]", r"^initial_weights = .*21 finite"),
    (
        "initial_weights: [" + ", ".join(["0"] * 20 + [".nan"]) + "]",
        r"^initial_weights = .*21 finite",
    ),
    ("windows: [[5, 1]]", r"^windows\[0\] = \[5.0, 1.0\]"),
    ("windows: [[1, 2], [3, 3]]", r"^windows\[1\] = \[3.0, 3.0\]"),
    ("windows: [[1, 2, 3]]", r"^windows\[0\] = "),
    ("max_weight_norm: 0", r"^max_weight_norm = 0"),
    (
        "simulator: {integration_scheme: rk4}",
        r"^simulator.integration_scheme = 'rk4'",
    ),
    ("simulator: {max_step_size: 0}", r"^simulator.max_step_size = 0"),
    ("simulator: {accuracy: 0}", r"^simulator.accuracy = 0"),
    ("simulator: {start_time: 1.0}", r"^simulator.start_time = 1.0"),
    (
        "simulator: {use_error_control: false, max_step_size: 1.0e-7}",
        r"^simulator.max_step_size = 1e-07: fixed-step",
    ),
    (
        "variant: zoh\nsimulator: {use_error_control: false, "
        "max_step_size: 0.003}",
        r"^sample_period, simulator.max_step_size = .*integer multiple",
    ),
    ("trajectory: {source: table}", r"^trajectory.source = 'table'"),
    ("trajectory: {spline_step: 0}", r"^trajectory.spline_step = 0"),
    ("trajectory: {spline_step: 0.5}", r"^trajectory.spline_step = 0.5: .*<="),
    (
        "duration: 4000\nlog_period: 1.0\n"
        "trajectory: {spline_step: 0.01}",
        r"^trajectory.spline_step = 0.01: duration / spline_step",
    ),
    (
        "robot: {model: multibody}\ntrajectory: {source: ik}",
        r"^trajectory.source = 'ik': .*analytic model",
    ),
    # -- the arms ----------------------------------------------------------
    ("robot: {name: ur5}", r"robot.name = 'ur5': must be one of"),
    ("robot: {model: exact}", r"robot.model = 'exact': must be one of"),
    (P2 + "robot: {name: planar2, model: analytic}",
     r"robot.model = 'analytic' exists for the Scorbot only"),
    (P2 + "plant: {model: analytic}",
     r"^plant.model = 'analytic': .*Scorbot only"),
    (P2 + "chi1: [-1, -1, -1]",
     r"^chi1 = \[-1.0, -1.0, -1.0\]: must be 2 finite numbers \(one per "
     r"joint of planar2\)"),
    (P2 + "chi2: [1, 1, 1]", r"^chi2 = .*must be 2 finite numbers"),
    (PUMA + "chi1: [-1, -2]", r"^chi1 = .*must be 6 finite numbers"),
    (P2 + "choc: {K1: [1, 1, 1]}", r"^choc.K1 = .*2 finite numbers"),
    (P2 + "choc: {theta: [1, 1, 1]}", r"^choc.theta = .*must be 4 numbers"),
    (P2 + "choc: {stack_size: 11}", r"^choc.stack_size = 11: .*\[0, 10\]"),
    (P2 + "plant: {initial_state: [0, 0, 0, 0, 0, 0]}",
     r"^plant.initial_state = .*4 finite numbers"),
    (P2 + "disturbance: {kind: sine, amplitude: [0.1, 0.1, 0.1]}",
     r"^disturbance.amplitude = .*2 finite numbers"),
    (P2 + "rac: {K5: [1, 1, 1]}", r"^rac.K5 = .*2 finite numbers"),
    (P2 + "actuator_fault: {joint: 2}", r"^actuator_fault.joint = 2"),
    (P2 + "initial_weights: [" + _NW + "]",
     r"^initial_weights = .*10 finite numbers .*n = 2"),
    (P2 + "trajectory: {center: [0, 1, 2]}",
     r"^trajectory.center = \[0.0, 1.0, 2.0\]: must be 2 finite numbers"),
    (P2 + "trajectory: {amplitude: [0.1]}", r"^trajectory.amplitude = "),
    (P2 + "trajectory: {frequency: [0.1, -0.1]}",
     r"^trajectory.frequency = \[0.1, -0.1\]: must be >= 0"),
    # A joint_sine outside the joint limits names the joint and the time.
    (P2 + "trajectory: {amplitude: [0.5, 1.6]}",
     r"^trajectory = 'joint_sine': the reference leaves the joint limits: "
     r"joint 1 \(elbow\) reaches 2.902 rad at t = 0.68 s"),
    # An unreachable circle names the knot and the time (Drake's IK): the
    # 51 checked points of [0, 2 s] are 0.04 s apart; the circle is 0.9035
    # m from planar2's shoulder (reach 0.9 m) at t = 0.44 s (knot 11),
    # 0.8970 m at 0.40 s.
    (P2 + _UNREACHABLE_P2,
     r"^trajectory.center, trajectory.radius = .*workspace of planar2: "
     r"knot 11 at t = 0.44 s"),
    (PUMA + "trajectory: {kind: circle, center: [2.0, 0.0, 0.7]}",
     r"^trajectory.center, trajectory.radius = .*workspace of puma560: "
     r"knot 0 at t = 0 s"),
]


@pytest.mark.parametrize("data, message", RULES)
def test_validation_rule(data, message):
    with pytest.raises(ConfigError) as info:
        load_config(data=data)
    assert re.search(message, str(info.value)), str(info.value)


def test_the_scorbots_unreachable_circle_names_the_first_checked_time():
    """The check samples one 25 s period at 401 points (every 62.5 ms):
    the message names the first sample farther than l2 + l3 = 0.444 m
    from the shoulder (eq 52's geometry, by hand)."""
    times = np.linspace(0.0, 25.0, 401)
    w = 0.08 * np.pi
    x = 0.36 + 0.2 * np.sin(w * times)
    y = 0.2 * np.cos(w * times)
    d = np.hypot(np.hypot(x, y) - 0.025, 0.4 - 0.35)
    first = times[np.argmax(d > 0.444)]
    with pytest.raises(ConfigError, match=(
            r"^trajectory.center, trajectory.radius = \(\[0.36, 0.0, 0.4\], "
            rf"0.2\): the circle leaves the workspace of scorbot: .* at t = "
            rf"{first:g} s")):
        load_config(data="trajectory: {radius: 0.2}")


def _urdf_robot(**fields):
    base = {"urdf": str(models_dir() / "planar2.urdf"), "end_effector": "tool",
            "torque_bounds": {"lower": [-20, -5], "upper": [20, 5]}}
    base.update(fields)
    return yaml.safe_dump({"robot": base}, default_flow_style=False)


SINE_P2 = ("trajectory: {kind: joint_sine, center: [0, 1.5], amplitude: "
           "[0.3, 0.2], frequency: [0.2, 0.3]}\n")


def test_a_urdf_robot_loads_with_its_own_bounds_and_no_friction():
    c = load_config(data=_urdf_robot() + SINE_P2)
    assert c.robot.model == c.plant.model == "multibody"
    assert c.chi1 == [-20.0, -5.0] and c.chi2 == [20.0, 5.0]
    handles = build_diagram(c)
    assert handles.n == 2 and handles.model.name == "planar2"
    np.testing.assert_array_equal(handles.model.friction(np.ones(2)), 0.0)


@pytest.mark.parametrize("fields, message", [
    ({"end_effector": "hand"}, r"robot: .*has no frame named 'hand' \(the "
                               r"robot's end_effector\)"),
    ({"end_effector": ""}, r"robot: .*no frame named '' \(the robot's "
                           r"end_effector\)"),
    ({"urdf": "/no/such/arm.urdf"}, r"robot: .*'/no/such/arm.urdf' does not "
                                    r"exist"),
    ({"torque_bounds": None}, r"robot: torque lower bound: 0 entries for 2"),
    ({"torque_bounds": {"lower": [-1, -1, -1], "upper": [1, 1]}},
     r"robot: torque lower bound: 3 entries for 2 joints"),
    ({"friction": {"viscous": [1.0], "coulomb": [1.0]}},
     r"robot: friction has 1 joints, the model 2"),
])
def test_a_bad_urdf_robot_names_the_field(fields, message):
    with pytest.raises(ConfigError, match=message):
        load_config(data=_urdf_robot(**fields) + SINE_P2)


@pytest.mark.parametrize(
    "data",
    [
        # kind none ignores the other disturbance fields.
        "disturbance: {kind: none, amplitude: [1]}",
        # Without error control the accuracy is unused.
        "simulator: {use_error_control: false, accuracy: 0}",
        # The URDF twin takes the load change too (a segmented run).
        "plant: {model: multibody}",
        "robot: {model: multibody}\nplant: {model: multibody}",
        "controller: rac\nvariant: zoh",
        "choc: {preset: paper}",
        "variant: zoh\nchoc: {preset: paper}",
        "disturbance: {kind: step, step_time: 0}",
        # The knot limit binds only the spline source.
        "duration: 4000\nlog_period: 1.0\ntrajectory: {source: ik}",
        "disturbance: {kind: sine, amplitude: [-0.1, 0, 0.1]}",
        # One phase for every joint.
        "disturbance: {kind: sine, phase: [0.5]}",
        "initial_weights: [" + ", ".join(["0.5"] * 21) + "]",
        P2 + "initial_weights: [" + ", ".join(["0.5"] * 10) + "]",
        "initial_weights: zero",
        P2 + "controller: inverse_dynamics\nvariant: zoh",
        PUMA + "controller: rac",
        P2 + "actuator_fault: {joint: 1}",
        # A reachable Drake-IK circle, from the default seed (planar2's
        # stretched, singular q = 0).
        P2 + "trajectory: {kind: circle, center: [0.5, 0.0, 0.35], "
             "radius: 0.05, angular_frequency: 0.5}\nduration: 4.0",
    ],
)
def test_valid_edge_cases_pass(data):
    load_config(data=data)


def test_every_scheme_of_drake_is_accepted():
    from pydrake.systems.analysis import GetIntegrationSchemes

    for scheme in GetIntegrationSchemes():
        load_config(data=f"simulator: {{integration_scheme: {scheme}}}")


def test_empty_tau_a_band_message(monkeypatch):
    """The Remark 3 band rule. The nu ordering rules already imply a
    non-empty band (see the next test), so the rule is a safety net; it is
    exercised here with a band function that returns an empty band."""
    monkeypatch.setattr(choc_checks, "tau_a_band", lambda *a: (
        np.full(3, 0.1), np.full(3, -0.1)))
    with pytest.raises(ConfigError, match=r"^choc.tau_a_band = .* is empty"):
        load_config(data="{}")


_finite = dict(allow_nan=False, allow_infinity=False)


@given(
    chi1=st.lists(st.floats(-10.0, -1e-3, **_finite), min_size=1, max_size=6),
    chi2=st.floats(1e-3, 10.0, **_finite),
    f1=st.floats(1e-3, 0.999, **_finite),
    f2=st.floats(1e-3, 0.999, **_finite),
    band=st.sampled_from(BANDS),
)
def test_nu_rules_imply_a_nonempty_tau_a_band(chi1, chi2, f1, f2, band):
    # Any chi1 < nu1 < 0 < nu2 < chi2 on every joint passes the nu rules.
    chi1 = np.array(chi1)
    chi2 = np.full(chi1.size, chi2)
    lo, hi = tau_a_band(chi1, chi2, f1 * chi1, f2 * chi2, band)
    assert np.all(lo < 0.0) and np.all(hi > 0.0)
    assert np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))


def test_default_integrator_accuracy_follows_the_variant():
    from chop_drake.configuration import DEFAULT_ACCURACY

    for variant, accuracy in DEFAULT_ACCURACY.items():
        config = load_config(data=f"variant: {variant}")
        assert config.simulator.accuracy == accuracy
        assert config.simulator.integration_scheme == "runge_kutta3"
        # A partial simulator block keeps the variant's accuracy...
        partial = load_config(
            data=f"variant: {variant}\nsimulator: {{max_step_size: 0.005}}"
        )
        assert partial.simulator.accuracy == accuracy
        assert partial.simulator.max_step_size == 0.005
        # ...and an explicit one wins.
        explicit = load_config(
            data=f"variant: {variant}\nsimulator: {{accuracy: 1.0e-6}}"
        )
        assert explicit.simulator.accuracy == 1.0e-6
    assert DEFAULT_ACCURACY["continuous"] < DEFAULT_ACCURACY["zoh"]


def test_with_variant_moves_the_default_accuracy_only():
    from chop_drake.configuration import DEFAULT_ACCURACY, with_variant

    zoh = with_variant(load_config(data=""), "zoh")
    assert zoh.variant == "zoh"
    assert zoh.simulator.accuracy == DEFAULT_ACCURACY["zoh"]
    back = with_variant(zoh, "continuous")
    assert back.simulator.accuracy == DEFAULT_ACCURACY["continuous"]
    chosen = with_variant(load_config(data="simulator: {accuracy: 2.0e-5}"),
                          "zoh")
    assert chosen.simulator.accuracy == 2.0e-5
    # The original is left as it was.
    base = load_config(data="")
    with_variant(base, "zoh")
    assert base.simulator.accuracy == DEFAULT_ACCURACY["continuous"]
    assert math.isfinite(base.simulator.accuracy)


@pytest.mark.parametrize("doc", [
    "", "variant: zoh\n", "choc: {preset: paper}\n",
    "variant: zoh\nchoc: {friction_band: 0.02, loop_rate_poses: start}\n",
    "choc: {friction_band_per_arm: true}\n",
    "adaptation: {kind: concurrent_learning}\n",
    "robot: {name: panda}\nvariant: zoh\nsample_period: 0.001\n",
], ids=["continuous", "zoh", "paper", "set", "per-arm", "adaptive",
        "panda-1ms"])
@pytest.mark.parametrize("period", [0.001, 0.02])
def test_sampled_at_is_what_the_loader_makes_of_the_document(doc, period):
    """A complete config re-sampled (the sweep's route) equals the loader's
    reading of its document with variant: zoh and that sample_period:
    the defaults that follow the period (the friction band, the loop-rate
    poses) move with it, a value set on purpose stays."""
    from chop_drake.configuration import sampled_at

    base = load_config(data=doc)
    lines = [x for x in doc.splitlines()
             if not x.startswith(("variant", "sample_period"))]
    again = load_config(data="\n".join(
        lines + ["variant: zoh", f"sample_period: {period}"]) + "\n")
    from pydrake.common.yaml import yaml_dump_typed

    assert yaml_dump_typed(sampled_at(base, period)) == yaml_dump_typed(again)
