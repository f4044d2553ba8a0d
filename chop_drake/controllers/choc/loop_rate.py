"""The loop-rate limit of the Bryson input weights (``choc.max_loop_rate``).

Bryson's rule sizes the cost of each optimal input by its bound, R_i =
1/varsigma_i^2, whatever the inertia it drives: tau* enters e_psi_dot
through H(q)^-1 (eq 12), so on a joint whose torque bound is large against
its inertia (a light wrist behind a strong motor) the game's policy closes
a loop of thousands of rad/s. Such a loop is stiff for the integrator of
the continuous run (its steps shrink to ~1/rate) and unstable when sampled
at any practical period (rate T > 2). The Scorbot's, planar2's and the PUMA
560's fastest closed-loop modes are 125-155 rad/s; the Panda's reach
1,200 rad/s and a random 7-joint arm's 39,000 rad/s.

``choc.loop_rate_modes`` picks the rule.

- ``coupled`` (default): :func:`limit_coupled_rate` iterates on the
  coupled LQ loop's eigenvalues (:func:`lq_rates`, at delta(0) and the
  critic's pose) until none is above the limit, raising for each fast
  mode the weight of the joint with the largest share of its input. It
  slows every mode, and with them the big joints whose torque drives a
  wrist mode through the off-diagonal H^-1 (the Panda's elbow weight
  rises about 200-fold, and its error after a doubled load is 4.4e-2
  rad).
- ``joint``: :func:`limit_loop_rate` raises the tau* weight of each joint
  whose own loop, decoupled (eq 12's tau* channel of that joint alone,
  through the largest (H^-1)_jj of delta(0) and the critic's pose), is
  faster than the limit, to the weight that puts it at the limit: a
  closed form, the big joints barely touched (the Panda: 9.3e-3 rad after
  its doubled load), but the coupled modes stay fast (stiff continuous
  runs; a random 7-joint arm at 1 ms and the Panda at 10 ms lose
  tracking).

Both are design-time computations (numpy); the weights they leave are the
law's R.
"""

import dataclasses

import numpy as np

from chop_drake.controllers.choc.riccati import game_riccati

# loop_rate_modes coupled: iterations of the weight update (each one
# Riccati solution), and the tolerance on the limit.
MAX_ITERATIONS = 200
TOLERANCE = 1.0e-3


def lq_rates(A, B0, Bs, theta, r_eff):
    """The closed-loop eigenvalues and eigenvectors of the LQ policy
    K = R^-1 B0^T P (P the stabilizing solution at (A, B0) with state
    weight theta, input weight r_eff) on each loop A - B K_B, K_B =
    R^-1 B^T P, for B in Bs (the input matrix at other poses: the critic
    keeps its P while the policy acts through the pose's H^-1). Returns
    [(eigenvalues, eigenvectors, K_B)], or None when there is no P."""
    D = np.zeros((A.shape[0], 1))
    P = game_riccati(A, B0, D, theta, r_eff, np.inf)
    if P is None:
        return None
    out = []
    for B in Bs:
        K = (B.T @ P) / np.asarray(r_eff, float)[:, None]
        lam, V = np.linalg.eig(A - B @ K)
        out.append((lam, V, K))
    return out


def limit_loop_rate(hinv, cb, theta_psi, r, ratio, limit):
    """(r, the fastest decoupled rate): Bryson's weights r (nz) with each
    joint's tau* weight raised so that its decoupled loop is at most
    ``limit`` (rad/s).

    Joint j's tau* loop, alone, is e_psi_j_dot = cb_j h_j tau*_j (eq 12
    with h_j = (H^-1)_jj) under the cost theta_psi_j e^2 + r_eff_j tau^2;
    its LQ pole is cb_j h_j sqrt(theta_psi_j / r_eff_j). The weight that
    puts it at the limit is r_eff_j = theta_psi_j (cb_j h_j / limit)^2; a
    weight already above it is kept (bit for bit).

    Args:
        hinv: (H^-1)_jj per joint (n), the largest over the poses checked.
        cb: tau*'s input gain factor per joint (1/(1 + K1) or 1).
        theta_psi: the e_psi block of Theta (n).
        r: the input weights (nz = 2n: the psi* block, then tau*).
        ratio: r_eff / r per entry (the curvature of the recentred cost).
        limit: the loop-rate limit (rad/s, > 0).
    """
    r = np.array(r, dtype=float)
    n = r.size // 2
    gain = np.asarray(cb, float) * np.asarray(hinv, float)
    th = np.asarray(theta_psi, float)
    rates = gain * np.sqrt(th / (r[n:] * ratio[n:]))
    need = th * (gain / limit) ** 2 / ratio[n:]
    raised = need > r[n:]
    r[n:] = np.where(raised, need, r[n:])
    return r, float(np.max(np.where(raised, limit, rates)))


