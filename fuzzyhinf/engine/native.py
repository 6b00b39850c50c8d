"""The compiled engine: one driver library, one model library per closed-loop structure.

The *driver* (``driver.c``) is compiled once per machine and kept in the
library cache (:mod:`fuzzyhinf.engine.libcache`); it links NumPy's random
distributions when they are there (``numpy/random/lib/libnpyrandom.a``), so
that batch threads draw noise and arrivals with NumPy's own C functions.
A *model library* holds the C of one closed-loop structure
(:func:`fuzzyhinf.engine.cstep.model_source`), scalar and, when a batch asks
for them, lane functions; it is compiled on first use and cached by the
SHA-256 of its source.  The two meet through the interface of
:mod:`fuzzyhinf.engine.abi`: the model library's ``fzh_model_descriptor()`` and
the driver's entry points, each of which takes one struct (``fzh_job``; its
ctypes class :class:`Job` is generated from the same table as the C).
"""
from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from ..memo import LRU
from . import abi
from .compiler import DEFAULT_OPTIMIZATION_FLAGS
from .libcache import compiled_library, load_library

__all__ = ["Job", "ModelDescriptor", "driver", "load_model", "compile_model", "ptr", "i64", "address", "numpy_random_library",
           "DRIVER_SOURCE", "MODEL_FLAGS"]

DRIVER_SOURCE = Path(__file__).with_name("driver.c")

#: Optimisation flags of the model libraries (a structure's stage and step): no FMA contraction (the
#: numbers equal the virtual machine's), code for the host CPU, calls between the generated functions
#: not through the PLT, and no straight-line (SLP) vectorisation, which packs the stage's scalar
#: arithmetic into vector registers at a loss (benchmarks/bench_compile_variants.py measures each flag;
#: docs/performance.md, the last table).
MODEL_FLAGS = ("-O3", "-fno-tree-slp-vectorize", "-ffp-contract=off", "-fno-semantic-interposition", "-march=native")

#: The ``fzh_job`` of the interface (:mod:`fuzzyhinf.engine.abi`): every pointer a ``c_void_p`` (an address).
Job = abi.ctypes_struct("fzh_job", "Job")
#: The ``fzh_model`` of the interface: the sizes, then the function pointers.
ModelDescriptor = abi.ctypes_struct("fzh_model", "ModelDescriptor")

_VP = ctypes.c_void_p


def ptr(a: np.ndarray | None) -> int | None:
    """The address of a C-contiguous float64 array (None: NULL)."""
    if a is None:
        return None
    if a.dtype != np.float64 or not a.flags.c_contiguous:
        raise TypeError(f"internal: expected a C-contiguous float64 array, got {a.dtype} {a.flags}")
    return a.ctypes.data


def i64(a: np.ndarray | None) -> int | None:
    """The address of a C-contiguous int64 array (None: NULL)."""
    if a is None:
        return None
    if a.dtype != np.int64 or not a.flags.c_contiguous:
        raise TypeError(f"internal: expected a C-contiguous int64 array, got {a.dtype} {a.flags}")
    return a.ctypes.data


_ADDRESSABLE = (np.dtype(np.float64), np.dtype(np.int64), np.dtype(np.intc))


def address(a: np.ndarray) -> int:
    """The address of a C-contiguous float64, int64 or C-int array (what a ``c_void_p`` field takes)."""
    if a.dtype not in _ADDRESSABLE or not a.flags.c_contiguous:
        raise TypeError(f"internal: expected a C-contiguous float64, int64 or int array, got {a.dtype} {a.flags}")
    return a.ctypes.data


def numpy_random_library() -> Path | None:
    """NumPy's static library of its random distributions (``numpy/random/lib/libnpyrandom.a``), or None."""
    path = Path(np.__file__).resolve().parent / "random" / "lib" / "libnpyrandom.a"
    return path if path.is_file() else None


def _source(path: Path) -> bytes:
    """A C source of the engine with the interface's header (:func:`fuzzyhinf.engine.abi.header`) put in
    at its ``/* @ABI@ */`` mark."""
    return path.read_text().replace("/* @ABI@ */", abi.header()).encode()


#: The driver library per compiler and cache folder (loaded once per process).
_DRIVERS = LRU(4)


def driver(compiler: str, cache=None):
    """The driver library (compiled on first use, then from the cache), with its C signatures.

    Linked with NumPy's random distributions when they link here (then its
    ``fzh_draws()`` is 1), else without them.
    """
    return _DRIVERS.get((compiler, str(cache)), lambda: _load_driver(compiler, cache))


def _load_driver(compiler: str, cache):
    source = _source(DRIVER_SOURCE)
    random_lib = numpy_random_library()
    lib = None
    if random_lib is not None:
        try:  # NumPy's version is in the source: a new NumPy gets a new library
            with_random = (f"#define FZH_NPYRANDOM 1\n/* numpy {np.__version__} */\n").encode() + source
            lib = compiled_library(with_random, compiler, DEFAULT_OPTIMIZATION_FLAGS, cache, prefix="fzh_driver",
                                   libraries=(random_lib,))
        except RuntimeError:  # it does not link here: batches get their draws from Python
            lib = None
    if lib is None:
        lib = compiled_library(source, compiler, DEFAULT_OPTIMIZATION_FLAGS, cache, prefix="fzh_driver")
    handle = lib.handle
    handle.fzh_run.restype = ctypes.c_int
    handle.fzh_run.argtypes = [ctypes.POINTER(Job)]
    handle.fzh_draws.restype = ctypes.c_int
    handle.fzh_signals_at.restype = ctypes.c_int
    handle.fzh_signals_at.argtypes = [_VP, ctypes.c_longlong, _VP, _VP, _VP, _VP, _VP]
    handle.fzh_reference_grid.restype = ctypes.c_int
    handle.fzh_reference_grid.argtypes = [_VP, ctypes.c_longlong, ctypes.c_double, ctypes.c_double, _VP, _VP]
    handle.fzh_grid_metrics.restype = ctypes.c_int
    handle.fzh_grid_metrics.argtypes = [ctypes.c_longlong, ctypes.c_longlong, ctypes.c_double] + [_VP] * 7
    return handle


def compile_model(source: str, compiler: str, cache=None, flags=MODEL_FLAGS):
    """A model library compiled from ``source`` (or taken from the cache); ``(CompiledLibrary, descriptor)``."""
    lib = compiled_library(source.encode(), compiler, tuple(flags), cache, prefix="fzh_model")
    return lib, _descriptor(lib.handle)


def load_model(path) -> tuple:
    """A model library of the cache by its path (checked as :func:`~fuzzyhinf.engine.libcache.load_library`)."""
    handle = load_library(path)
    return handle, _descriptor(handle)


def _descriptor(handle) -> int:
    """The address of the library's ``fzh_model``."""
    fn = handle.fzh_model_descriptor
    fn.restype = ctypes.c_void_p
    fn.argtypes = []
    return fn()


def sizes(descriptor: int) -> ModelDescriptor:
    """The size fields of a model descriptor (a copy)."""
    return ModelDescriptor.from_address(descriptor)
