"""Docs that cannot rot.

- Every ```python block of README.md and docs/**/*.md runs as printed, in
  a temporary folder, the blocks of one page in order in one namespace; a
  block followed by an ```output block must print that output (doctest's
  ELLIPSIS and whitespace rules).
- The README's YAML scenario runs with the `chop-drake simulate` line
  printed under it.
- The configuration reference (docs/_ext/config_reference.py, what the
  docs build includes) lists every field of the Config dataclass tree,
  each with its comment.
- The pages' generated tables: every block name is known, the
  `reproduce-*` blocks have the structure that a fresh `chop-drake
  reproduce` gives them (the shared 2 s run of conftest.py: same rows,
  labels and columns, and the same cells where the horizon does not
  matter), and each study's block has the columns that study writes.
"""

import contextlib
import dataclasses
import doctest
import importlib.util
import io
import re
import shlex
import typing
from pathlib import Path

import pytest

from chop_drake.studies import docs_tables

ROOT = Path(__file__).resolve().parent.parent
FENCE = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```[ \t]*$", re.S | re.M)


def pages():
    return [ROOT / "README.md"] + sorted(
        p for p in (ROOT / "docs").rglob("*.md")
        if "_generated" not in p.parts)


def fenced_blocks(text):
    """[(language, code, line, output or None)] of a Markdown text; the
    output is the ```output block that directly follows a block."""
    found = [(m.group(1), m.group(2), text.count("\n", 0, m.start()) + 1,
              m.start(), m.end()) for m in FENCE.finditer(text)]
    blocks = []
    for k, (lang, code, line, _start, end) in enumerate(found):
        if lang == "output":
            continue
        output = None
        if k + 1 < len(found) and found[k + 1][0] == "output" and (
                text[end:found[k + 1][3]].strip() == ""):
            output = found[k + 1][1]
        blocks.append((lang, code, line, output))
    return blocks


def python_pages():
    return [p for p in pages()
            if any(b[0] == "python" for b in fenced_blocks(p.read_text()))]


def _name(path):
    return str(path.relative_to(ROOT))


@pytest.mark.parametrize("page", python_pages(), ids=_name)
def test_python_blocks_run_as_printed(page, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": "__main__"}
    checker = doctest.OutputChecker()
    flags = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
    for lang, code, line, output in fenced_blocks(page.read_text()):
        if lang != "python":
            continue
        where = f"{_name(page)}:{line}"
        stdout = io.StringIO()
        with contextlib.redirect_stdout(stdout):
            exec(compile(code, where, "exec"), namespace)
        if output is not None:
            assert checker.check_output(output, stdout.getvalue(), flags), (
                f"{where}: the block printed\n{stdout.getvalue()}\nbut the "
                f"page shows\n{output}")


def test_readme_yaml_scenario_runs_with_its_simulate_line(tmp_path,
                                                           monkeypatch):
    from chop_drake.cli import main

    text = (ROOT / "README.md").read_text()
    section = text.split("## A scenario in YAML", 1)[1].split("\n## ", 1)[0]
    blocks = fenced_blocks(section)
    yaml_text = next(code for lang, code, _, _ in blocks if lang == "yaml")
    line = next(
        cl for lang, code, _, _ in blocks if lang == "sh"
        for cl in code.splitlines() if cl.startswith("chop-drake simulate"))
    fname = yaml_text.split(":", 1)[0].lstrip("# ").strip()
    args = shlex.split(line)[1:]
    assert fname in args, (fname, line)
    monkeypatch.chdir(tmp_path)
    (tmp_path / fname).write_text(yaml_text)
    assert main(args) == 0
    out = tmp_path / args[args.index("--out") + 1]
    assert (out / "metrics.json").is_file() and (out / "log.npz").is_file()


def _config_reference():
    path = ROOT / "docs" / "_ext" / "config_reference.py"
    spec = importlib.util.spec_from_file_location("config_reference", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _every_field(cls, prefix=""):
    """Dotted names of every field under cls, walked independently of the
    generator: dataclass fields, and a pydrake struct's __fields__."""
    if dataclasses.is_dataclass(cls):
        hints = typing.get_type_hints(cls)
        names = [(f.name, hints[f.name]) for f in dataclasses.fields(cls)]
    else:
        names = [(f.name, f.type) for f in cls.__fields__]
    out = []
    for name, tp in names:
        out.append(prefix + name)
        for sub in typing.get_args(tp) or (tp,):
            if dataclasses.is_dataclass(sub) or hasattr(sub, "__fields__"):
                out += _every_field(sub, f"{prefix}{name}.")
    return out


