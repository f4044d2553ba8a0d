"""The robot-model interface every plant and controller is built on.

A :class:`RobotModel` is an arm's rigid-body dynamics in the controller's
joint coordinates delta (n of them), eq 3 of the paper:

    H(delta) delta_ddot + C(delta, delta_dot) delta_dot + G(delta)
        + F(delta_dot) = tau - tau_d,

with its torque bounds [chi1, chi2] per joint, its joint limits and the
forward kinematics of its end effector. Two implementations:
:class:`chop_drake.systems.arms.scorbot.ScorbotModel` (eqs 53-56, analytic)
and :class:`chop_drake.systems.arms.multibody.MultibodyModel` (any URDF or
SDF that Drake's Parser loads).

Friction (:class:`Friction`) is one family, evaluated by one kernel
(:func:`friction_into`) for every arm:

    F_i(v) = b_i v + a_i s + c_i s^2 + p_i sig_i(v),
    s = tanh(v / eps)  (sgn(v) if eps = 0),
    sig_i(v) = 1 / (1 + exp(-k_i (v + d_i))) - 1 / (1 + exp(-k_i d_i)).

Its ``kind`` picks the terms:

- ``coulomb_viscous`` (the default): b v plus smoothed asymmetric Coulomb
  friction, a = (coulomb + coulomb_negative) / 2 and c = (coulomb -
  coulomb_negative) / 2, so F -> +coulomb for v >> eps and
  -coulomb_negative for v << -eps (the PUMA 560's). The Scorbot's eq 55 is
  the symmetric case (c = 0). Coefficients (3, n): rows b, a, c.
- ``sigmoid``: the model that C. Gaz, M. Cognetti, A. Oliva, P. Robuffo
  Giordano and A. De Luca identified on the Franka Emika Panda (IEEE RA-L
  4(4), 2019), p = phi1, k = phi2, d = phi3, plus an optional viscous b
  (0 in their model). F(0) = 0; F -> phi1 - C for v -> +inf and -C for
  v -> -inf, C = phi1 / (1 + exp(-phi2 phi3)). Coefficients (6, n): rows
  b, a, c (a = c = 0), phi1, phi2, phi3.

b, a, c and phi1 enter F linearly (the load change scales them, the
adaptive CHOC estimates them, see :attr:`Friction.linear_rows`); phi2 and
phi3 are the sigmoid's shape.
"""

import abc
import dataclasses

import numpy as np

from chop_drake.jit import njit, python_function


@dataclasses.dataclass
class FrictionConfig:
    """Joint-side friction added outside the rigid-body model (per joint).
    The model of each ``kind`` is in the module docstring."""

    # coulomb_viscous (viscous + smoothed asymmetric Coulomb) | sigmoid
    # (Gaz et al. 2019: phi1, phi2, phi3, and viscous if given).
    kind: str = "coulomb_viscous"
    # Viscous coefficient b (N*m*s/rad); with sigmoid, empty means 0.
    viscous: list[float] = dataclasses.field(default_factory=list)
    # Coulomb magnitude for v > 0 (N*m); coulomb_viscous only.
    coulomb: list[float] = dataclasses.field(default_factory=list)
    # Coulomb magnitude for v < 0 (N*m); null: the same as ``coulomb``.
    coulomb_negative: list[float] | None = None
    # Smoothing velocity eps (rad/s) of tanh(v / eps); 0 gives sgn(v).
    coulomb_epsilon: float = 0.01
    # sigmoid: the amplitude phi1 (N*m), >= 0.
    phi1: list[float] = dataclasses.field(default_factory=list)
    # sigmoid: the steepness phi2 (s/rad), > 0.
    phi2: list[float] = dataclasses.field(default_factory=list)
    # sigmoid: the velocity offset phi3 (rad/s).
    phi3: list[float] = dataclasses.field(default_factory=list)


FRICTION_KINDS = ("coulomb_viscous", "sigmoid")
# The rows of the coefficient array that a kind's F is linear in (b, a, c;
# b, phi1), and the first row of the sigmoid's shape (phi2, phi3).
LINEAR_ROWS = {"coulomb_viscous": (0, 1, 2), "sigmoid": (0, 3)}
SIGMOID_ROW = 3
SHAPE_ROW = 4


@dataclasses.dataclass
class TorqueBoundsConfig:
    """Asymmetric actuator bounds [chi1, chi2] per joint (eq 4)."""

    # chi1 per joint (N*m), < 0.
    lower: list[float] = dataclasses.field(default_factory=list)
    # chi2 per joint (N*m), > 0.
    upper: list[float] = dataclasses.field(default_factory=list)


