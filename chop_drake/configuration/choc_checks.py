"""Checks of a Config's ``choc`` block (:func:`validate_choc`), called by
:func:`~chop_drake.configuration.validation.validate_config` once the arm
and its torque bounds are known. Each failure raises
:class:`~chop_drake.configuration.ConfigError` naming the field."""

import math

import numpy as np

from chop_drake.configuration.checks import choice as _choice
from chop_drake.configuration.checks import fail as _fail
from chop_drake.configuration.checks import positive as _positive
from chop_drake.configuration.checks import vector as _vector
from chop_drake.controllers.choc.basis import num_weights
from chop_drake.controllers.choc.config import learner_period
from chop_drake.controllers.choc.sizing import NU_FRACTION, SCORBOT_NU
from chop_drake.controllers.limits.saturation import BANDS, tau_a_band


def validate_choc(config, n):
    """The checks of ``config.choc`` for an arm of n joints."""
    c = config.choc
    _vector("choc.nu1", c.nu1, n, "one per joint")
    _vector("choc.nu2", c.nu2, n, "one per joint")
    for i in range(n):
        lo, hi, a, b = config.chi1[i], config.chi2[i], c.nu1[i], c.nu2[i]
        if not lo < a < 0.0 < b < hi:
            _fail("choc.nu1, choc.nu2", (c.nu1, c.nu2),
                  f"need chi1 < nu1 < 0 < nu2 < chi2 on every joint (joint "
                  f"{i}: chi = [{lo:g}, {hi:g}], nu = [{a:g}, {b:g}]); "
                  f"null nu1, nu2 are the arm's: {SCORBOT_NU[0]:g}, "
                  f"{SCORBOT_NU[1]:g} on the Scorbot, {NU_FRACTION:g} chi1, "
                  f"{NU_FRACTION:g} chi2 on the other arms")
    _vector("choc.psi_nu1", c.psi_nu1, n, "one per joint")
    _vector("choc.psi_nu2", c.psi_nu2, n, "one per joint")
    for i, (a, b) in enumerate(zip(c.psi_nu1, c.psi_nu2, strict=True)):
        if not a < 0.0 < b:
            _fail("choc.psi_nu1, choc.psi_nu2", (c.psi_nu1, c.psi_nu2),
                  f"need psi_nu1 < 0 < psi_nu2 on every joint (joint {i})")
    _choice("choc.tau_a_band", c.tau_a_band, BANDS)
    lo, hi = tau_a_band(config.chi1, config.chi2, c.nu1, c.nu2,
                        c.tau_a_band)
    if not np.all(lo < hi):
        _fail("choc.tau_a_band", c.tau_a_band,
              f"the Remark 3 band [{lo}, {hi}] is empty on a joint")
    for name in ("K1", "K2", "K3", "K4"):
        value = getattr(c, name)
        _vector(f"choc.{name}", value, n, "one per joint, or one number")
        if min(value) <= 0:
            _fail(f"choc.{name}", value,
                  "must be positive definite (all diagonal entries > 0)")
    for name in ("theta", "R"):
        value = getattr(c, name)
        if value is None and name == "R":
            continue  # Bryson's rule (ChocLaw)
        if value is None or len(value) not in (2, 2 * n):
            _fail(f"choc.{name}", value,
                  f"must be {2 * n} numbers (the e_delta then the e_psi "
                  "entries), two (the two blocks) or one")
        _vector(f"choc.{name}", value, len(value))
        if min(value) <= 0:
            _fail(f"choc.{name}", value,
                  "must be positive definite (all diagonal entries > 0)")
    if c.rho is not None:
        _positive("choc.rho", c.rho)
    _positive("choc.alpha", c.alpha)
    for name, choices in CHOC_CHOICES.items():
        _choice(f"choc.{name}", getattr(c, name), choices)
    nw = num_weights(n)
    if not 0 <= c.stack_size <= nw:
        _fail("choc.stack_size", c.stack_size,
              f"must be in [0, {nw}] (the rank condition of eq 39: at most "
              f"the {nw} weights)")
    _positive("choc.record_period", c.record_period)
    if (config.variant == "zoh" and c.learning == "paper"
            and c.stack == "recorded"):
        ratio = c.record_period / config.sample_period
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            _fail("choc.record_period", c.record_period,
                  f"the sampled controller records stack points at samples: "
                  f"must be a multiple of sample_period "
                  f"({config.sample_period:g})")
    if c.max_loop_rate is not None:
        _positive("choc.max_loop_rate", c.max_loop_rate)
    _positive("choc.extrapolation_amplitude", c.extrapolation_amplitude)
    if not (math.isfinite(c.gn_regularization)
            and c.gn_regularization >= 0):
        _fail("choc.gn_regularization", c.gn_regularization, "must be >= 0")
    if c.friction_band is not None and not (
            isinstance(c.friction_band, (int, float))
            and c.friction_band >= 0):
        _fail("choc.friction_band", c.friction_band,
              "must be >= 0 rad/s (.inf: the measured velocity)")
    if not (isinstance(c.sampled_damping, (int, float))
            and 0.0 < c.sampled_damping < 1.0):
        _fail("choc.sampled_damping", c.sampled_damping,
              "must be in (0, 1): a damping ratio")
    if not c.sampled_design_loads:
        _fail("choc.sampled_design_loads", [], "must name a load factor")
    for i, f in enumerate(c.sampled_design_loads):
        _positive(f"choc.sampled_design_loads[{i}]", f)
    if c.learning_period is not None and not (
            isinstance(c.learning_period, int) and c.learning_period >= 1):
        _fail("choc.learning_period", c.learning_period,
              "must be an integer >= 1 (samples between learner steps), or "
              "null (the samples in 10 ms)")
    if not 0.0 <= c.learning_interval < math.inf:
        _fail("choc.learning_interval", c.learning_interval,
              "must be a finite time >= 0 (s; 0: at every evaluation)")
    if not 0.0 <= c.learning_rest_rate < math.inf:
        _fail("choc.learning_rest_rate", c.learning_rest_rate,
              "must be a finite rate >= 0 (1/s; 0: the learner never "
              "rests)")
    if c.learning_until is not None and not (
            math.isfinite(c.learning_until) and c.learning_until >= 0):
        _fail("choc.learning_until", c.learning_until,
              "must be a finite time >= 0 (s), or null")
    every = (learner_period(c, config.sample_period)
             if config.sample_period > 0 else 1)
    gn_step = c.alpha * every * config.sample_period
    if (c.learning == "gauss_newton" and config.variant == "zoh"
            and gn_step >= 2.0):
        # The user's field: the period if they wrote one, else alpha.
        field = ("learning_period" if c.learning_period is not None
                 else "alpha")
        _fail(f"choc.{field}", getattr(c, field),
              f"the Gauss-Newton step alpha * learning_period * "
              f"sample_period = {c.alpha:g} * {every} * "
              f"{config.sample_period:g} = {gn_step:g} must be < 2 (above "
              f"it the iteration overshoots)")
    if c.learning_freeze_residual is not None:
        _positive("choc.learning_freeze_residual",
                  c.learning_freeze_residual)
    if config.variant == "zoh" and c.learning_interval != 0:
        _fail("choc.learning_interval", c.learning_interval,
              "the continuous critic's learner schedule: the sampled "
              "controller (variant zoh) has learning_period instead")
    if config.variant != "zoh":
        for name, off in (("learning_period", (None, 1)),
                          ("learning_until", (None,)),
                          ("learning_freeze_residual", (None,))):
            if getattr(c, name) not in off:
                _fail(f"choc.{name}", getattr(c, name),
                      "a schedule of the sampled learner: needs variant: "
                      "zoh")
    if c.learning == "paper" and c.tanh_gain == "rho" and c.rho is None:
        _fail("choc.rho", c.rho, "tanh_gain 'rho' needs an explicit rho")


CHOC_CHOICES = {
    "preset": ("default", "paper"),
    "tanh_gain": ("varsigma", "rho"),
    "d_gain": ("rho_squared", "rho"),
    "cost_form": ("integral", "printed"),
    "fpsi": ("pd", "literal", "no_gravity"),
    "input_matrix": ("paper", "coupled"),
    "psi_ref_dot": ("nominal", "exact", "ddot_ref"),
    "learning": ("paper", "gauss_newton", "off"),
    "stack": ("recorded", "none"),
    "stack_points": ("frozen", "recomputed"),
    "critic_pose": ("current", "reference"),
    "sampled_design": ("hold", "damping"),
    "extrapolation_states": ("pairs", "minimal"),
    "loop_rate_modes": ("joint", "coupled"),
    "loop_rate_poses": ("reference", "start"),
}


__all__ = ["CHOC_CHOICES", "validate_choc"]
