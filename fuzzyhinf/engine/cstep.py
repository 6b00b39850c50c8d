"""C of a closed loop's step, printed from the one step description (:mod:`fuzzyhinf.engine.step`).

:func:`model_source` writes the C translation unit of a *model library*: the
closed loop's SX Functions (:func:`fuzzyhinf.engine.csource.sx_function`),
and the functions of the interface (:mod:`fuzzyhinf.engine.abi`) — ``step`` (one step,
:func:`~fuzzyhinf.engine.step.closed_loop_step`), ``point`` (a grid point
without a step, :func:`~fuzzyhinf.engine.step.grid_point`), ``delay_init``,
``signals``, ``reference`` — over one run (``double``) and, with
``lanes=True``, also over :data:`~fuzzyhinf.engine.csource.LANES` runs at
once.  Both variants are printed by :class:`COps` interpreting the same
description: arithmetic written with Python operators becomes C expressions
in the same order (each operation one rounding, compiled without FMA
contraction), vector arithmetic becomes one loop per materialised vector.

The driver (``driver.c``), compiled once, loops over the steps and calls
these functions through the ``fzh_model`` descriptor; it holds no model
arithmetic.
"""
from __future__ import annotations

from . import abi, csource
from .step import StepModel, closed_loop_step, grid_point

__all__ = ["model_source", "COps"]


class _Value:
    """A value of the generated C: a scalar (``size`` 0, ``text`` a C expression) or a vector of
    ``size`` entries (``text(i)`` the C expression of entry i); ``lane`` marks a per-run value in the
    lane code (a ``fzh_v``), as opposed to a value every lane shares (a ``double``)."""

    __slots__ = ("ops", "size", "text", "lane", "buffer", "pieces")

    def __init__(self, ops, size, text, lane, buffer=None, pieces=None):
        self.ops, self.size, self.text, self.lane, self.buffer = ops, size, text, lane, buffer
        self.pieces = pieces  # ((lo, hi, value), ...): a vector made of parts (see COps.splice)

    def at(self, i: str) -> str:
        return self.text(i) if self.size else self.text

    def _binary(self, other, sign: str, flipped: bool = False):
        other = self.ops.value(other)
        a, b = (other, self) if flipped else (self, other)
        lane = a.lane or b.lane
        if not (a.size or b.size):
            return self.ops.scalar(f"({a.text}{sign}{b.text})", lane)
        size = a.size or b.size
        return _Value(self.ops, size, lambda i: f"({a.at(i)}{sign}{b.at(i)})", lane)

    def __add__(self, other):
        return self._binary(other, "+")

    def __radd__(self, other):
        return self._binary(other, "+", True)

    def __sub__(self, other):
        return self._binary(other, "-")

    def __rsub__(self, other):
        return self._binary(other, "-", True)

    def __mul__(self, other):
        return self._binary(other, "*")

    def __rmul__(self, other):
        return self._binary(other, "*", True)

    def __truediv__(self, other):
        return self._binary(other, "/")


