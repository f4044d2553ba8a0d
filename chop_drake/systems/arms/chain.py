"""A MultibodyPlant arm that is a serial chain of revolute joints, as numba
kernels: its H(q) and h(q, v) = C(q, v) v + G(q) without a call into the
plant.

The controller's model evaluates H and h at every sample (and every
derivative evaluation); through the plant's ``CalcMassMatrix``,
``CalcBiasTerm`` and ``CalcGravityGeneralizedForces`` and their Python
bindings that is 23.4 us for the Panda, through these kernels 9.6 us, the
friction and the Python call included (``chop-drake bench --quick``). They
are the recursive Newton-Euler algorithm (Luh, Walker and Paul, "On-Line
Computational Schemes for Mechanical Manipulators", J. Dyn. Sys., Meas.,
Control 102(2), 1980) in the joints' own frames:

- frame k is joint k's frame on its child body (M_k), whose origin lies on
  the joint axis a_k; in frame k - 1 it sits at p_k with orientation
  R_k = E_k Rot(a_k, q_k), where (E_k, p_k) is the fixed pose of joint k's
  frame on its parent (F_k) in frame k - 1 (frame -1: the world);
- body k is the child body of joint k with every body welded to it
  (``MultibodyPlant.CalcSpatialInertia`` about M_k's origin, in M_k);
- h is the Newton-Euler torque at v_dot = 0 with the base accelerating at
  -g (gravity), and column j of H the torque at v = 0, v_dot = e_j, no
  gravity, plus the joint actuator's reflected rotor inertia on the
  diagonal (as ``CalcMassMatrix`` adds it).

:func:`chain_tables` reads these constants from a plant's context, or says
why the plant is not such a chain (then the model calls the plant, as
before). tests/test_chain.py checks the kernels against the plant's own
calls.
"""

import math

import numpy as np

from chop_drake.jit import njit
from chop_drake.systems.arms.base import friction_into


@njit
def _cross(a, b, out):
    x = a[1] * b[2] - a[2] * b[1]
    y = a[2] * b[0] - a[0] * b[2]
    z = a[0] * b[1] - a[1] * b[0]
    out[0], out[1], out[2] = x, y, z


@njit
def chain_rotations(q, E, axis, R):
    """R[k] = E[k] Rot(axis[k], q[k]) (Rodrigues' formula)."""
    for k in range(q.shape[0]):
        c, s = math.cos(q[k]), math.sin(q[k])
        t = 1.0 - c
        x, y, z = axis[k, 0], axis[k, 1], axis[k, 2]
        r00, r01, r02 = c + t * x * x, t * x * y - s * z, t * x * z + s * y
        r10, r11, r12 = t * x * y + s * z, c + t * y * y, t * y * z - s * x
        r20, r21, r22 = t * x * z - s * y, t * y * z + s * x, c + t * z * z
        for i in range(3):
            e0, e1, e2 = E[k, i, 0], E[k, i, 1], E[k, i, 2]
            R[k, i, 0] = e0 * r00 + e1 * r10 + e2 * r20
            R[k, i, 1] = e0 * r01 + e1 * r11 + e2 * r21
            R[k, i, 2] = e0 * r02 + e1 * r12 + e2 * r22


