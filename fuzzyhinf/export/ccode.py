"""Standalone C99 code of a design's sampled-data controller (docs/equations.md §14, ``fuzzyhinf export c``).

The arithmetic is CasADi's code generation of
:class:`fuzzyhinf.controller_part.ControllerPart` — the one-period step with
its run-time adaptation flag, the control law and the approximators — so the
C code computes what the simulator's controller computes; the hand-written
part (``templates/controller.c.in``) only moves numbers in and out, checks
them for finiteness and holds the design's numbers as ``static const`` data.

The generated code is made clean under ``-std=c99 -Wall -Wextra -pedantic``
by :func:`silence_unused_parameters`, which adds ``(void)name;`` for every
parameter of every generated function (CasADi's evaluation functions take
``iw``, ``w`` and ``mem`` whether they use them or not).
"""
from __future__ import annotations

import re
from pathlib import Path

from ..design import Design, DesignError
from ..errors import OptionError
from .ctext import c_array, header_values, render, silence_unused_parameters, single_precision

__all__ = ["export_c", "check_prefix", "export_file_names", "generated_code", "controller_texts"]

#: A prefix CasADi accepts in its function names once ``_cg`` (and ``_plant_cg``) is appended
#: (``casadi::Function::check_name``: a letter, then letters and digits with single '_' between
#: them — no "__", no leading or trailing '_'), at most 63 characters.
PREFIX_PATTERN = re.compile(r"[A-Za-z][A-Za-z0-9]*(?:_[A-Za-z0-9]+)*")
PREFIX_MAX = 63
#: Identifiers a prefix must not be (C keywords and the names of the standard headers used).
RESERVED = frozenset("""auto break case char const continue default do double else enum extern float for goto
if inline int long register restrict return short signed sizeof static struct switch typedef union unsigned void
volatile while _Bool _Complex _Imaginary main casadi fmi2 math string stddef""".split())



def check_prefix(prefix: str) -> str:
    """The C identifier prefix of the exported names, checked.

    The names CasADi generates are ``PREFIX_cg_*`` (and ``PREFIX_plant_cg_*``
    with ``--with-plant``), so the prefix must satisfy CasADi's rule for
    function names (``casadi::Function::check_name``: it starts with a letter
    and has no two ``_`` in a row) once ``_cg`` is appended, as well as C's.

    Raises
    ------
    DesignError
        Field ``--prefix`` unless ``prefix`` is letters and digits, starting
        with a letter, with single ``_`` between them (no ``__``, no leading
        or trailing ``_``), at most 63 characters, and not a C keyword.
    """
    text = str(prefix)
    if not PREFIX_PATTERN.fullmatch(text) or len(text) > PREFIX_MAX or text in RESERVED:
        raise OptionError("--prefix", prefix, "a C identifier CasADi accepts: letters and digits, starting with a "
                          "letter, single '_' between them (no '__', no leading or trailing '_'), at most "
                          f"{PREFIX_MAX} characters, not a C keyword")
    return text


def generated_code(part, prefix: str, float32: bool = False) -> tuple[str, dict]:
    """CasADi's C code of the period step, the law and the approximators, named ``PREFIX_cg_*``.

    Returns
    -------
    code : str
        The generated C (no header, no export attributes), parameters silenced;
        with ``float32`` in single precision throughout (:func:`single_precision`).
    sizes : dict
        ``{"period"|"law"|"approx": (sz_arg, sz_res, sz_iw, sz_w)}``, each at least 1.
    """
    import casadi as ca
    functions = {"period": part.adaptive_period_step, "law": part.law, "approx": part.approximators}
    gen = ca.CodeGenerator(f"{prefix}_cg", {"with_header": False, "with_export": False, "verbose": False})
    sizes = {}
    for key, fn in functions.items():
        ins = fn.sx_in() if fn.is_a("SXFunction") else fn.mx_in()  # an SX call with SX symbols inlines
        named = ca.Function(f"{prefix}_cg_{key}", ins, fn.call(ins), fn.name_in(), fn.name_out())
        gen.add(named)
        sizes[key] = tuple(max(1, int(x)) for x in (named.sz_arg(), named.sz_res(), named.sz_iw(), named.sz_w()))
    code = silence_unused_parameters(gen.dump())
    return (single_precision(code) if float32 else code), sizes


