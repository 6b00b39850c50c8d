"""Build an exported controller with the system's C compiler and call it from Python (ctypes).

Used by the tests, the benchmark and the FMU builder; handy for checking an
export by hand::

    from fuzzyhinf.export import export_c
    from fuzzyhinf.export.native import build_shared, CController
    export_c(design, "out")
    ctl = CController(build_shared("out"), "fuzzyhinf_ctrl")
    u, v = ctl.step(y, r)
"""
from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from ..engine.compiler import COMPILE_TIMEOUT, CompilerTimeout, find_compiler, run_compiler

__all__ = ["compile_c", "build_shared", "CController", "STRICT_FLAGS"]

#: The flags every exported file is checked with (spec: C99, warning-free).
STRICT_FLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic")


def compiler() -> str:
    """The C compiler of the engine (:func:`fuzzyhinf.engine.compiler.find_compiler`: ``$CC``, else
    ``gcc``, else ``cc``).

    Raises
    ------
    FileNotFoundError
        When there is none.
    """
    found = find_compiler()
    if found is None:
        raise FileNotFoundError("no C compiler found (set CC, or install gcc or cc)")
    return found


def compile_c(sources, output, *, shared: bool = True, flags=STRICT_FLAGS, include=(), cc: str | None = None,
              timeout: float = COMPILE_TIMEOUT) -> Path:
    """Compile ``sources`` into ``output`` (a shared library, or an executable); returns ``output``.

    The compiler (``cc``, default :func:`compiler`) runs through
    :func:`fuzzyhinf.engine.compiler.run_compiler`: its own process group, killed
    after ``timeout`` seconds (default the engine's
    :data:`~fuzzyhinf.engine.compiler.COMPILE_TIMEOUT`) or when Python stops,
    so it never outlives the caller.

    Raises
    ------
    RuntimeError
        With the compiler's messages when it fails (a warning fails too: ``-Werror``)
        or runs longer than ``timeout``.
    """
    cmd = [cc or compiler(), *flags, *(f"-I{p}" for p in include)]
    cmd += ["-fPIC", "-shared"] if shared else []
    cmd += ["-o", str(output), *map(str, sources), "-lm"]
    try:
        run = run_compiler(cmd, timeout=timeout)
    except CompilerTimeout:
        raise RuntimeError(f"{' '.join(cmd)} did not finish within {timeout:g} s (killed)") from None
    if run.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{run.stderr}")
    return Path(output)


def build_shared(directory, prefix: str = "fuzzyhinf_ctrl", flags=STRICT_FLAGS) -> Path:
    """``directory/libPREFIX.so`` from ``directory/PREFIX.c`` (the export of :func:`~fuzzyhinf.export.export_c`)."""
    folder = Path(directory)
    return compile_c([folder / f"{prefix}.c"], folder / f"lib{prefix}.so", flags=flags, include=[folder])


class CController:
    """An exported controller, loaded with ctypes; one ``PREFIX_state`` owned by this object.

    Parameters
    ----------
    library : path-like
        The shared library (:func:`build_shared`).
    prefix : str
    state_size : int
        ``PREFIX_NX`` (the length of ``x_c``).
    float32 : bool
        Whether the library was exported with ``float32`` (``PREFIX_real`` is float).
    """

    def __init__(self, library, prefix: str, state_size: int, float32: bool = False):
        self.lib = ctypes.CDLL(str(Path(library).resolve()))
        self.prefix, self.size = prefix, int(state_size)
        self.real = ctypes.c_float if float32 else ctypes.c_double
        f = self._fn
        self.state = ctypes.create_string_buffer(int(f("state_size", ctypes.c_size_t)()))
        dbl, ptr = ctypes.c_double, ctypes.POINTER(ctypes.c_double)
        self._step = f("step", ctypes.c_int, ctypes.c_void_p, dbl, ptr, ptr, ptr)
        self._output = f("output", ctypes.c_int, ctypes.c_void_p, dbl, ptr, ptr, ptr)
        self._fhat, self._ghat = f("fhat", dbl, ctypes.c_void_p), f("ghat", dbl, ctypes.c_void_p)
        f("init", None, ctypes.c_void_p)(self.state)

    def _fn(self, name, restype, *argtypes):
        fn = getattr(self.lib, f"{self.prefix}_{name}")
        fn.restype, fn.argtypes = restype, list(argtypes)
        return fn

    def step(self, y: float, r) -> tuple[int, float, float]:
        """``PREFIX_step``: ``(code, u, v)`` (u, v NaN when the code is negative)."""
        return self._call_io(self._step, y, r)

    def output(self, y: float, r) -> tuple[int, float, float]:
        """``PREFIX_output``: ``(code, u, v)`` of the next step, state unchanged."""
        return self._call_io(self._output, y, r)

    def _call_io(self, fn, y: float, r) -> tuple[int, float, float]:
        """``fn(state, y, r, &u, &v)`` of the C API: ``(code, u, v)``."""
        rr = np.ascontiguousarray(r, dtype=float)
        u, v = ctypes.c_double(np.nan), ctypes.c_double(np.nan)
        code = fn(self.state, float(y), rr.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                  ctypes.byref(u), ctypes.byref(v))
        return int(code), u.value, v.value

    def call(self, name: str, *args) -> None:
        """``PREFIX_name(state, *args)`` for the void functions (``init``, ``reset``, ``set_adaptation``)."""
        self._fn(name, None, ctypes.c_void_p, *[ctypes.c_int] * len(args))(self.state, *args)

    @property
    def xc(self) -> np.ndarray:
        """A copy of ``x_c`` (the struct's first member), as float64, shape (state_size,)."""
        return np.frombuffer(self.state, dtype=np.dtype(self.real), count=self.size).astype(float)

    def fhat(self) -> float:
        return float(self._fhat(self.state))

    def ghat(self) -> float:
        return float(self._ghat(self.state))
