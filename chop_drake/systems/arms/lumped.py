"""A MultibodyPlant arm's inertial parameters: the nominal values the load
change scales (:func:`nominal_parameters`, :func:`scale_parameters`) and
the lumped parameters the adaptive CHOC estimates
(:class:`LumpedParameters`, and the model's side of them,
:class:`LumpedModel`)."""

import numpy as np
from pydrake.multibody.tree import (
    BodyIndex,
    JointActuatorIndex,
    SpatialInertia,
)

from chop_drake.systems.arms.chain_lumped import ChainParameters

# The names of a joint's friction parameters, per friction kind (in the
# order of Friction.linear_rows).
FRICTION_NAMES = {"coulomb_viscous": ("viscous", "coulomb_a", "coulomb_c"),
                  "sigmoid": ("viscous", "sigmoid_phi1")}


def nominal_parameters(plant, instance=None):
    """{body index: default SpatialInertia} and {actuator index: default
    rotor inertia} of a finalized plant (the values the load change
    scales); with ``instance``, of that model instance's bodies and
    actuators only."""
    if instance is None:
        body_indices = [BodyIndex(i) for i in range(1, plant.num_bodies())]
        actuators = [JointActuatorIndex(i)
                     for i in range(plant.num_actuators())]
    else:
        body_indices = plant.GetBodyIndices(instance)
        actuators = plant.GetJointActuatorIndices(instance)
    bodies = {}
    for i in body_indices:
        body = plant.get_body(i)
        if body.index() != plant.world_body().index():
            bodies[body.index()] = body.default_spatial_inertia()
    rotors = {
        int(i): plant.get_joint_actuator(i).default_rotor_inertia()
        for i in actuators
    }
    return bodies, rotors


def scale_parameters(plant, context, nominal, factor):
    """Sets every body's mass and rotational inertia and every rotor inertia
    to ``factor`` times ``nominal`` (from :func:`nominal_parameters`) in
    ``context`` (the plant's own); ``factor`` is one number or a pair of
    {body index: factor} and {actuator index: factor}."""
    bodies, rotors = nominal
    body_f, rotor_f = factor if isinstance(factor, tuple) else (
        dict.fromkeys(bodies, factor), dict.fromkeys(rotors, factor)
    )
    for index, M in bodies.items():
        plant.get_body(index).SetSpatialInertiaInBodyFrame(
            context,
            SpatialInertia(
                body_f.get(index, 0.0) * M.get_mass(), M.get_com(),
                M.get_unit_inertia(),
            ),
        )
    for i, value in rotors.items():
        plant.get_joint_actuator(JointActuatorIndex(i)).SetRotorInertia(
            context, rotor_f.get(i, 0.0) * value
        )


def moving_bodies(plant, nominal):
    """The bodies of ``nominal`` with mass that are not welded to the world
    (their inertia enters the dynamics)."""
    fixed = {b.index() for b in plant.GetBodiesWeldedTo(plant.world_body())}
    return [i for i, M in nominal[0].items()
            if i not in fixed and M.get_mass() > 0.0]