class COps:
    """The C backend of :func:`~fuzzyhinf.engine.step.closed_loop_step` (see the module docstring).

    Parameters
    ----------
    model : StepModel
    lanes : bool
        Print the lane variant (``fzh_vu`` values, per-run arrays of lanes).
    functions : dict
        ``{id(Function): C name}`` of the SX Functions printed in the unit.
    """

    def __init__(self, model: StepModel, lanes: bool, functions: dict):
        self.model, self.lanes, self.functions = model, lanes, functions
        self.R = "fzh_vu" if lanes else "double"
        self.lines: list = []
        self.work = 0
        self.count = 0
        self._slot = None

    # -- values ----------------------------------------------------------------------------------
    def _name(self, stem: str) -> str:
        self.count += 1
        return f"{stem}{self.count}"

    def value(self, x) -> _Value:
        """``x`` as a value: a number is a literal every lane shares."""
        if isinstance(x, _Value):
            return x
        return _Value(self, 0, csource.literal(float(x)), False)

    def scalar(self, expression: str, lane: bool) -> _Value:
        """A scalar local ``const T sK = expression;``."""
        name = self._name("s")
        kind = self.R if lane else "double"
        self.lines.append(f"  const {kind} {name} = {expression};")
        return _Value(self, 0, name, lane)

    def array(self, pointer: str, size: int, lane: bool = True) -> _Value:
        """The vector ``pointer[0..size)`` (an io array or a work buffer)."""
        return _Value(self, size, lambda i: f"{pointer}[{i}]", lane, buffer=pointer)

    def buffer(self, size: int) -> str:
        """A fresh work buffer of ``size`` values; its C name."""
        name = self._name("b")
        width = csource.LANES if self.lanes else 1
        self.lines.append(f"  {self.R}* const {name} = ({self.R}*)(io->work + {self.work * width});")
        self.work += size
        return name

    def materialise(self, v: _Value) -> str:
        """A pointer to the values of ``v`` (a vector in a buffer, a scalar in a local)."""
        if v.buffer is not None:
            return v.buffer
        if not v.size:
            if self.lanes and not v.lane:  # a value every lane shares, as a lane vector
                name = self._name("u")
                self.lines.append(f"  const fzh_vu {name} = fzh_splat({v.text});")
                return f"&{name}"
            if not v.text.isidentifier():
                v = self.scalar(v.text, v.lane)
            return f"(const {self.R}*)&{v.text}"
        name = self.buffer(v.size)
        self.lines.append(f"  for (i = 0; i < {v.size}; ++i) {name}[i] = {v.at('i')};")
        return name

    def store(self, v: _Value, target: str, size: int) -> None:
        """Write the ``size`` entries of ``v`` to the array ``target``."""
        v = self.value(v)
        if v.pieces is not None:
            for lo, hi, part in v.pieces:
                if hi > lo:
                    self.lines.append(f"  for (i = {lo}; i < {hi}; ++i) {target}[i] = {part.at(f'i - {lo}')};")
            return
        if not v.size:
            text = f"fzh_splat({v.text})" if self.lanes and not v.lane else v.text
            self.lines.append(f"  {target}[0] = {text};")
        else:
            self.lines.append(f"  for (i = 0; i < {size}; ++i) {target}[i] = {v.at('i')};")

    # -- what the description asks for -------------------------------------------------------------
    def call(self, fn, args, optional=()):
        """Call an SX Function of the closed loop; its outputs (None for an optional one not wanted)."""
        ins = [self.materialise(self.value(a)) for a in args]
        outs, pointers = [], []
        for k in range(fn.n_out()):
            size = fn.numel_out(k)
            if fn is self.model.stage and k == 2:  # the signals of the grid point go to io->sig
                target = "0" if k in optional else "sig"
                outs.append(None if k in optional else self.array(target, size))
                pointers.append(target)
            elif k in optional:
                outs.append(None)
                pointers.append("0")
            elif size == 1:
                name = self._name("o")
                self.lines.append(f"  {'fzh_v' if self.lanes else 'double'} {name};")
                outs.append(_Value(self, 0, name, True))
                pointers.append(f"({self.R}*)&{name}")
            else:
                name = self.buffer(size)
                outs.append(self.array(name, size))
                pointers.append(name)
        self.lines.append(f"  {self.functions[id(fn)]}({', '.join(ins + pointers)});")
        return outs

    def fmin(self, a, b) -> _Value:
        a, b = self.value(a), self.value(b)
        if not self.lanes:
            return self.scalar(f"fzh_fmin({a.text}, {b.text})", True)
        name = self._name("s")
        self.lines.append(f"  fzh_v {name};")
        self.lines.append(f"  for (l = 0; l < FZH_L; ++l) {name}[l] = fzh_fmin({a.text}[l], {b.text}[l]);")
        return _Value(self, 0, name, True)

    def vector(self, items) -> _Value:
        """The vector of the scalars ``items`` (a stage input p)."""
        items = [self.value(x) for x in items]
        name = self.buffer(len(items))
        for j, x in enumerate(items):
            text = f"fzh_splat({x.text})" if self.lanes and not x.lane else x.text
            self.lines.append(f"  {name}[{j}] = {text};")
        return self.array(name, len(items))

    def part(self, v: _Value, lo: int, hi: int) -> _Value:
        """Entries ``lo..hi`` of a vector."""
        if v.buffer is not None:
            return self.array(f"({v.buffer} + {lo})", hi - lo, v.lane)
        return _Value(self, hi - lo, lambda i: v.at(f"{i} + {lo}"), v.lane)

    def splice(self, base: _Value, lo: int, hi: int, middle: _Value) -> _Value:
        """``base`` with entries ``lo..hi`` replaced by ``middle`` (each entry computed once when stored)."""
        return _Value(self, base.size, None, True,
                      pieces=((0, lo, self.part(base, 0, lo)), (lo, hi, middle), (hi, base.size, self.part(base, hi, base.size))))

    def sample(self, model: StepModel, k, t, s, p, q):
        """docs/equations.md §14: at ``k % sample_steps == 0`` the state and the held measurement are replaced."""
        lines, self.lines = self.lines, []
        new_s, new_held = self.call(model.sample, [t, s, p, q])
        self.store(new_s, s.buffer, model.state_size)
        self.lines.append(f"  held = {new_held.text};")
        body, self.lines = self.lines, lines
        self.lines.append(f"  if (io->k % {model.sample_steps} == 0) {{")
        self.lines += ["  " + line for line in body]
        self.lines.append("  }")
        return s, _Value(self, 0, "held", True)

    def _ring_slot(self) -> str:
        """The ring slot of the step ``delay`` steps ago (per lane in the lane code), printed once."""
        if self._slot is None:
            m = self.model
            d, top = f"q[{m.delay_entry}]", m.delay_max
            pick = f"(dq >= 1 && dq <= {top} ? (long long)dq : {top})"  # q is checked before the run
            if self.lanes:
                self.lines += ["  long long slot[FZH_L];", "  for (l = 0; l < FZH_L; ++l) {",
                               f"    const double dq = {d}[l];",
                               f"    slot[l] = (io->k + {top} - {pick}) % {top};", "  }"]
            else:
                self.lines += [f"  const double dq = {d};", f"  const long long slot = (io->k + {top} - {pick}) % {top};"]
            self._slot = "slot"
        return self._slot

    def delayed(self, j: int) -> list:
        """The actuator values stage j of step k − delay recorded (case J); [] without a delay."""
        m = self.model
        if not m.delay_max:
            return []
        slot, na = self._ring_slot(), m.actuator_size
        out = []
        for a in range(na):
            name = self._name("d")
            if self.lanes:
                self.lines.append(f"  fzh_v {name};")
                self.lines.append(f"  for (l = 0; l < FZH_L; ++l) {name}[l] = "
                                  f"ring[slot[l] * {4 * na} + {j * na + a}][l];")
            else:
                self.lines.append(f"  const double {name} = ring[{slot} * {4 * na} + {j * na + a}];")
            out.append(_Value(self, 0, name, True))
        return out

    def record(self, actuators) -> None:
        """This step's actuator values of each stage into the ring slot ``k % delay_max``."""
        na, top = self.model.actuator_size, self.model.delay_max
        for j, v in enumerate(actuators):
            for a in range(na):
                entry = v.at(str(a)) if v.size else v.text
                self.lines.append(f"  ring[(io->k % {top}) * {4 * na} + {j * na + a}] = {entry};")


