"""The kernel -> C99 translator (chop_drake.codegen): the subset it takes,
what it refuses, its sin/cos, and the generated control step against the
Python step, one sample at a time and in the closed loop.

The C step vs the Python float32 step, from the same state and input (the
bounds were set over 200 samples of the paper scenario from zero weights,
where the learner moves most, with about 3x margin, with the hold design;
the measurements below are the default sampled design's, float32 without
the stm32 sensing):

- The Python float32 kernels are numba's: their literals (2.0) and scalar
  accumulators (s = 0.0) are float64, so each expression is computed in
  float64 and rounded when stored; the C is float32 throughout. libm
  (numba/glibc vs the C's) and the C's sin/cos polynomial differ by ~1 ulp.
- psi*, tau* and the Bellman residual: those round-offs times the
  cancellation in the tanh argument (a sum of large terms 2 P Z):
  psi* within 4.5e-8 of up to 0.15 (9.2e-7 with the hold design), bound
  3e-6; the residual within 1.1e-7 of its scale, bound 1e-6.
- tau^a includes d/dt psi*, which is linear in w_dot, the solution of the
  learner's least squares (condition number ~1e8: w_dot is determined
  only where the data are, in float32 Python as in C): 6.1e-3 N*m of up to
  5.6 N*m in the first samples (1.1e-3 of the scale; the hold design's
  6.3e-3 of 11); bound 1.5e-3 of tau^a's scale. With the learner off,
  tau^a agrees to 1e-6 of its scale.
- The weight update, compared in what it does (the Bellman residuals'
  rates at the extrapolation states, as tests/test_choc.py does): 2.4e-5
  of the recording's largest update measured; bound 1e-4.
"""

import math

import numba
import numpy as np
import pytest

from chop_drake.codegen import TranslationError
from chop_drake.codegen.step import kernel_sources, write_sources
from chop_drake.configuration import load_config
from chop_drake.embedded import HostStep, build_host_library
from chop_drake.jit import python_function
from chop_drake.simulation import simulate
from chop_drake.studies import firmware


def c_step(kernel, sizes, constants, folder):
    source, header = kernel_sources(kernel, sizes, constants)
    sources, includes = write_sources(source, header, folder)
    lib = build_host_library(sources, includes, folder)
    return HostStep(lib), source, lib.parent / "compiler-output.txt"


@numba.njit
def _sin_cos(state, inp, out):
    for i in range(inp.shape[0]):
        out[2 * i] = np.sin(inp[i])
        out[2 * i + 1] = math.cos(inp[i])


@numba.njit
def _solve(M, b, n):
    for k in range(n):
        for i in range(k + 1, n):
            f = M[i, k] / M[k, k]
            for j in range(k, n):
                M[i, j] -= f * M[k, j]
            b[i] -= f * b[k]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= M[i, j] * b[j]
        b[i] = s / M[i, i]


@numba.njit
def _sums(x, m):
    s = 0.0
    c = 0
    for i in range(m):
        if x[i] < 0.0:
            continue
        s += x[i]
        c += 1
    return s, c


@numba.njit
def _subset(state, inp, out, table, flags, scale):
    n = inp.shape[0]
    M = np.zeros((n, n), dtype=inp.dtype)
    for i in range(n):
        for j in range(n):
            M[i, j] = inp[i] * table[j] if i != j else 4.0 + abs(inp[i])
    b = inp.copy()
    _solve(M, b, n)
    total, count = _sums(b[1:], n - 1)
    k = 0
    while k < n:
        if b[k] > 10.0:
            break
        k += 1
    if b[0] > 0.0 and flags[1] == 2:  # decided by the flag: folds
        b[0] = 7.25
    for i in range(n - 1, -1, -1):
        if flags[0] != 0:
            out[i] = min(max(b[i], -0.5), 0.5)
        elif flags[1] == 3:
            out[i] = 0.0
        else:
            out[i] = -b[i]
    acc = 0.0
    for i in range(n):
        acc += b[0 - i + n - 1] * (i * 1 + 0)
    for _ in range(3):  # an inner loop rebinds the outer loop's name
        for _ in range(2):
            acc += 1.0
    for m in (0, n - 1):  # unrolled
        acc += b[m]
    for t in (state[0], 2.0 * state[1]):
        acc += t
        t = 0.0
    out[n] = total * scale + float(count) + k + acc
    out[n + 1] = (math.tanh(state[0]) + np.sqrt(abs(state[1]))
                  + math.exp(-state[0] ** 2) + math.log(1.0 + state[1] ** 2))
    state[0] += 0.5 * out[0]
    state[1] = int(state[1] * 3.7) / 2


@numba.njit
def _floor_div(state, inp, out):
    k = int(inp[0])
    out[0] = k // 2


