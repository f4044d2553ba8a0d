"""Loading an arm into a MultibodyPlant and finding the joints a controller
drives: a fully actuated chain of 1-dof joints, the whole plant or one
model instance of it.

Most URDFs in the wild leave their root link (``base``, ``panda_link0``)
free, which Drake parses as a floating body: :func:`add_arm` welds a named
root link to the world (the config's ``robot.base_link``), and the error
for a floating arm names that fix and its Drake equivalent
(``plant.WeldFrames``).
"""

import os
from pathlib import Path

import numpy as np
from pydrake.multibody.parsing import Parser


class ArmLoadError(ValueError):
    """A model file or plant that cannot serve as a fully actuated arm."""


def make_parser(plant, model_name_prefix=""):
    """A Parser for ``plant`` that also works under DRAKE_ALLOW_NETWORK.

    Drake's default PackageMap registers its remote ``drake_models``
    package in every Parser; when DRAKE_ALLOW_NETWORK is set without
    ``package_map`` (e.g. ``DRAKE_ALLOW_NETWORK=meshcat``) and that package
    is not in Drake's download cache, the registration itself fails, even
    though no model here uses it. The registration is let through; a
    download would still be refused, since Drake checks the variable again
    when it fetches.
    """
    allowed = os.environ.get("DRAKE_ALLOW_NETWORK")
    if allowed is None or "package_map" in allowed.split(":"):
        return Parser(plant, model_name_prefix)
    os.environ["DRAKE_ALLOW_NETWORK"] = f"{allowed}:package_map"
    try:
        return Parser(plant, model_name_prefix)
    finally:
        os.environ["DRAKE_ALLOW_NETWORK"] = allowed


def add_arm(plant, model_file, base_link=None):
    """Parses ``model_file`` (URDF/SDF path) into ``plant`` (not finalized)
    and, with ``base_link``, welds that link to the world; returns the
    model instances."""
    path = Path(model_file)
    if not path.is_file():
        raise ArmLoadError(f"robot model file {model_file!r} does not exist")
    try:
        instances = make_parser(plant).AddModels(str(path))
    except RuntimeError as e:
        raise ArmLoadError(f"cannot parse {model_file!r}: {e}") from None
    if base_link:
        if not plant.HasBodyNamed(base_link):
            raise ArmLoadError(
                f"robot.base_link = {base_link!r}: {path.name} has no link "
                f"of that name"
            )
        plant.WeldFrames(plant.world_frame(),
                         plant.GetBodyByName(base_link).body_frame())
    return instances


def _floating_hint(plant):
    try:
        names = sorted(plant.get_body(b).name()
                       for b in plant.GetFloatingBaseBodies())
    except RuntimeError:
        names = []
    if not names:
        return ""
    return (f"; its root link {names[0]!r} is free (a floating base): weld "
            f"it to the world with robot.base_link: {names[0]} in the "
            f"config, or plant.WeldFrames(plant.world_frame(), "
            f"plant.GetFrameByName({names[0]!r})) before plant.Finalize()")


def arm_joints(plant, instance=None):
    """The actuated joints of a finalized plant (or of its model instance
    ``instance``) in velocity order, and the actuation matrix of that
    instance (n x n: generalized force = B u, u in the order of the
    instance's actuation input port), after checking that they are a fully
    actuated set of 1-dof joints."""
    if instance is None:
        nq, nv = plant.num_positions(), plant.num_velocities()
        nu = plant.num_actuators()
        actuators = [plant.get_joint_actuator(i)
                     for i in plant.GetJointActuatorIndices()]
        label = "the model"
    else:
        nq, nv = plant.num_positions(instance), plant.num_velocities(instance)
        nu = plant.num_actuated_dofs(instance)
        actuators = [plant.get_joint_actuator(i)
                     for i in plant.GetJointActuatorIndices(instance)]
        label = f"model instance {plant.GetModelInstanceName(instance)!r}"
    if nu == 0 or nq != nu or nv != nu:
        raise ArmLoadError(
            f"{label} has {nq} positions, {nv} velocities and {nu} "
            "actuators: an arm must be fully actuated with 1-dof joints (no "
            "floating base)" + _floating_hint(plant)
        )
    joints = [a.joint() for a in actuators]
    if any(j.num_velocities() != 1 for j in joints):
        raise ArmLoadError("every actuator must drive one 1-dof joint")
    starts = [j.velocity_start() for j in joints]
    order = sorted(range(nu), key=lambda k: starts[k])
    vel = sorted(starts)
    B = np.zeros((nu, nu))
    for k, a in enumerate(order):
        B[k, a] = 1.0
    return [joints[a] for a in order], np.asarray(vel, dtype=int), B


def actuated_joints(plant):
    """The actuated joints of a finalized plant, in actuator order, after
    checking that the plant is a fully actuated chain of 1-dof joints
    declared in joint order (the config route's model files)."""
    joints, _, B = arm_joints(plant)
    if not np.array_equal(B, np.eye(len(joints))):
        starts = [j.velocity_start() for j in
                  (plant.get_joint_actuator(i).joint()
                   for i in plant.GetJointActuatorIndices())]
        raise ArmLoadError(
            "the actuators must be declared in joint order (actuator i on "
            f"velocity i); got velocity indices {starts}"
        )
    return joints


def joint_damping(joints):
    """The default viscous damping (N*m*s/rad) of each 1-dof joint, which
    MultibodyPlant applies (URDF ``<dynamics damping=...>``)."""
    return np.array([float(j.default_damping_vector()[0]) for j in joints])


def joint_vector(value, n, what):
    """``value`` (one number or n) as n floats, or an ArmLoadError naming
    ``what``."""
    x = np.asarray(value, dtype=float).reshape(-1)
    if x.size == 1:
        x = np.full(n, float(x[0]))
    if x.size != n:
        raise ArmLoadError(f"{what}: {x.size} entries for {n} joints")
    return x


__all__ = ["ArmLoadError", "actuated_joints", "add_arm", "arm_joints",
           "joint_damping", "joint_vector", "make_parser"]
