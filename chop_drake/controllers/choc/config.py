"""CHOC options: the paper's gains and every reading of the paper as a
field (each one explained in docs/readings.md).

Two presets (:func:`preset`):

- ``default``: the repaired CHOC (see docs/readings.md); the field
  defaults below.
- ``paper``: the algorithm as printed (Section III, Section IV-A values),
  with the readings the derivation supports where the text contradicts
  itself (1/(2 varsigma) in eq 35, 1/(2 rho^2) in eq 36, R(mu - varrho) in
  eq 23).
"""

import dataclasses
import math
import typing

PRESETS = ("default", "paper")
# The sampled learner's interval (s) when choc.learning_period is null.
LEARNER_INTERVAL = 0.01


@dataclasses.dataclass
class ChocConfig:
    """Gains, bounds and options of the CHOC controller (Section III)."""

    # default | paper: which preset this config started from (informative;
    # apply a preset with chop_drake.controllers.choc.config.preset()).
    preset: str = "default"
    # Per-joint gains take n numbers, or one number for every joint (a
    # YAML scalar is read as that one number).
    # K1 of eq 7 (diagonal). The paper: 10. Repair "k1": 1 (K1 = 10 closes
    # a fast loop through psi_ref_dot that fails when sampled).
    K1: list[float] = dataclasses.field(default_factory=lambda: [1.0])
    # K2 of eq 7 (diagonal).
    K2: list[float] = dataclasses.field(default_factory=lambda: [10.0])
    # K3 of eq 10 (diagonal).
    K3: list[float] = dataclasses.field(default_factory=lambda: [10.0])
    # K4 of eq 10 (diagonal).
    K4: list[float] = dataclasses.field(default_factory=lambda: [10.0])
    # Theta (diagonal, 2n numbers, or two: the e_delta and e_psi blocks):
    # state weight of the cost (eq 20). The paper: I. Repair "bryson":
    # 1/(1e-3 rad)^2 on e_delta, 1/(0.1 rad/s)^2 on e_psi.
    theta: list[float] = dataclasses.field(
        default_factory=lambda: [1.0e6, 1.0e2]
    )
    # R (diagonal, 2n numbers, two blocks or one): input weight of eq 21.
    # The paper: I. null = repair "bryson": 1/varsigma_i^2 per joint (64
    # for the Scorbot's nu).
    R: typing.Optional[list[float]] = None
    # The fastest loop that Bryson's weights (R: null) may close (rad/s;
    # chop_drake.controllers.choc.loop_rate, docs/readings.md#loop-rate).
    # tau* acts through H^-1, so a light joint behind a strong motor
    # closes a loop of thousands of rad/s: stiff when continuous, unstable
    # when sampled. The Scorbot, planar2 and the PUMA 560 are below the
    # default (their weights keep their bits); null: Bryson's weights.
    max_loop_rate: typing.Optional[float] = 250.0
    # Which loops max_loop_rate limits: "coupled" iterates on the coupled
    # LQ loop's eigenvalues (at delta(0) and the critic's pose) until none
    # is faster, raising the weight of the joint that drives each fast
    # mode (this slows the big joints whose torque drives a wrist mode
    # through the off-diagonal H^-1: the Panda's error after its doubled
    # load is 4.4e-2 rad) | "joint" raises each joint whose own loop,
    # through (H^-1)_jj, is faster, to the limit (9.3e-3 rad there, but
    # the coupled loop stays fast: a 1 ms random 7-joint arm and the
    # Panda at 10 ms lose tracking, and continuous runs are 5-10x slower).
    loop_rate_modes: str = "coupled"
    # Where max_loop_rate holds: "start" at delta(0) and the critic's
    # pose | "reference" there and at the poses along one period of the
    # reference (the config route's; a ChocController's design_poses): the
    # fixed critic acts through each pose's H^-1, and a random 7-joint
    # arm's loop, limited at its start, reaches 14,000 rad/s along its
    # sine, beyond any sampled design at 10 ms (it loses a joint), while on
    # the Panda the limit along its reference slows the big joints and it
    # loses tracking after its doubled load. null: "reference" for a
    # sampled CHOC with max_loop_rate * T >= 1 (the limited loop is
    # already beyond the sample period there: the paper's 10 ms), "start"
    # otherwise (continuous; 1 ms) (docs/readings.md#loop-rate).
    loop_rate_poses: typing.Optional[str] = None
    # rho: disturbance attenuation level. The paper: 0.5 (below gamma*,
    # infeasible). null = repair "rho": 2 gamma* of the linearized game at
    # delta(0) (see chop_drake.controllers.choc.riccati.gamma_star).
    rho: typing.Optional[float] = None
    # alpha: learning rate. Eq 39 (learning: paper): the paper's 100.
    # Gauss-Newton (learning: gauss_newton): the rate (1/s) of the step.
    alpha: float = 5.0
    # nu1, nu2: bounds of the optimal inputs psi*, tau* (Remark 3), per
    # joint. null: the arm's (the Scorbot: the paper's -0.1, 0.15; other
    # arms: 0.4 chi1, 0.4 chi2, room for a model error of 40 % of the
    # bounds, i.e. the doubled static load that the bounds are sized for).
    nu1: typing.Optional[list[float]] = None
    nu2: typing.Optional[list[float]] = None
    # The loader's null nu on an arm other than the Scorbot: narrowed on a
    # joint whose reference needs more nominal torque than chi - nu leaves
    # the feedforward, to chi - 1.25 x that need (never below 0.1 chi;
    # chop_drake.controllers.choc.headroom, docs/readings.md#nu-headroom)
    # (true) | 0.4 chi whatever the reference (false). ChocController, which
    # does not see the reference, takes 0.4 chi.
    nu_from_reference: bool = True
    # Bounds of psi* alone (rad/s), per joint. The paper bounds psi* and tau* by
    # the same nu (eq 18 bounds a velocity by torque limits, see
    # docs/readings.md#psi-bounds). null: nu1, nu2 on the Scorbot (the paper's
    # reading); the paper's -0.1, 0.15 rad/s on the other arms, whose tau*
    # bounds are far larger: with psi* bounded like tau*, Bryson's R on psi*
    # would make the e_delta loop as fast as 6e4 rad/s on the PUMA.
    psi_nu1: typing.Optional[list[float]] = None
    psi_nu2: typing.Optional[list[float]] = None
    # Remark 3 band on tau_a: paper ([chi - nu tanh(1)]) | exact
    # ([chi - nu], so tau_a + tau_star never leaves [chi1, chi2]).
    tau_a_band: str = "exact"
    # docs/readings.md#tanh-gain, eq 35: gain inside tanh, varsigma (eq 28,
    # derived) | rho (eq 35 as printed).
    tanh_gain: str = "varsigma"
    # docs/readings.md#d-gain, eq 36: d_hat = K^T V_Z / (2 rho^2) (stationarity,
    # "rho_squared") | / (2 rho) (as printed, "rho").
    d_gain: str = "rho_squared"
    # docs/readings.md#cost-form, eq 23: the cost F(mu) integrated from eq 22
    # ("integral", R(mu - varrho)) | eq 23 as printed ("printed",
    # R(mu - varsigma)).
    cost_form: str = "integral"
    # docs/readings.md#recenter: recentre the cost so that mu = 0 at Z = 0
    # (true) | the paper's mu = varrho at V_Z = 0 (false).
    recenter: bool = True
    # docs/readings.md#f-psi, eq 10: F_psi(e_delta, e_psi) read as "literal"
    # (plant drift at the error state, gravity included) | "no_gravity" | "pd"
    # (F_bar_psi = -K3 e_delta - K4 e_delta_dot only).
    fpsi: str = "pd"
    # Input matrix of eqs 28/35: "paper" diag(I, H^-1) | "coupled" (adds the
    # -K4 path by which psi* enters e_psi_dot through -K4 e_delta_dot).
    input_matrix: str = "coupled"
    # docs/readings.md#psi-ref-dot, eqs 7, 10: e_psi is solved from eq 7 (it
    # depends on psi* itself; Newton's method) and psi_ref_dot is formed as
    # "nominal": from the designed acceleration of tau_a (tau* then enters
    # e_psi_dot through H^-1/(1+K1), which the input matrix accounts for) |
    # "exact": tau_a += K1 tau* so that tau* enters through H^-1 as eq 11 prints
    # | "ddot_ref": psi_ref_dot ~ delta_ref_ddot.
    psi_ref_dot: str = "nominal"
    # Include d/dt psi* (chain rule through Z and the weights) in
    # psi_ref_dot, as the backstepping derivation does (the paper preset).
    # Off by default: computed from the disturbance-free Z_dot (d is not
    # measured) it feeds dpsi*/dZ D d back, 1.6-2.0 x tau_d enters eq 12,
    # and Definition 2's gain against tau_d is 325-340 whatever rho
    # (chop-drake hinf); without it the gain is 78.9 / 119 / 132 against
    # rho^2 = 80.7 / 267 / 1067, and the tracking after the 60 s change is
    # better (continuous 3.3e-4 against 5.6e-4 rad, zoh 7.4e-4 against
    # 8.8e-4).
    psi_star_dot: bool = False
    # The velocity at which tau^a compensates the nominal friction
    # (docs/readings.md#friction-band): within friction_band (rad/s) of the
    # velocity eq 7 asks for (delta_ref_dot - K2 e_delta), the measured
    # one; beyond it, the band's edge.
    # .inf: the measured velocity, as eq 10 prints. A model whose friction
    # exceeds the arm's (a lighter load: the friction scales with it)
    # otherwise feeds the excess back as negative damping, which the
    # sampled loop's bounded tau* cannot hold (the Scorbot's wrist ran away
    # at 5 rad/s after the load fell to x0.25 at zoh). null: 0.05 in the
    # sampled (zoh) CHOC (see friction_band_per_arm), .inf continuous (the
    # H-infinity results' feedforward).
    friction_band: typing.Optional[float] = None
    # friction_band null in the sampled CHOC: false: 0.05 rad/s | true:
    # 0.05 / max(1, r), r the largest d T / H_jj over the joints at the
    # design pose (d the friction's slope: a joint whose damping acts
    # within a sample; chop_drake.controllers.sampled.friction_band).
    # Random 7-joint arms at 10 ms (r 8-63) track 2-4x closer with it; the
    # Scorbot at 50 ms (r 4.3) chatters (docs/readings.md#friction-band).
    friction_band_per_arm: bool = False
    # Learning law: "paper" (eq 39, normalized gradient with the
    # concurrent-learning stack) | "gauss_newton" (eq 39's residual,
    # minimised by a Gauss-Newton step over extrapolation states) | "off".
    learning: str = "gauss_newton"
    # Concurrent-learning stack of learning: paper: "recorded" (P points
    # recorded along the trajectory, eq 39) | "none". The Gauss-Newton
    # learner always uses its fixed extrapolation states around Z = 0.
    stack: str = "recorded"
    # Maximum stack size P (<= nw, the rank condition of eq 39); null: nw
    # (21 for the Scorbot).
    stack_size: typing.Optional[int] = None
    # recorded stack: the points are "frozen" (Psi, kappa as recorded) |
    # "recomputed" (at the recorded states with the current weights).
    stack_points: str = "recomputed"
    # recorded stack: period (s) of the event that considers a new point.
    record_period: float = 0.1
    # Gauss-Newton learner: the pose whose H(delta) the extrapolation uses.
    # "current": H(delta(t)), so the critic follows the local game solution
    # along the circle (its weights move with the pose, period 25 s) |
    # "reference": H(delta_ref(0)), fixed, so the weights settle to
    # constants (the paper's Fig. 4).
    critic_pose: str = "reference"
    # Gauss-Newton learner: amplitude of the extrapolation states in the
    # Theta-balanced coordinates (Z = Theta^-1/2 xi, |xi_i| = amplitude).
    extrapolation_amplitude: float = 1.0e-3
    # Regularisation of the Gauss-Newton normal matrix (relative).
    gn_regularization: float = 1.0e-6
    # Gauss-Newton learner: its extrapolation states. "pairs": e_i and
    # e_i +- e_j (nz^2 = 36 for n = 3) | "minimal": e_i and e_i + e_j
    # (nz (nz + 1) / 2 = 21, as many as the weights: the residuals then
    # determine the step exactly; the learner's cost drops by about 40 %).
    extrapolation_states: str = "pairs"
    # The continuous critic's learner (variant continuous): 0 runs it at
    # every derivative evaluation (the ODE of eq 39); T_L > 0 runs it in a
    # periodic event every T_L s and holds its w_dot between events (the
    # weights stay continuous state): on 7 joints the learner costs about
    # 40 x the rest of the law. Near the game's solution (initial_weights:
    # riccati) 0.01 s tracks as 0 does; from zero weights the held step
    # diverges (docs/readings.md#learning-schedule).
    learning_interval: float = 0.0
    # The continuous Gauss-Newton learner rests while it has converged:
    # every LEARNER_INTERVAL (10 ms) an event runs it at the current
    # weights and pose, and while |w_dot| / |w| is below this rate (1/s)
    # w_dot is 0 and the law's evaluations leave the learner out, until a
    # check finds it above (a moved theta_hat or pose). 1e-9: the flow
    # has converged to round-off (the weights then sit within 1e-9 / alpha
    # of its fixed point); 0: never rests, the ODE of eq 39
    # (docs/readings.md#learning-schedule). The continuous critic's only:
    # at zoh the sampled learner stops by learning_freeze_residual.
    learning_rest_rate: float = 1.0e-9
    # The sampled learner's schedule (variant zoh). The learner runs every
    # learning_period samples and then takes a weight step of
    # learning_period T (forward Euler over the skipped samples); between
    # them the weights are held. 1: every sample. null: a fixed rate, the
    # samples in LEARNER_INTERVAL = 10 ms (at least 1): every sample at the
    # paper's T = 10 ms, every 10th at 1 kHz (docs/readings.md
    # #learning-schedule).
    learning_period: typing.Optional[int] = None
    # The sampled controller's Gauss-Newton learner (variant zoh, any arm
    # but the analytic Scorbot's fused step) computes its next step ahead
    # in a second thread while the samples in between run: the same
    # numbers bit for bit, the learner's cost off the sample's path
    # (chop_drake.controllers.choc.prefetch). false: in the sample.
    learning_thread: bool = True
    # The sampled learner stops for good at this time (s); null: never.
    learning_until: typing.Optional[float] = None
    # The sampled learner stops for good at the first sample where its
    # Bellman residual (bellman_error[1]: relative rms over the
    # extrapolation states for gauss_newton) falls below this; null: never.
    learning_freeze_residual: typing.Optional[float] = None
    # The sampled controller (variant zoh) only: "damping" designs for the
    # sample period: Theta is scaled by the largest factor in (0, 1] for
    # which every eigenvalue of the linearized sampled closed loop (nominal
    # plant, hold, delay, compensation, observer; at the design poses) has
    # an equivalent damping ratio >= sampled_damping
    # (chop_drake.controllers.sampled.design) | "hold" (the continuous
    # design under the zero-order hold, as the paper ran it: at 10 ms its
    # loop has an unstable period-2 mode and the torque chatters).
    sampled_design: str = "damping"
    # The sampled design's target damping ratio (0 < zeta < 1; larger is
    # softer). The default 0.1 keeps a margin over the onset of chatter
    # measured on the paper scenario near zeta = 0
    # (docs/results/sampled.md).
    sampled_damping: float = 0.1
    # The sampled design's plants (damping): the load factors at which the
    # linearized sampled loop must reach sampled_damping, the plant's
    # inertial and friction parameters times each while the controller
    # keeps the nominal model. [1.0]: the nominal plant only. A lighter
    # arm raises the loop's gain: at 10 ms the default design's loop is
    # unstable at x0.5 (docs/results/load-map.md).
    sampled_design_loads: list[float] = dataclasses.field(
        default_factory=lambda: [1.0])


def preset(name):
    """The ChocConfig of a preset: ``default`` or ``paper``."""
    if name == "default":
        return ChocConfig()
    if name == "paper":
        return ChocConfig(
            preset="paper",
            K1=[10.0],
            theta=[1.0],
            R=[1.0],
            rho=0.5,
            tau_a_band="paper",
            recenter=False,
            fpsi="literal",
            input_matrix="paper",
            alpha=100.0,
            psi_ref_dot="exact",
            psi_star_dot=True,
            learning="paper",
            stack_points="frozen",
            sampled_design="hold",
            friction_band=math.inf,
            learning_rest_rate=0.0,
        )
    raise ValueError(f"preset must be one of {PRESETS}, got {name!r}")


def learner_period(options, sample_period):
    """The sampled learner's period in samples: ``options.learning_period``,
    or for null the samples in LEARNER_INTERVAL, at least 1 (1 at the
    paper's T = 10 ms, 10 at 1 ms).

    Args:
        options: a ChocConfig.
        sample_period: T (s).
    """
    if options.learning_period is not None:
        return int(options.learning_period)
    return max(1, int(round(LEARNER_INTERVAL / sample_period)))