@njit
def newton_euler(R, p, axis, mass, mc, Io, a0, v, vd, tau, work):
    """tau = H(q) vd + C(q, v) v + the base acceleration's share: the
    joint torques of the chain moving at (v, vd) with its base's origin
    accelerating at a0 (in frame -1; -g gives gravity). R, p: the frames'
    poses (:func:`chain_rotations`); work: 5 n + 6 rows of 3, scratch."""
    n = v.shape[0]
    # Angular velocity and acceleration of frame k - 1 and its origin's
    # linear acceleration, in it (row k; row 0: the world).
    w, wd, acc = work[:n + 1], work[n + 1:2 * n + 2], work[2 * n + 2:3 * n + 3]
    f, nm = work[3 * n + 3:4 * n + 3], work[4 * n + 3:5 * n + 3]
    t1, t2, t3 = work[5 * n + 3], work[5 * n + 4], work[5 * n + 5]
    for i in range(3):
        w[0, i], wd[0, i], acc[0, i] = 0.0, 0.0, a0[i]
    for k in range(n):
        wp, wdp, ap = w[k], wd[k], acc[k]
        # The origin's acceleration in the parent frame, then in frame k.
        _cross(wp, p[k], t1)
        _cross(wp, t1, t2)
        _cross(wdp, p[k], t3)
        for i in range(3):
            t1[i] = ap[i] + t3[i] + t2[i]
        wk, wdk, ak = w[k + 1], wd[k + 1], acc[k + 1]
        for j in range(3):
            ak[j] = R[k, 0, j] * t1[0] + R[k, 1, j] * t1[1] + R[k, 2, j] * t1[2]
            wk[j] = R[k, 0, j] * wp[0] + R[k, 1, j] * wp[1] + R[k, 2, j] * wp[2]
            wdk[j] = (R[k, 0, j] * wdp[0] + R[k, 1, j] * wdp[1]
                      + R[k, 2, j] * wdp[2] + axis[k, j] * vd[k])
        for j in range(3):
            t2[j] = axis[k, j] * v[k]
        _cross(wk, t2, t3)
        for j in range(3):
            wdk[j] += t3[j]
            wk[j] += t2[j]
        # The body's force and moment about the origin (Newton, Euler).
        _cross(wk, mc[k], t1)
        _cross(wk, t1, t2)
        _cross(wdk, mc[k], t3)
        for j in range(3):
            f[k, j] = mass[k] * ak[j] + t3[j] + t2[j]
        for j in range(3):
            t1[j] = (Io[k, j, 0] * wk[0] + Io[k, j, 1] * wk[1]
                     + Io[k, j, 2] * wk[2])
        _cross(wk, t1, t2)
        _cross(mc[k], ak, t3)
        for j in range(3):
            nm[k, j] = (Io[k, j, 0] * wdk[0] + Io[k, j, 1] * wdk[1]
                        + Io[k, j, 2] * wdk[2] + t2[j] + t3[j])
    for k in range(n - 1, -1, -1):
        if k + 1 < n:
            # The child's force and moment, in frame k, at its origin.
            for i in range(3):
                t1[i] = (R[k + 1, i, 0] * f[k + 1, 0] + R[k + 1, i, 1]
                         * f[k + 1, 1] + R[k + 1, i, 2] * f[k + 1, 2])
                t2[i] = (R[k + 1, i, 0] * nm[k + 1, 0] + R[k + 1, i, 1]
                         * nm[k + 1, 1] + R[k + 1, i, 2] * nm[k + 1, 2])
            _cross(p[k + 1], t1, t3)
            for i in range(3):
                f[k, i] += t1[i]
                nm[k, i] += t2[i] + t3[i]
        tau[k] = axis[k, 0] * nm[k, 0] + axis[k, 1] * nm[k, 1] + (
            axis[k, 2] * nm[k, 2])


@njit
def chain_dynamics(q, v, E, p, axis, mass, mc, Io, g, reflected, H, h):
    """H(q) (n x n) and h = C(q, v) v + G(q) (n) of the chain into H, h
    (either may be size 0 to skip it; g: gravity in the world)."""
    n = q.shape[0]
    R = np.empty((n, 3, 3))
    chain_rotations(q, E, axis, R)
    work = np.empty((5 * n + 6, 3))
    zero = np.zeros(n)
    a0 = np.zeros(3)
    if h.shape[0] == n:
        for i in range(3):
            a0[i] = -g[i]
        newton_euler(R, p, axis, mass, mc, Io, a0, v, zero, h, work)
        a0[:] = 0.0
    if H.shape[0] == n:
        e = np.zeros(n)
        col = np.empty(n)
        for j in range(n):
            e[j] = 1.0
            newton_euler(R, p, axis, mass, mc, Io, a0, zero, e, col, work)
            e[j] = 0.0
            for i in range(n):
                H[i, j] = col[i]
        for i in range(n):
            # Symmetric to round-off: keep it exactly so.
            for j in range(i):
                H[i, j] = H[j, i] = 0.5 * (H[i, j] + H[j, i])
            H[i, i] += reflected[i]

