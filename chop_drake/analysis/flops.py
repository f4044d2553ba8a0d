"""The cost of one sampled CHOC step: floating-point operations counted on
the law's own kernels, a Cortex-M4F estimate, and the Python wall time.

Counting: :func:`counting_kernels` compiles, from the SOURCE of the kernel
modules (``choc_kernels``, ``learning_kernels``, the arm's model kernels),
a Python copy in which every arithmetic operation goes through a counter
(``ast`` rewriting: ``a * b`` becomes a counted multiplication). An operation
counts one flop when its result is a float; ``tanh``, ``exp``, ``log`` and
``sqrt`` count ``TRANSCENDENTAL_FLOPS`` each (a polynomial approximation on
an FPU); comparisons, ``abs``, ``min``/``max`` and integer index arithmetic
count zero. The copy is made from the same source each time, so the count
follows the law as it is written.

Cortex-M4F estimate: its single-precision FPU issues one add/multiply per
cycle; with loads, stores and loop overhead, compiled C for small dense
kernels runs at about ``CYCLES_PER_FLOP`` = 4 cycles per flop (an
assumption, stated in the output). At 168 MHz that gives the estimate in
microseconds. ``chop-drake firmware`` counts the instructions of the
generated C on an emulated Cortex-M4 instead.
"""

import ast
import inspect
import operator
import sys
import textwrap
import time

import numpy as np

from chop_drake.jit import is_kernel

TRANSCENDENTAL_FLOPS = 20
CYCLES_PER_FLOP = 4.0
CLOCK_HZ = 168e6

_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
        ast.Div: operator.truediv, ast.Pow: operator.pow,
        ast.FloorDiv: operator.floordiv, ast.Mod: operator.mod}
_TRANSCENDENTAL = {"tanh", "exp", "log", "sqrt", "log1p", "cos", "sin"}


class _Counter:
    flops = 0


def _op(a, b, f):
    r = f(a, b)
    if isinstance(r, (float, np.floating)):
        _Counter.flops += 1
    return r


def _call(f, *args):
    r = f(*args)
    if getattr(f, "__name__", "") in _TRANSCENDENTAL:
        _Counter.flops += TRANSCENDENTAL_FLOPS
    return r


class _Instrument(ast.NodeTransformer):
    def visit_BinOp(self, node):  # noqa: N802
        self.generic_visit(node)
        name = _OPS[type(node.op)].__name__
        module = ast.Name("_flops_operator_", ast.Load())
        return ast.Call(ast.Name("_flops_op_", ast.Load()), [
            node.left, node.right, ast.Attribute(module, name, ast.Load()),
        ], [])

    def visit_AugAssign(self, node):  # noqa: N802
        self.generic_visit(node)
        target = node.target
        load = (ast.Name(target.id, ast.Load())
                if isinstance(target, ast.Name) else ast.Subscript(
                    target.value, target.slice, ast.Load()))
        value = self.visit_BinOp(ast.BinOp(load, node.op, node.value))
        return ast.Assign([target], value)

    def visit_Call(self, node):  # noqa: N802
        self.generic_visit(node)
        f = node.func
        if isinstance(f, ast.Attribute) and f.attr in _TRANSCENDENTAL:
            counted = ast.Name("_flops_call_", ast.Load())
            return ast.Call(counted, [f, *node.args], [])
        return node


def counting_kernels(*modules):
    """{name: counting Python function} for every kernel (numba dispatcher)
    defined in ``modules``, calling each other's counting versions."""
    namespace = {}
    functions = {}
    for module in modules:
        namespace.update({k: v for k, v in vars(module).items()
                          if not is_kernel(v)})
    namespace.update(_flops_op_=_op, _flops_call_=_call,
                     _flops_operator_=operator)
    for module in modules:
        for name, value in vars(module).items():
            if not is_kernel(value):
                continue
            if value.py_func.__module__ != module.__name__:
                continue
            source = textwrap.dedent(inspect.getsource(value.py_func))
            tree = ast.parse(source)
            tree.body[0].decorator_list = []
            tree = ast.fix_missing_locations(_Instrument().visit(tree))
            code = compile(tree, f"<counting {module.__name__}>", "exec")
            exec(code, namespace)
            functions[name] = namespace[name]
    return functions


