"""Design-time computations of the sampled CHOC (numpy; nothing here runs
in the control step).

- :func:`observer_gains`: the gains [l1, l2, l3] of the velocity observer
  of :class:`chop_drake.controllers.sampled.discrete.DiscreteChoc`, by pole
  placement on the sampled triple integrator.
- :func:`loop_jacobian`, :func:`loop_damping`: the linearized sampled
  closed loop (the nominal plant over one period under the held torque,
  the encoder's finite differences, and the controller's own step with its
  delay, compensation and observer) and the smallest equivalent damping
  ratio of its eigenvalues.
- :func:`theta_scale`: the sampled design ``choc.sampled_design:
  damping``: the largest factor s in (0, 1] on Theta for which that
  loop's eigenvalues all have an equivalent damping ratio of at least
  ``choc.sampled_damping`` at the design poses.

Why Theta, and why the radius: the continuous design's loop is about
120-160 rad/s fast; under a 10 ms hold that is omega T = 1.2-1.7, and the
linearized sampled loop has a real eigenvalue below -1 (a period-2 mode:
the torque flips every sample, bounded by the tanh into a limit cycle).
The loop gain of CHOC is set by the critic, V = Z^T P Z with P from the
game with weights Theta and R; scaling Theta by s scales the state cost and
with it the loop's stiffness (about sqrt(s)). The sampled design keeps the
continuous law, its learner and its bounds, and chooses the largest
stiffness whose sampled loop is stable with a margin: every eigenvalue z
of the linearized sampled loop inside the z-plane region of damping ratio
zeta >= zeta_min (the classic log-spiral region of sampled-data design;
the period-2 mode, z < 0, must then have |z| <= exp(-pi zeta_min /
sqrt(1 - zeta_min^2)), 0.73 for zeta_min = 0.1, while slow real modes
near z = 1 are allowed: they are slow, not chattering).
The plant's own Coulomb friction damps the sampled loop strongly inside its
band (|v| < eps) and not at all outside it, so the loop is linearized at a
velocity where the Coulomb term is flat (20 eps), the worst case.
"""

import dataclasses
import warnings

import numpy as np

from chop_drake.controllers.sampled import kernels as sk
from chop_drake.controllers.sampled.plant_period import (
    FD_STEP,
    plant_linearization,
)

# The analysis velocity, in units of the Coulomb smoothing eps (and at
# least 20 * MIN_EPSILON rad/s when eps is 0): tanh'(20) ~ 1e-17.
VELOCITY_IN_EPS = 20.0
MIN_EPSILON = 0.01
# Poses sampled along one period of the reference for the design.
REFERENCE_SAMPLES = 40
# The scan of s down from 1 (factor per step, smallest s), then the
# bisection steps on log(s) that refine it (to 0.8^(1/2^5): 0.7 %).
SCAN_FACTOR = 0.8
S_MIN = 1.0e-2
BISECTIONS = 5



