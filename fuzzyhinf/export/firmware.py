"""The exported controller in a software-in-the-loop closed loop, on the host and on a Cortex-M4F under QEMU.

``fuzzyhinf export c DESIGN -o DIR --with-plant`` writes, besides the
controller (:mod:`fuzzyhinf.export.ccode`):

- ``PREFIX_plant.h/.c``: the design's plant with its case blocks
  (:mod:`fuzzyhinf.export.plantcode`);
- ``example_main.c``: the closed loop, one line ``k,t,y,u`` per sample, for
  the host (``make example``) and the firmware (``make cortex-m4``);
- ``sil_io.h/.c``: exact number printing without printf or a heap;
- ``startup_mps2_an386.c``, ``mps2_an386.ld``: start-up and linker script
  of the firmware for QEMU's ``mps2-an386`` board (Cortex-M4F), semihosting;
- the ``Makefile`` with the targets ``example``, ``cortex-m4`` and ``qemu``.

The firmware is built with Debian's ``gcc-arm-none-eabi`` and
``libnewlib-arm-none-eabi`` (:data:`M4_ARCH`, newlib-nano, ``-nostartfiles``,
no heap) and runs under ``qemu-system-arm -M mps2-an386 -semihosting``.  The
helpers below run ``make``, QEMU and the ARM binutils through
:func:`fuzzyhinf.engine.compiler.run_compiler` with a timeout, so none of them
outlives its caller.
"""
from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np

from ..design import DesignError
from ..errors import OptionError

__all__ = ["SIL_FILES", "M4_ARCH", "sil_texts", "left_out_cases", "missing_tools", "run_tool", "make", "qemu_command",
           "run_firmware", "run_host", "instructions", "worst_stack"]

#: The files ``--with-plant`` adds or replaces: key -> name ("PREFIX" replaced by the prefix).
SIL_FILES = {"plant_header": "PREFIX_plant.h", "plant_source": "PREFIX_plant.c", "example": "example_main.c",
             "sil_io_header": "sil_io.h", "sil_io_source": "sil_io.c", "startup": "startup_mps2_an386.c",
             "linker": "mps2_an386.ld", "makefile": "Makefile", "readme": "README.md"}

#: The Cortex-M4F code generation flags of the firmware (single-precision FPU, hard-float ABI).
M4_ARCH = ("-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard")

#: The firmware's stack, bytes (a fixed region after .bss; see mps2_an386.ld).
STACK_BYTES = 32768

#: The programs the firmware needs and the Debian packages that hold them.
FIRMWARE_TOOLS = {"arm-none-eabi-gcc": "gcc-arm-none-eabi", "arm-none-eabi-size": "binutils-arm-none-eabi",
                  "qemu-system-arm": "qemu-system-arm"}

#: QEMU's board and options of ``make qemu``: no serial port, no monitor; the semihosting console is the
#: character device ``console`` on stdout (without one QEMU writes it to stderr).
QEMU_MACHINE = ("-M", "mps2-an386", "-nographic", "-monitor", "none", "-serial", "none",
                "-chardev", "stdio,id=console,signal=off")

#: One tick of the firmware's clock (sil_clock: the CMSDK timer of the MPS2 board at 25 MHz), ns.
TICK_NS = 40.0


def sil_texts(part, prefix: str, float32: bool, plant_cases=None) -> dict:
    """The texts of the files of :data:`SIL_FILES` for a controller part.

    Raises
    ------
    OptionError
        ``--plant-cases`` (a case the plant cannot hold), ``--with-plant``
        (a plant whose expressions cannot be generated as C).
    """
    from .ctext import header_values, render
    from .plantcode import case_list, sample_count
    from .plantcode import plant_cases as select
    step = part.sample_time / part.substeps
    cases, skipped = select(part.design, step, plant_cases)
    texts = _generated_plant(part, prefix, cases)
    values = {**header_values(part, prefix, float32), **makefile_values(prefix, sample_count(part)),
              "SAMPLES": sample_count(part), "STACK": STACK_BYTES, "CASE_LIST": case_list(cases),
              "SKIPPED": skipped_text(skipped)}
    values["SIL_RULES"] = render("Makefile_sil.in", values)
    texts.update({"example": render("sil_main.c.in", values), "sil_io_header": render("sil_io.h.in", values),
                  "sil_io_source": render("sil_io.c.in", values), "startup": render("startup_mps2_an386.c.in", values),
                  "linker": render("mps2_an386.ld.in", values), "makefile": render("Makefile.in", values),
                  "readme": render("README.md.in", values) + render("README_sil.md.in", values)})
    return texts