def _prologue(ops: COps, model: StepModel) -> tuple:
    """The io arrays as values: ``(t, h, s, held, nu, arrival, q)``."""
    R, lane = ops.R, ops.lanes
    ops.lines += [f"  {R}* const s = ({R}*)io->s;", f"  const {R}* const q = (const {R}*)io->q;",
                  f"  {R}* const sig = ({R}*)io->sig;", f"  {'fzh_v' if lane else 'double'} held = "
                  f"*(const {R}*)io->held;", f"  const {R}* const nu = (const {R}*)io->nu;",
                  f"  const {R}* const arrival = (const {R}*)io->arrival;", "  long long i;"]
    if lane:
        ops.lines.append("  int l;")
    if model.delay_max:
        ops.lines.append(f"  {R}* const ring = ({R}*)io->ring;")
    t, h = _Value(ops, 0, "io->t", False), _Value(ops, 0, "io->h", False)
    return (t, h, ops.array("s", model.state_size), _Value(ops, 0, "held", True), _Value(ops, 0, "nu[0]", True),
            _Value(ops, 0, "arrival[0]", True), ops.array("q", model.parameter_size))


def _function(model: StepModel, lanes: bool, functions: dict, name: str, point: bool) -> tuple:
    """C of ``step`` (``point`` False) or ``point`` over one run or lanes; (source, work entries)."""
    ops = COps(model, lanes, functions)
    t, h, s, held, nu, arrival, q = _prologue(ops, model)
    if point:
        s, held, _ = grid_point(ops, model, t, None, s, held, nu, arrival, q)
        ops.lines.append(f"  *({ops.R}*)io->held = held;")
    else:
        out = closed_loop_step(ops, model, t, h, None, s, held, nu, arrival, q)
        ops.lines.append(f"  *({ops.R}*)io->held = held;")
        ops.store(out.s_next, f"(({ops.R}*)io->s_next)", model.state_size)
        ops.store(out.held_next, f"(({ops.R}*)io->held_next)", 1)
        ops.store(out.guard, f"(({ops.R}*)io->guard)", 1)
    tail = ["  (void)i;", "  (void)s;", "  (void)sig;", "  (void)nu;", "  (void)arrival;", "  (void)q;"]
    if lanes:
        tail.append("  (void)l;")
    text = "\n".join([f"static void {name}(fzh_step_io* io) {{"] + ops.lines + tail + ["}", ""])
    return text, ops.work


