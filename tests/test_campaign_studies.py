"""The studies ported to the campaign engine give the numbers of a direct
``simulate`` of the same configs (as the serial loops did)."""

from pathlib import Path

import pytest

from chop_drake.configuration import load_config
from chop_drake.simulation import simulate
from chop_drake.studies.campaign.spec import load_spec

REPO = Path(__file__).resolve().parents[1]


def _without_wall(rows):
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


def test_faults_on_the_engine_match_direct_runs(tmp_path):
    from chop_drake.studies.soak import fault_config, fault_figures, run_faults

    names = ["actuator_fault"]
    rows = run_faults(2.0, names=names, out=tmp_path / "f", workers=1)
    direct = []
    for name in names:
        config = fault_config(name, 2.0)
        direct.append(fault_figures(config, simulate(config), name))
    assert _without_wall(rows) == _without_wall(direct)
    assert rows[0]["faulted_joint_tau_after"] is not None


def test_sweep_on_the_engine_matches_direct_runs():
    from chop_drake.studies.sweep import UNSTABLE_RAD, run_sweep

    doc = "variant: zoh\nduration: 2.0\nwindows: [[0.5, 1.0], [1.0, 2.0]]\n"
    rows = run_sweep([10, 20], config=load_config(data=doc), quiet=True,
                     workers=1)
    assert [r["period_ms"] for r in rows] == [10, 20]
    for row, ms in zip(rows, (10, 20), strict=True):
        # The document with that sample_period (the Scorbot's friction
        # band narrows at 20 ms: sampled_at follows the loader).
        r = simulate(load_config(data=doc + f"sample_period: {ms / 1000}\n"))
        errs = [max(w["max_abs_joint_error_rad"])
                for w in r.metrics["windows"]]
        assert row["window_max_joint_error_rad"] == errs
        assert row["tau_min"] == r.metrics["tau_min"]
        assert row["tau_max"] == r.metrics["tau_max"]
        assert row["verdict"] == ("unstable" if max(errs) > UNSTABLE_RAD
                                  else "degraded")


@pytest.mark.parametrize("name", sorted(
    p.name for p in (REPO / "docs" / "campaigns").glob("*.yaml")))
def test_example_specs_load(name):
    design = load_spec(path=REPO / "docs" / "campaigns" / name)
    assert design.runs and design.fields