def export_file_names(prefix: str, with_plant: bool = False) -> dict:
    """The files :func:`export_c` writes: key -> file name (the keys of its result)."""
    names = {"header": f"{prefix}.h", "source": f"{prefix}.c", "example": "example_main.c",
             "plant_header": f"{prefix}_plant.h", "plant_source": f"{prefix}_plant.c",
             "makefile": "Makefile", "readme": "README.md"}
    if with_plant:
        from .firmware import SIL_FILES
        names.update({key: name.replace("PREFIX", prefix) for key, name in SIL_FILES.items()})
    return names


def export_c(design: Design, directory, prefix: str = "fuzzyhinf_ctrl", sample_time: float | None = None,
             substeps: int | None = None, float32: bool = False, with_plant: bool = False,
             plant_cases=None) -> dict:
    """Write the design's sampled-data controller as standalone C99 (:ref:`§14 <eq-s14>`).

    Parameters
    ----------
    design : Design or path-like
    directory : path-like
        Output folder (created when missing).  The caller applies the output
        policy (the command line uses :class:`fuzzyhinf.files.OutputFolder`).
    prefix : str, default "fuzzyhinf_ctrl"
        C identifier prefix of every exported name and of the file names.
    sample_time : float, optional
        ``T_s``, s (default: the design's ``simulation.sampling.period``, else dt).
    substeps : int, optional
        RK4 steps per period (default ``T_s / dt``).
    float32 : bool, default False
        ``PREFIX_real`` is ``float`` instead of ``double``, and the generated
        arithmetic is single precision throughout (:func:`single_precision`).
    with_plant : bool, default False
        Also write the design's plant for software-in-the-loop tests
        (``PREFIX_plant.h/.c``), a closed-loop ``example_main.c`` that prints
        ``k,t,y,u`` per sample, and the Cortex-M4F firmware files with the
        Makefile targets ``cortex-m4`` and ``qemu``
        (:mod:`fuzzyhinf.export.firmware`).
    plant_cases : sequence of str, optional
        With ``with_plant``: the plant-side cases the plant file holds
        (:func:`fuzzyhinf.export.plantcode.plant_cases`; default those of A,
        B, C, F, H, I, J the design can run, see
        :func:`fuzzyhinf.export.firmware.left_out_cases`).

    Returns
    -------
    dict of str to Path
        ``"header"``, ``"source"``, ``"example"``, ``"plant_header"``,
        ``"plant_source"`` (the design's plant, case A, for the example: the
        exported plant of :mod:`fuzzyhinf.export.plantcode`), ``"makefile"``,
        ``"readme"`` (and with ``with_plant`` the keys of
        :data:`fuzzyhinf.export.firmware.SIL_FILES`).

    Raises
    ------
    OptionError
        A bad ``prefix``, ``sample_time`` or ``substeps``; ``--plant-cases``
        for a case that is not one of the plant's; ``--with-plant`` when the
        plant cannot be generated as C.
    DesignError
        A design whose controller cannot be exported (naming the field); ``plant.model``
        when the example's plant cannot be generated as C (without ``with_plant``).
    """
    from ..controller_part import ControllerPart
    from ..design import load_design
    from ..files import atomic_write_text
    design = design if isinstance(design, Design) else load_design(design)
    prefix = check_prefix(prefix)
    if plant_cases is not None and not with_plant:
        raise OptionError("--plant-cases", plant_cases, "--with-plant as well (the cases are those of the plant)")
    part = ControllerPart(design, sample_time=sample_time, substeps=substeps)
    if with_plant:
        from .firmware import sil_texts
        plant = sil_texts(part, prefix, float32, plant_cases)  # the plant first: its errors before any file
    else:
        plant = example_texts(part, prefix)
    texts = {**controller_texts(part, prefix, float32), **plant}
    folder = Path(directory)
    return {key: atomic_write_text(folder / name, texts[key])
            for key, name in export_file_names(prefix, with_plant).items()}


