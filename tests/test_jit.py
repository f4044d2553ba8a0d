"""The kernels' on-disk cache follows the source of every kernel module."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

from chop_drake import jit

REPO = Path(__file__).resolve().parents[1]


def _tree(root, body):
    pkg = root / "pkg"
    (pkg / "sub").mkdir(parents=True, exist_ok=True)
    (pkg / "caller.py").write_text(
        "from chop_drake.jit import njit\nfrom pkg.sub.callee import f\n"
        "@njit\ndef g():\n    return f()\n"
    )
    (pkg / "sub" / "callee.py").write_text(
        "from chop_drake.jit import njit\n@njit\ndef f():\n    return y\n"
        + body
    )
    # A user of kernels that defines none (the plant's system).
    (pkg / "plain.py").write_text("from chop_drake.jit import njit\nx = 1\n")
    return pkg


def test_cache_folder_changes_with_any_kernel_module(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(jit, "_PACKAGE", _tree(tmp_path, "y = 1\n"))
    first = jit.cache_dir()
    assert first.startswith(str(tmp_path / "pkg" / "__pycache__" / "numba"))
    assert jit.cache_dir() == first  # deterministic
    # A module without kernels does not invalidate the compiled code ...
    (tmp_path / "pkg" / "plain.py").write_text(
        "from chop_drake.jit import njit\nx = 2\n")
    assert jit.cache_dir() == first
    # ... an edit of a callee's module does (numba alone would not see it).
    _tree(tmp_path, "y = 2\n")
    assert jit.cache_dir() != first


def test_cache_folder_under_numba_cache_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "c"))
    monkeypatch.setattr(jit, "_PACKAGE", _tree(tmp_path, "y = 1\n"))
    assert os.path.dirname(jit.cache_dir()) == str(tmp_path / "c" / "numba")


def test_kernels_compile_into_the_folder(tmp_path, monkeypatch):
    """A kernel compiled in a fresh process leaves its cache files
    (numba's index and object code) under cache_dir(), and nowhere else
    under NUMBA_CACHE_DIR."""
    src = tmp_path / "src"
    src.mkdir()
    (src / "kernel_module.py").write_text(
        "from chop_drake.jit import njit\n@njit\ndef plus_one(x):\n"
        "    return x + 1.0\n")
    cache = tmp_path / "cache"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))
    monkeypatch.delenv("NUMBA_DISABLE_JIT", raising=False)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(REPO), str(src)]))
    subprocess.run([sys.executable, "-c", "import kernel_module; "
                    "assert kernel_module.plus_one(1.0) == 2.0"], check=True)
    files = [p for p in cache.rglob("*") if p.is_file()]
    assert any(p.name.startswith("kernel_module.plus_one")
               and p.suffix == ".nbi" for p in files), files
    folder = Path(jit.cache_dir())  # under the NUMBA_CACHE_DIR set above
    assert folder.parent == cache / "numba"
    assert all(folder in p.parents for p in files), files


def test_a_zoh_run_with_the_jit_off_counts_the_same_flops(tmp_path):
    """NUMBA_DISABLE_JIT=1 runs the same kernels as Python: a short zoh
    run completes, its metrics included (the flop count reads the kernels'
    source, which must be found without numba's dispatchers), and counts
    what the compiled run counts."""
    import json

    config = tmp_path / "c.yaml"
    config.write_text("variant: zoh\nduration: 0.3\n")
    flops = []
    # The count is kept per config (chop_drake.disk_cache): without its
    # folder, each run counts.
    counts = Path(jit.cache_dir()).parent.parent / "step_flops"
    for disable in ("1", "0"):
        shutil.rmtree(counts, ignore_errors=True)
        out = tmp_path / f"run{disable}"
        env = dict(os.environ, NUMBA_DISABLE_JIT=disable)
        subprocess.run(
            [sys.executable, "-m", "chop_drake.cli", "simulate", str(config),
             "--out", str(out), "--quiet"], check=True, env=env)
        metrics = json.loads((out / "metrics.json").read_text())
        assert metrics["status"] == "ok"
        flops.append(metrics["control_step_cost"]["flops_per_step"])
    assert flops[0] == flops[1] > 1000, flops
