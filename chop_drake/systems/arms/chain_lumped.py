"""The lumped parameters of a serial-chain arm (:class:`~chop_drake.systems.
arms.lumped.LumpedParameters`) by the chain kernels of
:mod:`chop_drake.systems.arms.chain`, without a call into the plant.

Each lumped body scale theta_b multiplies that body's mass and rotational
inertia (its centre of mass fixed), so every link's mass, first moment
m c and rotational inertia I_o in the chain's tables is linear in the
scales, and so is each rotor's reflected inertia:

    table(theta) = table_rest + sum_b theta_b table_b,

with table_b the tables of a context in which only body b (or rotor b)
keeps its nominal parameters, and table_rest those of the bodies that are
not estimated. :class:`ChainParameters` keeps those tables: the adaptive
CHOC's model moves theta at every evaluation and keeps the kernels, and
the regressor's body columns come from :func:`chain_regressor`, the same
Newton-Euler pass as the model's dynamics. tests/test_chain.py checks both
against the plant's own calls.
"""

import numpy as np

from chop_drake.jit import njit
from chop_drake.systems.arms.base import friction_basis_into
from chop_drake.systems.arms.chain import (
    chain_rotations,
    chain_tables,
    newton_euler,
)


@njit
def chain_regressor(q, v, E, p, axis, mass, mc, Io, g, eps, Yp, Yr):
    """Column b of Yp and Yr for body b alone (mass[b], mc[b], Io[b]: its
    chain tables, :func:`~chop_drake.systems.arms.chain.chain_tables`):
    Yp[:, b] = H_b(q) v and Yr[:, b] = C_b(q, v) v + G_b(q) - H_dot_b v,
    with H_dot_b v by central differences of H_b v along v (step eps), as
    :meth:`LumpedParameters.regressor` forms them from the plant's calls.
    Columns from mass.shape[0] on are left untouched."""
    n = q.shape[0]
    R = np.empty((n, 3, 3))
    Rp = np.empty((n, 3, 3))
    Rm = np.empty((n, 3, 3))
    chain_rotations(q, E, axis, R)
    chain_rotations(q + eps * v, E, axis, Rp)
    chain_rotations(q - eps * v, E, axis, Rm)
    work = np.empty((5 * n + 6, 3))
    zero = np.zeros(n)
    a0 = np.zeros(3)
    ag = np.empty(3)
    for i in range(3):
        ag[i] = -g[i]
    col, h = np.empty(n), np.empty(n)
    hp, hm = np.empty(n), np.empty(n)
    for b in range(mass.shape[0]):
        newton_euler(R, p, axis, mass[b], mc[b], Io[b], a0, zero, v, col,
                     work)
        newton_euler(R, p, axis, mass[b], mc[b], Io[b], ag, v, zero, h, work)
        newton_euler(Rp, p, axis, mass[b], mc[b], Io[b], a0, zero, v, hp,
                     work)
        newton_euler(Rm, p, axis, mass[b], mc[b], Io[b], a0, zero, v, hm,
                     work)
        for i in range(n):
            Yp[i, b] = col[i]
            Yr[i, b] = h[i] - (hp[i] - hm[i]) / (2.0 * eps)


@njit
def lumped_regressor(q, v, E, p, axis, mass, mc, Io, g, eps, rotor_diag,
                     coeffs, friction_eps, sigmoid, Yp, Yr):
    """The whole lumped regressor (:meth:`~chop_drake.systems.arms.lumped.
    LumpedParameters.regressor`) in one call: the bodies' columns
    (:func:`chain_regressor`), then a column per rotor (rotor_diag[r] * v,
    the rotor's diagonal inertia times v), then per joint its friction
    basis (:func:`~chop_drake.systems.arms.base.friction_basis_into`) on
    that joint's row. Fills Yp and Yr (zeroed first)."""
    n, size = Yp.shape
    for i in range(n):
        for k in range(size):
            Yp[i, k] = 0.0
            Yr[i, k] = 0.0
    chain_regressor(q, v, E, p, axis, mass, mc, Io, g, eps, Yp, Yr)
    k0 = mass.shape[0]
    for r in range(rotor_diag.shape[0]):
        for i in range(n):
            Yp[i, k0 + r] = rotor_diag[r, i] * v[i]
    k0 += rotor_diag.shape[0]
    kb = 2 if sigmoid else 3
    basis = np.empty((kb, n))
    friction_basis_into(v, coeffs, friction_eps, sigmoid, basis)
    for j in range(n):
        for i in range(kb):
            Yr[j, k0 + kb * j + i] = basis[i, j]