@njit
def chain_model_dynamics(q, v, tables, fcoef, feps, H, h):
    """H(q) and h = C(q, v) v + G(q) + F(v) of the chain into H, h: the
    model's dynamics (MultibodyModel.dynamics, the sampled chain step).

    Args:
        q, v: the joints' positions and velocities (float64, n each).
        tables: the chain's (E, p, axis, mass, mc, Io, g, reflected)
            (:func:`chain_tables`).
        fcoef, feps: the friction's coefficients and smoothing
            (:func:`~chop_drake.systems.arms.base.friction_into`).
        H, h: written (n x n, n); a 0 x 0 H is skipped (h alone).
    """
    E, p, axis, mass, mc, Io, g, reflected = tables
    chain_dynamics(q, v, E, p, axis, mass, mc, Io, g, reflected, H, h)
    f = np.empty(q.shape[0])
    friction_into(v, fcoef, feps, f)
    for i in range(q.shape[0]):
        h[i] += f[i]


def chain_tables(plant, context, joints):
    """(E, p, axis, mass, mc, Io, g, reflected): the constants of
    :func:`chain_dynamics` for ``joints`` (the plant's joints in velocity
    order) with the parameters in ``context``; or a string saying why the
    plant is not a serial chain of those revolute joints (every other body
    welded to the world or to one of the chain's links).

    Args:
        plant: a finalized MultibodyPlant.
        context: its context (the parameters are read; positions unused).
        joints: the controlled joints, in velocity order.
    """
    n = len(joints)
    if plant.num_velocities() != n or plant.num_positions() != n:
        return "other joints move in the plant"
    world = plant.world_body()
    groups, covered = [], set()
    for k, joint in enumerate(joints):
        if joint.type_name() != "revolute":
            return f"joint {joint.name()!r} is {joint.type_name()}"
        if joint.velocity_start() != k:
            return "the joints are not in velocity order"
        parent = joint.parent_body()
        inboard = world if k == 0 else joints[k - 1].child_body()
        welded = {b.index() for b in plant.GetBodiesWeldedTo(inboard)}
        if parent.index() not in welded | {inboard.index()}:
            return (f"joint {joint.name()!r} does not hang from the "
                    f"previous joint's link")
        group = [b.index() for b in plant.GetBodiesWeldedTo(
            joint.child_body())] or [joint.child_body().index()]
        groups.append(group)
        covered.update(group)
    covered.update(b.index() for b in plant.GetBodiesWeldedTo(world))
    covered.add(world.index())
    if len(covered) != plant.num_bodies():
        return "the plant has bodies off the chain"
    gravity = plant.gravity_field()
    for group in groups:
        for index in group:
            if not gravity.is_enabled(plant.get_body(index).model_instance()):
                return "gravity is disabled for a model instance of the chain"
    E, p = np.empty((n, 3, 3)), np.empty((n, 3))
    axis, mass = np.empty((n, 3)), np.empty(n)
    mc, Io = np.empty((n, 3)), np.empty((n, 3, 3))
    for k, joint in enumerate(joints):
        outboard = (plant.world_frame() if k == 0
                    else joints[k - 1].frame_on_child())
        X = plant.CalcRelativeTransform(context, outboard,
                                        joint.frame_on_parent())
        E[k], p[k] = X.rotation().matrix(), X.translation()
        axis[k] = joint.revolute_axis()
        M = plant.CalcSpatialInertia(context, joint.frame_on_child(),
                                     groups[k])
        mass[k] = M.get_mass()
        mc[k] = M.get_mass() * M.get_com()
        Io[k] = M.CalcRotationalInertia().CopyToFullMatrix3()
    reflected = np.zeros(n)
    for index in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(index)
        k = actuator.joint().velocity_start()
        reflected[k] = actuator.calc_reflected_inertia(context)
    g = np.asarray(plant.gravity_field().gravity_vector(), dtype=float)
    return E, p, axis, mass, mc, Io, g, reflected
