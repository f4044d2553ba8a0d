"""Writing run results so that nothing half-written ever looks whole.

Every output folder is first written as a sibling temporary folder, then
moved into place with one ``os.replace``; ``metrics.json`` and ``log.npz``
of one run therefore always belong together. An existing non-empty folder is
only replaced when ``force`` is set.
"""

import dataclasses
import json
import zipfile
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed

from chop_drake.atomic import atomic_folder
from chop_drake.configuration import Config

# zlib's level for log.npz: a run's float signals shrink to about 66 % of
# their size at any level, and level 1 writes them in a third of the time
# of numpy's default (6): 0.15 s against 0.44 s for the paper scenario's
# zoh log, 3.64 MB against 3.60 MB.
LOG_COMPRESSLEVEL = 1

LOG_KEYS = (
    "t", "delta", "delta_ref", "psi", "tau", "tau_star", "p", "p_desired",
    "weights",
)


class OutputExistsError(FileExistsError):
    """The output folder exists, is not empty, and --force was not given."""


def check_output_dir(out, force=False):
    """Raises OutputExistsError before a run if ``out`` would be clobbered."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f"{out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise OutputExistsError(
            f"output folder {out} is not empty; pass --force to replace it"
        )


def config_as_dict(config):
    """The config echoed back as plain data (via YAML, so it reloads to the
    same Config: a field that is null is written as null, where
    yaml_dump_typed leaves it out and a reload would take its default)."""
    import yaml

    # libyaml's loader when PyYAML has it (10x faster; the same data).
    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    data = yaml.load(yaml_dump_typed(config, schema=Config), Loader=loader)
    return _with_nulls(config, data)


def _with_nulls(obj, data):
    """``data`` with the null fields of the dataclass ``obj`` as None."""
    if not dataclasses.is_dataclass(obj) or not isinstance(data, dict):
        return data
    for field in dataclasses.fields(obj):
        value = getattr(obj, field.name)
        if value is None:
            data[field.name] = None
        elif field.name in data:
            data[field.name] = _with_nulls(value, data[field.name])
    return data


def _json_default(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serializable: {type(x)}")


class AtomicDir:
    """Context manager: a temporary folder that replaces ``out`` on success
    (:func:`chop_drake.atomic.atomic_folder`), after
    :func:`check_output_dir`.

    On an exception the temporary folder is removed and ``out`` is untouched.
    """

    def __init__(self, out, force=False):
        self.out = Path(out)
        self.force = force
        self.tmp = None
        self._folder = None

    def __enter__(self):
        check_output_dir(self.out, self.force)
        self._folder = atomic_folder(self.out)
        self.tmp = self._folder.__enter__()
        return self.tmp

    def __exit__(self, exc_type, exc, tb):
        return self._folder.__exit__(exc_type, exc, tb)


def log_arrays(result):
    """The arrays written to log.npz (the run's log, end-effector
    positions ``p`` included)."""
    return {k: np.asarray(v) for k, v in result.log.items()}


def run_metrics(result, config, extra=None):
    """The content of metrics.json: the run's metrics, status, timing,
    integrator statistics, the config, and ``extra``."""
    metrics = dict(result.metrics)
    metrics.update({
        "status": result.status,
        "t_stop": result.t_stop,
        "reason": result.reason,
        "wall_time_s": result.wall_time_s,
        "stats": result.stats,
        "config": config_as_dict(config),
    })
    if extra:
        metrics.update(extra)
    return metrics


def metrics_json(metrics):
    """metrics.json's text (sorted keys, numpy values as plain numbers)."""
    return json.dumps(metrics, indent=2, sort_keys=True,
                      default=_json_default)


def save_log(file, arrays):
    """Writes ``arrays`` ({name: array}) as an .npz (what ``np.load``
    reads) to ``file``, a path or a binary file object: numpy's
    ``savez_compressed`` at zlib level LOG_COMPRESSLEVEL."""
    with zipfile.ZipFile(file, "w", compression=zipfile.ZIP_DEFLATED,
                         compresslevel=LOG_COMPRESSLEVEL,
                         allowZip64=True) as archive:
        for name, value in arrays.items():
            with archive.open(f"{name}.npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(value),
                                          allow_pickle=False)


def write_run(folder, result, config, extra=None, log=True):
    """Writes metrics.json and (unless ``log`` is False) log.npz of one run
    into ``folder``; returns the metrics dict."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if log:
        save_log(folder / "log.npz", log_arrays(result))
    metrics = run_metrics(result, config, extra)
    (folder / "metrics.json").write_text(metrics_json(metrics))
    return metrics