def count_flops(fn, *args):
    """Flops counted while ``fn(*args)`` runs (fn from counting_kernels)."""
    _Counter.flops = 0
    fn(*args)
    return _Counter.flops


def _model_kernels(law):
    """(modules, analytic): the kernel modules of the law's model."""
    from chop_drake.controllers.choc import (
        gauss_newton,
        layout,
        learning_kernels,
        value,
    )
    from chop_drake.controllers.choc import kernels as choc_kernels
    from chop_drake.systems.arms import base

    modules = [layout, value, gauss_newton, choc_kernels, learning_kernels,
               base]
    model_module = sys.modules[type(law.model).__module__]
    analytic = any(is_kernel(v_)
                   for v_ in vars(model_module).values())
    if analytic:
        modules.append(model_module)
    return modules, analytic


def _dynamics_flops(k, law, q, v, analytic):
    """(flops, H, h) of one evaluation of the model's H(q) and h(q, v)
    (counted when the model is analytic; 0 for a MultibodyPlant model)."""
    dt = law.dtype
    cast = lambda x: np.ascontiguousarray(x, dtype=dt)  # noqa: E731
    n = law.n
    if analytic and "mass_matrix_into" in k:
        total = 0
        H = np.empty((n, n))
        total += count_flops(k["mass_matrix_into"], cast(q), law.model.p, H)
        h = np.empty(n)
        total += count_flops(k["bias_into"], cast(q), cast(v), law.model.p,
                             True, h)
        h = h + law.model.friction(v)
        total += count_flops(k["friction_into"], cast(v),
                             law.model.friction.coeffs,
                             law.model.friction.epsilon, np.empty(n))
        return total, H, h
    H, h = law.model.dynamics(q, v)
    return 0, H, h


def law_flops(law, q, v, qr, qdr, qddr, w, ps, learn=True):
    """Flops of one law evaluation and tau^a (the sampled step's work),
    the model's mass matrix and bias included when it is analytic; with
    ``learn`` False the learner is not run (a sample the schedule skips)."""
    modules, analytic = _model_kernels(law)
    k = counting_kernels(*modules)
    dt = law.dtype
    cast = lambda x: np.ascontiguousarray(x, dtype=dt)  # noqa: E731
    n = law.n
    total, H, h = _dynamics_flops(k, law, q, v, analytic)
    out = np.empty(law._offsets[-1], dt)
    Gc, cst, flags, Zx, AZx, cs, PI, PJ = law._static
    sp, sk = law._no_stack
    total += count_flops(
        k["evaluate"], cast(q), cast(v), cast(qr), cast(qdr), cast(w),
        cast(ps), True, bool(learn), cast(H), Gc, cast(np.zeros(n)), cst,
        flags, Zx, AZx, cs, PI, PJ, sp, sk, out,
    )
    o = law._offsets
    total += count_flops(
        k["tau_a"], cast(q), cast(v), cast(qr), cast(qdr), cast(qddr),
        out[o[1] + n:o[2]], out[o[4]:o[5]], cast(H), cast(h),
        cast(np.zeros(n)), cast(law.model.friction.coeffs),
        dt.type(law.model.friction.epsilon), cst, flags, np.empty(n, dt),
    )
    return total


def sampled_extra_flops(controller, q, v):
    """Flops the sampled step adds to the law: the observer (one model
    evaluation, the held torque, the prediction, the correction) and the
    delay compensation (the same prediction from the pending torque, and
    the reference one period ahead)."""
    from chop_drake.controllers.sampled import kernels as sampled_kernels

    law = controller.law
    observer = controller._gains is not None
    compensate = controller._compensate
    if not (observer or compensate):
        return 0
    modules, analytic = _model_kernels(law)
    k = counting_kernels(*modules, sampled_kernels)
    dt = law.dtype
    cast = lambda x: np.ascontiguousarray(x, dtype=dt)  # noqa: E731
    n = law.n
    T = dt.type(controller.sample_period)
    lo, hi, chi1, chi2 = controller._limits
    zeros = cast(np.zeros(n))

    def one_prediction():
        total, H, h = _dynamics_flops(k, law, q, v, analytic)
        tau = np.empty(n, dt)
        total += count_flops(k["applied_torque"], zeros, zeros, lo, hi,
                             chi1, chi2, tau)
        total += count_flops(k["predict_state"], cast(q), cast(v), tau,
                             zeros, cast(H), cast(h), controller._fcoeffs,
                             controller._feps, T, np.empty(n, dt),
                             np.empty(n, dt))
        return total

    total = 0
    if observer:
        total += one_prediction()
        total += count_flops(k["observer_correct"], cast(q), cast(v), zeros,
                             cast(q), controller._gains, T, np.empty(n, dt),
                             np.empty(n, dt), np.empty(n, dt))
    if compensate:
        total += one_prediction()
        total += count_flops(k["reference_ahead"], cast(q), cast(v), zeros,
                             T, np.empty(n, dt), np.empty(n, dt))
    return total