def _generated_plant(part, prefix: str, cases: list) -> dict:
    """:func:`fuzzyhinf.export.plantcode.plant_texts`, its failures as an OptionError on ``--with-plant``."""
    from .plantcode import plant_texts
    try:
        return plant_texts(part, prefix, cases)
    except (DesignError, OptionError):
        raise
    except Exception as exc:  # noqa: BLE001 -- a plant of the user's own: any failure to build it as SX
        raise OptionError("--with-plant", part.design.plant_model,
                          "a plant whose f and g are CasADi SX expressions that CasADi can write as C "
                          f"(building the plant's C failed: {type(exc).__name__}: {exc})") from None


def makefile_values(prefix: str, samples: int) -> dict:
    """The ``@KEY@`` values of ``Makefile.in`` with the software-in-the-loop targets."""
    headers = f"{prefix}.h {prefix}_plant.h sil_io.h"
    rows = (f"| `example_main.c` | the software-in-the-loop closed loop, host and firmware (below) |\n"
            f"| `Makefile` | `make` builds `./example`; `make cortex-m4` and `make qemu` the firmware (below); "
            f"`make lib{prefix}.so` a shared library |")
    return {"FILE_ROWS": rows, "EXAMPLE_WHAT": "the closed loop with the design's plant, k,t,y,u per sample",
            "EXAMPLE_OBJS": f"example_main.o {prefix}.o {prefix}_plant.o sil_io.o", "EXAMPLE_HEADERS": headers,
            "RUN_ARGS": " $(CASE) $(STEPS)", "CLEAN_MORE": f" {prefix}_plant.o sil_io.o firmware.elf\n\trm -rf m4",
            "PHONY_MORE": " cortex-m4 qemu", "SAMPLES": samples}


def skipped_text(skipped: dict) -> str:
    """The README's note on the default cases the plant does not hold (empty when none)."""
    if not skipped:
        return ""
    items = "; ".join(f"{letter}: {why}" for letter, why in skipped.items())
    return f"\nLeft out of the default cases (this design cannot run them): {items}.\n"


def left_out_cases(design, sample_time: float | None = None, substeps: int | None = None) -> dict:
    """The default plant cases (A, B, C, F, H, I, J) a design cannot run: letter -> why.

    What ``export c --with-plant`` without ``--plant-cases`` leaves out, e.g.
    case I for a plant with m = 0 (the play operator needs the input rate)
    or case H for a design without a ``cases.saturation`` section.  The
    sample time and substeps are as :class:`~fuzzyhinf.controller_part.ControllerPart`
    takes them (case J's delay must be a whole number of plant steps).
    """
    from ..controller_part import substep_count
    from .plantcode import plant_cases
    ts = float(sample_time if sample_time is not None else (getattr(design, "sample_period", None) or design.dt))
    return plant_cases(design, ts / substep_count(design, ts, substeps))[1]


# -- running the tools -------------------------------------------------------------------------

def missing_tools() -> list:
    """The programs of :data:`FIRMWARE_TOOLS` not on the PATH, as ``"program (Debian package)"``."""
    return [f"{tool} ({package})" for tool, package in FIRMWARE_TOOLS.items() if shutil.which(tool) is None]


def run_tool(command, cwd=None, timeout: float = 600.0):
    """Run ``command`` through :func:`fuzzyhinf.engine.compiler.run_compiler` (own process group, killed on timeout).

    Returns
    -------
    subprocess.CompletedProcess
        stdout and stderr as text.

    Raises
    ------
    subprocess.TimeoutExpired
        After ``timeout`` s (the process group is killed first).
    """
    from ..engine.compiler import run_compiler
    return run_compiler([str(c) for c in command], cwd=cwd, timeout=timeout)


def make(folder, target: str, *variables: str, timeout: float = 900.0):
    """``make -s -C folder target VAR=value ...``; RuntimeError with make's messages when it fails."""
    run = run_tool(["make", "-s", "--no-print-directory", "-C", str(folder), target, *variables], timeout=timeout)
    if run.returncode != 0:
        raise RuntimeError(f"make {target} in {folder} failed ({run.returncode}):\n{run.stdout}\n{run.stderr}")
    return run


def qemu_command(folder, case: str = "A", steps: int | None = None, count: bool = False,
                 icount_shift: int | None = None) -> list:
    """The ``qemu-system-arm`` command of ``make qemu`` (with ``-icount shift=S`` for instruction counts)."""
    elf = Path(folder) / "firmware.elf"
    args = ["firmware.elf", case] + ([str(int(steps))] if steps is not None else []) + (["count"] if count else [])
    if count and steps is None:
        raise ValueError("count needs steps")
    icount = ["-icount", f"shift={int(icount_shift)},align=off,sleep=off"] if icount_shift is not None else []
    semihosting = "enable=on,target=native,chardev=console," + ",".join(f"arg={a}" for a in args)
    return ["qemu-system-arm", *QEMU_MACHINE, *icount, "-semihosting-config", semihosting, "-kernel", str(elf)]


