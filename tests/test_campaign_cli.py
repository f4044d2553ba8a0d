"""``chop-drake campaign`` end to end: SIGKILL midway and resume (no lost,
no duplicated rows), a finished campaign's rerun simulates nothing, a
different spec in the same folder is refused (exit 2), --force starts
over; and the ported studies on the engine.

The spec's disturbance is 0.03 N m: at 0.1 N m the load halved at 1 s
throws the elbow 0.98 rad past its initial error (the start bound of the
verdict: lost_tracking), and every run here should finish ok."""

import os
import signal
import subprocess
import sys
import time

from chop_drake.cli import main
from chop_drake.studies.campaign.results import read_results

SPEC = """
base:
  duration: 2.0
  windows: [[0.5, 1.0], [1.0, 2.0]]
  parameter_change: {time: 1.0, factor: 2.0}
  disturbance: {kind: sine, amplitude: [0.03, 0.03, 0.03]}
vary:
  parameter_change.factor: [0.5, 1.0, 2.0]
  disturbance.frequency: [[0.5, 0.5, 0.5], [2.0, 2.0, 2.0]]
"""


def _cli(*args, **kwargs):
    return subprocess.Popen(
        [sys.executable, "-m", "chop_drake.cli", "campaign", *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True, **kwargs,
    )


def _finished(out):
    runs = out / "runs"
    if not runs.is_dir():
        return []
    # Not the temporary folders: a kill between a run's metrics.json and
    # its folder's rename leaves one, which the resume discards.
    return sorted(p.name for p in runs.iterdir()
                  if not p.name.startswith(".")
                  and (p / "metrics.json").exists())


def test_sigkill_resume_rerun_refuse_force(tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text(SPEC)
    out = tmp_path / "out"
    proc = _cli(str(spec), "--out", str(out), "--workers", "1")
    try:
        deadline = time.monotonic() + 120
        while len(_finished(out)) < 2:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no run finished"
            time.sleep(0.05)
    finally:
        # The whole session: the client and its cluster's processes.
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    killed_with = _finished(out)
    assert 2 <= len(killed_with) < 6
    mtimes = {i: (out / "runs" / i / "metrics.json").stat().st_mtime_ns
              for i in killed_with}

    proc = _cli(str(spec), "--out", str(out), "--workers", "1")
    stdout, stderr = proc.communicate(timeout=180)
    assert proc.returncode == 0, stderr
    assert f"{6 - len(killed_with)} now, {len(killed_with)} were" in stdout
    rows = read_results(out / "results.csv")
    assert len(rows) == 6 and len({r["run"] for r in rows}) == 6
    assert sorted(r["run"] for r in rows) == _finished(out)
    assert all(r["status"] == "ok" for r in rows)
    # The runs finished before the kill were kept, not redone.
    for i, mtime in mtimes.items():
        assert (out / "runs" / i / "metrics.json").stat().st_mtime_ns \
            == mtime
    assert not [p for p in (out / "runs").iterdir()
                if p.name.startswith(".")]

    # A finished campaign: nothing simulated, no cluster, seconds.
    start = time.perf_counter()
    assert main(["campaign", str(spec), "--out", str(out), "--quiet"]) == 0
    assert time.perf_counter() - start < 10.0
    assert read_results(out / "results.csv") == rows

    # Another spec in that folder: refused, with the reason.
    other = tmp_path / "other.yaml"
    other.write_text(SPEC.replace("[0.5, 1.0, 2.0]", "[0.5]")
                     .replace("[[0.5, 0.5, 0.5], [2.0, 2.0, 2.0]]",
                              "[[1.0, 1.0, 1.0]]"))
    proc = _cli(str(other), "--out", str(out), "--quiet")
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 2
    assert "holds another campaign" in stderr and "--force" in stderr
    assert len(_finished(out)) == 6

    # --force: the folder starts over with the new campaign.
    assert main(["campaign", str(other), "--out", str(out), "--force",
                 "--quiet", "--workers", "1", "--no-logs"]) == 0
    rows = read_results(out / "results.csv")
    assert len(rows) == 1 and _finished(out) == [rows[0]["run"]]
    assert not (out / "runs" / rows[0]["run"] / "log.npz").exists()


def test_bad_vary_field_exit_code_2(tmp_path, capsys):
    spec = tmp_path / "spec.yaml"
    spec.write_text("vary: {parameter_change.factor: [1.0, 0.0]}\n")
    assert main(["campaign", str(spec), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "parameter_change.factor = 0.0" in err
    assert not (tmp_path / "o").exists()
    spec.write_text("base: {duration: 1.0}\n")
    assert main(["campaign", str(spec), "--out", str(tmp_path / "o"),
                 "--workers", "0"]) == 2
    assert "--workers = 0: must be an integer >= 1" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
