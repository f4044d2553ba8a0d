"""The configuration: the :class:`Config` dataclasses (``schema``), their
checks (``validation``) and the YAML loader (``loader``)."""

from chop_drake.configuration.defaults import sampled_at
from chop_drake.configuration.loader import load_config
from chop_drake.configuration.schema import (
    DEFAULT_ACCURACY,
    Config,
    ConfigError,
    DisturbanceConfig,
    ParameterChangeConfig,
    PlantConfig,
    TrajectoryConfig,
    with_variant,
)
from chop_drake.configuration.validation import validate_config

__all__ = [
    "DEFAULT_ACCURACY",
    "Config",
    "ConfigError",
    "DisturbanceConfig",
    "ParameterChangeConfig",
    "PlantConfig",
    "TrajectoryConfig",
    "load_config",
    "sampled_at",
    "validate_config",
    "with_variant",
]
