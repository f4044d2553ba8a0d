"""The adaptive CHOC's options (:class:`AdaptationConfig`), read by
:class:`~chop_drake.controllers.adaptation.estimator.ParameterEstimator`."""

import dataclasses
import typing

# adaptation.dead_zone's default in the zoh variant (see AdaptationConfig).
ZOH_DEAD_ZONE = 0.02


@dataclasses.dataclass
class AdaptationConfig:
    """The online parameter estimator (issue 13)."""

    # none (the nominal model, as the paper) | concurrent_learning.
    kind: str = "none"
    # Rate (1/s) of the Gauss-Newton update in every excited direction.
    gain: float = 2.0
    # Regularization mu of J^T J, relative to its mean diagonal: below it a
    # direction is decided by the prior. 0.1: a disturbance the model
    # cannot explain (0.02 N m at 0.5 Hz on the paper's circle) moved
    # theta_hat over 0.1-8.8 x nominal at 1e-3, 0.28-1.36 x here; the
    # load changes are identified as well.
    regularization: float = 0.1
    # What the directions the data do not determine tend to: load_factor
    # (theta_nominal times the common factor that the determined ones
    # show: a load change scales every parameter, the paper's 60 s
    # change) | current (they stay where they are).
    prior: str = "load_factor"
    # Time constant lambda of the regressor filter 1/(lambda s + 1) (s).
    filter_time_constant: float = 0.05
    # Stack size (points), and the period (s) at which a point is offered.
    stack_size: int = 20
    record_period: float = 0.1
    # Purge the stack when the residual exceeds this times its running
    # level (an abrupt change of the arm).
    purge_threshold: float = 20.0
    # theta_hat in [lower, upper] times the nominal (sign-aware).
    bounds: list[float] = dataclasses.field(default_factory=lambda: [0.1, 10.0])
    # H(q, theta_hat) keeps at least this fraction of the nominal's
    # smallest eigenvalue at the current pose.
    pd_margin: float = 0.05
    # Dead zone: theta_hat holds while the stack's rms residual is below
    # this fraction of its rms torque (the equation's own error floor; a
    # smaller residual says nothing about the parameters). null: 0 in the
    # continuous variant, 0.02 in zoh (the per-sample equation's
    # trapezoid leaves 1.3 % on the paper's circle with exact parameters,
    # which moved theta_hat by +-10 % without a dead zone; 0.03 held
    # theta_hat as well but left the critic 10.2 s to re-settle after the
    # paper's change, 0.02 2.6 s).
    dead_zone: typing.Optional[float] = None
