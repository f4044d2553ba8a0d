"""Results computed once per key, kept in this process and across
processes as JSON files (:func:`cached`).

A file's name hashes its key, the package's source and the files the
result depends on (a robot's model files), so a change to any of them
computes anew. The files live beside the compiled kernels' cache (see
:func:`chop_drake.jit.cache_dir`), one folder per kind of result. What
uses it: the sampled design's search (about a second per zoh config) and
the flop count of the sampled step (about 0.2 s), which every
``chop-drake simulate`` of a zoh config would otherwise pay.
"""

import hashlib
import json
import pathlib

from chop_drake import jit
from chop_drake.atomic import atomic_write

_MEMORY = {}
_PACKAGE = pathlib.Path(__file__).resolve().parent  # chop_drake/


def cached(kind, key, compute, files=(), encode=None, decode=None):
    """compute() once per (kind, key), in this process and on disk.

    Args:
        kind: the folder's name (one per kind of result).
        key: a string that determines the result.
        compute: makes the result when neither cache has it.
        files: paths whose contents the result also depends on.
        encode, decode: the result to a JSON-able value and back (the
            identity by default); a file that does not decode (absent,
            unreadable, from another layout) computes anew.
    """
    if (kind, key) in _MEMORY:
        return _MEMORY[kind, key]
    path = _file(kind, key, files)
    value = _read(path, decode)
    if value is None:
        value = compute()
        _write(path, value if encode is None else encode(value))
    _MEMORY[kind, key] = value
    return value


def _file(kind, key, files):
    digest = hashlib.sha1(key.encode())
    for path in sorted(_PACKAGE.rglob("*.py")):
        digest.update(path.read_bytes())
    for path in files:
        path = pathlib.Path(path)
        if path.is_file():
            digest.update(path.read_bytes())
    folder = pathlib.Path(jit.cache_dir()).parent.parent / kind
    return folder / f"{digest.hexdigest()[:20]}.json"


def _read(path, decode):
    try:
        value = json.loads(path.read_text())
        return value if decode is None else decode(value)
    except (OSError, ValueError, TypeError, KeyError):
        return None  # absent or unreadable: compute anew


def _write(path, value):
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, json.dumps(value))
    except OSError:
        pass  # a read-only cache: the result is only kept in memory
