"""The parts of ``chop-drake bench`` beyond the closed-loop cases: the
per-system microbenchmarks, the law's cost against the number of joints,
the whole command's time, the reference source's build time and accuracy,
the default integrator against a tight one, and numba's load time."""

import sys
import time

import numpy as np

from chop_drake.studies.bench_runs import (
    PAPER,
    TIGHT,
    _config,
    _summary,
    run_once,
)


def time_calls(fn, n, repeat=5):
    """Best-of-``repeat`` us per call of fn(i) over n calls."""
    best = float("inf")
    for r in range(repeat):
        t0 = time.perf_counter()
        for i in range(n):
            fn(r * n + i)
        best = min(best, (time.perf_counter() - t0) / n)
    return 1e6 * best


def microbenchmarks(n=300):
    """us per evaluation of each leaf system (fresh context, FixValue), on
    the Scorbot's paper scenario."""
    from chop_drake.configuration import load_config
    from chop_drake.controllers.baselines.rac import ContinuousRac
    from chop_drake.controllers.choc.critic import ChocCritic
    from chop_drake.controllers.choc.feedforward import Feedforward
    from chop_drake.diagram import build_diagram, make_law
    from chop_drake.systems.arms.registry import make_model
    from chop_drake.systems.plant import ScorbotPlant
    from chop_drake.systems.reference import make_reference_source

    config = load_config(data=PAPER)
    law = make_law(config, make_model(config.robot))
    q = np.array([0.02, 0.35, 0.05])
    v = np.array([0.01, -0.02, 0.03])
    qr, qdr, qddr = q + 1e-3, v + 1e-2, np.array([0.01, 0.02, -0.01])
    x = np.concatenate([q, v])
    out = {}

    def with_state(ctx, evaluate):
        x0 = ctx.get_continuous_state_vector().CopyToVector()

        def call(i):
            x1 = x0.copy()
            x1[0] += 1e-9 * (i % 2)
            ctx.SetContinuousState(x1)
            evaluate()

        return time_calls(call, n)

    plant = ScorbotPlant(coulomb_epsilon=0.01)
    ctx = plant.CreateDefaultContext()
    plant.GetInputPort("tau").FixValue(ctx, [0.1, 0.2, 0.05])
    ctx.SetContinuousState(x)
    out["plant.CalcTimeDerivatives"] = with_state(
        ctx, lambda: plant.EvalTimeDerivatives(ctx)
    )
    critic = ChocCritic(law, law.initial_weights("riccati"))
    ctx = critic.CreateDefaultContext()
    critic.GetInputPort("state").FixValue(ctx, x)
    critic.GetInputPort("delta_ref").FixValue(ctx, qr)
    critic.GetInputPort("delta_ref_dot").FixValue(ctx, qdr)
    out["critic.CalcTimeDerivatives+outputs"] = with_state(
        ctx, lambda: (
            critic.EvalTimeDerivatives(ctx),
            critic.GetOutputPort("mu_star").Eval(ctx),
            critic.GetOutputPort("z").Eval(ctx),
            critic.GetOutputPort("psi_star_dot").Eval(ctx),
        )
    )
    step = law.evaluate(q, v, qr, qdr, law.initial_weights("riccati"))
    ff = Feedforward(law)
    ctx = ff.CreateDefaultContext()
    for name, value in (
        ("state", x), ("delta_ref", qr), ("delta_ref_dot", qdr),
        ("delta_ref_ddot", qddr), ("mu_star", step.mu), ("z", step.Z),
        ("psi_star_dot", step.psi_star_dot),
    ):
        ff.GetInputPort(name).FixValue(ctx, value)
    port = ff.GetInputPort("delta_ref_ddot")
    fix_us = time_calls(
        lambda i: port.FixValue(ctx, qddr + 1e-12 * (i % 2)), n
    )
    tau_a = ff.GetOutputPort("tau_a")
    out["feedforward.tau_a (incl. one FixValue)"] = time_calls(
        lambda i: (
            port.FixValue(ctx, qddr + 1e-12 * (i % 2)), tau_a.Eval(ctx)
        ), n,
    )
    out["FixValue alone (to subtract)"] = fix_us
    rac = ContinuousRac(config.rac, 3)
    ctx = rac.CreateDefaultContext()
    for name, value in (("state", x), ("delta_ref", qr),
                        ("delta_ref_dot", qdr), ("delta_ref_ddot", qddr)):
        rac.GetInputPort(name).FixValue(ctx, value)
    out["rac.CalcTimeDerivatives+tau"] = with_state(
        ctx, lambda: (
            rac.EvalTimeDerivatives(ctx), rac.GetOutputPort("tau").Eval(ctx)
        )
    )
    model = make_model(config.robot)
    for label, source in (
        ("IK trajectory source, Python (4 ports)", make_reference_source(
            load_config(data="trajectory: {source: ik}").trajectory, model,
            20.0)),
        ("spline trajectory source (4 ports)", make_reference_source(
            config.trajectory, model, 20.0)),
    ):
        ctx = source.CreateDefaultContext()
        ports = [source.GetOutputPort(name) for name in (
            "delta_ref", "delta_ref_dot", "delta_ref_ddot", "p_desired"
        )]

        def call(i, ctx=ctx, ports=ports):
            ctx.SetTime(1.0 + 1e-4 * i)
            for p in ports:
                p.Eval(ctx)

        out[label] = time_calls(call, n)
    diagram = build_diagram(config).diagram
    ctx = diagram.CreateDefaultContext()
    deriv = diagram.AllocateTimeDerivatives()

    def whole(i):
        ctx.SetTime(1.0 + 1e-4 * i)
        diagram.CalcTimeDerivatives(ctx, deriv)

    out["whole diagram CalcTimeDerivatives (choc continuous)"] = (
        time_calls(whole, n)
    )
    return out