def _helpers(model: StepModel, lanes: bool, functions: dict, prefix: str) -> str:
    """``delay_init``, ``signals`` and ``reference`` (plain calls of the closed loop's Functions)."""
    R, parts = ("fzh_vu" if lanes else "double"), []
    if model.delay_max:
        na, top = model.actuator_size, model.delay_max
        act = functions[id(model.delay_initial)]
        parts.append(f"static void {prefix}delay_init(const double* s0, const double* q, double* ring) {{\n"
                     f"  {R} a[{na}];\n  long long i;\n"
                     f"  {act}((const {R}*)s0, (const {R}*)q, a);\n"
                     f"  for (i = 0; i < {4 * top * na}; ++i) (({R}*)ring)[i] = a[i % {na}];\n}}\n")
    if not lanes:
        stage = functions[id(model.stage)]
        ns = model.state_size
        parts.append(f"static void {prefix}signals(double t, const double* s, const double* p, const double* q, "
                     f"double* sig) {{\n  double ds[{ns}], guard, act[{max(model.actuator_size, 1)}];\n"
                     f"  {stage}(&t, s, p, q, ds, &guard, sig{', act' if model.delay_max else ''});\n"
                     "  (void)ds;\n  (void)guard;\n  (void)act;\n}\n")
        if model.reference is not None:
            parts.append(f"static void {prefix}reference(double t, const double* q, double* yd) {{\n"
                         f"  {functions[id(model.reference)]}(&t, q, yd);\n}}\n")
    return "\n".join(parts)


def _functions_of(model: StepModel) -> list:
    """``[(Function, optional outputs), ...]`` the unit prints (the stage's signals are optional)."""
    out = [(model.stage, (2,)), (model.held, ())]
    for fn in (model.project, model.sample, model.delay_initial, model.reference):
        if fn is not None:
            out.append((fn, ()))
    return out


def model_source(model: StepModel, lanes: bool = False) -> str:
    """The C translation unit of a model library (see the module docstring).

    Raises
    ------
    fuzzyhinf.engine.csource.UnsupportedOperation
        A Function of the closed loop holds an operation without a C form.
    """
    parts = [abi.header(), csource.SCALAR_PRELUDE]
    if lanes:
        parts.append(csource.LANE_PRELUDE)
    scalar_names, lane_names = {}, {}
    for k, (fn, optional) in enumerate(_functions_of(model)):
        scalar_names[id(fn)] = f"fzh_f{k}"
        parts.append(csource.sx_function(fn, f"fzh_f{k}", optional=optional))
        if lanes and fn is not model.reference:
            lane_names[id(fn)] = f"fzh_lf{k}"
            parts.append(csource.sx_function(fn, f"fzh_lf{k}", lanes=True, optional=optional))
    step, work = _function(model, False, scalar_names, "fzh_step", point=False)
    point, work_p = _function(model, False, scalar_names, "fzh_point", point=True)
    parts += [step, point, _helpers(model, False, scalar_names, "fzh_")]
    lane_work = 0
    if lanes:
        lstep, lane_work = _function(model, True, lane_names, "fzh_lane_step", point=False)
        lpoint, lw_p = _function(model, True, lane_names, "fzh_lane_point", point=True)
        parts += [lstep, lpoint, _helpers(model, True, lane_names, "fzh_lane_")]
        lane_work = max(lane_work, lw_p)
    parts.append(_descriptor(model, lanes, max(work, work_p), lane_work))
    return "\n".join(parts)


def _descriptor(model: StepModel, lanes: bool, work: int, lane_work: int) -> str:
    """The exported ``fzh_model_descriptor()``: a designated initialiser of the interface's ``fzh_model``."""
    def fn(name, present=True):
        return name if present else "0"
    delay = bool(model.delay_max)
    nr = model.reference.numel_out(0) if model.reference is not None else 0
    values = dict(
        abi="FZH_ABI", lanes=int(lanes), lane_width="FZH_LANES", ns=model.state_size, nq=model.parameter_size,
        nsig=len(model.signal_names), np=model.input_size, nr=nr, ring=model.ring_size, work=work,
        lane_work=lane_work, sample_steps=model.sample_steps, step="fzh_step", point="fzh_point",
        delay_init=fn("fzh_delay_init", delay), signals="fzh_signals", reference=fn("fzh_reference", nr > 0),
        lane_step=fn("fzh_lane_step", lanes), lane_point=fn("fzh_lane_point", lanes),
        lane_delay_init=fn("fzh_lane_delay_init", lanes and delay))
    return ("#if defined(_WIN32)\n#define FZH_EXPORT __declspec(dllexport)\n#else\n"
            "#define FZH_EXPORT __attribute__((visibility(\"default\")))\n#endif\n"
            "FZH_EXPORT const fzh_model* fzh_model_descriptor(void) {\n"
            f"  static const fzh_model model = {abi.initialiser('fzh_model', values)};\n  return &model;\n}}\n")