@numba.njit
def _comprehension(state, inp, out):
    xs = [inp[i] for i in range(2)]
    out[0] = xs[0]


@numba.njit
def _tiny(state, inp, out):
    out[0] = inp[0] * 1e-300


@numba.njit
def _store_table(state, inp, out, table):
    table[0] = inp[0]
    out[0] = table[1]


def test_sin_and_cos_without_libm(tmp_path):
    """Cephes' float32 sin/cos in C: within 1.5 ulp of 1 over +-20 rad."""
    x = np.linspace(-20, 20, 4001).astype(np.float32)
    host, source, log = c_step(_sin_cos, (1, x.size, 2 * x.size), (),
                               tmp_path)
    assert "sinf(" not in source and "cosf(" not in source
    _, out = host.step([0.0], x)
    err = np.abs(out.astype(float) - np.ravel(np.column_stack(
        [np.sin(x.astype(float)), np.cos(x.astype(float))])))
    print(f"largest sin/cos error {err.max():.3g}")
    assert err.max() <= 1.5 * 2.0**-23
    assert log.read_text() == ""


def test_the_subset_matches_the_python_kernel(tmp_path):
    rng = np.random.default_rng(3)
    table, flags = rng.uniform(-0.3, 0.3, 4), np.array([1, 3])
    host, source, log = c_step(_subset, (2, 4, 6), (table, flags, 0.25),
                               tmp_path)
    assert log.read_text() == "", log.read_text()
    assert "flags" not in source  # folded: the dead branches are gone
    assert "7.25f" not in source
    assert "chop_minf" in source and "chop_ret1" in source
    for _ in range(20):
        state, inp = rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 4)
        new, out = host.step(state, inp)
        py_state, py_out = state.copy(), np.zeros(6)
        python_function(_subset)(py_state, inp.astype(np.float32).astype(
            float), py_out, table.astype(np.float32).astype(float), flags,
            0.25)
        np.testing.assert_allclose(out, py_out, rtol=2e-5, atol=2e-6)
        np.testing.assert_allclose(new[0], py_state[0], rtol=1e-5)


@pytest.mark.parametrize("kernel, args, message", [
    (_floor_div, (), r"_floor_div \(line \d+\): run-time //"),
    (_comprehension, (), r"_comprehension \(line \d+\): cannot translate "
     "ListComp"),
    (_tiny, (), r"_tiny \(line \d+\): the literal 1e-300 is not "
     "representable in float32"),
    (_store_table, (np.ones(2),), r"a store into the constant table"),
])
def test_what_cannot_be_translated_says_where(kernel, args, message):
    with pytest.raises(TranslationError, match=message):
        kernel_sources(kernel, (1, 1, 1), args)


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("codegen-build")


def _recording(data, steps=200):
    config = load_config(data=data, validate=False)
    config.duration = steps * config.sample_period
    _, step, records = firmware.record(config, steps)
    return step, records


@pytest.mark.parametrize("data", [
    "variant: zoh\nhardware: {float32: true}\n",
    "variant: zoh\nhardware: {preset: stm32}\n",
])
def test_c_step_agrees_with_the_python_step_sample_by_sample(data,
                                                             build_dir):
    from chop_drake.codegen import host_step

    step, records = _recording(data)
    host = host_step(step, build_dir)
    cmp = firmware.python_vs_c(step, host, records)
    diff = cmp["one_step_max_abs"]
    scale = firmware.group_max(np.abs([r[2] for r in records]), step.n)
    print(diff, cmp["one_step_weight_update_max_rel"])
    assert diff["psi_star"] <= 3e-6 and diff["tau_star"] <= 3e-6
    assert diff["bellman_residual"] <= 1e-6 * scale["bellman_residual"]
    assert diff["tau_a"] <= 1.5e-3 * scale["tau_a"]
    assert diff["tau"] <= 1.5e-3 * scale["tau_a"]
    assert cmp["one_step_weight_update_max_rel"] <= 1e-4
    # It learns, and the start drives tau^a well away from 0 (its velocity
    # errors leave choc.friction_band, so that branch runs in C too).
    assert scale["tau_a"] > 0.2 and scale["psi_star"] > 0.1
    log = (build_dir / next(p.name for p in build_dir.glob("host-*")
                            if (p / "libchopstep.so") == host.lib_path
                            .resolve()) / "compiler-output.txt")
    assert log.read_text() == "", log.read_text()


def test_c_step_with_the_learner_off_agrees_to_round_off(build_dir):
    from chop_drake.codegen import host_step

    step, records = _recording(
        "variant: zoh\nhardware: {float32: true}\nchoc: {learning: 'off'}\n"
        "initial_weights: riccati\n", 100)
    cmp = firmware.python_vs_c(step, host_step(step, build_dir), records)
    scale = firmware.group_max(np.abs([r[2] for r in records]), step.n)
    diff = cmp["one_step_max_abs"]
    print(diff)
    assert diff["tau_a"] <= 1e-6 * scale["tau_a"]
    assert diff["psi_star"] <= 1e-6


