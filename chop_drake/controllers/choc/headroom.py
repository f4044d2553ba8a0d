"""The feedforward's headroom on a reference (Remark 3's split of the
torque bounds).

CHOC commands tau = clip(tau^a, chi1 - nu1, chi2 - nu2) + tau*, with tau*
in [nu1, nu2]: the feedforward tau^a (eq 10) may use the bounds less the
band kept for tau*. Where the reference's own nominal torque
tau_ref = H(q_r) qdd_r + C(q_r, qd_r) qd_r + G(q_r) + F(qd_r) needs more
than that, tau^a is clipped and tau*, a fraction of its band at the
sampled design's stiffness, must make up the rest: the joint lags there.
On the random 7-joint arm ``random_arm.py 7 13`` the reference needs
1.83 N*m on the base joint around 11.6 s against chi2 - nu2 = 1.58 (0.6
chi2), and the zoh run's error rose from about 6e-3 to 3.4e-2 rad there.

- :func:`nu_for_reference`: ``choc.nu_from_reference`` (the default on
  every arm but the Scorbot, whose nu is the paper's): nu = NU_FRACTION
  chi (0.4), narrowed on a joint whose reference needs more than
  chi - nu, to chi - HEADROOM_MARGIN * need, and to no less than
  MIN_NU_FRACTION chi.
- :func:`headroom_report`: the largest share of the feedforward's band
  the reference needs, per joint, and the FeedforwardBandWarning text
  when it needs more than all of it.
"""

import numpy as np

# The reference's need times this is what the narrowed band leaves tau^a.
HEADROOM_MARGIN = 1.25
# nu is never narrowed below this fraction of chi.
MIN_NU_FRACTION = 0.1


class FeedforwardBandWarning(UserWarning):
    """The reference needs more torque than the feedforward may command
    (chi - nu) on some joint: tracking lags where it does."""


def reference_need(tau_ref):
    """(need_lo <= 0, need_hi >= 0) per joint: the reference's most
    negative and most positive nominal torque (``tau_ref``: samples x
    n)."""
    tau_ref = np.atleast_2d(np.asarray(tau_ref, dtype=float))
    return (np.minimum(tau_ref.min(axis=0), 0.0),
            np.maximum(tau_ref.max(axis=0), 0.0))


def nu_for_reference(tau_ref, chi1, chi2, nu1, nu2):
    """(nu1, nu2) narrowed where the reference needs more than chi - nu:
    nu = chi - HEADROOM_MARGIN * need there, kept between MIN_NU_FRACTION
    chi and the given nu (a band is never widened).

    Args:
        tau_ref: the reference's nominal torque (samples x n).
        chi1, chi2: the torque bounds (n each, chi1 < 0 < chi2).
        nu1, nu2: tau*'s bounds before (n each).
    """
    lo, hi = reference_need(tau_ref)
    chi1, chi2, nu1, nu2 = (np.asarray(x, dtype=float)
                            for x in (chi1, chi2, nu1, nu2))
    new2 = np.where(hi > chi2 - nu2, chi2 - HEADROOM_MARGIN * hi, nu2)
    new1 = np.where(lo < chi1 - nu1, chi1 - HEADROOM_MARGIN * lo, nu1)
    new2 = np.clip(new2, MIN_NU_FRACTION * chi2, nu2)
    new1 = np.clip(new1, nu1, MIN_NU_FRACTION * chi1)
    return new1.tolist(), new2.tolist()


def headroom_report(tau_ref, times, lo, hi):
    """({"band_used": per joint, the largest share of [lo, hi] the
    reference needs}, warning text or None). The text names the joint,
    the time and the torque where the need exceeds the band most.

    Args:
        tau_ref: the reference's nominal torque (samples x n).
        times: the samples' times (s).
        lo, hi: the feedforward's band (n each: chi - nu).
    """
    tau_ref = np.atleast_2d(np.asarray(tau_ref, dtype=float))
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    share = np.where(tau_ref >= 0.0, tau_ref / hi, tau_ref / lo)
    used = share.max(axis=0)
    report = {"band_used": used.tolist()}
    if not np.any(used > 1.0):
        return report, None
    k, j = np.unravel_index(int(np.argmax(share)), share.shape)
    bound = hi[j] if tau_ref[k, j] >= 0.0 else lo[j]
    return report, (
        f"the reference needs {tau_ref[k, j]:.4g} N*m on joint {j} at "
        f"t = {times[k]:.3g} s (nominal model), beyond what CHOC's "
        f"feedforward may command there ({bound:.4g} N*m: the bound less "
        f"tau*'s band nu, Remark 3); the joint will lag where it does. "
        f"Wider torque bounds, a slower reference or a narrower nu help")


__all__ = ["FeedforwardBandWarning", "HEADROOM_MARGIN", "MIN_NU_FRACTION",
           "headroom_report", "nu_for_reference", "reference_need"]