class ChainParameters:
    """The chain tables of a serial-chain arm as linear functions of its
    lumped body and rotor scales.

    Args:
        plant: the arm's finalized MultibodyPlant.
        joints: its controlled joints, in velocity order.
        body_contexts: per lumped body, a context in which only that body
            has its nominal mass and inertia (every rotor at zero).
        rotor_contexts: per lumped rotor, a context in which only that
            rotor has its nominal inertia.
        rest_context: a context with every lumped body and rotor at zero
            (the parameters that are not estimated).

    :attr:`reason` is None, or why the chain kernels do not apply (a
    string; then the model keeps the plant's calls).
    """

    def __init__(self, plant, joints, body_contexts, rotor_contexts,
                 rest_context):
        self.reason = None
        rest = chain_tables(plant, rest_context, joints)
        if isinstance(rest, str):
            self.reason = rest
            return
        bodies = [chain_tables(plant, c, joints) for c in body_contexts]
        rotors = [chain_tables(plant, c, joints)[7] for c in rotor_contexts]
        E, p, axis, mass, mc, Io, g, reflected = rest
        self._kinematics = (E, p, axis)
        self._gravity = g
        nb, n = len(bodies), len(joints)
        self.mass = np.array([b[3] for b in bodies]).reshape(nb, n)
        self.mc = np.array([b[4] for b in bodies]).reshape(nb, n, 3)
        self.Io = np.array([b[5] for b in bodies]).reshape(nb, n, 3, 3)
        # mass, mc, Io of each body as one row (tables: one product).
        self._rows = np.hstack([self.mass, self.mc.reshape(nb, -1),
                                self.Io.reshape(nb, -1)])
        self._rest = np.concatenate([mass, mc.ravel(), Io.ravel()])
        self.reflected = np.array(rotors).reshape(len(rotors), n)
        self._rest_reflected = reflected
        if not all(np.all(np.isfinite(x)) for x in (
                self._rows, self._rest, self.reflected, reflected)):
            self.reason = "a lumped body's inertia is not finite"

    def tables(self, body_scales, rotor_scales):
        """The chain tables (E, p, axis, mass, mc, Io, g, reflected) with
        the lumped bodies and rotors at those scales."""
        n = self._rest_reflected.shape[0]
        flat = self._rest + np.asarray(body_scales, dtype=float) @ self._rows
        reflected = self._rest_reflected + np.asarray(
            rotor_scales, dtype=float) @ self.reflected
        return (*self._kinematics, flat[:n], flat[n:4 * n].reshape(n, 3),
                flat[4 * n:].reshape(n, 3, 3), self._gravity, reflected)

    def regressor(self, q, v, eps, rotor_diag, friction, Yp, Yr):
        """Writes the whole regressor (:func:`lumped_regressor`):
        ``rotor_diag`` (rotors x n), ``friction`` the model's
        :class:`~chop_drake.systems.arms.base.Friction`."""
        E, p, axis = self._kinematics
        lumped_regressor(np.ascontiguousarray(q, dtype=float),
                         np.ascontiguousarray(v, dtype=float), E, p, axis,
                         self.mass, self.mc, self.Io, self._gravity, eps,
                         rotor_diag, friction.coeffs, friction.epsilon,
                         friction.kind == "sigmoid", Yp, Yr)