def _metrics(data, implementation):
    config = load_config(data=data.replace("IMPL", implementation))
    result = simulate(config)
    assert result.status == "ok", result.reason
    return np.array([w["max_abs_joint_error_rad"]
                     for w in result.metrics["windows"]])


@pytest.mark.parametrize("design, rtol, atol", [("hold", 3e-2, 0.0),
                                                 ("damping", 5e-4, 5e-7)])
def test_software_in_the_loop_agrees_with_python(build_dir, monkeypatch,
                                                 design, rtol, atol):
    """The C step as the diagram's zoh controller (ctypes) on the paper
    scenario (120 s from zero weights; the windows from 10 s on), float32
    without the stm32 sensing: each window's largest joint error agrees.
    The hold design (the continuous design under the hold) rides its
    saturation band, so round-off moves its maxima: 1.6 % measured on
    60-70 s (4.34e-4 vs 4.41e-4 rad) since psi_star_dot is off by default
    (a relative 4.4e-5 with it on), hence rtol 3 %. The sampled design
    (damping, the default) tracks to 2.4e-6 rad over 10-60 s, a few
    float32 ulps of the joint angles, where the two runs' round-off moves
    the maximum by 1.9e-8 rad (2.2e-7 with psi_star_dot on): atol 5e-7
    there. The first seconds
    of learning from zero weights differ more (20 % over 1-2 s): the
    weight updates differ in the learner's ill-determined directions, and
    the trajectories with them."""
    monkeypatch.setenv("CHOP_DRAKE_BUILD_DIR", str(build_dir))
    data = ("variant: zoh\nhardware: {float32: true, implementation: IMPL}\n"
            f"choc: {{sampled_design: {design}}}\n")
    py, c = _metrics(data, "python"), _metrics(data, "c")
    print(py, c)
    np.testing.assert_allclose(c.max(axis=1), py.max(axis=1), rtol=rtol,
                               atol=atol)


@pytest.mark.slow
def test_software_in_the_loop_with_the_stm32_preset(build_dir, monkeypatch):
    """The stm32 preset (quantized sensing, delay, PWM; the observer and the
    delay compensation) moves its metrics when one constant changes by a
    float32 ulp: the C run's windows must lie within the spread of three
    Python runs (alpha and alpha +- 1 ulp) widened by 5 %, or by the
    spread itself where that is wider: the C's own round-off (float32
    throughout) moves a window as much as one ulp of alpha does.
    Measured on 2026-12-21, with the friction band, whose start runs at
    the torque bounds: Python 1.72-1.97e-5 / 2.6873-2.6892e-3 /
    6.317-6.354e-4 rad, C 2.15e-5 / 2.6872e-3 / 6.284e-4 (before it:
    Python 1.88-1.97e-5 / 2.972-2.977e-3 / 8.58-8.63e-4, C 1.92e-5 /
    2.981e-3 / 8.65e-4; before the observer, the finite-difference loop's
    limit cycle spread 60-70 s over 2.1-2.6e-3 and needed 20 %)."""
    monkeypatch.setenv("CHOP_DRAKE_BUILD_DIR", str(build_dir))
    data = ("variant: zoh\nhardware: {preset: stm32, implementation: IMPL}\n"
            "choc: {alpha: ALPHA}\n")
    py = np.array([_metrics(data.replace("ALPHA", a), "python").max(axis=1)
                   for a in ("5.0", "5.0000005", "4.9999995")])
    c = _metrics(data.replace("ALPHA", "5.0"), "c").max(axis=1)
    print(py, c)
    lo, hi = py.min(axis=0), py.max(axis=0)
    margin = np.maximum(0.05 * hi, hi - lo)
    assert np.all(c >= lo - margin), (c, py)
    assert np.all(c <= hi + margin), (c, py)
    # Not a loose check: the margin stays a fraction of each window.
    assert np.all(margin <= 0.2 * hi), (margin, py)


def test_software_in_the_loop_without_a_compiler_is_a_config_error(
        tmp_path, monkeypatch):
    from chop_drake.configuration import ConfigError
    from chop_drake.simulation import build_checked

    monkeypatch.setenv("CHOP_DRAKE_BUILD_DIR", str(tmp_path))
    monkeypatch.setenv("PATH", str(tmp_path))
    config = load_config(data="variant: zoh\nhardware: {preset: stm32, "
                         "implementation: c}\n")
    with pytest.raises(ConfigError, match="cc not found on PATH"):
        build_checked(config, "x.yaml")