def observer_gains(T, bandwidth, inertia=None, damping=None):
    """The observer's gains [l1, l2, l3] per joint (3 x n) placing the three
    poles of its error at z = exp(-bandwidth T).

    Per joint the observer's state is x = [q, v, w] (w a constant
    acceleration the model does not have). Its prediction,
    :func:`chop_drake.controllers.sampled.kernels.predict_state`, is the
    trapezoidal rule with the friction slope d; linearized for one joint of
    inertia m it is x_k = Phi x_k-1 with

        Phi = [[1, T (1 + a) / 2, T c / 2], [0, a, c], [0, 0, 1]],
        a = (m - T d / 2) / (m + T d / 2),  c = T m / (m + T d / 2)

    (d = 0: the sampled triple integrator). The correction
    x = x_pred + K (y - q_pred), K = [l1, l2 / T, l3 / T^2], gives the error
    e_k = (I - K C) Phi e_k-1 with C = [1, 0, 0]; K is Ackermann's formula
    for the pair (Phi, C Phi). The model's other terms (H, h, the held
    torque) cancel from the error.

    Args:
        T: the sample period (s).
        bandwidth: the poles' rate (rad/s).
        inertia, damping: per joint (n): m = H_ii at the design pose and d
            the friction slope; None: d = 0 on one joint (then the gains
            do not depend on T: the alpha-beta-gamma gains).
    """
    if not (T > 0 and bandwidth > 0):
        raise ValueError(
            f"observer_gains: need T > 0 and bandwidth > 0, got {T}, "
            f"{bandwidth}"
        )
    m = np.ones(1) if inertia is None else np.asarray(inertia, float)
    d = np.zeros(m.size) if damping is None else np.asarray(damping, float)
    p = float(np.exp(-bandwidth * T))
    C = np.array([[1.0, 0.0, 0.0]])
    out = np.empty((3, m.size))
    for i in range(m.size):
        den = m[i] + 0.5 * T * d[i]
        a = (m[i] - 0.5 * T * d[i]) / den
        c = T * m[i] / den
        Phi = np.array([[1.0, 0.5 * T * (1.0 + a), 0.5 * T * c],
                        [0.0, a, c], [0.0, 0.0, 1.0]])
        CP = C @ Phi
        obs = np.vstack([CP, CP @ Phi, CP @ Phi @ Phi])
        M = Phi - p * np.eye(3)
        K = M @ M @ M @ np.linalg.solve(obs, np.array([0.0, 0.0, 1.0]))
        out[:, i] = [K[0], K[1] * T, K[2] * T * T]
    return out


def inertia_and_damping(model, q):
    """(m, d) per joint of ``model`` at pose q: m = diag H(q), d = the
    friction slope outside the Coulomb band (the viscous part, and the
    sigmoid's slope there) at :func:`analysis_velocity`."""
    d = np.empty(model.n)
    sk.friction_slope(analysis_velocity(model), model.friction.coeffs,
                      float(model.friction.epsilon), d)
    return np.diag(model.mass_matrix(q)), d


def design_observer_gains(model, q, T, bandwidth):
    """:func:`observer_gains` for ``model`` at pose q (m, d from
    :func:`inertia_and_damping`)."""
    m, d = inertia_and_damping(model, q)
    return observer_gains(T, bandwidth, m, d)


def _dynamic_entries(ctrl):
    """Indices of the packed controller state that carry dynamics: the held
    torques, the pending ones, the observer (not the weights, frozen in the
    analysis; not psi*, only Newton's warm start; not the outputs)."""
    sl = ctrl.slices
    idx = []
    names = ("tau_a", "tau_star", "observer") + (
        ("pending",) if ctrl.delay_samples else ())
    for name in names:
        if name in sl:
            idx.extend(range(sl[name].start, sl[name].stop))
    return np.array(idx, dtype=int)