class LumpedParameters:
    """The MultibodyPlant arm's dynamics as linear in lumped parameters
    theta: one scale factor per moving body (its mass and rotational
    inertia), one per nonzero rotor inertia, and the linear friction
    coefficients of every joint (b, a, c; for the sigmoid friction b and
    phi1, its shape phi2, phi3 fixed at the nominal: see
    :attr:`chop_drake.systems.arms.base.Friction.linear_rows`). H, C v, G
    are linear in the scales (each body's contribution is additive), F in
    its coefficients.

    The regressor is evaluated numerically, one plant context per body (the
    others massless): Yp theta = H v and Yr theta = -C^T v + G + F, with
    C^T v = H_dot v - C v and H_dot v by central differences of H along v.
    Where the model's plant is a serial chain (``model.chain_reason`` is
    None), the same columns come from the chain kernels
    (:class:`~chop_drake.systems.arms.chain_lumped.ChainParameters`), and
    :attr:`chain` holds the chain's tables as functions of theta.
    """

    def __init__(self, model):
        plant = model.plant
        self.model = model
        nominal = nominal_parameters(plant, model.instance)
        self.bodies = moving_bodies(plant, nominal)
        self.rotors = [i for i, r in nominal[1].items() if r > 0.0]
        n = model.n
        self.names = (
            [f"scale {plant.get_body(b).name()}" for b in self.bodies]
            + [f"rotor scale {i}" for i in self.rotors]
            + [f"{k} {j}" for j in model.joint_names for k in
               FRICTION_NAMES[model.friction.kind]]
        )
        self.size = len(self.names)
        self._nominal = nominal
        zero = (dict.fromkeys(nominal[0], 0.0), dict.fromkeys(nominal[1], 0.0))
        self._contexts = []
        for b in self.bodies:
            ctx = plant.CreateDefaultContext()
            scale_parameters(plant, ctx, nominal, ({b: 1.0}, zero[1]))
            self._contexts.append(ctx)
        self._rotor_terms, rotor_contexts = [], []
        for i in self.rotors:
            ctx = plant.CreateDefaultContext()
            scale_parameters(plant, ctx, nominal, (zero[0], {i: 1.0}))
            rotor_contexts.append(ctx)
            self._rotor_terms.append(
                np.diag(model.joint_block(plant.CalcMassMatrix(ctx))))
        # The chain's tables as functions of theta, where the model's
        # plant is a serial chain (else None: the plant's calls).
        self.chain = None
        if model.chain_reason is None:
            rest = plant.CreateDefaultContext()
            scale_parameters(plant, rest, nominal, 0.0)
            chain = ChainParameters(plant, model._joints, self._contexts,
                                    rotor_contexts, rest)
            self.chain = chain if chain.reason is None else None
        self._rotor_diag = np.array(self._rotor_terms, dtype=float).reshape(
            len(self.rotors), n)
        f = model.friction.coeffs[list(model.friction.linear_rows)]
        self.nominal = np.concatenate([
            np.ones(len(self.bodies) + len(self.rotors)), f.T.ravel()])
        self._n = n

    @property
    def inertia_scales(self):
        """How many leading entries of theta scale a body's or a rotor's
        inertia. H(q, theta) = sum_k theta_k H_k(q) over them, every H_k
        positive semidefinite (a body's or a rotor's kinetic energy
        alone), so H(q, theta) - c H(q, theta0) is positive definite
        wherever theta_k > c theta0_k for every k (theta0_k > 0)."""
        return len(self.bodies) + len(self.rotors)

    def regressor(self, q, v, eps=1e-6):
        """(Yp, Yr), each n x size, in delta coordinates."""
        m, plant = self.model, self.model.plant
        n = self._n
        Yp = np.zeros((n, self.size))
        Yr = np.zeros((n, self.size))
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        qq, vq = (q, v) if m._identity else (m._Ti @ q, m._Ti @ v)
        # The chain needs the identity coordinates (chain_reason).
        if self.chain is not None:
            self.chain.regressor(q, v, eps, self._rotor_diag, m.friction,
                                 Yp, Yr)
            return Yp, Yr
        for k, ctx in enumerate(self._contexts):
            m.set_joint_positions(ctx, qq + eps * vq)
            Hp = m.joint_block(plant.CalcMassMatrix(ctx))
            m.set_joint_positions(ctx, qq - eps * vq)
            Hm = m.joint_block(plant.CalcMassMatrix(ctx))
            m.set_joint_positions(ctx, qq)
            m.set_joint_velocities(ctx, vq)
            H = m.joint_block(plant.CalcMassMatrix(ctx))
            Cv = m.joint_rows(plant.CalcBiasTerm(ctx))
            G = -m.joint_rows(plant.CalcGravityGeneralizedForces(ctx))
            Hdot_v = (Hp - Hm) @ vq / (2.0 * eps)
            Yp[:, k] = m._to_delta(H @ vq)
            Yr[:, k] = m._to_delta(Cv - Hdot_v + G)
        k0 = len(self._contexts)
        for k, diag in enumerate(self._rotor_terms):
            Yp[:, k0 + k] = m._to_delta(diag * vq)
        k0 += len(self._rotor_terms)
        basis = m.friction.basis(v)
        k = basis.shape[0]
        for j in range(n):
            Yr[j, k0 + k * j:k0 + k * j + k] = basis[:, j]
        return Yp, Yr

    def apply(self, theta, context=None):
        """Writes theta into the model's friction and, unless ``context``
        is None, into that plant context. Returns the chain's tables at
        theta (:attr:`chain`), or None."""
        nb, nr = len(self.bodies), len(self.rotors)
        if context is not None:
            scale_parameters(
                self.model.plant, context, self._nominal,
                (dict(zip(self.bodies, theta[:nb], strict=True)),
                 dict(zip(self.rotors, theta[nb:nb + nr], strict=True))),
            )
        friction = self.model.friction
        rows = list(friction.linear_rows)
        coeffs = friction.coeffs.copy()
        coeffs[rows] = np.asarray(theta[nb + nr:], dtype=float).reshape(
            self._n, len(rows)).T
        friction.coeffs = np.ascontiguousarray(coeffs)
        if self.chain is None:
            return None
        return self.chain.tables(theta[:nb], theta[nb:nb + nr])


class LumpedModel:
    """The adaptive CHOC's side of a MultibodyModel (a mixin): its lumped
    parameters theta, read, set and as the regressor's columns."""

    @property
    def lumped(self):
        """The :class:`LumpedParameters` of this arm (made on first use)."""
        if getattr(self, "_lumped", None) is None:
            self._lumped = LumpedParameters(self)
            self._theta = self._lumped.nominal * np.concatenate([
                np.full(len(self._lumped.bodies) + len(self._lumped.rotors),
                        self.load_factor),
                np.ones(self._lumped.size - len(self._lumped.bodies)
                        - len(self._lumped.rotors))])
        return self._lumped

    @property
    def parameters(self):
        """The lumped parameters theta (:class:`LumpedParameters`)."""
        self.lumped  # noqa: B018 (creates them)
        return self._theta.copy()

    def set_parameters(self, theta):
        """Uses the lumped parameters theta from now on: as the chain's
        tables, else written into the context (a call per body)."""
        theta = np.array(theta, dtype=float)
        lumped = self.lumped
        if np.array_equal(theta, self._theta):
            return
        tables = lumped.apply(theta, None if lumped.chain else self.context)
        self._theta = theta
        self._chain = tables if tables is not None else (
            "the parameters moved from the model's")

    def regressor(self, q, v):
        """(Yp, Yr): H v = Yp theta, -C^T v + G + F = Yr theta."""
        return self.lumped.regressor(q, v)
