"""The docs' result tables, written from run folders, not typed.

A page marks each generated table::

    <!-- generated: NAME -->
    ...
    <!-- end generated -->

and ``python -m chop_drake.studies.docs_tables`` rewrites what lies
between the markers:

- ``reproduce-*`` blocks from a ``chop-drake reproduce --out DIR`` folder
  (``--reproduce DIR``), read from each run's ``metrics.json`` and
  ``l2_gain.json``;
- a study's block (``arms``, ``hinf``, ``sweep``, ...) from that study's
  output folder (``--study arms=DIR``): the table of the Markdown file the
  study writes there (``DIR/arms.md``, ...), as it is.

Blocks whose source is not given are left as they are. The files are
README.md and every ``docs/**/*.md`` under the current folder, or those
named. ``--check`` writes nothing and exits 1 when a block would change.
``tests/test_docs.py`` regenerates the reproduce blocks from a 2 s run and
fails when a page's block differs in structure (its rows, labels and
columns, and the cells that do not depend on the horizon).
"""

import argparse
import json
import re
import sys
from pathlib import Path

from chop_drake.analysis.metrics import window_claims
from chop_drake.studies.campaign.results import claims_met
from chop_drake.studies.reproduce import LABELS

BLOCK = re.compile(
    r"(<!-- generated: (?P<name>[\w-]+) -->\n)(?P<body>.*?)"
    r"(<!-- end generated -->)", re.S)
# A study's block: the study's command and the Markdown file it writes.
STUDIES = {
    "arms": ("chop-drake arms", "arms.md"),
    "adaptation": ("chop-drake adaptation", "adaptation.md"),
    "hinf": ("chop-drake hinf", "hinf.md"),
    "sweep": ("chop-drake sweep", "sweep.md"),
    "faults": ("chop-drake faults", "report.md"),
    "robustness": ("chop-drake robustness", "robustness.md"),
    "ablate": ("chop-drake ablate", "ablation.md"),
    "drop-in": ("chop-drake drop-in", "drop_in.md"),
    "load-map": ("chop-drake load-map", "load_map.md"),
    "load-map-misses": ("chop-drake load-map", "load_map_misses.md"),
    "load-map-chatter": ("chop-drake load-map", "load_map_chatter.md"),
    "load-map-damping": ("chop-drake load-map", "load_map_damping.md"),
    "load-map-need": ("chop-drake load-map", "load_map_need.md"),
}
# The reproduce runs of the paper scenario (choc_l2 has a scenario of its
# own: Definition 2's block).
SCENARIO_RUNS = ("choc", "choc_riccati", "choc_adaptive", "choc_paper",
                 "rac", "choc_zoh", "choc_zoh_adaptive", "choc_zoh_hold",
                 "choc_stm32", "rac_zoh")
SAMPLED_RUNS = ("choc", "choc_zoh", "choc_zoh_adaptive", "choc_zoh_hold",
                "choc_stm32", "rac_zoh")
LEARNING_RUNS = ("choc", "choc_riccati", "choc_paper", "choc_adaptive",
                 "choc_zoh_adaptive")
# Per block: the columns whose cells do not depend on the horizon.
STABLE_COLUMNS = {
    "reproduce-claims": (),
    "reproduce-sampled": ("Theta scale",),
    "reproduce-learning": (),
    "reproduce-hinf": ("rho", "gamma*", "rho^2"),
}
# Per block: stable columns of counts that differ between machines, so
# compared within COUNT_TOLERANCE: the sampled step's flops, counted on
# its kernels' Python copy, are 26,967 on one 2-core machine and 30,063 on
# another (an AMD EPYC) for the same code and the same run, whatever its
# BLAS core type, numpy (2.3, 2.4), numba target or JIT (each tried).
COUNT_COLUMNS = {
    "reproduce-sampled": ("flops per step", "Cortex-M4F estimate (us)"),
}
COUNT_TOLERANCE = 0.15
# Per block: the rows (by first cell) that do not depend on the horizon.
STABLE_ROWS = {"reproduce-claims": ("the paper's claim",)}
# A metric window's column header (``10-60 s``, ``0.2-2 s``).
WINDOW_COLUMN = re.compile(r"[\d.e+-]+-[\d.e+-]+ s")


def sci(x):
    """1.0e-7, not 1.0e-07; n/a for None."""
    if x is None:
        return "n/a"
    if x == 0:
        return "0"
    mantissa, exponent = f"{x:.1e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def _range(lo, hi, spec=".2f"):
    if lo is None or hi is None:
        return "n/a"
    return f"[{lo:{spec}}, {hi:{spec}}]"


def _window_errors(m):
    return [None if w["max_abs_joint_error_rad"] is None
            else max(w["max_abs_joint_error_rad"]) for w in m["windows"]]


def _windows(m):
    return [f"{w['t0']:g}-{w['t1']:g} s" for w in m["windows"]]