def loop_jacobian(ctrl, model, q, v, finite_difference, plant=None,
                  plants_seen=None):
    """The linearized sampled closed loop at pose q moving at velocity v
    (reference q, v, zero acceleration): the Jacobian of the map from
    (plant state, previous encoder reading, controller state) at t_k to
    t_{k+1}.

    Args:
        ctrl: a DiscreteChoc (float64 law, learning off).
        model: the nominal model, as the plant.
        q, v: the operating point (n each).
        finite_difference: the sensed velocity is (q_k - q_k-1) / T.
        plant: (A, B) from :func:`plant_linearization`, or None.
        plants_seen: a dict that keeps each (A, B) computed here, by
            model, operating point and held torque (a design's scan
            meets the same ones at every Theta scale), or None.
    """
    n, T = model.n, ctrl.sample_period
    sl = ctrl.slices
    z = np.zeros(n)
    ref = (q, v, z)
    x0 = np.concatenate([q, v])
    # A consistent operating point: the held and pending torques are the
    # law's at x0 (what the loop holds there); the observer holds the
    # estimate of t_k-1, which its prediction carries to x0.
    law = ctrl.law
    w = ctrl.get_packed_state(ctrl.CreateDefaultContext())[sl["weights"]]
    ev = law.evaluate(q, v, q, v, w, learn=False)
    tau_star = ev.mu[n:]
    tau_a = law.tau_a(q, v, q, v, z, tau_star, ev.psi_star_dot, ev.fex)
    xd = ctrl.get_packed_state(ctrl.CreateDefaultContext())
    xd[sl["psi_star"]] = ev.mu[:n]
    xd[sl["tau_a"]], xd[sl["tau_star"]] = tau_a, tau_star
    xd[sl["pending"]] = np.concatenate([tau_a, tau_star])
    if sl["observer"].stop > sl["observer"].start:
        xd[sl["observer"]] = np.concatenate([q - T * v, v, z])
    lo, hi, chi1, chi2 = ctrl._limits
    dyn = _dynamic_entries(ctrl)

    def torque(xd_):
        u = np.clip(xd_[sl["tau_a"]], lo, hi) + xd_[sl["tau_star"]]
        return np.clip(u, chi1, chi2)

    if plant is None:
        tau = torque(xd)
        key = (id(model), q.tobytes(), v.tobytes(), tau.tobytes(), T)
        if plants_seen is not None and key in plants_seen:
            plant = plants_seen[key]
        else:
            plant = plant_linearization(model, q, v, tau, T)
            if plants_seen is not None:
                plants_seen[key] = plant
    A, B = plant
    ne = n if finite_difference else 0
    m = 2 * n + ne + dyn.size
    J = np.zeros((m, m))

    def controller(xp, prev, xdd):
        vs = (xp[:n] - prev) / T if finite_difference else xp[n:]
        return ctrl.step(xdd, np.concatenate([xp[:n], vs]), *ref, sample=3)

    prev0 = q - T * v
    base = xd.copy()
    for col in range(m):
        sign_out = []
        for sign in (1.0, -1.0):
            xp, prev, xdd = x0.copy(), prev0.copy(), base.copy()
            if col < 2 * n:
                xp[col] += sign * FD_STEP
            elif col < 2 * n + ne:
                prev[col - 2 * n] += sign * FD_STEP
            else:
                xdd[dyn[col - 2 * n - ne]] += sign * FD_STEP
            xd1 = controller(xp, prev, xdd)
            # The torque held over [t_k, t_k+1) is the one the step just
            # wrote; the plant moves under it (linearized).
            dtau = torque(xd1) - torque(base)
            dx = xp - x0
            x1 = A @ dx + B @ dtau
            e1 = xp[:n] - q if ne else np.zeros(0)
            sign_out.append(np.concatenate([x1, e1, (xd1 - base)[dyn]]))
        J[:, col] = (sign_out[0] - sign_out[1]) / (2 * FD_STEP)
    return J


def equivalent_damping(z, T):
    """The damping ratio of the continuous mode exp(lambda T) = z:
    zeta = -Re(lambda) / |lambda| with lambda = ln(z) / T (principal
    branch; a negative real z is the Nyquist mode, angle pi). 1 for a real
    z in [0, 1) (and for z = 0), < 0 for |z| > 1. zeta >= zeta_min is the
    z-plane's log-spiral region |z| <= exp(-zeta_min |arg z| /
    sqrt(1 - zeta_min^2)), plus |z| < 1 on the positive real axis."""
    z = np.asarray(z, dtype=complex)
    out = np.ones(z.shape)
    nz = np.abs(z) > 1e-12
    lam = np.log(z[nz]) / T
    mag = np.abs(lam)
    ok = mag > 0
    zeta = np.where(ok, -lam.real / np.where(ok, mag, 1.0), 0.0)
    out[nz] = zeta
    return out


def loop_damping(ctrl, plants, poses, finite_difference, velocity,
                 plants_seen=None):
    """min over the ``plants`` (a model, or a list of them: the nominal and
    load-scaled ones), over ``poses`` and over the eigenvalues of
    :func:`loop_jacobian` (at velocity ``velocity``, n, on every pose) of
    their :func:`equivalent_damping`: > 0 iff the sampled loop is stable
    there, and the period-2 mode of a too-stiff design has the smallest.
    A loop whose linearization is not finite (the plant's own period
    overflowing at a nearly singular inertia) counts as -1."""
    worst = np.inf
    for model in plants if isinstance(plants, (list, tuple)) else [plants]:
        for q in poses:
            J = loop_jacobian(ctrl, model, np.asarray(q, float),
                              np.asarray(velocity, float), finite_difference,
                              plants_seen=plants_seen)
            if not np.all(np.isfinite(J)):
                worst = -1.0
                continue
            zeta = equivalent_damping(np.linalg.eigvals(J),
                                      ctrl.sample_period)
            worst = min(worst, float(zeta.min()))
    return worst


