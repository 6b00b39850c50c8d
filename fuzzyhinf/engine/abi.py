"""The C interface of the engine, described once: the structs the driver and the model libraries share.

A *model library* (:mod:`fuzzyhinf.engine.cstep`, one per closed-loop
structure) exports ``fzh_model_descriptor()``, a pointer to a constant
``fzh_model``; the *driver* (``driver.c``, compiled once) calls its functions
with one ``fzh_step_io``, and every entry point of the driver takes one
``fzh_job``.  The three structs are written here, once, as a table of fields
(name, C type, meaning), and everything else is generated from it:

* :func:`header` — the C declarations (the header both C sources start with);
* :func:`ctypes_struct` — the ctypes classes (:class:`fuzzyhinf.engine.native.Job`,
  :class:`~fuzzyhinf.engine.native.ModelDescriptor`);
* :func:`initialiser` — a designated initialiser of a struct (the model's descriptor);
* :data:`ABI` — the interface's version, a hash of the table: a model library
  or driver generated from another table is refused by ``fzh_run``.

Every per-run value of a model function is an array: of one double for the
scalar functions, of :data:`LANES` doubles (one lane per run) for the lane
functions, whose arrays are entry-major (entry j of lane l at
``[j * FZH_LANES + l]``).  The generated functions cannot fail.

``tests/test_abi.py`` compiles the header and compares ``sizeof`` and
``offsetof`` of every struct and field with the ctypes layout.
"""
from __future__ import annotations

import ctypes
import hashlib
from dataclasses import dataclass

__all__ = ["Field", "Struct", "STRUCTS", "LANES", "ABI", "header", "ctypes_struct", "initialiser", "struct"]

#: Runs per SIMD block of the lane functions (the vector width: 4 doubles, one AVX register); the
#: model's descriptor carries the width it was generated for, and ``fzh_run`` compares it with its own.
LANES = 4


@dataclass(frozen=True)
class Field:
    """One field of a struct: its ``name``, its C type (``"double"``, ``"const double*"``, or a function
    pointer ``"void (*)(fzh_step_io*)"``) and what it holds (``doc``, the C comment)."""

    name: str
    ctype: str
    doc: str = ""

    def declaration(self) -> str:
        """The C declaration of the field (without the ``;``)."""
        if "(*)" in self.ctype:
            return self.ctype.replace("(*)", f"(*{self.name})", 1)
        return f"{self.ctype} {self.name}"

    def ctypes_type(self):
        """The ctypes type of the field: a pointer of any kind is a ``c_void_p`` (an address)."""
        if "*" in self.ctype:
            return ctypes.c_void_p
        return _SCALARS[self.ctype]


_SCALARS = {"int": ctypes.c_int, "long long": ctypes.c_longlong, "double": ctypes.c_double}


@dataclass(frozen=True)
class Struct:
    """A C struct of the interface: its ``name`` (the typedef), what it is (``doc``) and its ``fields``."""

    name: str
    doc: str
    fields: tuple


_F = Field
_STEP_FN = "void (*)(fzh_step_io*)"
_INIT_FN = "void (*)(const double*, const double*, double*)"

