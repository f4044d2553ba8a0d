"""numba's ``njit`` with the project's settings.

Every numeric kernel of chop_drake (the robot models, the CHOC law, its
learners) is written once, as plain numpy/``math`` code in the subset numba
compiles, and decorated with :data:`njit`. Under ``NUMBA_DISABLE_JIT=1`` the
same functions run as Python (numba's own switch). :func:`python_function`
gives the Python version of one kernel whose calls to other kernels are
Python too: it runs on AutoDiffXd and symbolic scalars where a kernel is
written scalar-generic (``np.cos``, not ``math.cos``).

Compiled code is cached on disk (``cache=True``), so only the first run
after an install or an edit pays the compilation. numba checks the cache of
a kernel against its own source file only: a kernel that calls a kernel of
another module (the fused Scorbot law calls the law's and the model's)
would keep running the callee's old machine code after the callee's module
is edited. The cache therefore lives in a folder named after a hash of
the source of every module that defines kernels (:func:`cache_dir`): an
edit of any of them starts a fresh cache.
"""

import hashlib
import os
import pathlib
import types

import numba
from numba.core.registry import CPUDispatcher

_PACKAGE = pathlib.Path(__file__).resolve().parent


def cache_dir():
    """The folder of this source tree's compiled kernels: under
    NUMBA_CACHE_DIR if set, else the package's __pycache__ (or the user's
    cache folder when the package is read-only), then the hash of the
    modules that define kernels."""
    digest = hashlib.sha1()
    for path in sorted(_PACKAGE.rglob("*.py")):
        text = path.read_bytes()
        if b"@njit" in text:  # the modules that define kernels
            digest.update(path.relative_to(_PACKAGE).as_posix().encode())
            digest.update(text)
    base = os.environ.get("NUMBA_CACHE_DIR")
    if not base:
        base = _PACKAGE / "__pycache__"
        if not os.access(_PACKAGE, os.W_OK):
            base = pathlib.Path.home() / ".cache" / "chop_drake"
    return str(pathlib.Path(base) / "numba" / digest.hexdigest()[:16])


# Read when a kernel is decorated, hence before any kernel module runs.
numba.config.CACHE_DIR = cache_dir()


def _kernel_decorator(**options):
    """numba.njit(**options); under NUMBA_DISABLE_JIT numba returns the
    plain function, which is marked here as a kernel with ``py_func`` =
    itself, so that the code reading kernels (flops, codegen,
    :func:`python_function`) treats both runs alike."""
    decorate = numba.njit(**options)

    def wrap(func):
        kernel = decorate(func)
        if not isinstance(kernel, CPUDispatcher):
            kernel.py_func = kernel
            kernel.is_chop_kernel = True
        return kernel

    return wrap


def is_kernel(value):
    """Whether ``value`` is a kernel (compiled, or with the JIT off)."""
    return isinstance(value, CPUDispatcher) or getattr(
        value, "is_chop_kernel", False)


# The decorator of every kernel.
njit = _kernel_decorator(cache=True, nogil=True)
# The same for the small kernels called in inner loops: numba inlines them
# into their callers (a call that passes arrays costs as much as their
# arithmetic).
njit_inline = _kernel_decorator(cache=True, nogil=True, inline="always")
# For a kernel of long dot products: LLVM may reorder their sums (the only
# fast-math flag), which lets it vectorize them.
njit_sums = _kernel_decorator(cache=True, nogil=True, fastmath={"reassoc"})

_PYTHON = {}


def python_function(kernel):
    """``kernel`` as a Python function, the kernels it calls included."""
    if not isinstance(kernel, CPUDispatcher):
        return kernel  # already Python (or the JIT is off)
    key = id(kernel)
    if key in _PYTHON:
        return _PYTHON[key]
    f = kernel.py_func
    namespace = dict(f.__globals__)
    copy = types.FunctionType(
        f.__code__, namespace, f.__name__, f.__defaults__, f.__closure__
    )
    _PYTHON[key] = copy
    for name, value in f.__globals__.items():
        if isinstance(value, CPUDispatcher):
            namespace[name] = python_function(value)
    return copy
