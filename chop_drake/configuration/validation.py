"""Checks a Config before anything is simulated.

Each failure raises :class:`~chop_drake.configuration.ConfigError` with a
message that names the field, the value and the rule.
"""

import math

import numpy as np
from pydrake.systems.analysis import GetIntegrationSchemes

from chop_drake.configuration.checks import choice as _choice
from chop_drake.configuration.checks import fail as _fail
from chop_drake.configuration.checks import positive as _positive
from chop_drake.configuration.checks import vector as _vector
from chop_drake.configuration.choc_checks import validate_choc
from chop_drake.configuration.scenario_checks import (
    validate_disturbance,
    validate_parameter_change,
    validate_plant,
    validate_trajectory,
    validate_windows_and_verdict,
)
from chop_drake.configuration.schema import CONTROLLERS
from chop_drake.controllers.choc.basis import num_weights
from chop_drake.controllers.sampled.implementations import (
    implementation_error,
)
from chop_drake.systems.arms.joints import ArmLoadError
from chop_drake.systems.arms.registry import (
    MODEL_KINDS,
    SHIPPED_ARMS,
    is_scorbot,
    make_model,
)

# The smallest controller sample period of variant zoh (s): below it the
# run is an event storm (and the paper's controller runs at 100 Hz).
MIN_SAMPLE_PERIOD = 1.0e-4
# At most this many log samples (duration / log_period): each is ~70
# doubles, so 1e6 samples is ~0.5 GB of log.
MAX_LOG_SAMPLES = 1_000_000
# At most this many fixed integrator steps (duration / max_step_size,
# use_error_control: false).
MAX_FIXED_STEPS = 100_000_000
# Relative tolerance of "sample_period is a multiple of max_step_size".
MULTIPLE_RTOL = 1.0e-9


def validate_config(config):
    """Raises ConfigError on the first impossible setting of ``config``
    (a completed config: see ``configuration.defaults.complete``)."""
    _positive("duration", config.duration)
    model = _validate_robot(config)
    n = model.n
    joints = f"one per joint of {model.name}"
    _choice("controller", config.controller, CONTROLLERS)
    _choice("variant", config.variant, ("continuous", "zoh"))
    _positive("sample_period", config.sample_period)
    if config.sample_period > config.duration:
        _fail("sample_period", config.sample_period,
              f"must be <= duration ({config.duration})")
    if config.variant == "zoh" and config.sample_period < MIN_SAMPLE_PERIOD:
        _fail("sample_period", config.sample_period,
              f"must be >= {MIN_SAMPLE_PERIOD:g} s for variant zoh")
    _positive("log_period", config.log_period)
    if config.log_period > config.duration:
        _fail("log_period", config.log_period,
              f"must be <= duration ({config.duration})")
    if config.duration / config.log_period > MAX_LOG_SAMPLES:
        _fail("log_period", config.log_period,
              f"duration / log_period = "
              f"{config.duration / config.log_period:.3g} log samples; at "
              f"most {MAX_LOG_SAMPLES:g} (raise log_period or shorten "
              f"duration)")
    _vector("chi1", config.chi1, n, joints)
    _vector("chi2", config.chi2, n, joints)
    for i, (lo, hi) in enumerate(zip(config.chi1, config.chi2, strict=True)):
        if not lo < 0.0 < hi:
            _fail("chi1, chi2", (config.chi1, config.chi2),
                  f"need chi1 < 0 < chi2 on every joint (joint {i}: "
                  f"[{lo:g}, {hi:g}])")
    # The user's trajectory before the start derived from it.
    validate_trajectory(config, model)
    validate_plant(config, n)
    validate_disturbance(config.disturbance, n)
    validate_parameter_change(config)
    validate_choc(config, n)
    _validate_rac(config, n)
    _validate_inverse_dynamics(config, model)
    _validate_adaptation(config)
    _validate_hardware(config, n)
    _validate_initial_weights(config.initial_weights, n)
    validate_windows_and_verdict(config)
    _positive("max_weight_norm", config.max_weight_norm)
    _validate_simulator(config)