def step_flops(controller):
    """The flops of one step of ``controller`` (a
    :class:`chop_drake.controllers.sampled.discrete.DiscreteChoc`), near
    its initial pose: ``flops_per_step`` with the learner (the worst case,
    which the 10 ms budget must hold), ``flops_per_step_without_learner``
    (a sample the learning schedule skips) and
    ``flops_observer_and_compensation`` (in both). Counting runs the
    kernels as instrumented Python (about 0.2 s on the Scorbot), so
    callers may keep the result per config."""
    law = controller.law
    n = law.n
    q, v, ref = _count_point(law)
    w = controller.get_packed_state(
        controller.CreateDefaultContext())[:law.num_weights]
    extra = sampled_extra_flops(controller, q, v)
    quiet = law_flops(law, q, v, *ref, w, np.zeros(n), learn=False) + extra
    flops = (law_flops(law, q, v, *ref, w, np.zeros(n)) + extra
             if law.c.learning != "off" else quiet)
    return {
        "flops_per_step": int(flops),
        "flops_per_step_without_learner": int(quiet),
        "flops_observer_and_compensation": int(extra),
    }


def _count_point(law):
    """The state and reference where a step is counted and timed."""
    n = law.n
    return (law.q_init + 1e-3, np.full(n, 0.01),
            (law.q_init, np.zeros(n), np.zeros(n)))


def step_cost(controller, samples=200, learner_runs=None,
              total_samples=None, flops=None):
    """Flops, the Cortex-M4F estimate and Python wall time of one step.

    ``flops_per_step`` is the step with the learner (the worst case, which
    the 10 ms budget must hold); ``flops_per_step_without_learner`` a
    sample the learning schedule skips. With ``learner_runs`` of
    ``total_samples`` (a run's schedule group), ``flops_per_step_mean`` is
    their average over the run.

    Args:
        controller: a
            :class:`chop_drake.controllers.sampled.discrete.DiscreteChoc`.
        samples: number of timed steps.
        learner_runs, total_samples: the run's counts, or None.
        flops: :func:`step_flops` of this controller, or None to count.
    """
    counts = step_flops(controller) if flops is None else flops
    q, v, ref = _count_point(controller.law)
    xd = controller.get_packed_state(controller.CreateDefaultContext())
    x = np.concatenate([q, v])
    times = []
    # The step with its learner in it: each timed call replays the same
    # state, so a step the learner's thread computed ahead for the next
    # weights would never be used, only compete with the timed calls.
    step = controller.sampled_step
    ahead, step.prefetch = step.prefetch, None
    try:
        for k in range(samples):
            start = time.perf_counter()
            controller.step(xd, x, *ref, sample=k + 1)
            times.append(time.perf_counter() - start)
    finally:
        step.prefetch = ahead
    flops = counts["flops_per_step"]
    quiet = counts["flops_per_step_without_learner"]
    cycles = flops * CYCLES_PER_FLOP
    out = dict(counts)
    out.update({
        "cortex_m4f_estimate_us": cycles / CLOCK_HZ * 1e6,
        "cortex_m4f_assumption": (
            f"{CYCLES_PER_FLOP:g} cycles per flop at "
            f"{CLOCK_HZ / 1e6:g} MHz; transcendental = "
            f"{TRANSCENDENTAL_FLOPS} flops"
        ),
        "python_step_median_us": float(np.median(times) * 1e6),
    })
    if learner_runs is not None and total_samples:
        frac = float(learner_runs) / float(total_samples)
        out["learner_runs"] = int(learner_runs)
        out["samples"] = int(total_samples)
        out["flops_per_step_mean"] = float(quiet + frac * (flops - quiet))
    return out


__all__ = ["count_flops", "counting_kernels", "law_flops",
           "sampled_extra_flops", "step_cost", "step_flops"]
