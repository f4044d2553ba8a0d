"""The shipped arms and the ``robot`` section of a config.

Each shipped arm is a model file and a spec in ``models/`` (the package
data ``chop_drake/models`` once installed): ``scorbot`` (the paper's
Scorbot-ER, the default), ``planar2`` (the horizontal two-link arm of the
concurrent-learning ADP literature), ``puma560`` (the 6-joint PUMA 560)
and ``panda`` (the 7-joint Franka Emika Panda, with the dynamic parameters
and the sigmoid joint friction identified by Gaz et al., 2019).
A spec (``models/<name>.yaml``, loaded into :class:`ArmSpec` with
``yaml_load_typed``) names the URDF, the end-effector frame, the joints, the
joint-side friction, the torque bounds, the joint limits and the arm's
default reference trajectory. ``models/ARMS.md`` says how the bounds were
chosen.

:func:`make_model` turns a :class:`RobotConfig` into the
:class:`~chop_drake.systems.arms.base.RobotModel` the controllers and plants
use: the analytic Scorbot (``model: analytic``, eqs 53-56) or a
:class:`~chop_drake.systems.arms.multibody.MultibodyModel` of the URDF.
"""

import dataclasses
import typing
from pathlib import Path

from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.plant import MultibodyPlant

from chop_drake.systems.arms.base import FrictionConfig, TorqueBoundsConfig
from chop_drake.systems.arms.joints import (
    ArmLoadError,
    actuated_joints,
    add_arm,
)
from chop_drake.systems.arms.multibody import MultibodyModel
from chop_drake.systems.arms.scorbot import ScorbotModel
from chop_drake.systems.arms.scorbot_params import PAPER_PARAMS
from chop_drake.systems.arms.scorbot_urdf import T as SCORBOT_T
from chop_drake.systems.arms.scorbot_urdf import models_dir

SHIPPED_ARMS = ("scorbot", "planar2", "puma560", "panda")
MODEL_KINDS = ("analytic", "multibody")


@dataclasses.dataclass
class JointLimitsConfig:
    """Joint position limits (rad), per joint."""

    # Lower limits.
    lower: list[float] = dataclasses.field(default_factory=list)
    # Upper limits.
    upper: list[float] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class ArmScenario:
    """An arm's default reference: delta_ref,i(t) = center_i + amplitude_i
    sin(2 pi frequency_i t + phase_i)."""

    # joint_sine (the only kind an arm spec sets).
    kind: str = "joint_sine"
    # Joint-space centre (rad).
    center: list[float] = dataclasses.field(default_factory=list)
    # Amplitude (rad).
    amplitude: list[float] = dataclasses.field(default_factory=list)
    # Frequency (Hz).
    frequency: list[float] = dataclasses.field(default_factory=list)
    # Phase (rad).
    phase: list[float] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class ArmSpec:
    """The contents of ``models/<name>.yaml``."""

    # The URDF/SDF file, relative to models/.
    urdf: str = ""
    # The frame whose origin is the task-space point.
    end_effector: str = ""
    # The actuated joints in controller order.
    joints: list[str] = dataclasses.field(default_factory=list)
    # Joint-side friction, added outside MultibodyPlant.
    friction: FrictionConfig = dataclasses.field(
        default_factory=FrictionConfig
    )
    # Torque bounds [chi1, chi2] per joint.
    torque_bounds: TorqueBoundsConfig = dataclasses.field(
        default_factory=TorqueBoundsConfig
    )
    # Joint limits, or null.
    joint_limits: typing.Optional[JointLimitsConfig] = None
    # The default reference trajectory, or null (the Scorbot's circle).
    scenario: typing.Optional[ArmScenario] = None


@dataclasses.dataclass
class RobotConfig:
    """Which arm: a shipped one by name, or any URDF/SDF."""

    # scorbot | planar2 | puma560 | panda; ignored when urdf is set.
    name: str = "scorbot"
    # A URDF or SDF path (any arm Drake's Parser loads), or empty.
    urdf: str = ""
    # With urdf: the end-effector frame's name.
    end_effector: str = ""
    # With urdf: the root link to weld to the world, for a model file
    # whose root is free (Drake parses it as a floating body), e.g.
    # panda_link0. Empty: the file welds its own root.
    base_link: str = ""
    # Joint-side friction; null: the shipped arm's (none for a urdf).
    friction: typing.Optional[FrictionConfig] = None
    # Torque bounds; null: the shipped arm's. The top-level chi1, chi2
    # override them.
    torque_bounds: typing.Optional[TorqueBoundsConfig] = None
    # The controllers' nominal model: analytic (the Scorbot's eqs 53-56;
    # the Scorbot's default) | multibody (the URDF in MultibodyPlant; every
    # other arm's). Null: the arm's default.
    model: typing.Optional[str] = None


def spec_path(name):
    """The path of ``models/<name>.yaml`` of a shipped arm."""
    if name not in SHIPPED_ARMS:
        raise ArmLoadError(
            f"robot.name = {name!r}: must be one of {list(SHIPPED_ARMS)} "
            "(or give robot.urdf)"
        )
    return models_dir() / f"{name}.yaml"