def _validate_simulator(config):
    sim = config.simulator
    _choice("simulator.integration_scheme", sim.integration_scheme,
            GetIntegrationSchemes())
    _positive("simulator.max_step_size", sim.max_step_size)
    if sim.use_error_control:
        _positive("simulator.accuracy", sim.accuracy)
    if sim.start_time != 0.0:
        _fail("simulator.start_time", sim.start_time,
              "must be 0 (a run covers [0, duration])")
    rate = sim.target_realtime_rate
    if not (math.isfinite(rate) and rate >= 0.0):
        _fail("simulator.target_realtime_rate", rate,
              "must be a finite number >= 0")
    if sim.use_error_control:
        return
    steps = config.duration / sim.max_step_size
    if steps > MAX_FIXED_STEPS:
        _fail("simulator.max_step_size", sim.max_step_size,
              f"fixed-step integration of duration {config.duration:g} s "
              f"takes {steps:.3g} steps; at most {MAX_FIXED_STEPS:g}")
    if config.variant == "zoh":
        # Fixed steps must land on the sample times: T = n h.
        ratio = config.sample_period / sim.max_step_size
        n = round(ratio)
        if n < 1 or abs(ratio - n) > MULTIPLE_RTOL * ratio:
            _fail("sample_period, simulator.max_step_size",
                  (config.sample_period, sim.max_step_size),
                  "with fixed-step integration (use_error_control: false) "
                  "the sample period cannot be represented against the "
                  "integrator step: sample_period must be an integer "
                  "multiple of max_step_size")


def _validate_robot(config):
    """Loads the arm's nominal model (errors name robot.*)."""
    r = config.robot
    if not r.urdf:
        _choice("robot.name", r.name, SHIPPED_ARMS)
    elif not r.end_effector:
        _fail("robot.end_effector", r.end_effector,
              "robot.urdf needs the name of its end-effector frame")
    _choice("robot.model", r.model, MODEL_KINDS)
    if r.model == "analytic" and not is_scorbot(r):
        _fail("robot.model", r.model,
              "the analytic model exists for the Scorbot only; use multibody")
    try:
        return make_model(r)
    except (ArmLoadError, FileNotFoundError) as e:
        _fail("robot", r.urdf or r.name, str(e))


def _validate_rac(config, n):
    r = config.rac
    for name in ("K5", "K6"):
        value = getattr(r, name)
        _vector(f"rac.{name}", value, n, "one per joint, or one number")
        if min(value) <= 0:
            _fail(f"rac.{name}", value,
                  "must be positive definite (all diagonal entries > 0)")
    if not r.K7 >= 0:
        _fail("rac.K7", r.K7, "must be >= 0")
    if r.num_centers < 1:
        _fail("rac.num_centers", r.num_centers, "must be >= 1")
    _positive("rac.width", r.width)
    _positive("rac.gamma", r.gamma)
    if not r.e_modification >= 0:
        _fail("rac.e_modification", r.e_modification, "must be >= 0")
    _choice("rac.switching", r.switching, ("sign", "tanh"))
    _positive("rac.switching_width", r.switching_width)
    _vector("rac.input_scale", r.input_scale, 5)
    if min(r.input_scale) <= 0:
        _fail("rac.input_scale", r.input_scale, "must be > 0")


def _validate_adaptation(config):
    a = config.adaptation
    _choice("adaptation.kind", a.kind, ("none", "concurrent_learning"))
    _choice("adaptation.prior", a.prior, ("load_factor", "current"))
    if a.kind == "none":
        return
    if config.controller != "choc":
        _fail("adaptation.kind", a.kind,
              "the estimator feeds CHOC's model: needs controller: choc")
    for name in ("gain", "filter_time_constant", "record_period",
                 "purge_threshold", "pd_margin"):
        _positive(f"adaptation.{name}", getattr(a, name))
    if not (math.isfinite(a.regularization) and a.regularization > 0):
        _fail("adaptation.regularization", a.regularization, "must be > 0")
    if a.stack_size < 0:
        _fail("adaptation.stack_size", a.stack_size, "must be >= 0")
    if len(a.bounds) != 2 or not 0 < a.bounds[0] < 1 < a.bounds[1]:
        _fail("adaptation.bounds", a.bounds,
              "must be [lower, upper] with 0 < lower < 1 < upper (times "
              "the nominal parameters)")
    if not a.pd_margin < 1:
        _fail("adaptation.pd_margin", a.pd_margin, "must be < 1")
    if a.dead_zone is not None and not (
            math.isfinite(a.dead_zone) and 0 <= a.dead_zone < 1):
        _fail("adaptation.dead_zone", a.dead_zone, "must be in [0, 1)")
    if config.variant == "zoh" and a.filter_time_constant < (
            config.sample_period):
        _fail("adaptation.filter_time_constant", a.filter_time_constant,
              f"must be >= sample_period ({config.sample_period:g} s) in "
              "zoh")