def limit_coupled_rate(A, B0, Bs, theta, r, to_r_eff, entries, limit):
    """``choc.loop_rate_modes: coupled``. (r, the loop's fastest rate,
    iterations): the input weights r with
    the entries ``entries`` (the tau* block) raised until every loop of
    :func:`lq_rates` has its eigenvalues at most ``limit`` (rad/s) in
    magnitude. Per iteration, each joint that drives a mode above the
    limit (the entry with the largest share of that mode's input) has its
    weight times (|lambda| / limit)^2 for its fastest such mode.

    Args:
        A, B0: the error system (12) at the design pose.
        Bs: the input matrices at the poses to check (B0 among them).
        theta: the state weight (nz).
        r: the input weights (nz) before the limit (Bryson's).
        to_r_eff: r -> the curvature weights the Riccati equation uses.
        entries: the indices of r that may be raised.
        limit: the loop-rate limit (rad/s, > 0).

    Returns the last weights that the Riccati equation solved (with their
    rate, above the limit) when the raised ones leave its numerical reach.
    """
    r = np.array(r, dtype=float)
    entries = np.asarray(entries)
    fastest, previous = np.inf, r.copy()
    for it in range(MAX_ITERATIONS):
        loops = lq_rates(A, B0, Bs, theta, to_r_eff(r))
        if loops is None and it == 0:
            raise ValueError("choc.max_loop_rate: the linearized LQ loop "
                             "has no stabilizing solution")
        if loops is None:
            # The raised weights left the Riccati equation's numerical
            # reach (a chain of many light joints): keep the last weights
            # it solved, short of the limit.
            return previous, fastest, it
        fastest = max(float(np.abs(lam).max()) for lam, _, _ in loops)
        if fastest <= limit * (1.0 + TOLERANCE):
            return r, fastest, it
        previous = r.copy()
        factor = np.ones(r.size)
        for lam, V, K in loops:
            for i in np.nonzero(np.abs(lam) > limit)[0]:
                share = np.abs(K[entries] @ V[:, i])
                j = entries[int(np.argmax(share))]
                factor[j] = max(factor[j], (abs(lam[i]) / limit) ** 2)
        r *= factor
    return r, fastest, MAX_ITERATIONS


def limit_law_rate(law, A, B, poses):
    """(r, r_eff, the fastest rate) of a ChocLaw's Bryson weights under
    its ``max_loop_rate`` at ``poses`` (its loop_rate_modes: the coupled
    loop, :func:`limit_coupled_rate`, or each joint's,
    :func:`limit_loop_rate`), with (A, B) its error system at delta(0).
    Only the raised entries change: the others keep their bits."""
    c, n = law.c, law.n
    ratio = law.r_eff / law.r
    if c.loop_rate_modes == "coupled":
        Bs = [law.linearization(q)[1] for q in poses]
        r, rate, _ = limit_coupled_rate(
            A, B, Bs, law.theta, law.r, lambda r: r * ratio,
            np.arange(n, 2 * n), c.max_loop_rate)
    else:
        hinv = np.max([np.diag(np.linalg.inv(law.model.mass_matrix(q)))
                       for q in poses], axis=0)
        r, rate = limit_loop_rate(hinv, law.cb, law.theta[n:], law.r, ratio,
                                  c.max_loop_rate)
    raised = r != law.r
    return (np.where(raised, r, law.r),
            np.where(raised, r * ratio, law.r_eff), rate)


def fixed_input_weights(options, law):
    """``options`` (a ChocConfig) with R fixed at ``law``'s when the law
    limited its loop rate (``max_loop_rate``): a law made from them with
    Theta scaled (the sampled design) keeps the limited weights instead of
    limiting its softer loop again."""
    if law.loop_rate is None:
        return options
    return dataclasses.replace(options, R=[float(x) for x in law.r],
                               max_loop_rate=None)


__all__ = ["fixed_input_weights", "limit_coupled_rate", "limit_law_rate",
           "limit_loop_rate", "lq_rates"]
