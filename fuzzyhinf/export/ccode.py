"""Standalone C99 code of a design's sampled-data controller (spec §14, ``fuzzyhinf export c``).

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

import numpy as np

from ..design import Design, DesignError
from ..errors import OptionError

TEMPLATES = Path(__file__).with_name("templates")
PREFIX_PATTERN = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,62}")
#: Identifiers a prefix must not be (C keywords and the names of the standard headers used).
RESERVED = frozenset("""auto break case char const continue default do double else enum extern float for goto
if inline int long register restrict return short signed sizeof static struct switch typedef union unsigned void
volatile while _Bool _Complex _Imaginary main casadi fmi2 math string stddef""".split())

_FUNCTION_LINE = re.compile(r"^(?:static )?(?:const )?[A-Za-z_][A-Za-z0-9_]*\*? \*?([A-Za-z_][A-Za-z0-9_]*)\((.*)\) ?\{$")


def check_prefix(prefix: str) -> str:
    """The C identifier prefix of the exported names, checked.

    Raises
    ------
    DesignError
        Field ``--prefix`` unless ``prefix`` is a C identifier (letters,
        digits, ``_``; not starting with a digit; at most 63 characters) other
        than a keyword, and does not start with ``__`` or ``_`` + capital
        (reserved in C).
    """
    text = str(prefix)
    if (not PREFIX_PATTERN.fullmatch(text) or text in RESERVED or text.startswith("__")
            or re.match(r"_[A-Z]", text)):
        raise OptionError("--prefix", prefix, "a C identifier: letters, digits and '_', not starting with a digit "
                          "or a reserved '__'/'_X', at most 63 characters, not a C keyword")
    return text


def render(name: str, values: dict) -> str:
    """``templates/name`` with every ``@KEY@`` replaced by ``values["KEY"]`` (all must be given)."""
    text = (TEMPLATES / name).read_text(encoding="utf-8")

    def lookup(match):
        return str(values[match.group(1)])
    return re.sub(r"@([A-Z][A-Z0-9_]*)@", lookup, text)


def silence_unused_parameters(code: str) -> str:
    """Add ``(void)p;`` at the top of each generated function for each of its parameters ``p``.

    Parameters
    ----------
    code : str
        CasADi-generated C; a function definition is one line ending in ``{``.

    Returns
    -------
    str
        The same code, which ``-Wunused-parameter`` no longer flags.
    """
    out = []
    for line in code.splitlines():
        out.append(line)
        match = _FUNCTION_LINE.match(line)
        if not match or match.group(2).strip() in ("", "void"):
            continue
        names = [re.findall(r"[A-Za-z_][A-Za-z0-9_]*", p)[-1] for p in match.group(2).split(",")]
        out.append("  " + " ".join(f"(void){p};" for p in names))
    return "\n".join(out) + "\n"


def c_number(value: float, float32: bool = False) -> str:
    """A C literal that reads back as ``value`` exactly (Python's shortest round-trip ``repr``; ``f`` for float)."""
    value = float(value)
    if not np.isfinite(value):
        raise DesignError("design", value, "finite controller numbers")
    text = repr(value)
    if "e" not in text and "." not in text:
        text += ".0"
    return text + ("f" if float32 else "")


def c_array(values, float32: bool = False, per_line: int = 4) -> str:
    """The entries of an initialiser list, ``per_line`` to a line."""
    items = [c_number(v, float32) for v in np.asarray(values, float).ravel()]
    lines = [", ".join(items[i:i + per_line]) for i in range(0, len(items), per_line)]
    return ",\n".join("    " + line for line in lines)


def generated_code(part, prefix: str) -> tuple[str, dict]:
    """CasADi's C code of the period step, the law and the approximators, named ``PREFIX_cg_*``.

    Returns
    -------
    code : str
        The generated C (no header, no export attributes), parameters silenced.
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
    return silence_unused_parameters(gen.dump()), sizes


def plant_period_function(part):
    """``(xp, v) -> xp_next``: the design's plant over one sample period, as a casadi Function.

    ``xp = (x, ū)``: the plant state and the plant's copy of the input chain,
    integrated with :meth:`fuzzyhinf.plants.Plant.dynamics` (no disturbance:
    case A) and :func:`fuzzyhinf.closedloop.input_chain_rhs` by the
    controller's number of RK4 steps with ``v`` held — the plant side of the
    sampled-data loop of spec §14, for demos and checks.
    """
    import casadi as ca
    from .. import closedloop
    from ..plants import get_plant
    d = part.design
    plant = get_plant(d.plant_model, d.plant_params)
    xp, v = ca.SX.sym("xp", d.n + d.m), ca.SX.sym("v")
    x, ub = xp[:d.n], xp[d.n:]
    rhs = ca.Function("rhs", [xp, v], [ca.vertcat(plant.dynamics(x, ub, v), closedloop.input_chain_rhs(ub, v))])
    from ..engine.step import rk4_step
    h = part.sample_time / part.substeps
    nxt = xp
    for _ in range(part.substeps):  # the one RK4 of the package (the simulator's and the controller's)
        nxt, _ = rk4_step(lambda j, _, z: (rhs(z, v), None), 0.0, nxt, h)
    return ca.Function("example_plant_period", [xp, v], [nxt], ["xp", "v"], ["xp_next"])


def example_code(part, n_steps: int) -> tuple[str, dict]:
    """CasADi's C code of the demo's plant period and reference (``example_plant_period``, ``example_reference``).

    The plant is :func:`plant_period_function`; the reference is
    :func:`fuzzyhinf.closedloop.reference_sx` of the design.
    """
    import casadi as ca
    from .. import closedloop
    d = part.design
    t = ca.SX.sym("t")
    functions = {"PLANT": plant_period_function(part),
                 "REF": ca.Function("example_reference", [t],
                                    [ca.vertcat(*closedloop.reference_sx(d.reference, t, d.n))])}
    gen = ca.CodeGenerator("example_gen", {"with_header": False, "with_export": False, "verbose": False})
    values = {"NXP": d.n + d.m, "STEPS": n_steps, "XP0": c_array(np.concatenate([d.x0, d.u0]))}
    for key, fn in functions.items():
        gen.add(fn)
        for label, size in zip(("ARG", "RES", "IW", "W"), (fn.sz_arg(), fn.sz_res(), fn.sz_iw(), fn.sz_w())):
            values[f"SZ_{label}_{key}"] = max(1, int(size))
    return silence_unused_parameters(gen.dump()), values


def header_values(part, prefix: str, float32: bool) -> dict:
    """The ``@KEY@`` values shared by the templates: names, sizes, offsets, the design's facts."""
    import casadi as ca
    from .. import __version__
    d, sl = part.design, part.slices
    return {"PREFIX": prefix, "GUARD": f"{prefix.upper()}_H_INCLUDED", "DESIGN": d.name, "VERSION": __version__,
            "CASADI_VERSION": ca.__version__, "KIND": d.kind, "OBSERVER": part.observer_form,
            "N": d.n, "M": d.m, "NR": d.n + 1, "NX": part.state_size, "RULES": d.rules,
            "NTHETA_F": sl["theta_f"].stop - sl["theta_f"].start,
            "NTHETA_G": sl["theta_g"].stop - sl["theta_g"].start,
            "SAMPLE_TIME": repr(part.sample_time), "SAMPLE_TIME_C": c_number(part.sample_time),
            "SUBSTEPS": part.substeps, "H": f"{part.sample_time / part.substeps:.6g}",
            "REAL": "float" if float32 else "double", "PLANT": d.plant_model,
            **{f"OFF_{k.upper()}": sl[k].start for k in sl}}


def export_c(design: Design, directory, prefix: str = "fuzzyhinf_ctrl", sample_time: float | None = None,
             substeps: int | None = None, float32: bool = False) -> dict:
    """Write the design's sampled-data controller as standalone C99 (spec §14).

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
        ``PREFIX_real`` is ``float`` instead of ``double``.

    Returns
    -------
    dict of str to Path
        ``"header"``, ``"source"``, ``"example"``, ``"makefile"``, ``"readme"``.

    Raises
    ------
    DesignError
        A bad ``prefix``, ``sample_time`` or ``substeps`` (field named).
    """
    from ..controller_part import ControllerPart
    from ..design import load_design
    from ..files import atomic_write_text
    design = design if isinstance(design, Design) else load_design(design)
    prefix = check_prefix(prefix)
    part = ControllerPart(design, sample_time=sample_time, substeps=substeps)
    texts = controller_texts(part, prefix, float32)
    folder = Path(directory)
    names = {"header": f"{prefix}.h", "source": f"{prefix}.c", "example": "example_main.c",
             "makefile": "Makefile", "readme": "README.md"}
    written = {}
    for key, name in names.items():
        written[key] = atomic_write_text(folder / name, texts[key])
    return written


def controller_texts(part, prefix: str, float32: bool = False) -> dict:
    """The five files' texts (``header``, ``source``, ``example``, ``makefile``, ``readme``)."""
    values = header_values(part, prefix, float32)
    code, sizes = generated_code(part, prefix)
    values.update({f"SZ_{label}": max(sizes["period"][i], 1) for i, label in enumerate(("ARG", "RES", "IW", "W"))})
    for key in ("law", "approx"):
        values.update({f"SZ_{label}_{key.upper()}": sizes[key][i] for i, label in enumerate(("ARG", "RES", "IW", "W"))})
    values.update({"GENERATED": code, "NQ": len(part.parameters), "QNAMES": ", ".join(part.parameter_names),
                   "Q": c_array(part.parameters, float32), "XC0": c_array(part.initial_state(), float32)})
    n_steps = max(1, int(round(part.design.T / part.sample_time)))
    example, example_values = example_code(part, n_steps)
    values_example = {**values, **example_values, "GENERATED": example}
    return {"header": render("controller.h.in", values), "source": render("controller.c.in", values),
            "example": render("example_main.c.in", values_example), "makefile": render("Makefile.in", values),
            "readme": render("README.md.in", values)}