@njit
def sigmoid_friction(v, phi1, phi2, phi3):
    """Gaz et al.'s phi1 / (1 + exp(-phi2 (v + phi3))) - phi1 / (1 +
    exp(-phi2 phi3)), written with 1 / (1 + exp(-x)) = (1 + tanh(x / 2))
    / 2, which cannot overflow (exp(-x) does for x < -709, and in float32
    for x < -88)."""
    return 0.5 * phi1 * (np.tanh(0.5 * phi2 * (v + phi3))
                         - np.tanh(0.5 * phi2 * phi3))


@njit
def sigmoid_friction_slope(v, phi1, phi2, phi3):
    """d/dv of :func:`sigmoid_friction`: phi1 phi2 (1 - t^2) / 4, t =
    tanh(phi2 (v + phi3) / 2)."""
    t = np.tanh(0.5 * phi2 * (v + phi3))
    return 0.25 * phi1 * phi2 * (1.0 - t * t)


@njit
def friction_basis_into(v, coeffs, eps, sigmoid, out):
    """The functions of v that F is linear in, into out (k, n): v, s, s^2
    with s = tanh(v / eps) (sign(v) at eps = 0) for coulomb_viscous, or v
    and the sigmoid at phi1 = 1 (its shape phi2, phi3 from coeffs) with
    ``sigmoid`` (:attr:`Friction.linear_rows`)."""
    for i in range(v.shape[0]):
        out[0, i] = v[i]
        if sigmoid:
            out[1, i] = sigmoid_friction(v[i], 1.0, coeffs[SHAPE_ROW, i],
                                         coeffs[SHAPE_ROW + 1, i])
        else:
            s = np.tanh(v[i] / eps) if eps > 0.0 else np.sign(v[i])
            out[1, i] = s
            out[2, i] = s * s


@njit
def friction_into(v, coeffs, eps, out):
    """out = F(v) per joint; coeffs is (3, n), rows b, a, c, or (6, n),
    rows b, a, c, phi1, phi2, phi3 (see module)."""
    for i in range(v.shape[0]):
        if eps > 0.0:
            s = np.tanh(v[i] / eps)
        else:
            # Not (v > 0) - (v < 0): numpy booleans do not subtract, so
            # that failed as Python (NUMBA_DISABLE_JIT, the flop counter).
            s = 1.0 if v[i] > 0.0 else (-1.0 if v[i] < 0.0 else 0.0)
        out[i] = coeffs[0, i] * v[i] + coeffs[1, i] * s + coeffs[2, i] * s * s
        if coeffs.shape[0] > SIGMOID_ROW:
            out[i] += sigmoid_friction(v[i], coeffs[3, i], coeffs[4, i],
                                       coeffs[5, i])


def scale_friction(coeffs, factor):
    """A copy of ``coeffs`` with its linear rows (b, a, c, phi1) times
    ``factor`` and the sigmoid's shape (phi2, phi3) kept: the load change."""
    out = np.array(coeffs, dtype=float)
    out[:SHAPE_ROW] *= float(factor)
    return out


class Friction:
    """The friction model of the module docstring, for n joints.

    Args:
        config: a :class:`FrictionConfig` with n entries per list.
        scale: a factor on every linear coefficient (the load change).
    """

    def __init__(self, config, scale=1.0):
        kind = config.kind
        if kind not in FRICTION_KINDS:
            raise ValueError(f"friction.kind = {kind!r}: must be one of "
                             f"{list(FRICTION_KINDS)}")
        coeffs = (_coulomb_viscous(config) if kind == "coulomb_viscous"
                  else _sigmoid(config))
        self.config = config
        self.kind = kind
        self.epsilon = float(config.coulomb_epsilon)
        self.coeffs = np.ascontiguousarray(scale_friction(coeffs, scale))

    @property
    def n(self):
        return self.coeffs.shape[1]

    @property
    def linear_rows(self):
        """The rows of ``coeffs`` that F is linear in (b, a, c for
        coulomb_viscous; b, phi1 for sigmoid, its shape fixed)."""
        return LINEAR_ROWS[self.kind]

    def basis(self, v):
        """The functions that multiply the linear rows, (len(linear_rows),
        n) at the velocities v: v, s, s^2 (coulomb_viscous) or v, sig(v)
        (sigmoid), so that F(v) = sum over them of coefficient x function.
        """
        v = np.ascontiguousarray(v, dtype=float)
        out = np.empty((len(self.linear_rows), v.size))
        friction_basis_into(v, self.coeffs, self.epsilon,
                            self.kind == "sigmoid", out)
        return out

    def __call__(self, v):
        """F(v) (n,), for float or AutoDiffXd/Expression entries."""
        v = np.asarray(v)
        if v.dtype == object:
            out = np.empty(self.n, dtype=object)
            python_function(friction_into)(v, self.coeffs, self.epsilon, out)
            return out
        out = np.empty(self.n)
        friction_into(np.ascontiguousarray(v, dtype=float), self.coeffs,
                      self.epsilon, out)
        return out


