"""The defaults of a :class:`ChocConfig` that depend on the arm: what a
``ChocConfig()`` left null becomes for n joints and torque bounds
[chi1, chi2]. :class:`~chop_drake.controllers.choc_controller.ChocController`
and the config loader both call :func:`complete_options`, so the drop-in
block and a YAML file that names only the robot run the same law.

- ``nu1``, ``nu2`` (the bounds of tau*, Remark 3): the paper's -0.1, 0.15
  on the Scorbot; NU_FRACTION (0.4) of chi1, chi2 on every other arm, room
  for a model error of 40 % of the bounds;
- ``psi_nu1``, ``psi_nu2`` (the bounds of psi*, rad/s): nu on the Scorbot
  (the paper's one nu for both), the paper's -0.1, 0.15 rad/s elsewhere;
- one-number gains (K1..K4, nu) widened to n entries, theta and R to 2n;
- ``stack_size``: nw = n (2n + 1), the rank condition of eq 39;
- ``friction_band``: inf (the measured velocity, eq 10 as printed)
  continuous; a sampled CHOC's stays null here, and the loader and the
  block fill it: SAMPLED_FRICTION_BAND (0.05 rad/s), or with
  ``friction_band_per_arm`` the arm's model's at the design pose
  (:func:`~chop_drake.controllers.sampled.friction_band.sampled_friction_band`:
  narrowed where a joint's damping acts within a sample).

R and rho stay null: :class:`~chop_drake.controllers.choc.law.ChocLaw`
resolves them (Bryson's rule on the bounds of mu; 2 gamma* at the design
pose).
"""

import copy

import numpy as np

from chop_drake.controllers.choc.basis import num_weights

SCORBOT_NU = (-0.1, 0.15)
NU_FRACTION = 0.4
# choc.friction_band's default in a sampled CHOC (rad/s): tau^a compensates
# the nominal friction at the measured velocity while it is within this of
# the reference's (docs/readings.md#friction-band).
SAMPLED_FRICTION_BAND = 0.05


def widen(values, n):
    """A one-number list widened to n entries (others unchanged)."""
    if values is not None and len(values) == 1:
        return [float(values[0])] * n
    return None if values is None else [float(x) for x in values]


def complete_options(options, n, chi1, chi2, scorbot=False,
                     sample_period=None):
    """A copy of ``options`` (a ChocConfig) with every arm-dependent null
    filled for n joints and the bounds chi1 < 0 < chi2 (n each); a field
    already set is kept, right or wrong: the law and the validation judge
    it. ``scorbot``: the paper's nu for the Scorbot-ER; ``sample_period``:
    T (s) of a sampled (zoh) CHOC, None for the continuous one."""
    sampled = sample_period is not None
    c = copy.deepcopy(options)
    # No broadcast: bounds of the wrong length give nu of that length,
    # which the validation then reports by the user's field (chi1, chi2).
    chi1 = np.asarray(chi1, dtype=float)
    chi2 = np.asarray(chi2, dtype=float)
    for name in ("K1", "K2", "K3", "K4"):
        setattr(c, name, widen(getattr(c, name), n))
    if c.nu1 is None:
        c.nu1 = ([SCORBOT_NU[0]] * n if scorbot
                 else (NU_FRACTION * chi1).tolist())
    if c.nu2 is None:
        c.nu2 = ([SCORBOT_NU[1]] * n if scorbot
                 else (NU_FRACTION * chi2).tolist())
    c.nu1, c.nu2 = widen(c.nu1, n), widen(c.nu2, n)
    if c.psi_nu1 is None:
        c.psi_nu1 = list(c.nu1) if scorbot else [SCORBOT_NU[0]] * n
    if c.psi_nu2 is None:
        c.psi_nu2 = list(c.nu2) if scorbot else [SCORBOT_NU[1]] * n
    c.psi_nu1, c.psi_nu2 = widen(c.psi_nu1, n), widen(c.psi_nu2, n)
    if c.R is not None:
        c.R = widen(c.R, 2 * n)
    c.theta = widen(c.theta, 2 * n)
    if c.stack_size is None:
        c.stack_size = num_weights(n)
    if c.friction_band is None and not sampled:
        c.friction_band = float("inf")
    if c.loop_rate_poses is None:
        c.loop_rate_poses = loop_rate_poses(c.max_loop_rate, sample_period)
    return c


def loop_rate_poses(max_loop_rate, sample_period):
    """``choc.loop_rate_poses`` null: "reference" for a sampled CHOC whose
    limited loop is already beyond its period (max_loop_rate * T >= 1),
    else "start"."""
    if (sample_period and max_loop_rate is not None
            and max_loop_rate * sample_period >= 1.0):
        return "reference"
    return "start"


__all__ = ["NU_FRACTION", "SAMPLED_FRICTION_BAND", "SCORBOT_NU",
           "complete_options", "loop_rate_poses", "widen"]
