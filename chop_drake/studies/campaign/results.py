"""``results.csv``: one row per finished run, in design order.

Columns: ``run`` (the run id, also the folder ``runs/<run>``); one column
per varied field under its dotted name (lists and mappings as JSON);
``status`` (ok, diverged, integrator_failure, interrupted, lost_tracking
or failed; only ok is a run that tracked to its end) and ``reason`` (for
lost_tracking: the joint, its error and the time); ``t_stop``;
``wall_time_s`` (Initialize + AdvanceTo); ``windows`` (the run's metric
windows [[t0, t1], ...] as JSON: derived from its scenario unless the
config gives them, so they may differ between runs); for each metric
window k = 1, 2, ... ``window<k>_max_joint_error_rad`` (the max over the
joints; empty when the run never reached the window); ``tau_min``,
``tau_max`` (the applied torque's range); ``claims_met`` (the paper's
joint-error claims, see :func:`claims_met`); and the worker's timing:
``task_s`` (the whole task), ``overhead_s`` (the task outside
``simulate``'s timed Initialize + AdvanceTo), ``reused`` (the diagram came
from the worker's cache).
"""

import csv
import io
import json
import math

from chop_drake.analysis.metrics import window_claims
from chop_drake.atomic import atomic_write

TIMING_COLUMNS = ("task_s", "overhead_s", "reused")


def window_errors(metrics):
    """Each window's max joint error (None where the window has no data,
    or for a failed run)."""
    out = []
    for w in metrics.get("windows") or []:
        err = w.get("max_abs_joint_error_rad")
        out.append(None if err is None else float(max(err)))
    return out


def window_spans(metrics):
    """[[t0, t1], ...] of the run's metric windows."""
    return [[w["t0"], w["t1"]] for w in metrics.get("windows") or []]


def claims_met(metrics):
    """True when the run is ok and each window with data and a claim
    (analysis.metrics.window_claims: by kind for derived windows, the
    paper's first three for given ones) meets it; False when one misses
    (or the run is not ok: stopped early, lost tracking, failed); None when
    no window has data."""
    if metrics.get("status") != "ok":
        return False
    claims = window_claims(metrics.get("windows") or [])
    pairs = [(e, c) for e, c in zip(window_errors(metrics), claims,
                                    strict=True)
             if e is not None and c is not None]
    if not pairs:
        return None
    return all(e <= c for e, c in pairs)


def make_row(run, metrics):
    """The results.csv row (dict) of a run and its metrics.json."""
    row = {"run": run.run_id}
    row.update(run.values)
    timing = metrics.get("campaign", {})
    row.update({
        "status": metrics.get("status"),
        "reason": metrics.get("reason") or "",
        "t_stop": metrics.get("t_stop"),
        "wall_time_s": metrics.get("wall_time_s"),
        "windows": window_spans(metrics),
    })
    for k, e in enumerate(window_errors(metrics), start=1):
        row[f"window{k}_max_joint_error_rad"] = e
    row["tau_min"] = metrics.get("tau_min")
    row["tau_max"] = metrics.get("tau_max")
    row["claims_met"] = claims_met(metrics)
    for name in TIMING_COLUMNS:
        row[name] = timing.get(name)
    return row


def columns(fields, rows):
    """The column order: run, fields, status..., windows, the rest."""
    n = max((sum(is_window_column(k) for k in r) for r in rows), default=0)
    return (["run", *fields, "status", "reason", "t_stop", "wall_time_s",
             "windows"]
            + [f"window{k}_max_joint_error_rad" for k in range(1, n + 1)]
            + ["tau_min", "tau_max", "claims_met", *TIMING_COLUMNS])


def is_window_column(name):
    return name.startswith("window") and name.endswith("_joint_error_rad")


def cell(value):
    """A CSV cell: repr-exact floats, JSON for lists and mappings."""
    if value is None:
        return ""
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


def write_results(out, fields, rows):
    """Writes ``out/results.csv`` (and results.parquet with pyarrow)
    atomically; returns the column names."""
    names = columns(fields, rows)
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(names)
    for r in rows:
        writer.writerow([cell(r.get(c)) for c in names])
    atomic_write(out / "results.csv", text.getvalue())
    _write_parquet(out / "results.parquet", names, rows)
    return names


def _write_parquet(path, names, rows):
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return
    data = {}
    for c in names:
        values = [r.get(c) for r in rows]
        if any(isinstance(v, (list, dict)) for v in values):
            values = [None if v is None else json.dumps(v) for v in values]
        data[c] = values
    try:
        table = pa.table(data)
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        # Mixed value types in one column (e.g. a choice of a number and a
        # string): every cell as text.
        table = pa.table({c: [None if v is None else str(v) for v in vs]
                          for c, vs in data.items()})
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    atomic_write(path, sink.getvalue().to_pybytes())


def read_results(path):
    """results.csv as a list of dicts of strings (for tests and tools)."""
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def factor_table(rows, keys, headers, text):
    """Markdown: a row per distinct value of the fields ``keys`` (their
    columns ``headers``), a column per load factor (``load_factor``), each
    cell ``text(row)`` ("-" where no run has that pair)."""
    factors = sorted({r["load_factor"] for r in rows})
    lines = ["| " + " | ".join(headers) + " | "
             + " | ".join(f"x{f:g}" for f in factors) + " |",
             "|" + "---|" * (len(headers) + len(factors))]
    table = {}
    for r in rows:
        table.setdefault(tuple(r[k] for k in keys), {})[r["load_factor"]] = (
            text(r))
    for key, by_f in table.items():
        lines.append("| " + " | ".join(
            f"{x:g}" if isinstance(x, float) else str(x) for x in key)
            + " | " + " | ".join(by_f.get(f, "-") for f in factors) + " |")
    return "\n".join(lines) + "\n"

