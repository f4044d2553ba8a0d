"""The sampled design's cache: a :class:`~chop_drake.controllers.sampled.
design.SampledDesign` computed once per key, in this process and across
processes (:func:`cached`, on :func:`chop_drake.disk_cache.cached`)."""

import dataclasses

import numpy as np

from chop_drake import disk_cache
from chop_drake.controllers.sampled.design import SampledDesign


def cached(key, compute, files=()):
    """compute() once per key: in this process, and across processes
    through a JSON file (the design search costs about a second, which
    every ``chop-drake simulate`` of a zoh config paid at start-up). The
    file's name hashes the key, the package's source and ``files`` (the
    robot's model files), so a change to any of them designs anew."""
    return disk_cache.cached("sampled_designs", key, compute, files,
                             encode=_encode, decode=_decode)


def _decode(d):
    d["poses"] = [np.asarray(q, float) for q in d["poses"]]
    return SampledDesign(**d)


def _encode(design):
    d = dataclasses.asdict(design)
    d["poses"] = [list(map(float, q)) for q in design.poses]
    d["velocity"] = list(map(float, design.velocity))
    return d
