"""The Scorbot-ER rigid-body model of the paper (Section IV, eqs 52-56).

Joint coordinates follow eq 52: delta_1 is the base yaw, delta_2 the
shoulder angle and delta_3 the *absolute* forearm angle, both measured from
the horizontal (the Scorbot's elbow is belt-driven from the base).

Each equation is written once, as a kernel that fills an array
(:func:`mass_matrix_into` eq 53, :func:`coriolis_matrix_into` eq 54,
:func:`gravity_into` eq 56, friction eq 55 through
:func:`chop_drake.systems.arms.base.friction_into`). numba compiles them for
floats; their Python functions (``.py_func``) run the same code on
AutoDiffXd and symbolic scalars, which is what the scalar-generic wrappers
(:func:`mass_matrix`, ...) and the plant's AutoDiff/Expression
instantiations call.
"""

import numpy as np

from chop_drake.jit import njit, python_function
from chop_drake.systems.arms.base import (
    Friction,
    FrictionConfig,
    RobotModel,
    friction_into,
)
from chop_drake.systems.arms.scorbot_kinematics import forward_kinematics
from chop_drake.systems.arms.scorbot_params import (  # noqa: F401
    GRAVITY,
    NUM_PARAMS,
    PAPER_PARAMS,
    ScorbotParams,
)

# -- the equations, once --------------------------------------------------


@njit
def mass_matrix_into(q, p, H):
    """H(delta) of eq 53 into H (3 x 3)."""
    le, l2 = p[14], p[15]
    c2, c3 = np.cos(q[1]), np.cos(q[2])
    h11 = (
        2.0 * p[0] * le * c2
        + 2.0 * p[1] * (le + l2 * c2) * c3
        + 0.5 * p[2] * np.cos(2.0 * q[1])
        + 0.5 * p[3] * np.cos(2.0 * q[2])
        + p[4]
    )
    h23 = l2 * p[1] * np.cos(q[2] - q[1])
    zero = 0.0 * h11
    H[0, 0], H[0, 1], H[0, 2] = h11, zero, zero
    H[1, 0], H[1, 1], H[1, 2] = zero, p[5] + zero, h23
    H[2, 0], H[2, 1], H[2, 2] = zero, h23, p[6] + zero


@njit
def coriolis_matrix_into(q, v, p, C):
    """C(delta, delta_dot) of eq 54 into C (3 x 3), with its Delta_1..3."""
    s1, s2, s3, s4 = p[0], p[1], p[2], p[3]
    le, l2 = p[14], p[15]
    s2q, c3, s3q = np.sin(q[1]), np.cos(q[2]), np.sin(q[2])
    d1 = -(s1 * le * s2q + s2 * l2 * s2q * c3 + 0.5 * s3 * np.sin(2.0 * q[1]))
    d2 = -(s2 * (le + l2 * np.cos(q[1])) * s3q + 0.5 * s4 * np.sin(2.0 * q[2]))
    d3 = l2 * s2 * np.sin(q[2] - q[1])
    zero = 0.0 * d1
    C[0, 0], C[0, 1], C[0, 2] = d1 * v[1] + d2 * v[2], d1 * v[0], d2 * v[0]
    C[1, 0], C[1, 1], C[1, 2] = -d1 * v[0], zero, -d3 * v[2]
    C[2, 0], C[2, 1], C[2, 2] = -d2 * v[0], d3 * v[1], zero


@njit
def gravity_into(q, p, G):
    """G(delta) of eq 56 (G = dU/d delta) into G (3)."""
    c2 = np.cos(q[1])
    G[0] = 0.0 * c2
    G[1] = p[0] * p[17] * c2
    G[2] = p[1] * p[17] * np.cos(q[2])


@njit
def bias_into(q, v, p, gravity, out):
    """out = C(q, v) v (+ G(q) if ``gravity``) (3)."""
    C = np.empty((3, 3), dtype=out.dtype)
    coriolis_matrix_into(q, v, p, C)
    G = np.empty(3, dtype=out.dtype)
    gravity_into(q, p, G)
    for i in range(3):
        s = C[i, 0] * v[0] + C[i, 1] * v[1] + C[i, 2] * v[2]
        out[i] = s + G[i] if gravity else s


@njit
def friction_coeffs(p):
    """The (3, 3) coefficients of eq 55 for friction_into: rows b, a, c."""
    coeffs = np.zeros((3, 3), dtype=p.dtype)
    for i in range(3):
        coeffs[0, i] = p[7 + i]
        coeffs[1, i] = p[10 + i]
    return coeffs


@njit
def dynamics_into(q, v, p, fcoef, eps, H, h):
    """The model at (q, v): H(q) of eq 53 and h = C v + G + F(v) of eqs
    54-56 (friction coefficients fcoef, Coulomb smoothing eps).

    Args:
        q, v: the state (n each).
        H, h: written (n x n, n).
    """
    n = q.shape[0]
    mass_matrix_into(q, p, H)
    bias_into(q, v, p, True, h)
    fr = np.empty(n, dtype=h.dtype)
    friction_into(v, fcoef, eps, fr)
    for i in range(n):
        h[i] += fr[i]