def run_firmware(folder, case: str = "A", steps: int | None = None, count: bool = False,
                 icount_shift: int | None = None, timeout: float = 600.0):
    """Run ``DIR/firmware.elf`` under QEMU: ``(status, table)``, ``table`` as :func:`read_table` gives it."""
    run = run_tool(qemu_command(folder, case, steps, count, icount_shift), timeout=timeout)
    return run.returncode, read_table(run.stdout)


def run_host(folder, case: str = "A", steps: int | None = None, timeout: float = 600.0):
    """Run the host closed loop ``DIR/example``: ``(status, table)``."""
    args = [str(Path(folder) / "example"), case] + ([str(int(steps))] if steps is not None else [])
    run = run_tool(args, timeout=timeout)
    return run.returncode, read_table(run.stdout)


def read_table(text: str) -> dict:
    """The columns of the closed loop's output ``k,t,y,u[,ticks]``: name -> ndarray; ``"#"`` lines as ``notes``.

    The numbers are read back exactly (they are printed with 17 significant digits).
    """
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    header = next((line for line in lines if line.startswith("k,")), None)
    notes = [line for line in lines if line.startswith("#")]
    if header is None:
        return {"notes": notes}
    names = header.split(",")
    rows = [line.split(",") for line in lines if line[:1].isdigit()]
    table = {name: np.array([float(r[i]) for r in rows]) for i, name in enumerate(names)}
    table["k"] = table["k"].astype(int)
    table["notes"] = notes
    return table


def instructions(ticks, icount_shift: int) -> np.ndarray:
    """Instruction counts from firmware clock ticks under ``-icount shift=S``: ticks × 40 ns / 2^S ns."""
    return np.asarray(ticks, float) * TICK_NS / float(2 ** int(icount_shift))


# -- the stack ---------------------------------------------------------------------------------

_CI_NODE = re.compile(r'node: \{ title: "([^"]+)" label: "([^"]*)"')
_CI_EDGE = re.compile(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"')
_CI_BYTES = re.compile(r"\\n(\d+) bytes \((static|dynamic|bounded)")


def call_graph(folder) -> tuple[dict, dict]:
    """Frames and calls of the firmware's functions from GCC's ``m4/*.ci`` (``-fcallgraph-info=su``).

    Returns
    -------
    frames : dict of str to (int or None, str)
        Function -> (stack frame in bytes, ``"static"``/``"dynamic"``/``"bounded"``); ``(None, "")`` for
        functions without GCC's information (library routines: soft-float, libm, memcpy).
    calls : dict of str to set of str
        Function -> the functions it calls.
    """
    frames, calls = {}, {}
    for path in sorted((Path(folder) / "m4").glob("*.ci")):
        text = path.read_text(encoding="utf-8", errors="replace")
        for title, label in _CI_NODE.findall(text):
            found = _CI_BYTES.search(label)
            if found or title not in frames:
                frames[title] = (int(found.group(1)), found.group(2)) if found else (None, "")
        for source, target in _CI_EDGE.findall(text):
            calls.setdefault(source, set()).add(target)
    return frames, calls


def worst_stack(folder, root: str) -> tuple[int, list, list]:
    """The deepest stack of ``root`` and what it calls: the largest sum of frames along a call path.

    Parameters
    ----------
    folder : path-like
        An export built with ``make cortex-m4`` (its ``m4/*.ci`` files).
    root : str
        A function name (``"main"``, ``"PREFIX_step"``).

    Returns
    -------
    bytes : int
        Frames of the functions compiled here (library routines count 0: they are listed).
    path : list of str
        The deepest call path, from ``root``.
    unknown : list of str
        Functions on any path from ``root`` without a frame size (library routines), sorted.

    Raises
    ------
    ValueError
        ``root`` unknown, recursion, or a function with a dynamic stack.
    """
    frames, calls = call_graph(folder)
    if root not in frames:
        raise ValueError(f"{root!r} is not in the call graph of {folder}")
    best, unknown = {}, set()

    def deepest(name, active):
        if name in active:
            raise ValueError(f"recursion through {name}: no bounded stack")
        if name not in best:
            size, kind = frames.get(name, (None, ""))
            if kind == "dynamic":
                raise ValueError(f"{name} has a dynamic stack frame")
            if size is None:
                unknown.add(name.split(":")[-1])
            below = [deepest(callee, active | {name}) for callee in sorted(calls.get(name, ()))]
            depth, path = max(below, default=(0, []), key=lambda item: item[0])
            best[name] = ((size or 0) + depth, [name.split(":")[-1]] + path)
        return best[name]

    total, path = deepest(root, frozenset())
    return total, path, sorted(unknown)
