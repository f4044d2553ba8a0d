"""What a Dask worker runs: one campaign run per task.

Drake systems do not pickle, so a task carries the run's canonical config
data and each worker process builds its own diagrams. A worker keeps the
last ``MAX_CACHED`` diagrams keyed by :func:`structure_key` and reuses one
for a run whose config has the same key, after :func:`prepare`. The reuse
decision lives in these two functions only:

- :func:`structure_key` is the validated config without the fields that
  ``build_diagram`` never reads (``NOT_IN_DIAGRAM``: the integrator
  settings, the metric windows, the divergence bound and the tracking
  verdict's settling time, bound and stop, all read by
  ``simulate`` itself, which makes a new Simulator and Context per run).
  Everything else, ``duration`` included (the spline reference source is
  built for [0, duration]), is part of the key: two configs that differ in
  a field the diagram is built from never share a diagram.
- :func:`prepare` makes a cached diagram ready for a config of its key.
  Today nothing is left to do; when a system gets a parameter that can be
  set in a fresh Context, its field can leave the key and be set here.

tests/test_campaign_engine.py checks that a reused diagram gives the
bit-identical metrics of a fresh build.

The test hook: the environment variable ``CHOP_DRAKE_CAMPAIGN_TEST_FAULT``
(read only by :func:`_test_hook`, for the tests), a comma-separated list of
``exit:RUN_ID`` (the worker process calls ``os._exit(3)`` when it starts
that run, as a crash would) and ``raise:RUN_ID`` (the run raises
RuntimeError).
"""

import collections
import hashlib
import io
import json
import os
import time
import traceback

TEST_FAULT_ENV = "CHOP_DRAKE_CAMPAIGN_TEST_FAULT"
# Top-level config fields that build_diagram does not read.
NOT_IN_DIAGRAM = ("simulator", "windows", "max_weight_norm", "settling_time",
                  "max_tracking_error", "stop_on_lost_tracking")
MAX_CACHED = 2

_cache = collections.OrderedDict()
_state = {"tasks": 0, "builds": 0}


def structure_key(config, data=None):
    """The key under which a built diagram can serve ``config``.

    Args:
        config: a validated Config.
        data: its canonical data (design.canonical_data), if at hand.
    """
    from chop_drake.studies.campaign.design import canonical_data

    data = dict(canonical_data(config) if data is None else data)
    for name in NOT_IN_DIAGRAM:
        data.pop(name, None)
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def prepare(handles, config):
    """Makes cached ``handles`` (built for a config of the same
    structure_key) ready to simulate ``config``; returns them."""
    return handles


def get_handles(config, reuse=True, data=None):
    """(handles, reused, build_s): a cached diagram of ``config``'s
    structure (after prepare), or a new one (cached when ``reuse``);
    ``data``: the config's canonical data, if at hand."""
    from chop_drake.diagram import build_diagram

    key = structure_key(config, data) if reuse else None
    if key is not None and key in _cache:
        _cache.move_to_end(key)
        start = time.perf_counter()
        handles = prepare(_cache[key], config)
        return handles, True, time.perf_counter() - start
    start = time.perf_counter()
    handles = build_diagram(config)
    build_s = time.perf_counter() - start
    _state["builds"] += 1
    if key is not None:
        _cache[key] = handles
        while len(_cache) > MAX_CACHED:
            _cache.popitem(last=False)
    return handles, False, build_s


def clear_cache():
    """Forgets every cached diagram of this process."""
    _cache.clear()


def dask_setup(dask_worker):
    """Dask worker preload (the local cluster's workers load this module
    with ``preload``): a worker process ignores SIGINT. Ctrl-C is the
    client's: it stops the campaign and closes the cluster, whose workers
    would otherwise each print a KeyboardInterrupt traceback."""
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _test_hook(run_id):
    spec = os.environ.get(TEST_FAULT_ENV, "")
    for item in filter(None, (s.strip() for s in spec.split(","))):
        action, _, target = item.partition(":")
        if target != run_id:
            continue
        if action == "exit":
            os._exit(3)
        if action == "raise":
            raise RuntimeError(f"{TEST_FAULT_ENV} asked run {run_id} to fail")


def execute(run_id, data, logs=True, extra=None, reuse=True):
    """Runs one campaign run; returns a plain dict (picklable).

    Args:
        run_id: the run's id (checked against the config's own).
        data: the canonical config data (design.canonical_data).
        logs: also return log.npz's bytes.
        extra: None or a module-level function (config, result) -> dict
            whose entries go into metrics.json.
        reuse: keep and reuse diagrams by structure_key.

    Returns:
        {"run_id", "status", "metrics" (metrics.json's content; for status
        ``failed`` the reason and the traceback), "log_npz" (bytes or
        None), "timing" {...}}. The status ``interrupted`` (SIGINT in the
        worker) is not a result: the client leaves the run to be redone.
    """
    start = time.perf_counter()
    first = _state["tasks"] == 0
    _state["tasks"] += 1
    timing = {"first_task": first, "pid": os.getpid(), "reused": False}
    try:

        from chop_drake.analysis.results import (
            log_arrays,
            run_metrics,
            save_log,
        )
        from chop_drake.simulation import simulate
        from chop_drake.studies.campaign.design import (
            canonical_data,
            config_from_data,
        )
        from chop_drake.studies.campaign.design import run_id as hash_id

        timing["import_s"] = time.perf_counter() - start
        config = config_from_data(data)
        canonical = canonical_data(config)
        if hash_id(canonical) != run_id:
            raise RuntimeError(
                f"the config of run {run_id} does not reload to the same "
                "config on this worker (another chop_drake version?)"
            )
        _test_hook(run_id)
        handles, reused, build_s = get_handles(config, reuse, canonical)
        timing.update(reused=reused, build_s=build_s)
        result = simulate(config, handles=handles)
        post = time.perf_counter()
        metrics = run_metrics(
            result, config, extra(config, result) if extra else None
        )
        log_npz = None
        if logs and result.status != "interrupted":
            buffer = io.BytesIO()
            save_log(buffer, log_arrays(result))
            log_npz = buffer.getvalue()
        status = result.status
        timing["post_s"] = time.perf_counter() - post
        timing["simulate_s"] = result.wall_time_s
    except Exception as e:  # noqa: BLE001 - recorded, never lost.
        status, log_npz = "failed", None
        metrics = {
            "status": "failed",
            "reason": f"{type(e).__name__}: {e}".splitlines()[0],
            "traceback": traceback.format_exc(),
            "t_stop": None, "wall_time_s": None, "config": data,
        }
        timing["simulate_s"] = 0.0
    timing["task_s"] = time.perf_counter() - start
    timing["overhead_s"] = timing["task_s"] - timing["simulate_s"]
    timing["builds"] = _state["builds"]
    return {"run_id": run_id, "status": status, "metrics": metrics,
            "log_npz": log_npz, "timing": timing}