@njit
def rates_into(x, tau, p, eps, out):
    """[delta_dot; delta_ddot] of eq 3 at x = [delta; delta_dot] and the
    net torque tau (3) into out (6); H is block diagonal (h12 = h13 = 0)."""
    q, v = x[:3], x[3:]
    H = np.empty((3, 3), dtype=out.dtype)
    mass_matrix_into(q, p, H)
    n = np.empty(3, dtype=out.dtype)
    bias_into(q, v, p, True, n)
    F = np.empty(3, dtype=out.dtype)
    friction_into(v, friction_coeffs(p), eps, F)
    r0 = tau[0] - n[0] - F[0]
    r1 = tau[1] - n[1] - F[1]
    r2 = tau[2] - n[2] - F[2]
    det = H[1, 1] * H[2, 2] - H[1, 2] * H[1, 2]
    out[0], out[1], out[2] = v[0], v[1], v[2]
    out[3] = r0 / H[0, 0]
    out[4] = (H[2, 2] * r1 - H[1, 2] * r2) / det
    out[5] = (H[1, 1] * r2 - H[1, 2] * r1) / det


@njit
def regressor_into(q, v, p, eps, Yp, Yr):
    """The Scorbot's dynamics are linear in sigma_1..13 (eqs 53-56):
    Yp sigma = H(q) v (the momentum) and Yr sigma = -C(q, v)^T v + G(q) +
    F(v), so that H v_dot + C v + G + F = d/dt(Yp sigma) + Yr sigma (H_dot
    = C + C^T). Column i is each term at sigma = e_i (the same kernels):
    fills Yp, Yr (3 x 13)."""
    unit = p.copy()
    H = np.empty((3, 3), dtype=Yp.dtype)
    C = np.empty((3, 3), dtype=Yp.dtype)
    G = np.empty(3, dtype=Yp.dtype)
    F = np.empty(3, dtype=Yp.dtype)
    for i in range(13):
        for k in range(13):
            unit[k] = 1.0 if k == i else 0.0
        mass_matrix_into(q, unit, H)
        coriolis_matrix_into(q, v, unit, C)
        gravity_into(q, unit, G)
        friction_into(v, friction_coeffs(unit), eps, F)
        for r in range(3):
            m = 0.0
            c = 0.0
            for j in range(3):
                m += H[r, j] * v[j]
                c += C[j, r] * v[j]
            Yp[r, i] = m
            Yr[r, i] = -c + G[r] + F[r]


# -- scalar-generic wrappers -----------------------------------------------


def _unpack(p):
    return p.to_vector() if isinstance(p, ScorbotParams) else np.asarray(p)


def _call(kernel, shape, *args):
    """Runs ``kernel(*args, out)``: compiled for floats, as Python (on
    object arrays) for AutoDiffXd or symbolic entries."""
    arrays = [np.asarray(a) for a in args if not isinstance(a, bool)]
    if any(a.dtype == object for a in arrays):
        out = np.empty(shape, dtype=object)
        python_function(kernel)(*(
            a if isinstance(a, bool) else np.asarray(a) for a in args
        ), out)
        return out
    out = np.empty(shape)
    kernel(*(a if isinstance(a, bool) else np.ascontiguousarray(a, float)
             for a in args), out)
    return out


def mass_matrix(q, p=PAPER_PARAMS):
    """Inertia matrix H(delta) of eq 53."""
    return _call(mass_matrix_into, (3, 3), q, _unpack(p))


def coriolis_matrix(q, v, p=PAPER_PARAMS):
    """Coriolis-centripetal matrix C(delta, delta_dot) of eq 54."""
    return _call(coriolis_matrix_into, (3, 3), q, v, _unpack(p))


def gravity(q, p=PAPER_PARAMS):
    """Gravity vector G(delta) of eq 56."""
    return _call(gravity_into, (3,), q, _unpack(p))


def friction(v, p=PAPER_PARAMS, coulomb_epsilon=0.0):
    """Friction F(delta_dot) of eq 55; coulomb_epsilon > 0 replaces sgn(v)
    by tanh(v / coulomb_epsilon) (rad/s)."""
    p = _unpack(p)
    coeffs = python_function(friction_coeffs)(p) if p.dtype == object else (
        friction_coeffs(np.ascontiguousarray(p, float))
    )
    v = np.asarray(v)
    out = np.empty(3, dtype=object if v.dtype == object else float)
    kernel = friction_into if out.dtype != object else python_function(
        friction_into
    )
    kernel(v, coeffs, float(coulomb_epsilon), out)
    return out