def test_configuration_reference_lists_every_field_with_its_comment():
    from chop_drake.configuration import Config

    text = _config_reference().reference_markdown()
    rows = {}
    for line in text.splitlines():
        m = re.match(r"\| `([\w.]+)` \|.*\| (.*) \|$", line)
        if m:
            rows[m.group(1)] = m.group(2).strip()
    fields = _every_field(Config)
    assert len(fields) > 100, len(fields)
    missing = [f for f in fields if f not in rows]
    assert not missing, f"the configuration reference lacks {missing}"
    silent = [f for f in fields if not rows[f]]
    assert not silent, f"fields without a comment in the source: {silent}"


def test_every_generated_block_is_a_known_one():
    for page in pages():
        text = page.read_text()
        starts = re.findall(r"^<!-- generated: [\w-]+ -->$", text, re.M)
        ends = re.findall(r"^<!-- end generated -->$", text, re.M)
        assert len(starts) == len(ends), _name(page)
        # Raises on an unknown name; with no sources, changes nothing.
        assert docs_tables.fill(text) == text, _name(page)


def test_reproduce_blocks_have_the_structure_of_a_fresh_run(reproduce_2s):
    code, out = reproduce_2s
    assert code == 0
    seen = set()
    for page in pages():
        for name, body in docs_tables.blocks(page.read_text()).items():
            if name not in docs_tables.REPRODUCE:
                continue
            seen.add(name)
            fresh = docs_tables.reproduce_block(name, out)
            assert docs_tables.same_structure(
                docs_tables.structure(name, body),
                docs_tables.structure(name, fresh)), (
                f"{_name(page)}: block {name} is stale; regenerate it with "
                "python -m chop_drake.studies.docs_tables --reproduce DIR")
    assert seen == set(docs_tables.REPRODUCE), seen


def _study_headers():
    from chop_drake.analysis.windows import metric_windows
    from chop_drake.configuration import Config
    from chop_drake.studies import (
        ablation,
        adaptation,
        arms,
        drop_in,
        hinf,
        soak,
    )
    from chop_drake.studies import sweep as sweep_study

    c = Config()
    windows = [[w["t0"], w["t1"]] for w in metric_windows(c)]
    tables = {
        "arms": arms.arms_table([], "."),
        "adaptation": adaptation.adaptation_table([], "."),
        "hinf": hinf.hinf_table([]),
        "faults": soak.fault_table([]),
        "sweep": sweep_study.format_table([], windows, c.steady_windows),
        "ablate": ablation.format_table([]),
        "drop-in": drop_in.drop_in_table({}),
    }
    return {k: docs_tables.table_rows(v)[0] for k, v in tables.items()}


def test_count_cells_agree_within_their_tolerance_only():
    """The reproduce-sampled block's flop counts may differ between
    machines by up to COUNT_TOLERANCE; a larger change, a count that
    became "-", or a changed Theta scale is stale."""
    head = ("| run | Theta scale | flops per step | Cortex-M4F estimate (us) |"
            "\n|---|---|---|---|\n")

    def block(scale, flops, us):
        return docs_tables.structure(
            "reproduce-sampled", head + f"| zoh | {scale} | {flops} | {us} |")

    doc = block("0.379", "26,967", "642")
    assert docs_tables.same_structure(doc, block("0.379", "30,063", "716"))
    assert not docs_tables.same_structure(doc, block("0.379", "40,000",
                                                     "952"))
    assert not docs_tables.same_structure(doc, block("0.379", "-", "642"))
    assert not docs_tables.same_structure(doc, block("0.380", "26,967",
                                                     "642"))


def test_study_blocks_have_the_columns_their_study_writes():
    headers = _study_headers()
    for page in pages():
        for name, body in docs_tables.blocks(page.read_text()).items():
            if name in headers:
                assert docs_tables.table_rows(body)[0] == headers[name], (
                    f"{_name(page)}: block {name}'s columns are not those "
                    f"of the study's table; regenerate it with --study "
                    f"{name}=DIR")


# Built from parts, so that this file does not contain them itself.
FORBIDDEN = ("../" + "shared", "/" + "work/", "NOTES" + " item",
             "NOTES" + ".md")
TEXT_SUFFIXES = {".py", ".md", ".yaml", ".yml", ".urdf", ".sdf", ".txt",
                 ".c", ".h", ".S", ".ld", ".toml", ".cfg", ".json"}


def _repository_texts():
    roots = [ROOT / "chop_drake", ROOT / "docs", ROOT / "models",
             ROOT / "tests"]
    files = [ROOT / "README.md"]
    for root in roots:
        files += [p for p in root.rglob("*")
                  if p.is_file() and p.suffix in TEXT_SUFFIXES
                  and not {"__pycache__", "_generated"} & set(p.parts)]
    return files


def test_no_file_refers_outside_the_repository():
    hits = []
    for path in _repository_texts():
        text = path.read_text(errors="replace")
        for word in FORBIDDEN:
            if word in text:
                line = text.count("\n", 0, text.index(word)) + 1
                hits.append(f"{_name(path)}:{line}: {word!r}")
    assert not hits, "\n".join(hits)
