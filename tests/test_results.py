"""AtomicDir: an output folder appears whole or not at all; write_run:
log.npz with n columns per signal and metrics.json whose config reloads."""

import io
import json
import os

import numpy as np
import pytest
import yaml
from pydrake.common.yaml import yaml_dump_typed

from chop_drake.analysis.results import (
    AtomicDir,
    OutputExistsError,
    check_output_dir,
    save_log,
    write_run,
)
from chop_drake.configuration import Config, load_config
from chop_drake.simulation import simulate


class _BoomError(Exception):
    pass


def _tree(folder):
    """{relative path: content} of every file under ``folder``."""
    out = {}
    for root, _, files in os.walk(folder):
        for name in files:
            path = os.path.join(root, name)
            with open(path) as f:
                out[os.path.relpath(path, folder)] = f.read()
    return out


def _siblings(parent):
    return sorted(p.name for p in parent.iterdir())


def _write(folder, files):
    for name, text in files.items():
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def test_success_appears_whole(tmp_path):
    out = tmp_path / "run"
    with AtomicDir(out) as tmp:
        assert tmp.is_dir()
        assert tmp.parent == tmp_path
        _write(tmp, {"metrics.json": "{}", "sub/log.txt": "x"})
        # Nothing is visible at the destination until the block ends.
        assert not out.exists()
    assert _tree(out) == {"metrics.json": "{}", "sub/log.txt": "x"}
    assert _siblings(tmp_path) == ["run"]


def test_creates_missing_parents(tmp_path):
    out = tmp_path / "a" / "b" / "run"
    with AtomicDir(out) as tmp:
        _write(tmp, {"f": "1"})
    assert _tree(out) == {"f": "1"}


def test_relative_path(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with AtomicDir("run") as tmp:
        _write(tmp, {"f": "1"})
    assert _tree(tmp_path / "run") == {"f": "1"}
    assert _siblings(tmp_path) == ["run"]


def test_exception_leaves_nothing(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(_BoomError):
        with AtomicDir(out) as tmp:
            _write(tmp, {"metrics.json": "{}"})
            raise _BoomError()
    assert not out.exists()
    assert _siblings(tmp_path) == []


@pytest.mark.parametrize("force", [False, True])
def test_exception_keeps_existing_content(tmp_path, force):
    out = tmp_path / "run"
    _write(out, {"metrics.json": "old", "log.npz": "old log"})
    if not force:
        # A non-empty folder without force is refused before anything runs.
        with pytest.raises(OutputExistsError):
            with AtomicDir(out, force=force):
                pass
    else:
        with pytest.raises(_BoomError):
            with AtomicDir(out, force=force) as tmp:
                _write(tmp, {"metrics.json": "new"})
                raise _BoomError()
    assert _tree(out) == {"metrics.json": "old", "log.npz": "old log"}
    assert _siblings(tmp_path) == ["run"]


def test_keyboard_interrupt_cleans_up(tmp_path):
    out = tmp_path / "run"
    _write(out, {"f": "old"})
    with pytest.raises(KeyboardInterrupt):
        with AtomicDir(out, force=True) as tmp:
            _write(tmp, {"f": "new"})
            raise KeyboardInterrupt()
    assert _tree(out) == {"f": "old"}
    assert _siblings(tmp_path) == ["run"]


def test_non_empty_folder_raises_without_force(tmp_path):
    out = tmp_path / "run"
    _write(out, {"f": "old"})
    with pytest.raises(OutputExistsError, match="--force"):
        with AtomicDir(out):
            pytest.fail("the block must not run")
    assert _tree(out) == {"f": "old"}
    assert _siblings(tmp_path) == ["run"]
    assert issubclass(OutputExistsError, FileExistsError)


def test_non_empty_folder_replaced_with_force(tmp_path):
    out = tmp_path / "run"
    _write(out, {"old.txt": "old", "sub/old.txt": "old"})
    with AtomicDir(out, force=True) as tmp:
        _write(tmp, {"new.txt": "new"})
        # The old content stays until the new one is complete.
        assert _tree(out) == {"old.txt": "old", "sub/old.txt": "old"}
    # Replaced, not merged, and no old or temporary folder is left.
    assert _tree(out) == {"new.txt": "new"}
    assert _siblings(tmp_path) == ["run"]


def test_empty_existing_folder_needs_no_force(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    with AtomicDir(out) as tmp:
        _write(tmp, {"f": "1"})
    assert _tree(out) == {"f": "1"}
    assert _siblings(tmp_path) == ["run"]


def test_existing_file_is_refused_even_with_force(tmp_path):
    out = tmp_path / "run"
    out.write_text("not a folder")
    for force in (False, True):
        with pytest.raises(OutputExistsError, match="not a folder"):
            with AtomicDir(out, force=force):
                pass
    assert out.read_text() == "not a folder"


def test_check_output_dir(tmp_path):
    check_output_dir(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    check_output_dir(tmp_path / "empty")
    _write(tmp_path / "full", {"f": "1"})
    with pytest.raises(OutputExistsError):
        check_output_dir(tmp_path / "full")
    check_output_dir(tmp_path / "full", force=True)


@pytest.mark.parametrize("data, n", [
    ("", 3),
    ("robot: {name: planar2}\ncontroller: rac\nvariant: zoh\n", 2),
    ("robot: {name: puma560}\ncontroller: inverse_dynamics\n", 6),
])
def test_write_run_of_an_n_joint_run(tmp_path, data, n):
    config = load_config(data=data + "duration: 0.3\nparameter_change: null")
    result = simulate(config)
    with AtomicDir(tmp_path / "run") as tmp:
        metrics = write_run(tmp, result, config)
    with np.load(tmp_path / "run" / "log.npz") as log:
        samples = len(log["t"])
        assert samples == len(result.log["t"]) > 10
        for name in ("delta", "delta_ref", "psi", "tau", "tau_cmd"):
            assert log[name].shape == (samples, n), name
            np.testing.assert_array_equal(log[name], result.log[name])
        for name in ("p", "p_desired"):
            assert log[name].shape == (samples, 3)
    with open(tmp_path / "run" / "metrics.json") as f:
        saved = json.load(f)
    assert saved == json.loads(json.dumps(metrics))
    assert saved["status"] == "ok" and saved["robot"]["n"] == n
    assert saved["torque_bounds"] == {"lower": config.chi1,
                                      "upper": config.chi2}
    # The echoed config is the completed one, and it reloads to itself.
    echoed = load_config(data=yaml.safe_dump(saved["config"]))
    assert yaml_dump_typed(echoed, schema=Config) == yaml_dump_typed(
        config, schema=Config)
    assert len(saved["config"]["chi1"]) == n


def test_save_log_is_a_compressed_npz_that_numpy_reads(tmp_path):
    arrays = {"t": np.linspace(0.0, 1.0, 1001),
              "delta": np.zeros((1001, 3)),
              "runs": np.arange(5, dtype=np.int32)}
    buffer = io.BytesIO()
    save_log(buffer, arrays)
    raw = sum(a.nbytes for a in arrays.values())
    assert len(buffer.getvalue()) < raw / 2  # the zeros compress
    buffer.seek(0)
    with np.load(buffer) as log:
        assert sorted(log.files) == sorted(arrays)
        for name, value in arrays.items():
            assert log[name].dtype == value.dtype
            np.testing.assert_array_equal(log[name], value)
    with pytest.raises(ValueError, match="pickle"):
        save_log(tmp_path / "objects.npz",
                 {"bad": np.array([None, {}], dtype=object)})
