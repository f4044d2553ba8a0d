"""sin and cos for the generated C, as kernels in the translatable subset.

The step's contract allows sqrtf, tanhf, expf, logf and fabsf only, but the
Scorbot's model (eqs 53-56) needs cos and sin: the translator maps
``np.cos``/``np.sin``/``math.cos``/``math.sin`` to :func:`cos_f` and
:func:`sin_f`, translated to C like the law (the Python step keeps numpy's
cos and sin). They are Cephes' single-precision sinf/cosf: the argument
reduced by k pi/2 with pi/2 split in three parts (Cody-Waite; the first two
have few bits, so k times them is exact in float32 for |k| < 2^15), then
the minimax polynomials on [-pi/4, pi/4]. Error: about 1 ulp of float32
for |x| <= 1e3 (tests/test_codegen.py measures it on the compiled C).
"""

from chop_drake.jit import njit

_TWO_OVER_PI = 0.6366197723675814
_PIO2_1 = 1.5703125
_PIO2_2 = 4.837512969970703125e-4
_PIO2_3 = 7.54978995489188216e-8
_S0, _S1, _S2 = -1.9515295891e-4, 8.3321608736e-3, -1.6666654611e-1
_C0, _C1, _C2 = 2.443315711809948e-5, -1.388731625493765e-3, \
    4.166664568298827e-2


@njit
def reduce_pio2(x):
    """(k, r) with x = k pi/2 + r, |r| <= pi/4 (nearly)."""
    t = x * _TWO_OVER_PI
    k = int(t + 0.5) if t >= 0.0 else int(t - 0.5)
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    return k, r


@njit
def sin_poly(r):
    """sin r on [-pi/4, pi/4]."""
    z = r * r
    return ((_S0 * z + _S1) * z + _S2) * z * r + r


@njit
def cos_poly(r):
    """cos r on [-pi/4, pi/4]."""
    z = r * r
    return ((_C0 * z + _C1) * z + _C2) * z * z - 0.5 * z + 1.0


@njit
def sin_quadrant(k, r):
    """sin(k pi/2 + r) for r on [-pi/4, pi/4]."""
    quadrant = k & 3
    if quadrant == 0:
        return sin_poly(r)
    if quadrant == 1:
        return cos_poly(r)
    if quadrant == 2:
        return -sin_poly(r)
    return -cos_poly(r)


@njit
def sin_f(x):
    """sin x."""
    k, r = reduce_pio2(x)
    return sin_quadrant(k, r)


@njit
def cos_f(x):
    """cos x = sin(x + pi/2): one quadrant on."""
    k, r = reduce_pio2(x)
    return sin_quadrant(k + 1, r)
