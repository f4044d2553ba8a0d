"""The layout of the CHOC law's packed arrays, shared by its kernels and
by :class:`chop_drake.controllers.choc.law.ChocLaw`, which fills them:
``cst`` packs the law's constants (the ``C_*`` block offsets, in units of n
entries, then the ``S_*`` scalars), ``flags`` its options (``F_*``), and
:func:`output_offsets` gives the blocks of an evaluation's output."""

from chop_drake.jit import njit

# -- cst: blocks of n entries (offset = unit * n) ----------------------------
C_K1, C_K2, C_K3, C_K4 = 0, 1, 2, 3
C_K4B = 4  # K4 where input_matrix is coupled, else 0
C_CB = 5  # the tau* channel gain: 1/(1 + K1) (psi_ref_dot nominal) or 1
C_A21, C_A22 = 6, 7  # the diagonal blocks -(1 + K3) + K4 K2, -K4 (1 + K1)
# ... and blocks of nz = 2n entries (one per entry of mu or Z)
C_THETA, C_R, C_GI = 8, 10, 12  # theta, R, 1 / (2 gain R)
C_VS, C_VR, C_A0, C_TA0, C_LCA0 = 14, 16, 18, 20, 22  # a0 = atanh(vr/vs)
C_HC = 24  # the series coefficients c2..c5 of h (4 blocks of nz)
C_UNITS = 32
# -- cst: scalars after the blocks ---------------------------------------
S_RHO, S_DD, S_ALPHA, S_REG, S_CUT = 0, 1, 2, 3, 4
S_FBAND = 5  # friction_band (rad/s; -1 for .inf: the measured velocity)
S_SIZE = 6

# -- flags ---------------------------------------------------------------
F_COUPLED = 0  # input_matrix: coupled 1 | paper 0
F_FPSI = 1  # fpsi: 0 pd | 1 no_gravity | 2 literal (fex is an input)
F_PRINTED = 2  # cost_form: printed 1 | integral 0
F_PSD = 3  # psi_star_dot
F_LEARNING = 4  # learning: 0 off | 1 gauss_newton | 2 paper
F_CURRENT = 5  # critic_pose: current 1 | reference 0
F_MODE = 6  # psi_ref_dot: 0 nominal | 1 exact | 2 ddot_ref
F_SOLVER = 7  # Gauss-Newton step: 0 normal equations | 1 QR
F_SIZE = 8



@njit
def cst_size(n):
    return C_UNITS * n + S_SIZE


@njit
def output_offsets(n):
    """(Z, mu, d_hat, w_dot, psi_star_dot, bellman, Psi, kappa, size): the
    offsets of :func:`evaluate`'s packed output for n joints."""
    nz = 2 * n
    nw = nz * (nz + 1) // 2
    o_mu = nz
    o_d = o_mu + nz
    o_wdot = o_d + n
    o_psd = o_wdot + nw
    o_bell = o_psd + n
    o_psi = o_bell + 2
    o_kappa = o_psi + nw
    return 0, o_mu, o_d, o_wdot, o_psd, o_bell, o_psi, o_kappa, o_kappa + 1
