"""Any arm that Drake's Parser loads, as a :class:`RobotModel`.

:class:`MultibodyModel` wraps a continuous ``MultibodyPlant`` of a URDF or
SDF: H from ``CalcMassMatrix`` (reflected rotor inertia included, from the
``drake:rotor_inertia`` and ``drake:gear_ratio`` actuator tags), C v from
``CalcBiasTerm`` and G = -``CalcGravityGeneralizedForces``. MultibodyPlant
has no Coulomb joint friction, so the friction of
:mod:`chop_drake.systems.arms.base` is added outside it. Where the plant
is a serial chain of the controlled revolute joints (every shipped
multibody arm), H and C v + G come instead from the numba kernels of
:mod:`chop_drake.systems.arms.chain`, built from the same context's
parameters (equal to the plant's calls to round-off, several times
faster); :attr:`MultibodyModel.chain_reason` says why not otherwise.

Controller coordinates: delta = T q for a constant invertible T (the
Scorbot's URDF elbow angle is relative, delta_3 = q_2 + q_3); T = I for
every other shipped arm. In delta coordinates H_delta = T^-T H T^-1,
C_delta v = T^-T (C v) and G_delta = T^-T G, and tau_q = T^T tau_delta.

A model is built from a model file (:class:`MultibodyModel`, the config
route: its own continuous plant) or from a user's finalized plant,
continuous or discrete, and optionally one model instance of it
(:meth:`MultibodyModel.from_plant`): then delta = q of that instance's
joints, and H, C v, G are the rows (and columns) of that instance's
velocities (exact when no other instance moves it). Joint damping
(``<dynamics damping=...>``) is part of the viscous friction.

The load change scales every body's mass and rotational inertia (centres
of mass fixed), every rotor inertia and the friction by one factor
(:func:`scale_parameters`); the adaptive CHOC moves the lumped parameters
(:class:`LumpedParameters`), on a chain as the kernels' tables.
"""

import copy
import dataclasses
from pathlib import Path

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable

from chop_drake.systems.arms.base import Friction, FrictionConfig, RobotModel
from chop_drake.systems.arms.chain import (
    chain_dynamics,
    chain_model_dynamics,
    chain_tables,
)
from chop_drake.systems.arms.joints import (
    ArmLoadError,
    add_arm,
    arm_joints,
    joint_damping,
    joint_vector,
)
from chop_drake.systems.arms.lumped import (
    LumpedModel,
    nominal_parameters,
    scale_parameters,
)