def accuracy(duration, windows="", yaml=PAPER):
    """The default integrator against a tight run of the same diagram."""
    _, tight = run_once(_config(yaml, duration, windows + TIGHT))
    stats, default = run_once(_config(yaml, duration, windows))
    n = min(len(tight.log["t"]), len(default.log["t"]))
    dx = np.abs(
        np.hstack([default.log["delta"][:n], default.log["psi"][:n]])
        - np.hstack([tight.log["delta"][:n], tight.log["psi"][:n]])
    )
    rows = []
    pairs = zip(
        default.metrics["windows"], tight.metrics["windows"], strict=True
    )
    for a, b in pairs:
        ea, eb = a["max_abs_joint_error_rad"], b["max_abs_joint_error_rad"]
        if ea is None or eb is None:
            continue
        diff = np.abs(np.subtract(ea, eb))
        rows.append({
            "window": [a["t0"], a["t1"]],
            "tight_rad": [float(v) for v in eb],
            "max_abs_diff_rad": float(diff.max()),
            "max_rel_diff": float((diff / np.abs(eb)).max()),
        })
    return {
        "duration_s": duration,
        "tight": TIGHT.strip(),
        "max_abs_delta_diff_rad": float(dx[:, :3].max()),
        "max_abs_delta_dot_diff_rad_s": float(dx[:, 3:].max()),
        "metric_windows": rows,
        "default_steps": stats["integrator_steps"],
        "tight_steps": tight.stats["integrator_steps"],
    }


def reference_source_info(duration=120.0, samples=2000):
    """Build time of the default (spline) reference source for
    ``duration`` and its largest deviation from the Python IK source at
    random times (per port)."""
    from chop_drake.systems.arms.registry import make_model
    from chop_drake.systems.reference import make_reference_source

    config = _config(PAPER, duration)
    model = make_model(config.robot)
    t0 = time.perf_counter()
    spline = make_reference_source(config.trajectory, model, duration)
    build = time.perf_counter() - t0
    ik = make_reference_source(
        _config(PAPER + "trajectory: {source: ik}\n", duration).trajectory,
        model, duration,
    )
    sc, ic = spline.CreateDefaultContext(), ik.CreateDefaultContext()
    names = ("delta_ref", "delta_ref_dot", "delta_ref_ddot", "p_desired")
    err = dict.fromkeys(names, 0.0)
    for t in np.random.default_rng(0).uniform(0.0, duration, samples):
        sc.SetTime(t)
        ic.SetTime(t)
        for name in names:
            d = np.abs(spline.GetOutputPort(name).Eval(sc)
                       - ik.GetOutputPort(name).Eval(ic)).max()
            err[name] = max(err[name], float(d))
    return {"duration_s": duration, "build_s": build,
            "max_abs_diff_vs_ik": err}