def _validate_inverse_dynamics(config, model):
    g = config.inverse_dynamics
    for name in ("kp", "kd", "ki"):
        value = getattr(g, name)
        _vector(f"inverse_dynamics.{name}", value, model.n,
                "one per joint, or one number")
        if min(value) < 0:
            _fail(f"inverse_dynamics.{name}", value, "must be >= 0")
    if config.controller == "inverse_dynamics" and min(g.kp) <= 0:
        _fail("inverse_dynamics.kp", g.kp, "must be > 0")


def _validate_hardware(config, n):
    hw = config.hardware
    _choice("hardware.preset", hw.preset, ("none", "stm32"))
    if hw.encoder_counts < 0:
        _fail("hardware.encoder_counts", hw.encoder_counts, "must be >= 0")
    _positive("hardware.gear_ratio", hw.gear_ratio)
    _choice("hardware.delay_samples", hw.delay_samples, (0, 1))
    if not 0 <= hw.pwm_bits <= 24:
        _fail("hardware.pwm_bits", hw.pwm_bits, "must be in [0, 24]")
    if hw.delay_compensation and hw.delay_samples != 1:
        _fail("hardware.delay_compensation", hw.delay_compensation,
              "compensates the one-sample computation delay: needs "
              "hardware.delay_samples: 1")
    _positive("hardware.observer_bandwidth", hw.observer_bandwidth)
    if (hw.delay_compensation or hw.velocity_observer) and (
            config.controller != "choc"):
        _fail("hardware.delay_compensation, hardware.velocity_observer",
              (hw.delay_compensation, hw.velocity_observer),
              f"are parts of the sampled CHOC step; controller is "
              f"{config.controller!r}")
    d = hw.encoder_dropout
    if d is not None:
        if not (math.isfinite(d.time) and d.time >= 0):
            _fail("hardware.encoder_dropout.time", d.time,
                  "must be finite and >= 0")
        if d.samples < 1:
            _fail("hardware.encoder_dropout.samples", d.samples,
                  "must be >= 1")
    uses = (hw.float32 or hw.any_sensor_effect or hw.delay_samples
            or hw.pwm_bits or hw.delay_compensation or hw.velocity_observer)
    if uses and config.variant != "zoh":
        _fail("hardware", hw.preset if hw.preset != "none" else "effects",
              "hardware effects model the sampled controller: set "
              "variant: zoh")
    error = implementation_error(config)
    if error is not None:
        _fail(*error)
    f = config.actuator_fault
    if f is not None:
        _choice("actuator_fault.joint", f.joint, tuple(range(n)))
        if not 0 < f.capacity <= 1:
            _fail("actuator_fault.capacity", f.capacity,
                  "must be in (0, 1]")
        if not (math.isfinite(f.time) and f.time >= 0):
            _fail("actuator_fault.time", f.time, "must be finite and >= 0")


def _validate_initial_weights(w, n):
    if isinstance(w, str):
        _choice("initial_weights", w, ("zero", "riccati"))
        return
    nw = num_weights(n)
    if len(w) != nw or not np.all(np.isfinite(w)):
        _fail("initial_weights", w,
              f"must be 'zero', 'riccati' or a list of {nw} finite numbers "
              f"(n (2n + 1) for the arm's n = {n} joints)")
