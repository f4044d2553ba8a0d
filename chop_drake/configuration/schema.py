"""Configuration dataclasses, loaded from YAML with ``yaml_load_typed``.

Every field has a default, so a file that sets only a few keys is valid;
unknown keys are rejected by ``yaml_load_typed``. Each block's own config
lives with the block (ChocConfig with the CHOC law, RacConfig with RAC,
TrajectoryConfig with the reference sources, ...); :class:`Config` puts
them together. Per-joint fields (``list[float]``) take n numbers or one
number for every joint, and a field left null takes the arm's value
(:func:`~chop_drake.configuration.defaults.complete`, which the loader
runs). :func:`load_config` then runs
:func:`~chop_drake.configuration.validation.validate_config`, so an
impossible setting fails before anything is simulated, with a message
naming the field.
"""

import copy
import dataclasses
import typing

from pydrake.systems.analysis import SimulatorConfig

from chop_drake.controllers.adaptation.config import AdaptationConfig
from chop_drake.controllers.baselines.inverse_dynamics import (
    InverseDynamicsConfig,
)
from chop_drake.controllers.baselines.rac import RacConfig
from chop_drake.controllers.choc.config import ChocConfig
from chop_drake.systems.arms.registry import RobotConfig
from chop_drake.systems.disturbance import DisturbanceConfig
from chop_drake.systems.hardware import ActuatorFaultConfig, HardwareConfig
from chop_drake.systems.trajectory import TrajectoryConfig

CONTROLLERS = ("choc", "rac", "inverse_dynamics")


class ConfigError(ValueError):
    """A configuration value that cannot be simulated."""


@dataclasses.dataclass
class ParameterChangeConfig:
    """The paper's load change: every inertial and friction parameter of
    the plant multiplied at a given time (sigma_1..13 on the Scorbot)."""

    # Time of the change (s); the paper's 60 s.
    time: float = 60.0
    # The factor (the paper: 2). The controllers keep their nominal model.
    factor: float = 2.0


@dataclasses.dataclass
class PlantConfig:
    """Which plant model fills the plant slot, and its friction."""

    # analytic (the Scorbot's eqs 53-56 as a LeafSystem) | multibody (the
    # arm's URDF in Drake's MultibodyPlant, friction added outside it).
    # null: analytic for the Scorbot, multibody for every other arm.
    model: typing.Optional[str] = None
    # Coulomb friction smoothing eps (rad/s): 0 keeps the paper's sgn(v)
    # (eq 55); > 0 is tanh(v / eps). null: the arm's (0.01 on the Scorbot,
    # which matches the controllers' nominal model; with sgn,
    # error-controlled integrators shrink their steps at every velocity
    # reversal, 5x the cost, and the plant/model mismatch leaves about 1e-4
    # rad of error).
    coulomb_epsilon: typing.Optional[float] = None
    # Initial [delta (rad); delta_dot (rad/s)] (2n). null: the Scorbot's
    # paper values [0.01, 0.01, 0.01, 0, 0, 0]; on other arms the
    # reference's start plus 0.01 rad on every joint.
    initial_state: typing.Optional[list[float]] = None


# Integrator accuracy by variant, chosen by measurement (``chop-drake
# bench``, "accuracy"; runge_kutta3 with error control, max step 10 ms):
# - continuous: the critic's learning law is part of the ODE. At 1e-4 the
#   paper-scenario metrics are within 5e-7 rad of runge_kutta5 at 1e-9; the
#   paper preset's stiff learner needs it (its 10-60 s metric is 0.050 rad
#   at 1e-4, 1e-5 and 1e-6, but 0.233 at 1e-3). The steps are bound by the
#   10 ms maximum anyway: 1e-3 would save only 5 %.
# - zoh: only the plant is integrated, between samples. At 1e-3 every
#   paper-scenario metric is within 2e-6 rad of the tight run (3e-5 rad in
#   the first seconds' 0.83 rad transient); 1e-4 takes 1.6x the steps.
DEFAULT_ACCURACY = {"continuous": 1.0e-4, "zoh": 1.0e-3}


def with_variant(config, variant):
    """``config`` switched to ``variant``. The integrator accuracy moves to
    the new variant's default (DEFAULT_ACCURACY) when it was the old one's;
    an accuracy set on purpose is kept. (``dataclasses.replace`` alone
    would keep the old variant's default.)"""
    simulator = config.simulator
    if simulator.accuracy == DEFAULT_ACCURACY.get(config.variant):
        simulator = copy.copy(simulator)
        simulator.accuracy = DEFAULT_ACCURACY.get(variant, 1.0e-4)
    return dataclasses.replace(config, variant=variant, simulator=simulator)


def _default_simulator(variant="continuous"):
    config = SimulatorConfig()
    config.integration_scheme = "runge_kutta3"
    config.accuracy = DEFAULT_ACCURACY.get(variant, 1.0e-4)
    config.max_step_size = 0.01
    return config