def design_poses(law_model, reference_poses, q_critic):
    """The poses the sampled design checks: per joint, the reference pose
    where that joint's entry of H^-1 is largest (the highest loop gain:
    tau* acts through H^-1 on a plant with inertia H), and the critic's
    pose."""
    Hinv = np.array([np.diag(np.linalg.inv(law_model.mass_matrix(q)))
                     for q in reference_poses])
    picks = {int(i) for i in np.argmax(Hinv, axis=0)}
    poses = [np.asarray(reference_poses[i], float) for i in sorted(picks)]
    return poses + [np.asarray(q_critic, float)]


class SampledDesignWarning(UserWarning):
    """The sampled design found no Theta scale that reaches its target
    damping: the sampled loop it leaves may be unstable."""


@dataclasses.dataclass
class SampledDesign:
    """What :func:`theta_scale` found (reported in metrics.json)."""

    theta_scale: float
    damping: float
    damping_unscaled: float
    target: float
    poses: list
    velocity: list

    def as_dict(self):
        return {
            "method": "damping",
            "theta_scale": self.theta_scale,
            "loop_damping": self.damping,
            "loop_damping_unscaled": self.damping_unscaled,
            "target_damping": self.target,
            "design_poses": [list(map(float, q)) for q in self.poses],
            "design_velocity": list(map(float, self.velocity)),
        }


def theta_scale(make_controller, plants, poses, finite_difference, velocity,
                target):
    """The largest s in [S_MIN, 1] with loop_damping(make_controller(s))
    >= target: a scan down from s = 1 by SCAN_FACTOR, then bisection (on
    log s) between the last s that failed and the first that passed.
    Returns a :class:`SampledDesign`; s = S_MIN, the softest loop, if no s
    meets the target (a SampledDesignWarning says so, and its damping).
    The scan's best damping instead was tried on two random 7-joint arms:
    one tracked to 2.1e-2 rad against 8.7e-3 at S_MIN, the other to
    4.6e-3 against 5.0e-3."""

    def damping(s):
        return loop_damping(make_controller(s), plants, poses,
                            finite_difference, velocity, plants_seen)

    plants_seen = {}
    z1 = damping(1.0)
    if z1 >= target:
        return SampledDesign(1.0, z1, z1, target, poses, list(velocity))
    fail, passed, best = 1.0, None, None
    s = 1.0
    while s > S_MIN:
        s = max(s * SCAN_FACTOR, S_MIN)
        z = damping(s)
        if z >= target:
            passed, best = s, z
            break
        fail = s
    if passed is None:
        warnings.warn(
            f"choc.sampled_design = 'damping': no Theta scale in "
            f"[{S_MIN:g}, 1] gives the linearized sampled loop a damping "
            f"ratio of choc.sampled_damping = {target:g} at its design "
            f"poses (at {S_MIN:g}, used: {z:.3g}; < 0 is unstable, -1 "
            f"also a real mode slowly growing): the loop may lose "
            f"tracking; a shorter sample_period or a larger R helps",
            SampledDesignWarning, stacklevel=2)
        return SampledDesign(S_MIN, z, z1, target, poses, list(velocity))
    lo, hi = np.log(passed), np.log(fail)
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        z = damping(float(np.exp(mid)))
        if z >= target:
            lo, best = mid, z
        else:
            hi = mid
    return SampledDesign(float(np.exp(lo)), best, z1, target, poses,
                         list(velocity))


def analysis_velocity(model):
    """The analysis velocity: VELOCITY_IN_EPS times the Coulomb smoothing
    (at least VELOCITY_IN_EPS * MIN_EPSILON) on every joint."""
    eps = max(float(model.friction.epsilon), MIN_EPSILON)
    return np.full(model.n, VELOCITY_IN_EPS * eps)
