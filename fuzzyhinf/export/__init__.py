"""A design's controller outside Python (docs/equations.md §14): standalone C99 and an FMI 2.0 Co-Simulation FMU.

:func:`export_c` writes ``PREFIX.h``, ``PREFIX.c``, ``example_main.c``, a
``Makefile`` and a ``README.md`` (with ``with_plant=True`` also the plant for
software-in-the-loop tests and a Cortex-M4F firmware run under QEMU,
:mod:`fuzzyhinf.export.firmware`); :func:`export_fmu` writes ``NAME.fmu``.
Both generate the arithmetic with CasADi from
:class:`fuzzyhinf.controller_part.ControllerPart`, the expressions the
simulator integrates.  CasADi is imported when a function runs, not here.
"""
from __future__ import annotations

from .ccode import export_c
from .fmu import export_fmu

__all__ = ["export_c", "export_fmu"]