def jit_info():
    """numba's version and the time of the first ChocLaw evaluation in this
    process (loading the compiled kernels from numba's on-disk cache, or
    compiling them; build_diagram pays it, outside the timed run)."""
    import numba

    from chop_drake.configuration import load_config
    from chop_drake.diagram import make_law
    from chop_drake.systems.arms.registry import make_model

    config = load_config(data=PAPER)
    t0 = time.perf_counter()
    law = make_law(config, make_model(config.robot))
    law.evaluate(law.q_init, np.zeros(3), law.q_init, np.zeros(3),
                 np.zeros(law.num_weights))
    return {"numba": numba.__version__,
            "first_law_evaluation_s": time.perf_counter() - t0}


# The stress case of the law's scaling: a serial chain of this many joints.
STRESS_JOINTS = 12


def chain_urdf(n, path):
    """A serial chain of n actuated revolute joints (0.25 m links of 1 kg,
    axes alternating z and y), written to ``path``: the law's stress
    case."""
    links, joints = [], []
    for i in range(n + 1):
        links.append(
            f'<link name="l{i}"><inertial><origin xyz="0 0 0.125"/>'
            f'<mass value="1.0"/><inertia ixx="0.006" iyy="0.006" '
            f'izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>')
    for i in range(n):
        axis = "0 0 1" if i % 2 == 0 else "0 1 0"
        joints.append(
            f'<joint name="j{i + 1}" type="revolute"><parent link="l{i}"/>'
            f'<child link="l{i + 1}"/><origin xyz="0 0 0.25"/>'
            f'<axis xyz="{axis}"/><limit lower="-3" upper="3" effort="100"'
            f' velocity="3"/></joint><transmission name="t{i + 1}"><type>'
            f'transmission_interface/SimpleTransmission</type><joint '
            f'name="j{i + 1}"><hardwareInterface>EffortJointInterface'
            f'</hardwareInterface></joint><actuator name="m{i + 1}"/>'
            f'</transmission>')
    path.write_text('<?xml version="1.0"?><robot name="chain">'
                    + "".join(links) + "".join(joints) + "</robot>")
    return path


def _exponent(ns, costs):
    """The fitted exponent p of cost ~ n^p (least squares in log-log)."""
    return float(np.polyfit(np.log(ns), np.log(costs), 1)[0])


def _dynamics_us(model, q, v, calls=500):
    """us per model.dynamics(q, v), q moving by 1e-6 rad per call (the
    plant caches its kinematics for an unchanged q), best of 5."""
    qs = q + 1e-6 * np.arange(calls)[:, None]
    return time_calls(lambda i: model.dynamics(qs[i % calls], v), calls)


def _sample_us(law, calls):
    """(one call, sequenced from Python): us per sample of the sampled
    step at T = 1 ms that is not a learner sample, by one call (the fused
    kernel, or step_chain on a serial chain) and by the general
    sequencer; None where a path does not apply."""
    from chop_drake.controllers.sampled.step import SampledStep
    from chop_drake.controllers.sampled.step_layout import (
        SC_PHASE,
        state_offsets,
    )

    step = SampledStep(law, 0.001, learner_thread=False)
    n = law.n
    state = step.initial_state(law.riccati_weights())
    state[state_offsets(n, law.num_weights)[7] + SC_PHASE] = 1.0
    inp = step.sensed_input(np.r_[law.q_init + 1e-3, np.full(n, 0.01)],
                            law.q_init, np.zeros(n), np.zeros(n))
    one = time_calls(lambda i: step.run(state, inp), calls)
    if step.fused:
        return one, None
    if not step.chain:
        return None, one
    step.chain = False
    sequenced = time_calls(lambda i: step.run(state, inp), calls)
    step.chain = True
    return one, sequenced


