"""Any arm as a Drake MultibodyPlant in the plant slot of the diagram.

:class:`MultibodyArmPlant` wraps a continuous MultibodyPlant (and its
SceneGraph) of the arm's URDF/SDF: H delta_ddot + C delta_dot + G + F =
tau - tau_d (eq 3) with H, C, G from the MultibodyPlant and the friction F
of :mod:`chop_drake.systems.arms.base` added as a joint torque (Drake has
no Coulomb joint friction). Inputs and outputs are in the controller's
coordinates delta = T q (the Scorbot's URDF elbow angle is relative;
T = I for the other arms). The load change scales every mass, inertia,
rotor inertia and friction coefficient in the context
(:meth:`MultibodyArmPlant.SetLoadFactor`).
"""

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import (
    BasicVector,
    Diagram,
    DiagramBuilder,
    LeafSystem,
)
from pydrake.systems.primitives import MatrixGain

from chop_drake.systems.arms.base import (
    Friction,
    friction_into,
    scale_friction,
)
from chop_drake.systems.arms.joints import actuated_joints, add_arm
from chop_drake.systems.arms.lumped import (
    nominal_parameters,
    scale_parameters,
)


class _DeltaToJointTorque(LeafSystem):
    """u = B^T T^T (tau - tau_d - F(delta_dot)), the plant's actuation.

    .. pydrake_system::

        name: _DeltaToJointTorque
        input_ports:
        - tau
        - tau_d (optional)
        - x
        output_ports:
        - u

    The friction coefficients are a numeric parameter (index 0, the rows
    of :class:`Friction` (b, a, c, and the sigmoid's), flattened) so the
    load change can scale them in a context.
    """

    def __init__(self, friction, actuation_matrix, T):
        """
        Args:
            friction: a :class:`chop_drake.systems.arms.base.Friction`.
            actuation_matrix: the plant's B (tau_q = B u).
            T: delta = T q (n x n).
        """
        super().__init__()
        n = friction.n
        self._n, self._eps, self._T = n, friction.epsilon, T
        self._tau = self.DeclareVectorInputPort(name="tau", size=n)
        self._tau_d = self.DeclareVectorInputPort(name="tau_d", size=n)
        self._x = self.DeclareVectorInputPort(name="x", size=2 * n)
        self.DeclareNumericParameter(BasicVector(friction.coeffs.ravel()))
        self._map = np.asarray(actuation_matrix).T @ T.T
        # The common case skips the products (exact: an identity's are).
        self._T_identity = np.array_equal(T, np.eye(n))
        self._map_identity = np.array_equal(self._map, np.eye(n))
        self.DeclareVectorOutputPort(
            name="u", size=n, calc=self.CalcJointTorque
        )

    def CalcJointTorque(self, context, output):
        n = self._n
        tau = self._tau.Eval(context)
        if self._tau_d.HasValue(context):
            tau = tau - self._tau_d.Eval(context)
        v = self._x.Eval(context)[n:]
        delta_dot = v if self._T_identity else self._T @ v
        coeffs = context.get_numeric_parameter(0).value().reshape(-1, n)
        F = np.empty(n)
        friction_into(delta_dot, coeffs, self._eps, F)
        u = tau - F
        output.SetFromVector(u if self._map_identity else self._map @ u)


class MultibodyArmPlant(Diagram):
    """An arm's MultibodyPlant with friction, in delta coordinates.

    .. pydrake_system::

        name: MultibodyArmPlant
        input_ports:
        - tau
        - tau_d (optional)
        output_ports:
        - state
        - query

    ``tau``, ``tau_d`` (zero when unconnected) are torques in delta
    coordinates (N*m); ``state`` is [delta; delta_dot]; ``query`` is the
    SceneGraph query object (for MeshcatVisualizer). The continuous state is
    the MultibodyPlant's [q; v]: set it with :meth:`SetDeltaState`.
    """

    def __init__(self, model_file, friction, coordinates=None,
                 initial_state=None, time_step=0.0, base_link=None):
        """
        Args:
            model_file: the arm's URDF/SDF.
            friction: a FrictionConfig (joint side, delta coordinates).
            coordinates: T of delta = T q, or None (identity).
            initial_state: default [delta; delta_dot] (2n), or None
                (zeros). Nonzero velocities are set by
                :meth:`SetDeltaState` in a context (MultibodyPlant's
                defaults hold positions only).
            time_step: MultibodyPlant time step (0 = continuous).
            base_link: a root link to weld to the world, or None.
        """
        super().__init__()
        builder = DiagramBuilder()
        self.plant, scene_graph = AddMultibodyPlantSceneGraph(
            builder, time_step
        )
        add_arm(self.plant, model_file, base_link)
        self.plant.Finalize()
        n = self.n = len(actuated_joints(self.plant))
        T = np.eye(n) if coordinates is None else np.asarray(coordinates)
        self._T, self._Ti = T, np.linalg.inv(T)
        self._nominal = nominal_parameters(self.plant)
        self._friction = Friction(friction)
        x0 = np.zeros(2 * n) if initial_state is None else np.asarray(
            initial_state, dtype=float
        )
        if x0.shape != (2 * n,):
            raise ValueError(f"initial_state: {x0.size} entries, need {2 * n}")
        self.initial_state = x0
        self.plant.SetDefaultPositions(self._Ti @ x0[:n])
        torque = builder.AddNamedSystem("friction_and_map", _DeltaToJointTorque(
            self._friction, self.plant.MakeActuationMatrix(), T
        ))
        self._torque = torque
        state = self.plant.get_state_output_port()
        builder.Connect(state, torque.GetInputPort("x"))
        if not np.array_equal(T, np.eye(n)):
            # [delta; delta_dot] = [T q; T v], by Drake's own block.
            to_delta = builder.AddNamedSystem(
                "to_delta", MatrixGain(np.kron(np.eye(2), T)))
            builder.Connect(state, to_delta.get_input_port())
            state = to_delta.get_output_port()
        builder.Connect(
            torque.GetOutputPort("u"), self.plant.get_actuation_input_port()
        )
        builder.ExportInput(torque.GetInputPort("tau"), "tau")
        builder.ExportInput(torque.GetInputPort("tau_d"), "tau_d")
        builder.ExportOutput(state, "state")
        builder.ExportOutput(scene_graph.get_query_output_port(), "query")
        builder.BuildInto(self)

    def SetDeltaState(self, context, x):
        """Sets [delta; delta_dot] (2n) in ``context`` (this system's)."""
        x = np.asarray(x, dtype=float)
        n = self.n
        plant_context = self.GetMutableSubsystemContext(self.plant, context)
        self.plant.SetPositionsAndVelocities(
            plant_context, np.concatenate([self._Ti @ x[:n], self._Ti @ x[n:]])
        )

    def SetLoadFactor(self, context, factor):
        """Every mass, inertia, rotor inertia and friction coefficient
        times ``factor`` (from the nominal values) in ``context`` (this
        system's): the paper's load change."""
        scale_parameters(
            self.plant, self.GetMutableSubsystemContext(self.plant, context),
            self._nominal, factor,
        )
        self.GetMutableSubsystemContext(
            self._torque, context
        ).get_mutable_numeric_parameter(0).SetFromVector(
            scale_friction(self._friction.coeffs, factor).ravel()
        )
