"""``chop-drake bench --adaptive``: the adaptive CHOC's wall time against
the nominal one's, per shipped arm, measured interleaved.

The machine this project is measured on swings in speed by up to 2.7x
within minutes, so two runs timed one after the other say little about
their ratio. Here both simulators of an arm's default scenario (the same
config but ``adaptation.kind``) live in one process and advance in turn,
``chunk`` simulated seconds at a time, each chunk timed on its own: a
swing slows both alike. The load change of the scenario is applied to both
plants at its time, as :func:`chop_drake.simulation.simulate` does. The
wall times are of ``AdvanceTo`` alone (the diagram's build and the
simulator's initialization are left out, as in ``wall_time_s``).

:func:`estimator_us` times the estimator's ``CalcTimeDerivatives`` alone,
in its own context, its inputs fixed and its stack full.
"""

import time

import numpy as np

from chop_drake.analysis.windows import load_schedule
from chop_drake.configuration import load_config
from chop_drake.controllers.adaptation.config import AdaptationConfig
from chop_drake.controllers.adaptation.estimator import ParameterEstimator
from chop_drake.diagram import build_diagram
from chop_drake.simulation import make_simulator
from chop_drake.studies.bench_parts import time_calls
from chop_drake.systems.arms.registry import RobotConfig, make_model

ARMS = ("scorbot", "planar2", "puma560")
VARIANTS = ("continuous", "zoh")


def _start(config):
    handles = build_diagram(config)
    simulator = make_simulator(handles, config)
    context = simulator.get_mutable_context()
    plant_context = handles.plant.GetMyMutableContextFromRoot(context)
    handles.plant.SetDeltaState(plant_context, config.plant.initial_state)
    simulator.Initialize()
    return handles, simulator, plant_context


def adaptive_ratio(arm, duration=120.0, chunk=2.0, extra=""):
    """{arm, duration_s, nominal_s, adaptive_s, ratio, chunk ratios'
    median, final_states}: ``robot: {name: arm}`` with default options
    (and the YAML ``extra``), nominal and ``adaptation: {kind:
    concurrent_learning}``, advanced in turn; final_states are the plants'
    [delta; delta_dot] at the end, nominal then adaptive."""
    runs = []
    for kind in ("none", "concurrent_learning"):
        config = load_config(data=(
            f"robot: {{name: {arm}}}\nduration: {duration}\n"
            f"adaptation: {{kind: {kind}}}\n{extra}"))
        runs.append(_start(config))
    schedule = load_schedule(config)
    ends = sorted({*np.arange(chunk, duration, chunk).round(9), duration,
                   *(t for t, _ in schedule if t < duration)})
    walls = np.zeros((len(ends), 2))
    for k, t_end in enumerate(ends):
        for i, (handles, simulator, plant_context) in enumerate(runs):
            for t, factor in schedule:
                if simulator.get_context().get_time() == t:
                    handles.plant.SetLoadFactor(plant_context, factor)
            start = time.perf_counter()
            simulator.AdvanceTo(t_end)
            walls[k, i] = time.perf_counter() - start
    total = walls.sum(axis=0)
    return {
        "arm": arm,
        "duration_s": duration,
        "nominal_s": float(total[0]),
        "adaptive_s": float(total[1]),
        "ratio": float(total[1] / total[0]),
        "median_chunk_ratio": float(np.median(walls[:, 1] / walls[:, 0])),
        "final_states": [
            handles.plant.GetOutputPort("state").Eval(plant_context).tolist()
            for handles, _, plant_context in runs],
    }


def estimator_us(arm, n=2000):
    """us per ``CalcTimeDerivatives`` of the continuous
    :class:`ParameterEstimator` of ``arm`` (best of 5 rounds of ``n``),
    its ``state`` and ``tau`` fixed at seeded random values and its stack
    filled by 25 records at random filter states; the state is nudged
    every call so that no cache entry is reused."""
    model = make_model(RobotConfig(name=arm))
    est = ParameterEstimator(AdaptationConfig(kind="concurrent_learning"),
                             model)
    ctx = est.CreateDefaultContext()
    rng = np.random.default_rng(0)
    n_joints = model.n
    est.GetInputPort("tau").FixValue(ctx, rng.uniform(-0.5, 0.5, n_joints))
    for _ in range(25):
        est.GetInputPort("state").FixValue(
            ctx, rng.uniform(-0.5, 0.5, 2 * n_joints))
        x = ctx.get_continuous_state_vector().CopyToVector()
        ctx.SetContinuousState(
            x + 1e-3 * rng.standard_normal(x.size))
        update = est.AllocateDiscreteVariables()
        est.CalcForcedDiscreteVariableUpdate(ctx, update)
        ctx.SetDiscreteState(update)
    x0 = ctx.get_continuous_state_vector().CopyToVector()
    derivatives = est.AllocateTimeDerivatives()

    def call(i):
        ctx.SetContinuousState(x0 * (1.0 + 1e-9 * (i % 2)))
        est.CalcTimeDerivatives(ctx, derivatives)

    def nudge(i):
        ctx.SetContinuousState(x0 * (1.0 + 1e-9 * (i % 2)))

    time_calls(call, 50, 1)  # warm: numba's cache loads
    return time_calls(call, n) - time_calls(nudge, n)


def print_rows(rows):
    for r in rows:
        print(f"  {r['arm']:8s} {r.get('variant', ''):10s} "
              f"{r['duration_s']:g} s: nominal "
              f"{r['nominal_s']:.2f} s, adaptive {r['adaptive_s']:.2f} s, "
              f"ratio {r['ratio']:.2f} (median over chunks "
              f"{r['median_chunk_ratio']:.2f})")
