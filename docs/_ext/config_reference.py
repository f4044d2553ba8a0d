"""The configuration reference, generated from the ``Config`` dataclasses.

Walks :class:`chop_drake.configuration.Config` and every dataclass under
it (a field whose type is a dataclass, or an optional one, is a block of
its own), and lists each field with its type, its default and the comment
written above it in the source. The comments are the documentation of the
schema (the project writes one per field, not a docstring), so they are
read from the source with :mod:`tokenize`: the comment lines directly
above a field; a field with none shares the comment of the field above it
(``nu1`` and ``nu2``). Drake's ``SimulatorConfig`` (a pydrake struct, not a
dataclass) is listed from its ``__fields__`` with the project's defaults.

Sphinx runs :func:`write` when the build starts; the page
``reference/configuration.md`` includes what it writes, so the reference
cannot drift from the schema. ``tests/test_docs.py`` checks that every
field of the tree appears in it.
"""

import ast
import dataclasses
import inspect
import io
import textwrap
import tokenize
import types
import typing
from pathlib import Path

GENERATED = "configuration_fields.md"


def _blocks_of(tp):
    """The dataclass (or pydrake struct) types inside a field's type."""
    args = typing.get_args(tp) or (tp,)
    return [a for a in args
            if dataclasses.is_dataclass(a) or hasattr(a, "__fields__")]


def _field_names(cls):
    if dataclasses.is_dataclass(cls):
        return [f.name for f in dataclasses.fields(cls)]
    return [f.name for f in cls.__fields__]


def _field_types(cls):
    if dataclasses.is_dataclass(cls):
        return typing.get_type_hints(cls)
    return {f.name: f.type for f in cls.__fields__}


def walk(cls, prefix=""):
    """(dotted block path, block class) for ``cls`` and every block under
    it, depth first in field order."""
    out = [(prefix, cls)]
    types_ = _field_types(cls)
    for name in _field_names(cls):
        for sub in _blocks_of(types_[name]):
            out += walk(sub, f"{prefix}{name}.")
    return out


def field_comments(cls):
    """{field: its comment text} from the class's source: the fields'
    lines from :mod:`ast`, the comment lines from :mod:`tokenize`."""
    source = textwrap.dedent(inspect.getsource(cls))
    lines = source.splitlines()
    comment_only = {}
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            row = tok.start[0]
            if lines[row - 1].strip().startswith("#"):
                comment_only[row] = tok.string.lstrip("#").strip()
    body = ast.parse(source).body[0].body
    result, previous = {}, None
    for node in body:
        if not (isinstance(node, ast.AnnAssign)
                and isinstance(node.target, ast.Name)):
            continue
        name = node.target.id
        block, r = [], node.lineno - 1
        while r in comment_only:
            block.insert(0, comment_only[r])
            r -= 1
        if block:
            result[name] = " ".join(block)
        elif previous is not None and previous[1] == node.lineno - 1:
            result[name] = f"As for `{previous[0]}`."
        previous = (name, node.end_lineno)
    return result


def type_text(tp):
    """A field's type as a reader writes it in YAML terms."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        names = [type_text(a) for a in args if a is not type(None)]
        if type(None) in args:
            names.append("null")
        return " or ".join(names)
    if origin is list:
        return f"list[{', '.join(type_text(a) for a in typing.get_args(tp))}]"
    if dataclasses.is_dataclass(tp) or hasattr(tp, "__fields__"):
        return "block"
    return getattr(tp, "__name__", str(tp))


def _value_text(value):
    """A default as YAML flow text (floats in Python's shortest form, large
    and small ones in exponent form)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if value != 0.0 and not 1e-4 <= abs(value) < 1e5:
            mantissa, exponent = f"{value:.15e}".split("e")
            mantissa = mantissa.rstrip("0")
            if mantissa.endswith("."):
                mantissa += "0"
            if "." not in mantissa:
                mantissa += ".0"
            return f"{mantissa}e{int(exponent)}"
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value_text(v) for v in value) + "]"
    if isinstance(value, str):
        return value if value else "''"
    return str(value)


def _default_text(value):
    if dataclasses.is_dataclass(value) or hasattr(value, "__fields__"):
        return "(block below)"
    return _value_text(value)


def _escape(text):
    """Comment text made safe inside a Markdown table cell."""
    text = text.replace("``", "`")
    out, code = [], False
    for ch in text:
        if ch == "`":
            code = not code
        elif not code and ch in "*_|[]<>$\\":
            ch = "\\" + ch
        elif code and ch == "|":
            ch = "\\|"
        out.append(ch)
    return "".join(out)


def block_rows(cls, instance):
    """[(field, type, default, comment)] of one block."""
    comments = field_comments(cls) if dataclasses.is_dataclass(cls) else {}
    types_ = _field_types(cls)
    rows = []
    for name in _field_names(cls):
        default = getattr(instance, name)
        comment = comments.get(name, "")
        if not dataclasses.is_dataclass(cls):
            comment = comment or "Drake's `SimulatorConfig` field."
        rows.append((name, type_text(types_[name]), _default_text(default),
                     comment))
    return rows


def _instance(root, path, cls):
    """The default value of the block at ``path`` (a fresh default of its
    class when the block itself defaults to null)."""
    value = root
    for part in [p for p in path.split(".") if p]:
        value = getattr(value, part, None) if value is not None else None
    return value if value is not None else cls()


def reference_markdown(root_cls=None):
    """The reference as MyST Markdown: one section per block."""
    if root_cls is None:
        from chop_drake.configuration import Config

        root_cls = Config
    root = root_cls()
    parts = []
    for path, cls in walk(root_cls):
        title = f"`{path.rstrip('.')}`" if path else "The top level"
        doc = inspect.getdoc(cls) or ""
        if not dataclasses.is_dataclass(cls):
            doc = (f"Drake's `{cls.__name__}`, with the project's defaults "
                   "(see the `simulator` field above).")
        parts += [f"## {title}", "", _escape(" ".join(doc.split())), "",
                  "| field | type | default | meaning |",
                  "|---|---|---|---|"]
        for name, tp, default, comment in block_rows(
                cls, _instance(root, path, cls)):
            parts.append(f"| `{path}{name}` | {_escape(tp)} | "
                         f"`{default}` | {_escape(comment)} |")
        parts.append("")
    return "\n".join(parts)


def write(app=None, config=None):
    """Writes the reference into docs/_generated (Sphinx's config-inited
    handler, or a plain call)."""
    folder = Path(__file__).resolve().parent.parent / "_generated"
    folder.mkdir(exist_ok=True)
    text = reference_markdown()
    path = folder / GENERATED
    if not path.is_file() or path.read_text() != text:
        path.write_text(text)
    return path


def setup(app):
    app.connect("config-inited", write)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