def forward_dynamics(q, v, tau, tau_d=None, p=PAPER_PARAMS,
                     coulomb_epsilon=0.0):
    """delta_ddot from eq 3: H dd + C d + G + F = tau - tau_d."""
    net = np.asarray(tau) if tau_d is None else np.asarray(tau) - tau_d
    x = np.concatenate([np.asarray(q), np.asarray(v)])
    p = _unpack(p)
    if any(np.asarray(a).dtype == object for a in (x, net, p)):
        out = np.empty(6, dtype=object)
        python_function(rates_into)(x, net, p, float(coulomb_epsilon), out)
    else:
        out = np.empty(6)
        rates_into(np.ascontiguousarray(x, float),
                   np.ascontiguousarray(net, float),
                   np.ascontiguousarray(p, float), float(coulomb_epsilon), out)
    return out[3:]


def potential_energy(q, p=PAPER_PARAMS):
    """U(delta) = sigma_1 g sin(delta_2) + sigma_2 g sin(delta_3)."""
    p = _unpack(p)
    return p[0] * p[17] * np.sin(q[1]) + p[1] * p[17] * np.sin(q[2])


def kinetic_energy(q, v, p=PAPER_PARAMS):
    """0.5 v^T H(q) v."""
    v = np.asarray(v)
    return 0.5 * v.dot(mass_matrix(q, p).dot(v))


# -- the RobotModel ---------------------------------------------------------


class ScorbotModel(RobotModel):
    """The analytic Scorbot-ER (eqs 52-56) as a :class:`RobotModel`.

    Args:
        params: ScorbotParams (the paper's by default).
        coulomb_epsilon: the Coulomb smoothing of eq 55 (rad/s; 0 = sgn).
        torque_lower, torque_upper: the bounds (N*m, 3 each); the paper's
            chi1 = -0.8, chi2 = 0.9 by default.
        position_lower, position_upper: joint limits (rad, 3 each).
    """

    name = "scorbot"
    n = 3
    joint_names = ("yaw", "shoulder", "elbow")

    def __init__(self, params=PAPER_PARAMS, coulomb_epsilon=0.01,
                 torque_lower=(-0.8,) * 3, torque_upper=(0.9,) * 3,
                 position_lower=(-np.pi,) * 3, position_upper=(np.pi,) * 3):
        self.params = params
        self.p = np.ascontiguousarray(params.to_vector())
        self._p_initial = self.p.copy()
        self.coulomb_epsilon = float(coulomb_epsilon)
        s = params.sigma
        self.friction = Friction(FrictionConfig(
            viscous=list(s[7:10]), coulomb=list(s[10:13]),
            coulomb_epsilon=coulomb_epsilon,
        ))
        self.torque_lower = np.asarray(torque_lower, dtype=float)
        self.torque_upper = np.asarray(torque_upper, dtype=float)
        self.position_lower = np.asarray(position_lower, dtype=float)
        self.position_upper = np.asarray(position_upper, dtype=float)

    @property
    def parameters(self):
        """The identifiable parameters theta: sigma_1..13 (eqs 53-56)."""
        return self.p[:13].copy()

    def set_parameters(self, theta):
        """Uses sigma_1..13 = theta from now on (an estimate, say)."""
        p = self.p.copy()
        p[:13] = theta
        self.p = p
        self.friction.coeffs = friction_coeffs(p)

    def regressor(self, q, v):
        """(Yp, Yr), each 3 x 13: H v = Yp theta and -C^T v + G + F = Yr
        theta (:func:`regressor_into`)."""
        Yp, Yr = np.empty((3, 13)), np.empty((3, 13))
        regressor_into(_f64(q), _f64(v), self.p, self.coulomb_epsilon, Yp, Yr)
        return Yp, Yr

    def mass_matrix(self, q):
        H = np.empty((3, 3))
        mass_matrix_into(_f64(q), self.p, H)
        return H

    def initial_mass_matrix(self, q):
        """H(q) with the parameters the model was built with."""
        H = np.empty((3, 3))
        mass_matrix_into(_f64(q), self._p_initial, H)
        return H

    def bias(self, q, v, gravity=True):
        out = np.empty(3)
        bias_into(_f64(q), _f64(v), self.p, bool(gravity), out)
        return out

    def forward_kinematics(self, q):
        return forward_kinematics(np.asarray(q, dtype=float), self.params)

    def forward_kinematics_rows(self, Q):
        Q = np.asarray(Q, dtype=float)
        return forward_kinematics(Q.T, self.params).T.reshape(len(Q), 3)

    def scaled(self, factor):
        return ScorbotModel(
            self.params.scaled(factor), self.coulomb_epsilon,
            self.torque_lower, self.torque_upper, self.position_lower,
            self.position_upper,
        )


def _f64(x):
    if type(x) is np.ndarray and x.dtype == np.float64 and (
            x.flags.c_contiguous):
        return x
    return np.ascontiguousarray(x, dtype=np.float64)