class MultibodyModel(LumpedModel, RobotModel):
    """A URDF/SDF arm in MultibodyPlant, in controller coordinates.

    Args:
        model_file: URDF or SDF path.
        end_effector: the name of the frame whose origin is the task-space
            point.
        friction: a :class:`chop_drake.systems.arms.base.FrictionConfig`
            (joint side, delta coordinates). The model file's joint
            damping is added to its viscous terms.
        torque_lower, torque_upper: bounds per joint (N*m).
        joints: the expected joint names in controller order (checked), or
            None.
        coordinates: T of delta = T q (n x n), or None for the identity.
        name: a label.
        load_factor: every inertial and friction parameter times this.
        base_link: a root link to weld to the world (a URDF whose root is
            free), or None.
    """

    def __init__(self, model_file, end_effector, friction, torque_lower,
                 torque_upper, joints=None, coordinates=None, name="",
                 load_factor=1.0, base_link=None):
        plant = MultibodyPlant(0.0)
        add_arm(plant, model_file, base_link)
        plant.Finalize()
        self._rebuild = lambda factor: MultibodyModel(
            model_file, end_effector, friction, torque_lower, torque_upper,
            joints, coordinates, name, factor, base_link)
        self._setup(plant, None, end_effector, friction, torque_lower,
                    torque_upper, coordinates, name or Path(model_file).stem,
                    load_factor, where=str(model_file))
        if joints is not None and list(joints) != list(self.joint_names):
            raise ArmLoadError(
                f"{model_file}: expected the joints {list(joints)} in this "
                f"order, the model has {list(self.joint_names)}"
            )

    @classmethod
    def from_plant(cls, plant, model_instance=None, *, torque_lower,
                   torque_upper, friction=None, end_effector=None, name="",
                   load_factor=1.0):
        """The model of a user's finalized ``plant`` (continuous or
        discrete), or of its ``model_instance``'s joints: delta = q of
        those joints in velocity order.

        Args:
            plant: a finalized MultibodyPlant (its own context is made
                here; the caller's diagram is not touched).
            model_instance: the controlled instance, or None for the whole
                plant.
            torque_lower, torque_upper: bounds per joint (N*m).
            friction: a FrictionConfig, or None for none (the joint damping
                of the plant is added either way).
            end_effector: the task-space frame's name (default: the body
                frame of the instance's last joint's child).
            name: a label (default: the instance's name).
            load_factor: every inertial and friction parameter times this.
        """
        if not plant.is_finalized():
            raise ArmLoadError("the plant must be finalized (call "
                               "plant.Finalize() first)")
        self = cls.__new__(cls)
        joints, _, _ = arm_joints(plant, model_instance)
        n = len(joints)
        if friction is None:
            friction = FrictionConfig(viscous=[0.0] * n, coulomb=[0.0] * n)
        if end_effector is None:
            end_effector = joints[-1].child_body().body_frame().name()
        if not name:
            name = (plant.GetModelInstanceName(model_instance)
                    if model_instance is not None else "arm")
        self._rebuild = lambda factor: cls.from_plant(
            plant, model_instance, torque_lower=torque_lower,
            torque_upper=torque_upper, friction=friction,
            end_effector=end_effector, name=name, load_factor=factor)
        self._setup(plant, model_instance, end_effector, friction,
                    torque_lower, torque_upper, None, name, load_factor,
                    where=name)
        return self

    def _setup(self, plant, instance, end_effector, friction, torque_lower,
               torque_upper, coordinates, name, load_factor, where):
        self.name = name
        self.plant = plant
        self.instance = instance
        found, self._velocity_indices, self.actuation_matrix = arm_joints(
            plant, instance)
        self.n = n = len(found)
        self._joints = found
        self._whole = instance is None or n == plant.num_velocities()
        self.joint_names = tuple(j.name() for j in found)
        scope = () if instance is None else (instance,)
        if not plant.HasFrameNamed(end_effector, *scope):
            raise ArmLoadError(
                f"{where} has no frame named {end_effector!r} (the "
                "robot's end_effector)"
            )
        self.end_effector = end_effector
        self._frame = plant.GetFrameByName(end_effector, *scope)
        T = np.eye(n) if coordinates is None else np.asarray(
            coordinates, dtype=float
        )
        self.T = T
        self._identity = np.array_equal(T, np.eye(n))
        self._Ti = np.linalg.inv(T)
        damping = joint_damping(found)
        if np.any(damping != 0.0):
            if not self._identity:
                raise ArmLoadError(
                    f"{where}: joint damping in non-identity controller "
                    "coordinates is not supported"
                )
            # A sigmoid friction's viscous may be empty (0).
            b = (np.zeros(n) if friction.kind == "sigmoid"
                 and not friction.viscous else
                 np.asarray(friction.viscous, dtype=float))
            friction = dataclasses.replace(friction, viscous=list(b + damping))
        self.friction = Friction(friction, scale=load_factor)
        if self.friction.n != n:
            raise ArmLoadError(
                f"friction has {self.friction.n} joints, the model {n}"
            )
        self.torque_lower = joint_vector(torque_lower, n, "torque lower bound")
        self.torque_upper = joint_vector(torque_upper, n, "torque upper bound")
        lo = self.joint_rows(plant.GetPositionLowerLimits())
        hi = self.joint_rows(plant.GetPositionUpperLimits())
        # Limits in delta coordinates: exact for T = I, else unbounded.
        self.position_lower = lo if self._identity else np.full(n, -np.inf)
        self.position_upper = hi if self._identity else np.full(n, np.inf)
        self.load_factor = float(load_factor)
        self.context = plant.CreateDefaultContext()
        if load_factor != 1.0:
            scale_parameters(plant, self.context,
                             nominal_parameters(plant, instance), load_factor)
        # The parameters the model was built with (initial_mass_matrix).
        self._initial_context = self.context.Clone()
        # The chain kernels' constants, or why the plant's calls are used
        # (None: not looked at yet); the last H(q) (mass_matrix).
        self._chain, self._mass_memo = None, (None, None, None)

    # -- the instance's rows of the plant's vectors -------------------------
    @property
    def end_effector_frame(self):
        """The plant's Frame of the task-space point."""
        return self._frame

    def joint_rows(self, x):
        """The entries of a plant-wide vector (positions = velocities for
        1-dof joints) that belong to the controlled joints."""
        return x if self._whole else np.asarray(x)[self._velocity_indices]

    def joint_block(self, M):
        """The controlled joints' block of a plant-wide nv x nv matrix."""
        if self._whole:
            return M
        i = self._velocity_indices
        return M[np.ix_(i, i)]

    def set_joint_positions(self, context, q):
        """Writes the joint positions q (plant coordinates) in context."""
        if self.instance is None:
            self.plant.SetPositions(context, q)
        else:
            self.plant.SetPositions(context, self.instance, q)

    def set_joint_velocities(self, context, v):
        """Writes the joint velocities v (plant coordinates) in context."""
        if self.instance is None:
            self.plant.SetVelocities(context, v)
        else:
            self.plant.SetVelocities(context, self.instance, v)

    def default_positions(self):
        """The plant's default positions of the controlled joints (delta)."""
        q = self.joint_rows(self.plant.GetDefaultPositions())
        return q if self._identity else self.T @ q

    def _set(self, q, v=None):
        q = np.asarray(q, dtype=float)
        if not self._identity:
            q = self._Ti @ q
        self.set_joint_positions(self.context, q)
        if v is not None:
            v = np.asarray(v, dtype=float)
            self.set_joint_velocities(
                self.context, v if self._identity else self._Ti @ v
            )

    def _to_delta(self, x):
        """A joint-space covector (generalized force) in delta coordinates."""
        return x if self._identity else self._Ti.T @ x

    @property
    def chain_reason(self):
        """None when H and C v + G come from the chain kernels, else why
        they come from the plant's calls (a string)."""
        chain = self._chain_tables()
        return chain if isinstance(chain, str) else None

    @property
    def chain_tables(self):
        """The chain kernels' constants (:func:`chain_tables`), or None
        (:attr:`chain_reason` says why)."""
        chain = self._chain_tables()
        return None if isinstance(chain, str) else chain

    def without_chain(self):
        """A copy (sharing the plant and its context, with the parameters)
        that calls the plant for H, C v + G (``chop-drake bench``)."""
        if getattr(self, "_lumped", None) is not None:
            self._lumped.apply(self._theta, self.context)
        other = copy.copy(self)
        other._chain = "without_chain(): the plant's calls"
        return other

    def _chain_tables(self):
        if self._chain is None:
            self._chain = ("the controller coordinates are not the plant's"
                           if not self._identity else chain_tables(
                               self.plant, self.context, self._joints))
            self._initial_chain = self._chain
        return self._chain

    def _chain_call(self, q, v, H, h, gravity=True, tables=None):
        E, p, axis, mass, mc, Io, g, reflected = tables or self._chain
        chain_dynamics(np.ascontiguousarray(q, dtype=float),
                       np.ascontiguousarray(v, dtype=float), E, p, axis,
                       mass, mc, Io, g if gravity else np.zeros(3),
                       reflected, H, h)

    def mass_matrix(self, q, tables=None):
        if not isinstance(self._chain_tables(), str) or tables:
            # The last H(q) is kept, with its tables (so their id stays
            # theirs): the critic and the feedforward ask at the same q in
            # each evaluation, and H does not depend on v.
            q, tables = np.ascontiguousarray(q, float), tables or self._chain
            key, memo = (q.tobytes(), id(tables)), self._mass_memo
            if key != memo[0]:
                H = np.empty((self.n, self.n))
                self._chain_call(q, np.zeros(self.n), H, np.empty(0),
                                 tables=tables)
                self._mass_memo = memo = (key, H, tables)
            return memo[1].copy()
        self._set(q)
        M = self.joint_block(self.plant.CalcMassMatrix(self.context))
        return M if self._identity else self._Ti.T @ M @ self._Ti

    def initial_mass_matrix(self, q):
        """H(q) with the parameters the model was built with (kept)."""
        self._chain_tables()
        if not isinstance(self._initial_chain, str):
            return self.mass_matrix(q, self._initial_chain)
        q = np.asarray(q, dtype=float)
        self.set_joint_positions(self._initial_context,
                                 q if self._identity else self._Ti @ q)
        M = self.joint_block(self.plant.CalcMassMatrix(self._initial_context))
        return M if self._identity else self._Ti.T @ M @ self._Ti

    def bias(self, q, v, gravity=True):
        if not isinstance(self._chain_tables(), str):
            h = np.empty(self.n)
            self._chain_call(q, v, np.empty((0, 0)), h, gravity)
            return h
        self._set(q, v)
        h = self.plant.CalcBiasTerm(self.context)
        if gravity:
            h = h - self.plant.CalcGravityGeneralizedForces(self.context)
        return self._to_delta(self.joint_rows(h))

    def dynamics(self, q, v):
        if not isinstance(self._chain_tables(), str):
            q, v = (np.ascontiguousarray(x, dtype=float) for x in (q, v))
            H, h = self.mass_matrix(q), np.empty(self.n)
            chain_model_dynamics(q, v, self._chain, self.friction.coeffs,
                                 self.friction.epsilon, np.empty((0, 0)), h)
            return H, h
        H = self.mass_matrix(q)
        self.set_joint_velocities(
            self.context,
            np.asarray(v, dtype=float) if self._identity
            else self._Ti @ np.asarray(v, dtype=float),
        )
        h = self.plant.CalcBiasTerm(self.context) - (
            self.plant.CalcGravityGeneralizedForces(self.context)
        )
        return H, self._to_delta(self.joint_rows(h)) + self.friction(v)

    def forward_kinematics(self, q):
        self._set(q)
        return self.plant.CalcPointsPositions(
            self.context, self._frame, np.zeros(3),
            self.plant.world_frame(),
        ).reshape(3)

    def task_jacobian(self, q, orientation=False):
        """d p / d delta (3 x n), or [d p; angular] (6 x n) with
        ``orientation``, of the end effector in the world frame."""
        self._set(q)
        J = self.plant.CalcJacobianSpatialVelocity(
            self.context, JacobianWrtVariable.kV, self._frame, np.zeros(3),
            self.plant.world_frame(), self.plant.world_frame(),
        )
        J = np.vstack([J[3:], J[:3]]) if orientation else J[3:]
        if not self._whole:
            J = J[:, self._velocity_indices]
        return J if self._identity else J @ self._Ti

    def scaled(self, factor):
        return self._rebuild(self.load_factor * factor)
