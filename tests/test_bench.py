"""``chop-drake bench --quick`` runs end to end and reports every section.

No timing is asserted here (the benchmark is the place for speed figures);
the test checks that each section ran, that its numbers are well formed,
and that the default integrator stays within the stated accuracy of the
tight run on the short scenario.
"""

import json
import math
import time

import pytest

from chop_drake.cli import main


@pytest.mark.slow
def test_bench_quick_writes_every_section(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--repeat", "1", "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["quick"] and report["repeat"] == 1
    assert {c["case"] for c in report["cases"]} >= {
        "choc_continuous", "choc_zoh", "rac", "inverse_dynamics", "puma560"
    }
    for case in report["cases"]:
        assert case["status"] == "ok", case["case"]
        assert case["integrator_steps"] > 0
        assert case["derivative_evaluations"] >= case["integrator_steps"]
        w = case["wall_s"]
        assert 0 < w["min"] <= w["median"] <= w["max"]
    joints = {r["n"]: r for r in report["law_cost_by_joints"]}
    assert sorted(joints) == [2, 3, 6, 7, 12]
    assert joints[6]["weights"] == 78 and joints[2]["weights"] == 10
    assert joints[12]["weights"] == 300
    assert all(r["us_per_law_evaluation"]
               > r["us_per_law_evaluation_without_learner"] > 0
               for r in joints.values())
    # The 1 ms sample: the Scorbot's fused kernel alone, both paths on the
    # multibody chains.
    assert joints[3]["us_per_sample_sequenced"] is None
    assert all(r["us_per_sample_one_call"] > 0 for r in joints.values())
    assert all(r["us_per_sample_sequenced"] > 0
               for n, r in joints.items() if n != 3)
    assert all(math.isfinite(p) for p in report["law_cost_exponent"].values())
    assert all(v["median"] > 0 for v in report["command_s"].values())
    micro = report["microbenchmarks_us"]
    assert all(v > 0 and math.isfinite(v) for v in micro.values())
    ref = report["reference_source"]
    assert ref["max_abs_diff_vs_ik"]["delta_ref"] < 1e-12
    assert ref["max_abs_diff_vs_ik"]["delta_ref_ddot"] < 1e-6
    # The quick window is the initial 0.83 rad transient: the docs state
    # the default's deviation from the tight run there (about 1e-7 rad
    # continuous, 3e-5 rad zoh; the paper-scenario windows are within 2e-6).
    for variant, bound in (("continuous", 1e-6), ("zoh", 5e-5)):
        acc = report["accuracy_default_vs_tight"][variant]
        assert acc["tight_steps"] > acc["default_steps"]
        for row in acc["metric_windows"]:
            assert row["max_abs_diff_rad"] < bound, (variant, row)
    assert 0 < report["peak_rss_mb"] < 2000
    for rss in report["paper_run_peak_rss_mb"].values():
        assert 50 < rss < report["peak_rss_mb"] + 500
    assert "us/eval" in capsys.readouterr().out


@pytest.mark.parametrize("robot", ["scorbot", "planar2"])
def test_step_timing_replays_the_samples_that_ran(robot):
    """Each sample of a short zoh run replayed at the loop's clock gives
    the recorded output bit for bit; one record per sample (t = 0, T, ...,
    up to the run's end, whose event Drake does not take), not the
    post-run step-cost replays. On the general
    step (planar2) the learner's thread computed every learner sample's
    step but the replay's first."""
    from chop_drake.configuration import load_config
    from chop_drake.studies.step_timing import step_timing

    config = load_config(data=f"robot: {{name: {robot}}}\nvariant: zoh\n"
                              "duration: 0.3\nparameter_change: null\n")
    t0 = time.monotonic()
    row = step_timing(config)
    assert row["status"] == "ok"
    assert row["samples"] == 30
    assert row["mismatches"] == 0
    assert row["budget_us"] == pytest.approx(1e4)
    assert 0 < row["median_us"] <= row["p99_us"] <= row["max_us"]
    assert 0 <= row["over_budget"] <= row["samples"]
    assert row["paced"] and time.monotonic() - t0 > 0.29  # 30 samples, T
    # At T = 10 ms the default learner runs at every sample.
    assert row["learner_samples"] == 30 and row["other_us"] == (None, None)
    median, p99 = row["learner_us"]
    assert median == row["median_us"] and p99 == row["p99_us"]
    if robot == "scorbot":  # the fused kernel: no thread
        assert row["learner_ahead"] is None
    else:
        assert row["learner_ahead"] == row["samples"] - 1


def test_step_timing_splits_the_learner_samples_at_1_khz():
    """At 1 ms the default learner runs every 10th sample: the replay
    times those and the others apart."""
    from chop_drake.configuration import load_config
    from chop_drake.studies.step_timing import step_timing

    config = load_config(data="robot: {name: planar2}\nvariant: zoh\n"
                              "sample_period: 0.001\nduration: 0.05\n"
                              "parameter_change: null\n")
    row = step_timing(config)
    assert row["samples"] == 50 and row["mismatches"] == 0
    assert row["learner_samples"] == 5
    assert all(0 < m <= p for m, p in (row["learner_us"], row["other_us"]))


def test_adaptive_ratio_runs_the_scenarios_that_simulate_runs():
    """The interleaved nominal and adaptive runs of ``bench --adaptive``
    end where simulate() of the same configs ends, the load change
    applied at its time (a change at 1.0 s that the chunks of 0.75 s do
    not meet on a boundary)."""
    import numpy as np

    from chop_drake.configuration import load_config
    from chop_drake.simulation import simulate
    from chop_drake.studies.bench_adaptive import adaptive_ratio

    extra = "parameter_change: {time: 1.0, factor: 2.0}\n"
    row = adaptive_ratio("scorbot", 2.0, chunk=0.75, extra=extra)
    assert row["nominal_s"] > 0 and row["adaptive_s"] > 0
    for kind, final in zip(("none", "concurrent_learning"),
                           row["final_states"], strict=True):
        config = load_config(data=(
            f"robot: {{name: scorbot}}\nduration: 2.0\n"
            f"adaptation: {{kind: {kind}}}\n{extra}"))
        result = simulate(config)
        x = np.concatenate([result.log["delta"][-1],
                            result.log["psi"][-1]])
        np.testing.assert_allclose(final, x, rtol=0, atol=1e-6)
    # Without the change the runs end elsewhere: the check is not vacuous.
    moved = adaptive_ratio("scorbot", 2.0, chunk=0.75)["final_states"]
    assert np.max(np.abs(np.subtract(moved, row["final_states"]))) > 1e-6
