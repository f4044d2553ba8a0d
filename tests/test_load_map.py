"""The robustness map of the defaults (``chop-drake load-map``): the
verdict of a cell by hand, then the reduced map the suite runs (a load
halved at zoh, tripled without adaptation, doubled with it at zoh), whose
cells must hold, checked against a direct simulation of one of them."""

import json
import math

import numpy as np
import pytest

from chop_drake.analysis.metrics import (
    ALTERNATION_FRACTION,
    run_command_inside,
    torque_variation,
    window_chatter,
)
from chop_drake.cli import main as cli_main
from chop_drake.simulation import simulate
from chop_drake.studies.campaign import load_map
from chop_drake.systems.reference import reference_torque


def _row(error, factor=1.5, adaptation="none", status="ok"):
    return {"status": status, "window3_max_joint_error_rad": error,
            "load_factor": factor, "adaptation": adaptation}


@pytest.mark.parametrize("row, holds", [
    (_row(1.9e-3), True),                       # x1.5: goal 2e-3
    (_row(2.1e-3), False),
    (_row(5e-2, factor=3.0), True),             # x3 nominal: bounded only
    (_row(5e-2, factor=0.25), True),
    (_row(1.1e-3, factor=4.0, adaptation="concurrent_learning"), True),
    (_row(1.3e-3, factor=0.5, adaptation="concurrent_learning"), False),
    (_row(1e-4, status="lost_tracking"), False),
    (_row(1e-4, status="diverged"), False),
    (_row(None), False),                        # the run ended too early
])
def test_cell_verdict(row, holds):
    assert load_map.verdict(row)[0] is holds


def test_a_command_outside_the_bounds_misses():
    assert load_map.verdict(_row(1e-4), command_inside=False) == (
        False, "command outside the bounds")
    metrics = {"torque_bounds": {"lower": [-1.0, -2.0], "upper": [1.0, 2.0]},
               "tau_cmd_min_per_joint": [-0.5, -2.5],
               "tau_cmd_max_per_joint": [0.5, 1.0]}
    assert run_command_inside(metrics) is False
    metrics["tau_cmd_min_per_joint"] = [-0.5, -1.5]
    assert run_command_inside(metrics) is True


def test_reduced_map_holds(tmp_path):
    out = tmp_path / "map"
    code = cli_main(["load-map", "--reduced", "--out", str(out),
                     "--workers", "1", "--quiet", "--no-logs"])
    cells = json.loads((out / "load_map.json").read_text())
    assert len(cells) == len(load_map.REDUCED)
    bad = [c for c in cells if not c["holds"]]
    assert not bad, bad
    assert code == 0
    assert all(c["status"] == "ok" and c["command_inside_bounds"]
               for c in cells)
    assert (out / "load_map.png").stat().st_size > 0
    assert "Every cell holds" in (out / "load_map_misses.md").read_text()
    assert "3 of 3 cells hold" in (out / "load_map.md").read_text()
    damping = (out / "load_map_damping.md").read_text()
    assert "| scorbot | zoh |" in damping
    assert "| scorbot |" in (out / "load_map_need.md").read_text()
    # The halved load at zoh, simulated directly: the campaign's error
    # from 10 s after the change is the log's.
    arm, variant, adaptation, factor = load_map.REDUCED[0]
    config = load_map.map_config(arm, variant, adaptation, factor, 12.0)
    log = simulate(config).log
    after = log["t"] >= 22.0
    direct = np.abs(log["delta"][after] - log["delta_ref"][after]).max()
    cell = next(c for c in cells if (c["arm"], c["variant"],
                                     c["load_factor"]) == (arm, variant,
                                                           factor))
    assert math.isclose(cell["after_change_error_rad"], direct,
                        rel_tol=1e-9)
    # Its torque chatter (or none) is the one the log's torque gives.
    range_ = np.subtract(config.chi2, config.chi1)
    rms, alt = torque_variation(log["tau"], after, ALTERNATION_FRACTION
                                * range_)
    assert cell["torque_chatter"] == window_chatter(rms, alt, range_)
    chattering = [c for c in cells if c["torque_chatter"]]
    listed = (out / "load_map_chatter.md").read_text()
    assert all(f"| {c['arm']} | {c['variant']} | {c['adaptation']} | "
               f"x{c['load_factor']:g} |" in listed for c in chattering)
    assert ("No cell's torque chatters" in listed) is (not chattering)


@pytest.mark.parametrize("arm", ["scorbot", "planar2"])
def test_the_reference_torque_scales_with_the_load(arm):
    """load_limits reads the factor f as f times the nominal torque: the
    scaled model's inverse dynamics along the reference agree."""
    from chop_drake.systems.arms.registry import make_model

    config = load_map.map_config(arm, "continuous", "none", 1.0, 20.0)
    model = make_model(config.robot)
    tau = reference_torque(config.trajectory, model)[1]
    tau3 = reference_torque(config.trajectory, model.scaled(3.0))[1]
    np.testing.assert_allclose(tau3, 3.0 * tau, rtol=1e-9,
                               atol=1e-12 * np.abs(tau).max())
    lim = load_map.load_limits(config, model)
    chi2 = np.asarray(config.chi2)
    chi1 = np.asarray(config.chi1)
    f = lim["bounds"]
    assert np.all(f * tau <= chi2 * (1 + 1e-9))
    assert np.all(f * tau >= chi1 * (1 + 1e-9))
    assert np.any(np.isclose(f * tau, chi2) | np.isclose(f * tau, chi1))


def test_factor_table_by_hand():
    from chop_drake.studies.campaign.results import factor_table

    rows = [{"arm": "a", "x": 0.5, "load_factor": 2.0, "e": "1"},
            {"arm": "a", "x": 0.5, "load_factor": 0.5, "e": "2"},
            {"arm": "b", "x": 1.0, "load_factor": 2.0, "e": "3"}]
    assert factor_table(rows, ("arm", "x"), ("arm", "x (s)"),
                        lambda r: r["e"]) == (
        "| arm | x (s) | x0.5 | x2 |\n|---|---|---|---|\n"
        "| a | 0.5 | 2 | 1 |\n| b | 1 | - | 3 |\n")
