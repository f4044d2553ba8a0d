"""Configuration dataclasses, loaded from YAML with ``yaml_load_typed``.

Every field has a default, so a file that sets only a few keys is valid;
unknown keys are rejected by ``yaml_load_typed``. :func:`load_config` also
runs :func:`chop_drake.validation.validate_config`, so an impossible setting
fails before anything is simulated, with a message naming the field.
"""

import dataclasses
import math
import typing

from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import SimulatorConfig

from chop_drake.controllers.choc_config import PRESETS, ChocConfig, preset
from chop_drake.controllers.rac import RacConfig

PAPER_OMEGA = 0.08 * math.pi  # rad/s, eq 57.


class ConfigError(ValueError):
    """A configuration value that cannot be simulated."""


@dataclasses.dataclass
class TrajectoryConfig:
    """The Cartesian circle of eq 57: p = c + r [sin wt, cos wt, 0]."""

    # Centre of the circle (m).
    center: list[float] = dataclasses.field(
        default_factory=lambda: [0.36, 0.0, 0.4]
    )
    # Radius (m).
    radius: float = 0.05
    # Angular frequency w (rad/s); the paper's 0.08*pi (period 25 s).
    angular_frequency: float = PAPER_OMEGA
    # Inverse-kinematics branch: "up" (elbow above the wrist line) or "down".
    elbow: str = "up"


@dataclasses.dataclass
class ParameterChangeConfig:
    """The paper's load change: sigma_1..13 multiplied at a given time."""

    # Time of the change (s); the paper's 60 s.
    time: float = 60.0
    # Factor applied to every sigma of the plant (the paper: 2). The
    # controllers keep their nominal model.
    factor: float = 2.0


@dataclasses.dataclass
class DisturbanceConfig:
    """External torque tau_d (eq 3 sign). The paper does not state it."""

    # none | sine | random | step.
    kind: str = "none"
    # sine: amplitude per joint (N*m); random: standard deviation per joint;
    # step: the step size per joint.
    amplitude: list[float] = dataclasses.field(
        default_factory=lambda: [0.02, 0.02, 0.02]
    )
    # sine: frequency per joint (Hz).
    frequency: list[float] = dataclasses.field(
        default_factory=lambda: [0.5, 0.5, 0.5]
    )
    # sine: phase per joint (rad).
    phase: list[float] = dataclasses.field(
        default_factory=lambda: [0.0, 0.0, 0.0]
    )
    # random: seed of the generator (same seed, same disturbance).
    seed: int = 0
    # random: cut-off frequency of the band limit (Hz).
    bandwidth: float = 2.0
    # step: time of the step (s).
    step_time: float = 30.0


@dataclasses.dataclass
class PlantConfig:
    """Which plant model fills the plant slot, and its friction."""

    # analytic (eqs 53-56 as a LeafSystem) | multibody (the URDF twin in
    # Drake's MultibodyPlant, friction added outside it).
    model: str = "analytic"
    # Coulomb friction: 0 keeps the paper's sgn(v) (eq 55); > 0 replaces it
    # by tanh(v / coulomb_epsilon) (rad/s).
    coulomb_epsilon: float = 0.0
    # Initial [delta (rad); delta_dot (rad/s)]; the paper's values.
    initial_state: list[float] = dataclasses.field(
        default_factory=lambda: [0.01, 0.01, 0.01, 0.0, 0.0, 0.0]
    )


def _default_simulator():
    config = SimulatorConfig()
    config.integration_scheme = "runge_kutta3"
    config.accuracy = 1.0e-4
    config.max_step_size = 0.01
    return config


@dataclasses.dataclass
class Config:
    """One simulation run: scenario, controller and numerics."""

    # Simulated time (s).
    duration: float = 120.0
    # choc | rac.
    controller: str = "choc"
    # continuous | zoh (controller sampled with period sample_period).
    variant: str = "continuous"
    # Controller sample period (s) for variant zoh; the paper's T = 0.01 s.
    sample_period: float = 0.01
    # Lower torque bound chi_1 (N*m), eq 4.
    chi1: float = -0.8
    # Upper torque bound chi_2 (N*m), eq 4.
    chi2: float = 0.9
    # The reference trajectory.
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
    # CHOC gains and options (see controllers/choc_config.py).
    choc: ChocConfig = dataclasses.field(default_factory=ChocConfig)
    # RAC gains (see controllers/rac.py).
    rac: RacConfig = dataclasses.field(default_factory=RacConfig)
    # Critic start: zero | riccati | a list of 21 weights.
    initial_weights: typing.Union[list[float], str] = "riccati"
    # Drake integrator settings.
    simulator: SimulatorConfig = dataclasses.field(
        default_factory=_default_simulator
    )
    # Logging period (s) of LogVectorOutput.
    log_period: float = 0.01
    # Metric windows [[t0, t1], ...] (s).
    windows: list[list[float]] = dataclasses.field(
        default_factory=lambda: [[10.0, 60.0], [60.0, 70.0], [70.0, 120.0]]
    )
    # Stop with status "diverged" when the critic-weight norm exceeds this.
    max_weight_norm: float = 1.0e8


def load_config(path=None, data=None, validate=True):
    """Loads a Config from a YAML file (``path``) or string (``data``).

    Raises:
        ConfigError: unknown keys, wrong types, or a value that fails
            :func:`chop_drake.validation.validate_config`.
    """
    where = path if path is not None else "<string>"
    try:
        if path is not None:
            with open(path) as f:
                data = f.read()
        defaults = Config(choc=preset(_choc_preset_name(data)))
        config = yaml_load_typed(
            schema=Config, data=data or "{}", defaults=defaults
        )
    except OSError as e:
        raise ConfigError(f"{where}: cannot read: {e}") from None
    except (RuntimeError, ValueError, TypeError, KeyError) as e:
        raise ConfigError(f"{where}: {e}") from None
    if validate:
        from chop_drake.validation import validate_config

        validate_config(config)
    return config


def _choc_preset_name(data):
    """The ``choc.preset`` named in YAML text (``default`` when absent)."""
    import yaml

    try:
        raw = yaml.safe_load(data or "{}")
    except yaml.YAMLError as e:
        raise ValueError(f"invalid YAML: {e}") from None
    if not isinstance(raw, dict):
        return "default"
    choc = raw.get("choc")
    if not isinstance(choc, dict) or "preset" not in choc:
        return "default"
    name = choc["preset"]
    if name not in PRESETS:
        raise ValueError(
            f"choc.preset = {name!r}: must be one of {list(PRESETS)}"
        )
    return name