def model_files(robot):
    """The files a RobotConfig's models are read from: the shipped models'
    folder and ``robot.urdf`` (what a cached design or flop count of the
    arm depends on besides the config)."""
    files = sorted(models_dir().iterdir())
    if robot.urdf:
        files.append(Path(robot.urdf))
    return files


def arm_spec(robot, friction=True):
    """The ArmSpec of a RobotConfig: the shipped arm's, or one built from
    ``robot.urdf`` (no friction unless given, bounds required), with the
    config's friction and torque_bounds taking precedence.

    Args:
        robot: a RobotConfig.
        friction: False skips the zero friction of a ``robot.urdf`` without
            any (it needs the model's actuators; drawing an arm needs none).
    """
    if robot.urdf:
        urdf = str(Path(robot.urdf).resolve())
        spec = ArmSpec(
            urdf=urdf, end_effector=robot.end_effector,
            friction=(_no_friction(urdf, robot.base_link)
                      if robot.friction is None and friction
                      else robot.friction),
        )
    else:
        spec = yaml_load_typed(
            schema=ArmSpec, filename=str(spec_path(robot.name))
        )
        spec.urdf = str(models_dir() / spec.urdf)
    if robot.friction is not None:
        spec.friction = robot.friction
    if robot.torque_bounds is not None:
        spec.torque_bounds = robot.torque_bounds
    return spec


def _no_friction(model_file, base_link=""):
    """Zero friction on every actuated joint of ``model_file`` (an empty
    FrictionConfig would have 0 joints, which the model refuses)."""
    plant = MultibodyPlant(0.0)
    add_arm(plant, model_file, base_link)
    plant.Finalize()
    n = len(actuated_joints(plant))
    return FrictionConfig(viscous=[0.0] * n, coulomb=[0.0] * n)


def arm_name(robot):
    """A label: the shipped name, or the model file's stem."""
    return Path(robot.urdf).stem if robot.urdf else robot.name


def model_kind(robot):
    """robot.model, or the arm's default (analytic for the Scorbot)."""
    if robot.model is not None:
        return robot.model
    return "analytic" if is_scorbot(robot) else "multibody"


def is_scorbot(robot):
    return not robot.urdf and robot.name == "scorbot"


def coordinates(robot):
    """T of delta = T q for the arm's URDF (None: the identity)."""
    return SCORBOT_T if is_scorbot(robot) else None


def make_model(robot, kind=None, load_factor=1.0, coulomb_epsilon=None,
               spec=None):
    """The RobotModel of ``robot`` (a RobotConfig).

    Args:
        robot: a RobotConfig.
        kind: analytic | multibody, or None for :func:`model_kind`.
        load_factor: every inertial and friction parameter times this.
        coulomb_epsilon: overrides the friction's smoothing (rad/s).
        spec: the ArmSpec, if already loaded (:func:`arm_spec`).
    """
    spec = arm_spec(robot) if spec is None else spec
    kind = model_kind(robot) if kind is None else kind
    friction = spec.friction
    if coulomb_epsilon is not None:
        friction = dataclasses.replace(
            friction, coulomb_epsilon=float(coulomb_epsilon)
        )
    bounds = spec.torque_bounds
    if kind == "analytic":
        if not is_scorbot(robot):
            raise ArmLoadError(
                f"robot.model = 'analytic' exists for the Scorbot only, not "
                f"for {arm_name(robot)!r}; use multibody"
            )
        return ScorbotModel(
            _scorbot_params(friction).scaled(load_factor),
            friction.coulomb_epsilon, bounds.lower, bounds.upper,
        )
    if kind != "multibody":
        raise ArmLoadError(
            f"robot.model = {kind!r}: must be one of {list(MODEL_KINDS)}"
        )
    return MultibodyModel(
        spec.urdf, spec.end_effector, friction, bounds.lower, bounds.upper,
        joints=spec.joints or None, coordinates=coordinates(robot),
        name=arm_name(robot), load_factor=load_factor,
        base_link=robot.base_link or None,
    )


def _scorbot_params(friction):
    """The paper's ScorbotParams with sigma_8..13 from ``friction``."""
    if friction.kind != "coulomb_viscous":
        raise ArmLoadError(
            f"the analytic Scorbot model (eq 55) has viscous and Coulomb "
            f"friction: robot.friction.kind = {friction.kind!r} must be "
            "coulomb_viscous (or use robot.model: multibody)")
    neg = friction.coulomb_negative
    if neg is not None and list(neg) != list(friction.coulomb):
        raise ArmLoadError(
            "the analytic Scorbot model (eq 55) has symmetric Coulomb "
            "friction: robot.friction.coulomb_negative must equal coulomb"
        )
    sigma = list(PAPER_PARAMS.sigma)
    sigma[7:10] = [float(x) for x in friction.viscous]
    sigma[10:13] = [float(x) for x in friction.coulomb]
    return dataclasses.replace(PAPER_PARAMS, sigma=sigma)