@dataclasses.dataclass
class Config:
    """One simulation run: scenario, controller and numerics."""

    # Simulated time (s).
    duration: float = 120.0
    # The arm (robot: {name: scorbot | planar2 | puma560 | panda} or a URDF).
    robot: RobotConfig = dataclasses.field(default_factory=RobotConfig)
    # choc | rac | inverse_dynamics (Drake's computed torque, the baseline).
    controller: str = "choc"
    # continuous | zoh (controller sampled with period sample_period). To
    # switch a loaded Config, use with_variant (it moves the integrator's
    # default accuracy along).
    variant: str = "continuous"
    # Controller sample period (s) for variant zoh; the paper's T = 0.01 s.
    sample_period: float = 0.01
    # Lower torque bounds chi_1 (N*m, eq 4), n numbers or one. null: the
    # arm's (the Scorbot: the paper's -0.8).
    chi1: typing.Optional[list[float]] = None
    # Upper torque bounds chi_2 (N*m), likewise (the Scorbot: 0.9).
    chi2: typing.Optional[list[float]] = None
    # The reference trajectory; on arms other than the Scorbot its default
    # is the arm's joint_sine scenario (models/<name>.yaml).
    trajectory: TrajectoryConfig = dataclasses.field(
        default_factory=TrajectoryConfig
    )
    # The load change, or null for none.
    parameter_change: typing.Optional[ParameterChangeConfig] = (
        dataclasses.field(default_factory=ParameterChangeConfig)
    )
    # The external disturbance.
    disturbance: DisturbanceConfig = dataclasses.field(
        default_factory=DisturbanceConfig
    )
    # The plant.
    plant: PlantConfig = dataclasses.field(default_factory=PlantConfig)
    # CHOC gains and options (see controllers/choc/config.py).
    choc: ChocConfig = dataclasses.field(default_factory=ChocConfig)
    # RAC gains (see controllers/baselines/rac.py).
    rac: RacConfig = dataclasses.field(default_factory=RacConfig)
    # The online estimation of the arm's parameters (the adaptive CHOC,
    # controllers/adaptation/estimator.py): kind none | concurrent_learning.
    adaptation: AdaptationConfig = dataclasses.field(
        default_factory=AdaptationConfig
    )
    # The computed-torque baseline's gains
    # (controllers/baselines/inverse_dynamics.py).
    inverse_dynamics: InverseDynamicsConfig = dataclasses.field(
        default_factory=InverseDynamicsConfig
    )
    # Critic start: zero (the paper) | riccati (the linearized game's
    # solution at delta(0)) | a list of nw weights (21 on the Scorbot).
    initial_weights: typing.Union[list[float], str] = "zero"
    # Drake integrator settings. Default: runge_kutta3 with error control,
    # max_step_size 0.01, accuracy DEFAULT_ACCURACY[variant] (1e-4
    # continuous, 1e-3 zoh; load_config picks it from the YAML's variant).
    simulator: SimulatorConfig = dataclasses.field(
        default_factory=_default_simulator
    )
    # Logging period (s) of LogVectorOutput.
    log_period: float = 0.01
    # Metric windows [[t0, t1], ...] (s), or null: derived from the run
    # (analysis/windows.py): the settled start (from settling_time) up to
    # the first timed change (parameter_change, actuator_fault, a step
    # disturbance, an encoder dropout in zoh), the 10 s after each change
    # and the rest after it, up to the next change; none straddles a
    # change. On the paper scenario (the change at 60 s of 120 s): 10-60,
    # 60-70 and 70-120 s. metrics.json gives each window's derived_from.
    windows: typing.Optional[list[list[float]]] = None
    # The end of the start's transient (s): the derived windows start here
    # and the tracking verdict (max_tracking_error) counts from here. null:
    # 10 s (the paper's settling); for runs shorter than 20 s the windows
    # start at a tenth of the duration, but the verdict still counts from
    # 10 s (a start transient can outlast a tenth of a short run), so a
    # run shorter than 10 s meets only the start bound (max_tracking_error)
    # unless this is set.
    settling_time: typing.Optional[float] = None
    # A run whose joint error |delta - delta_ref| exceeds this (rad) on any
    # joint from settling_time (null: 10 s) on, or exceeds that joint's
    # initial error plus this before (the start bound), ends with status
    # lost_tracking (never ok; chop-drake simulate exits 1), naming the
    # first joint and time (metrics.json: tracking).
    max_tracking_error: float = 0.1
    # true: the run stops where it loses tracking (status lost_tracking,
    # everything up to there written); false: it runs on to the end.
    stop_on_lost_tracking: bool = False
    # Windows [[t0, t1], ...] (s) of steady tracking, away from the start
    # and the load change, where metrics.json judges the torque's smoothness
    # (``steady_windows``: torque_variation_rms, torque_alternation and the
    # joint error per window). A window past the run's end gets nulls.
    steady_windows: list[list[float]] = dataclasses.field(
        default_factory=lambda: [[20.0, 60.0], [80.0, 120.0]]
    )
    # Stop with status "diverged" when the critic-weight norm exceeds this.
    max_weight_norm: float = 1.0e8
    # Hardware effects of the sampled controller (variant zoh); all off by
    # default, ``hardware: {preset: stm32}`` for the STM32F407 set-up.
    hardware: HardwareConfig = dataclasses.field(
        default_factory=HardwareConfig
    )
    # One joint's torque capacity reduced at a time (Remark 1), or null.
    actuator_fault: typing.Optional[ActuatorFaultConfig] = None