STRUCTS = (
    Struct("fzh_step_io", "one step of a model library's step or point function: what it reads and writes", (
        _F("k", "long long", "the step's index: it starts at t_k = t0 + k dt"),
        _F("t", "double", "t_k (s)"),
        _F("h", "double", "dt (s)"),
        _F("q", "const double*", "the parameter column (nq entries)"),
        _F("s", "double*", "in: the state at t_k; out: the state the step starts from (after a sample)"),
        _F("s_next", "double*", "out: the state at t_{k+1} (step)"),
        _F("held", "double*", "in: the held measurement at t_k; out: after a sample"),
        _F("held_next", "double*", "out: after the step (step)"),
        _F("nu", "const double*", "the noise sample of step k"),
        _F("arrival", "const double*", "1.0 when step k's measurement arrives, else 0.0"),
        _F("ring", "double*", "case J: the delay ring (ring entries), read and written"),
        _F("work", "double*", "work entries of scratch"),
        _F("sig", "double*", "NULL, or out: the nsig signals of grid point k (contiguous)"),
        _F("guard", "double*", "out: the smallest stage guard of the step (step)"),
    )),
    Struct("fzh_model", "a model library's descriptor (fzh_model_descriptor())", (
        _F("abi", "int", "FZH_ABI of the table the library was generated from"),
        _F("lanes", "int", "1 when the lane_* functions are set"),
        _F("lane_width", "int", "FZH_LANES of the library (runs per lane block)"),
        _F("ns", "long long", "state size"),
        _F("nq", "long long", "parameter column size"),
        _F("nsig", "long long", "signals per grid point"),
        _F("np", "long long", "stage input size"),
        _F("nr", "long long", "reference size (y_d, ..., y_d^(n))"),
        _F("ring", "long long", "entries of the delay ring (per run)"),
        _F("work", "long long", "entries of scratch of step and point (per run)"),
        _F("lane_work", "long long", "entries of scratch of the lane functions (per block of lanes)"),
        _F("sample_steps", "long long", "RK4 steps per sample period (0: continuous control)"),
        _F("step", _STEP_FN, "one step (fuzzyhinf.engine.step.closed_loop_step)"),
        _F("point", _STEP_FN, "grid point k without a step (fuzzyhinf.engine.step.grid_point)"),
        _F("delay_init", _INIT_FN, "case J, the ring before t = tau: (s0, q, ring)"),
        _F("signals", "void (*)(double, const double*, const double*, const double*, double*)",
           "the signals at (t, s, p, q) into sig"),
        _F("reference", "void (*)(double, const double*, double*)", "(y_d, ..., y_d^(n)) at (t, q), nr entries"),
        _F("lane_step", _STEP_FN, "step over FZH_LANES runs"),
        _F("lane_point", _STEP_FN, "point over FZH_LANES runs"),
        _F("lane_delay_init", _INIT_FN, "delay_init over FZH_LANES runs"),
    )),
    Struct("fzh_job", "what every entry point of the driver reads and writes", (
        _F("model", "const fzh_model*", "the model library's descriptor"),
        _F("runs", "long long", "R"),
        _F("steps", "long long", "N"),
        _F("t0", "double", "s"),
        _F("dt", "double", "s"),
        _F("bound", "double", "divergence bound on |s_i|"),
        _F("s0", "const double*", "R x ns"),
        _F("held0", "const double*", "R"),
        _F("nu", "const double*", "R x (N+1), or one row for all (input_stride 0): entry N read for the signals"),
        _F("arrival", "const double*", "as nu"),
        _F("input_stride", "long long", "N + 1, or 0"),
        _F("q", "const double*", "R x nq"),
        _F("signal_index", "const long long*", "K indices into the model's signals: the ones kept"),
        _F("signal_count", "long long", "K"),
        _F("signals", "double*", "K x R x (N+1), or NULL: NaN after the step at which a run stopped"),
        _F("metric_index", "const long long*", "6 indices (y, y_d, e1hat, e1tilde, u, v) into the signals, or NULL"),
        _F("metrics", "double*", "R x FZH_NMETRICS: the metrics of the runs that ran all steps, else NaN"),
        _F("state_index", "const long long*", "NULL: keep every state entry; else state_count indices to keep"),
        _F("state_count", "long long", "entries of a row of states (ns when state_index is NULL)"),
        _F("states", "double*", "R x (N+1) x state_count, or NULL: the trajectory (row k after a sample at k)"),
        _F("held", "double*", "R x (N+1), or NULL: the held measurement at each grid point"),
        _F("guards", "double*", "R x N, or NULL: each step's smallest stage guard"),
        _F("final_state", "double*", "R x ns: after the last step run (for a stopped run, its stop step)"),
        _F("last_guard", "double*", "R: the guard of the last step run (NaN when none ran)"),
        _F("status", "int*", "R: on entry 0 to run the run, else skip it; on return 0 (all steps ran), "
                             "1 (stopped at stop_step: non-finite or beyond bound, or guard not > 0)"),
        _F("stop_step", "long long*", "R"),
        _F("threads", "long long", "threads to use, the calling one included (at most R)"),
        _F("lanes", "int", "nonzero: blocks of runs in the model's lane functions (when it has them)"),
        _F("bitgen", "const int64_t*", "NULL, or R addresses of NumPy bitgen_t: run r draws its own nu, arrival"),
        _F("sigma", "const double*", "R: sigma of the noise (NaN: no noise)"),
        _F("prob", "const double*", "R: arrival probability (NaN: no data loss)"),
    )),
)


def struct(name: str) -> Struct:
    """The :class:`Struct` of :data:`STRUCTS` named ``name``."""
    for s in STRUCTS:
        if s.name == name:
            return s
    raise KeyError(name)


def _table_text() -> str:
    """The table without its comments: what the interface's version hashes."""
    rows = [f"lanes {LANES}"] + [f"{s.name} {f.name} {f.ctype}" for s in STRUCTS for f in s.fields]
    return "\n".join(rows)


#: The interface's version: 31 bits of the SHA-256 of the table (names, types, order, lane width).
ABI = int(hashlib.sha256(_table_text().encode()).hexdigest()[:8], 16) & 0x7FFFFFFF


def header() -> str:
    """The C declarations of the interface (``FZH_ABI``, ``FZH_LANES`` and the three structs)."""
    lines = ["/* The engine's C interface, generated from fuzzyhinf/engine/abi.py (do not edit). */",
             "#ifndef FZH_ABI_H", "#define FZH_ABI_H", "#include <stdint.h>",
             f"#define FZH_ABI 0x{ABI:08x}", f"#define FZH_LANES {LANES}", "",
             "typedef struct fzh_step_io fzh_step_io;", "typedef struct fzh_model fzh_model;",
             "typedef struct fzh_job fzh_job;", ""]
    for s in STRUCTS:
        lines.append(f"/* {s.name}: {s.doc} */")
        lines.append(f"struct {s.name} {{")
        lines += [f"  {f.declaration()}; /* {f.doc} */" for f in s.fields]
        lines += ["};", ""]
    lines.append("#endif")
    return "\n".join(lines) + "\n"


def ctypes_struct(name: str, class_name: str, doc: str = ""):
    """A ``ctypes.Structure`` subclass with the fields of struct ``name`` (pointers as ``c_void_p``)."""
    s = struct(name)
    body = {"_fields_": [(f.name, f.ctypes_type()) for f in s.fields],
            "__doc__": doc or f"The ``{name}`` of the engine's C interface ({s.doc}; fuzzyhinf.engine.abi)."}
    return type(class_name, (ctypes.Structure,), body)


def initialiser(name: str, values: dict) -> str:
    """A C designated initialiser ``{.field = value, ...}`` of struct ``name``.

    ``values`` maps every field to its C expression; a missing or an unknown
    field is an error (so the initialiser always matches the table).
    """
    fields = [f.name for f in struct(name).fields]
    missing, unknown = set(fields) - set(values), set(values) - set(fields)
    if missing or unknown:
        raise ValueError(f"internal: initialiser of {name}: missing {sorted(missing)}, unknown {sorted(unknown)}")
    return "{" + ", ".join(f".{k} = {values[k]}" for k in fields) + "}"