def law_cost_by_joints(n_calls=2000):
    """us per law evaluation against the number of joints, with the
    Gauss-Newton learner (at its nz^2 extrapolation states) and without it
    (what a derivative evaluation pays with ``learning_interval`` > 0, and
    while the learner rests, ``learning_rest_rate``):
    planar2 (2), the Scorbot (3), the PUMA 560 (6), the Panda (7) and a
    12-joint chain (the stress case); the nominal H(q) evaluated once
    outside the timed call. Returns (rows, fitted exponents)."""
    import tempfile
    from pathlib import Path

    from chop_drake.configuration import load_config
    from chop_drake.diagram import make_law
    from chop_drake.systems.arms.registry import make_model

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        chain = chain_urdf(STRESS_JOINTS, Path(tmp) / "chain.urdf")
        bounds = ", ".join(["50.0"] * STRESS_JOINTS)
        specs = [(name, f"robot: {{name: {name}}}") for name in (
            "planar2", "scorbot", "puma560", "panda")]
        specs.append((f"chain{STRESS_JOINTS}", (
            f"robot: {{urdf: {chain}, end_effector: l{STRESS_JOINTS}, "
            f"base_link: l0, "
            f"torque_bounds: {{lower: [{bounds.replace('5', '-5')}], "
            f"upper: [{bounds}]}}}}\n"
            f"trajectory: {{kind: joint_sine, center: "
            f"[{', '.join(['0.3'] * STRESS_JOINTS)}], amplitude: "
            f"[{', '.join(['0.1'] * STRESS_JOINTS)}], frequency: "
            f"[{', '.join(['0.1'] * STRESS_JOINTS)}]}}")))
        for name, yaml in specs:
            config = load_config(data=yaml)
            law = make_law(config, make_model(config.robot))
            n = law.n
            w = law.riccati_weights()
            q, v = law.q_init + 1e-3, np.full(n, 0.01)
            H = law.model.mass_matrix(q)
            z = np.zeros(n)
            calls = max(n_calls // (1 if n < 10 else 50), 20)
            per = {}
            for learn in (True, False):
                per[learn] = time_calls(
                    lambda i, law=law, q=q, v=v, w=w, H=H, z=z, learn=learn:
                    law.evaluate(q, v, law.q_init, z, w, H=H, learn=learn),
                    calls)
            model = law.model
            chain = getattr(model, "chain_reason", "") is None
            one_call, sequenced = _sample_us(law, calls)
            rows.append({
                "arm": name, "n": n, "weights": law.num_weights,
                "extrapolation_states": int(law.Zx.shape[0]),
                "us_per_law_evaluation": per[True],
                "us_per_law_evaluation_without_learner": per[False],
                "us_per_model_dynamics": _dynamics_us(model, q, v),
                # The plant's own calls, where the chain kernels replace
                # them (systems/arms/chain.py); else None.
                "us_per_plant_dynamics": _dynamics_us(
                    model.without_chain(), q, v) if chain else None,
                # The sampled step at 1 ms, a sample without the learner:
                # one call, and sequenced from Python (None: no such path).
                "us_per_sample_one_call": one_call,
                "us_per_sample_sequenced": sequenced,
            })
    ns = [r["n"] for r in rows]
    exponents = {
        "with_learner": _exponent(ns, [r["us_per_law_evaluation"]
                                       for r in rows]),
        "without_learner": _exponent(
            ns, [r["us_per_law_evaluation_without_learner"] for r in rows]),
    }
    return rows, exponents


def command_times(repeat=3, duration=120.0):
    """Wall time of the whole command ``chop-drake simulate`` (a fresh
    process: imports, loading, building, the run, writing), continuous and
    zoh, median and min-max over ``repeat``."""
    import subprocess
    import tempfile
    from pathlib import Path

    from chop_drake.studies.bench_baseline import user_environment

    out = {}
    exe = Path(sys.executable).with_name("chop-drake")
    command = [str(exe)] if exe.exists() else [
        sys.executable, "-m", "chop_drake.cli"]
    for variant in ("continuous", "zoh"):
        times = []
        with tempfile.TemporaryDirectory() as tmp:
            spec = Path(tmp) / "c.yaml"
            spec.write_text(f"duration: {duration}\nvariant: {variant}\n")
            for k in range(repeat):
                t0 = time.perf_counter()
                subprocess.run(
                    command + ["simulate", str(spec), "--out",
                               f"{tmp}/run{k}", "--quiet"],
                    check=True, capture_output=True, env=user_environment(),
                )
                times.append(time.perf_counter() - t0)
        out[variant] = _summary(times)
    return out