def _makefile_values(prefix: str, plant: str) -> dict:
    """Makefile and README values of an export without the plant (:func:`fuzzyhinf.export.firmware.makefile_values`
    gives those with it)."""
    rows = (f"| `{prefix}_plant.h`, `{prefix}_plant.c` | the design's plant (`{plant}`, case A) for the example: "
            f"a model of the plant, not part of the controller |\n"
            f"| `example_main.c` | a closed loop with the design's own plant (`{plant}`, case A), printing the "
            f"tracking error |\n| `Makefile` | `make` builds `./example`; `make lib{prefix}.so` a shared library |")
    return {"EXAMPLE_WHAT": "a closed loop with the design's plant",
            "EXAMPLE_OBJS": f"example_main.o {prefix}.o {prefix}_plant.o",
            "EXAMPLE_HEADERS": f"{prefix}.h {prefix}_plant.h", "RUN_ARGS": "", "SIL_RULES": "",
            "CLEAN_MORE": f" {prefix}_plant.o", "PHONY_MORE": "", "FILE_ROWS": rows}


def controller_texts(part, prefix: str, float32: bool = False) -> dict:
    """The controller's files' texts (``header``, ``source``, ``makefile``, ``readme``)."""
    values = controller_values(part, prefix, float32)
    return {"header": render("controller.h.in", values), "source": render("controller.c.in", values),
            "makefile": render("Makefile.in", values), "readme": render("README.md.in", values)}


def example_texts(part, prefix: str) -> dict:
    """``example_main.c`` and the plant it closes the loop with (case A, :func:`fuzzyhinf.export.plantcode.plant_texts`).

    Raises
    ------
    DesignError
        Field ``plant.model`` when the design's plant cannot be generated as C.
    """
    from .plantcode import plant_cases, plant_texts
    d = part.design
    try:
        cases, _ = plant_cases(d, part.sample_time / part.substeps, ["A"])
        texts = plant_texts(part, prefix, cases)
    except DesignError:
        raise
    except Exception as exc:  # noqa: BLE001 -- a plant of the user's own that CasADi cannot build
        reason = exc.expected if isinstance(exc, OptionError) else f"{type(exc).__name__}: {exc}"
        raise DesignError("plant.model", d.plant_model,
                          "a plant whose f and g are CasADi SX expressions: example_main.c closes the loop with it "
                          f"(building its C failed: {reason})") from None
    texts["example"] = render("example_main.c.in", header_values(part, prefix, False))
    return texts


def controller_values(part, prefix: str, float32: bool = False) -> dict:
    """The ``@KEY@`` values of the controller's files: :func:`header_values`, the generated code, the numbers."""
    values = header_values(part, prefix, float32)
    code, sizes = generated_code(part, prefix, float32)
    values.update({f"SZ_{label}": max(sizes["period"][i], 1) for i, label in enumerate(("ARG", "RES", "IW", "W"))})
    for key in ("law", "approx"):
        values.update({f"SZ_{label}_{key.upper()}": sizes[key][i] for i, label in enumerate(("ARG", "RES", "IW", "W"))})
    values.update({"GENERATED": code, "NQ": len(part.parameters), "QNAMES": ", ".join(part.parameter_names),
                   "Q": c_array(part.parameters, float32), "XC0": c_array(part.initial_state(), float32),
                   **_makefile_values(prefix, part.design.plant_model)})
    return values