# What _per_joint accepts: any finite number, > 0, or >= 0.
_RULES = {"": (lambda x: True, "finite numbers"),
          ">0": (lambda x: x > 0, "finite numbers > 0"),
          ">=0": (lambda x: x >= 0, "finite numbers >= 0")}


def _per_joint(config, name, n=None, rule=""):
    """config.<name> as a float array: n entries (if n is given), each
    finite and within ``rule`` (a key of _RULES)."""
    value = getattr(config, name)
    x = np.asarray(value, dtype=float).reshape(-1)
    if n is not None and x.size != n:
        raise ValueError(f"friction.{name} = {value!r}: must have {n} "
                         "entries, one per joint (as phi1)")
    test, text = _RULES[rule]
    if not np.all(np.isfinite(x) & test(x)):
        raise ValueError(f"friction.{name} = {value!r}: must be {text}")
    return x


def _coulomb_viscous(config):
    """The (3, n) rows b, a, c of a coulomb_viscous config."""
    for name in ("phi1", "phi2", "phi3"):
        if getattr(config, name):
            raise ValueError(f"friction.{name} = {getattr(config, name)!r}:"
                             " only for friction.kind = 'sigmoid' (kind is "
                             "coulomb_viscous)")
    b = np.asarray(config.viscous, dtype=float)
    pos = np.asarray(config.coulomb, dtype=float)
    neg = pos if config.coulomb_negative is None else np.asarray(
        config.coulomb_negative, dtype=float
    )
    if not (b.shape == pos.shape == neg.shape and b.ndim == 1):
        raise ValueError(
            "friction: viscous, coulomb and coulomb_negative must have "
            f"the same length, got {b.size}, {pos.size}, {neg.size}"
        )
    return np.stack([b, 0.5 * (pos + neg), 0.5 * (pos - neg)])


def _sigmoid(config):
    """The (6, n) rows b, a = 0, c = 0, phi1, phi2, phi3 of a sigmoid
    config."""
    if config.coulomb or config.coulomb_negative:
        raise ValueError(
            "friction.coulomb, coulomb_negative: not for friction.kind = "
            "'sigmoid' (its Coulomb-like part is phi1, phi2, phi3)")
    p1 = _per_joint(config, "phi1", rule=">=0")
    n = p1.size
    if n == 0:
        raise ValueError("friction.phi1 = []: friction.kind = 'sigmoid' "
                         "needs phi1, phi2 and phi3 (one per joint)")
    p2 = _per_joint(config, "phi2", n, rule=">0")
    p3 = _per_joint(config, "phi3", n)
    b = (_per_joint(config, "viscous", n, rule=">=0") if config.viscous
         else np.zeros(n))
    zero = np.zeros(n)
    return np.stack([b, zero, zero, p1, p2, p3])


class RobotModel(abc.ABC):
    """An arm's dynamics and kinematics in controller coordinates.

    Subclasses set ``name``, ``n``, ``joint_names``, ``torque_lower``,
    ``torque_upper``, ``position_lower``, ``position_upper`` (arrays of n)
    and implement the abstract methods; all take and return float arrays.
    """

    name = ""
    n = 0

    @abc.abstractmethod
    def mass_matrix(self, q):
        """H(q) (n x n), symmetric positive definite."""

    @abc.abstractmethod
    def bias(self, q, v, gravity=True):
        """C(q, v) v + G(q) (n); without G when ``gravity`` is False."""

    @abc.abstractmethod
    def forward_kinematics(self, q):
        """The end effector's position (3,) in the world frame (m)."""

    @abc.abstractmethod
    def scaled(self, factor):
        """The same arm with every inertial and friction parameter times
        ``factor`` (the paper's load change); geometry is unchanged."""

    friction = None  # a Friction

    def gravity(self, q):
        """G(q) (n): the bias at zero velocity."""
        return self.bias(q, np.zeros(self.n))

    def dynamics(self, q, v):
        """(H(q), C v + G + F(v)): what the feedforward needs, in one call."""
        return self.mass_matrix(q), self.bias(q, v) + self.friction(v)

    def forward_dynamics(self, q, v, tau):
        """delta_ddot = H^-1 (tau - C v - G - F)."""
        H, h = self.dynamics(q, v)
        return np.linalg.solve(H, np.asarray(tau, dtype=float) - h)

    def forward_kinematics_rows(self, Q):
        """:meth:`forward_kinematics` of each row of Q (N x n) -> (N, 3)."""
        Q = np.asarray(Q, dtype=float)
        return np.array([self.forward_kinematics(q) for q in Q]).reshape(
            len(Q), 3
        )