def _table(header, rows):
    lines = ["| " + " | ".join(header) + " |",
             "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def _read_runs(folder):
    folder = Path(folder)
    return {name: json.loads((folder / name / "metrics.json").read_text())
            for name in LABELS if (folder / name / "metrics.json").is_file()}


def _horizon(runs):
    return runs["choc"]["config"]["duration"]


def _claims_met(m):
    return {True: "met", False: "missed", None: "n/a"}[claims_met(m)]


def claims_table(runs):
    """The paper scenario's runs: window errors, torques, the verdict."""
    base = runs["choc"]
    bounds = base["torque_bounds"]
    header = ["run"] + _windows(base) + [
        "applied tau (N*m)", "tau* (N*m)", "joint-error claims"]
    claim = ["the paper's claim"] + [
        "-" if c is None else f"<= {sci(c)}"
        for c in window_claims(base["windows"])]
    nu = base["config"]["choc"]
    claim += [_range(min(bounds["lower"]), max(bounds["upper"]), "g"),
              _range(min(nu["nu1"]), max(nu["nu2"]), "g"), "-"]
    rows = [claim]
    for name in SCENARIO_RUNS:
        m = runs.get(name)
        if m is None:
            continue
        rows.append([LABELS[name]] + [sci(e) for e in _window_errors(m)] + [
            _range(m["tau_min"], m["tau_max"]),
            _range(m.get("tau_star_min"), m.get("tau_star_max")),
            _claims_met(m)])
    return _table(header, rows)


def sampled_table(runs):
    """Continuous, zoh and the stm32 set-up: errors, smoothness, cost."""
    base = runs["choc"]
    steady = [f"{w['t0']:g}-{w['t1']:g} s" for w in base["steady_windows"]]
    header = (["run"] + _windows(base) + [f"dtau rms {s}" for s in steady]
              + [f"alternation {s}" for s in steady]
              + ["Theta scale", "flops per step", "Cortex-M4F estimate (us)"])
    rows = []
    for name in SAMPLED_RUNS:
        m = runs.get(name)
        if m is None:
            continue
        sw = m.get("steady_windows", [])

        def worst(key, spec, sw=sw):
            return [
                "n/a" if w.get(key) is None else format(max(w[key]), spec)
                for w in sw]

        design = m.get("sampled_design", {})
        cost = m.get("control_step_cost", {})
        scale = design.get("theta_scale")
        flops = cost.get("flops_per_step")
        estimate = cost.get("cortex_m4f_estimate_us")
        rows.append(
            [LABELS[name]] + [sci(e) for e in _window_errors(m)]
            + [c if c == "n/a" else sci(float(c))
               for c in worst("torque_variation_rms", ".6e")]
            + worst("torque_alternation", ".2g")
            + ["-" if scale is None else f"{scale:.3g}",
               "-" if flops is None else f"{flops:,}",
               "-" if estimate is None else f"{estimate:,.0f}"])
    return _table(header, rows)


def learning_table(runs):
    """The critic's settling and the estimator's parameter error."""
    header = ["run", "weights settled by (s)", "re-settled after the "
              "change by (s)", "parameter error at each segment's end"]
    rows = []
    for name in LEARNING_RUNS:
        m = runs.get(name)
        if m is None:
            continue
        segments = m.get("parameter_segments")
        seg = "-" if not segments else "; ".join(
            f"x{s['load_factor']:g}: {sci(s['parameter_error'])}"
            for s in segments)

        def seconds(x):
            return "n/a" if x is None else f"{x:.3g}"

        rows.append([LABELS[name], seconds(m.get("weights_settle_time_s")),
                     seconds(m.get("weights_resettle_time_s")), seg])
    return _table(header, rows)


def hinf_table(folder):
    """Definition 2 on reproduce's disturbed run."""
    gains = json.loads((Path(folder) / "l2_gain.json").read_text())
    ratio, rho2 = gains["l2_gain_whole_run"], gains["rho_squared"]
    header = ["run", "rho", "gamma*", "rho^2", "measured ratio", "holds"]
    row = [LABELS["choc_l2"], f"{gains['rho']:.4g}",
           f"{gains['gamma_star']:.4g}", f"{rho2:.4g}", f"{ratio:.4g}",
           "yes" if ratio <= rho2 else "no"]
    return _table(header, [row])


# Each reproduce block's table, from (the runs' metrics, the folder).
REPRODUCE = {
    "reproduce-claims": lambda runs, folder: claims_table(runs),
    "reproduce-sampled": lambda runs, folder: sampled_table(runs),
    "reproduce-learning": lambda runs, folder: learning_table(runs),
    "reproduce-hinf": lambda runs, folder: hinf_table(folder),
}


def reproduce_block(name, folder):
    """A reproduce block's text (caption and table) from a run folder."""
    runs = _read_runs(folder)
    table = REPRODUCE[name](runs, folder)
    return (f"*`chop-drake reproduce`, {_horizon(runs):g} s; written by "
            "`python -m chop_drake.studies.docs_tables --reproduce "
            f"DIR`.*\n\n{table}\n")


def study_block(name, folder):
    """A study's block: the table of the Markdown file it wrote."""
    command, fname = STUDIES[name]
    lines = (Path(folder) / fname).read_text().splitlines()
    table = [line for line in lines if line.startswith("|")]
    if not table:
        raise ValueError(f"{Path(folder) / fname}: no table in it")
    return (f"*`{command} --out DIR` (`DIR/{fname}`); written by `python "
            f"-m chop_drake.studies.docs_tables --study {name}=DIR`.*\n\n"
            + "\n".join(table) + "\n")


def blocks(text):
    """{name: body} of a page's generated blocks (a name may repeat; the
    first is kept)."""
    out = {}
    for m in BLOCK.finditer(text):
        out.setdefault(m.group("name"), m.group("body"))
    return out


def fill(text, reproduce=None, studies=None):
    """``text`` with every block whose source is given regenerated."""
    studies = studies or {}

    def one(m):
        name = m.group("name")
        if name in REPRODUCE:
            if reproduce is None:
                return m.group(0)
            body = reproduce_block(name, reproduce)
        elif name in STUDIES:
            if name not in studies:
                return m.group(0)
            body = study_block(name, studies[name])
        else:
            raise ValueError(f"unknown generated block {name!r}; known: "
                             f"{sorted([*REPRODUCE, *STUDIES])}")
        return m.group(1) + body + m.group(4)

    return BLOCK.sub(one, text)


def table_rows(body):
    """The Markdown table of a block body as lists of cells (the header
    first, the |---| line left out)."""
    rows = []
    for line in body.splitlines():
        if not line.startswith("|") or set(line) <= set("|-: "):
            continue
        rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    return rows


def structure(name, body):
    """What a horizon does not change: the header, the first column, and
    the block's stable columns and rows; without the metric windows'
    columns (``10-60 s``), which follow the run (analysis/windows.py: a
    2 s run has one window, the paper's 120 s three)."""
    rows = table_rows(body)
    spans = {k for k, c in enumerate(rows[0]) if WINDOW_COLUMN.fullmatch(c)}
    rows = [[c for k, c in enumerate(r) if k not in spans] for r in rows]
    header = rows[0]
    keep = [header.index(c) for c in STABLE_COLUMNS.get(name, ())
            if c in header]
    counts = [header.index(c) for c in COUNT_COLUMNS.get(name, ())
              if c in header]
    stable_rows = STABLE_ROWS.get(name, ())
    return {
        "header": header,
        "labels": [r[0] for r in rows[1:]],
        "stable_cells": [[r[k] for k in keep] for r in rows[1:]],
        "stable_rows": [r for r in rows[1:] if r[0] in stable_rows],
        "count_cells": [[_count(r[k]) for k in counts] for r in rows[1:]],
    }


def _count(cell):
    """A count cell ("26,967") as a number; None for "-"."""
    return None if cell.strip() == "-" else float(cell.replace(",", ""))


def same_structure(a, b):
    """Whether two :func:`structure` results agree: exactly, but for
    their count cells, within COUNT_TOLERANCE of each other."""
    if {k: v for k, v in a.items() if k != "count_cells"} != {
            k: v for k, v in b.items() if k != "count_cells"}:
        return False
    for ra, rb in zip(a["count_cells"], b["count_cells"], strict=True):
        for x, y in zip(ra, rb, strict=True):
            if (x is None) != (y is None):
                return False
            if x is not None and abs(x - y) > COUNT_TOLERANCE * max(
                    abs(x), abs(y)):
                return False
    return True


def default_files(root="."):
    root = Path(root)
    files = [root / "README.md"] if (root / "README.md").is_file() else []
    files += sorted(p for p in (root / "docs").rglob("*.md")
                    if "_generated" not in p.parts)
    return files


def main(argv=None):
    parser = argparse.ArgumentParser(
        prog="python -m chop_drake.studies.docs_tables",
        description="Rewrite the docs' generated tables from run folders.")
    parser.add_argument("files", nargs="*", help="Markdown files (default: "
                        "README.md and docs/**/*.md)")
    parser.add_argument("--reproduce", metavar="DIR",
                        help="a chop-drake reproduce --out folder")
    parser.add_argument("--study", action="append", default=[],
                        metavar="NAME=DIR", help="a study's output folder "
                        f"({', '.join(STUDIES)})")
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 if a block would change")
    args = parser.parse_args(argv)
    studies = {}
    for item in args.study:
        name, sep, folder = item.partition("=")
        if not sep or name not in STUDIES:
            parser.error(f"--study {item}: expected NAME=DIR, NAME one of "
                         f"{', '.join(STUDIES)}")
        studies[name] = folder
    stale = []
    for path in [Path(f) for f in args.files] or default_files():
        text = path.read_text()
        new = fill(text, args.reproduce, studies)
        if new != text:
            stale.append(str(path))
            if not args.check:
                path.write_text(new)
    verb = "would change" if args.check else "rewrote"
    for path in stale:
        print(f"{verb} {path}")
    return 1 if args.check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
