"""The design's plant as C, for the example and for software-in-the-loop tests (``fuzzyhinf export c``).

``PREFIX_plant.c`` holds CasADi's code generation of one sample period of
the plant of a design, behind the actuator and disturbance blocks of each
plant-side case of docs/equations.md §8 (A, B, C, F, H, I, J, alone or combined; case A
alone without ``--with-plant``): the simulator's plant side
(:func:`fuzzyhinf.plant_side.plant_stage`, through
:func:`~fuzzyhinf.plant_side.plant_state_rhs`) over the toolbox's one
sample period (:func:`fuzzyhinf.plant_side.plant_period`, the RK4 steps of
:func:`fuzzyhinf.engine.step.rk4_period`), case J's ring of delayed
actuator values a :class:`fuzzyhinf.engine.step.DelayRing` (the virtual
machine's) and u(0) held before τ :func:`~fuzzyhinf.plant_side.held_actuator`
(the simulator's).  The plant parameters, every value of the case
(:meth:`fuzzyhinf.scenarios.Scenario.value_names`: the disturbances'
amplitudes and times, the dead-zone, saturation and backlash parameters)
and the reference values enter as run-time numbers (``static const``
arrays), as in the simulator's parameter column ``q``, so the generated
arithmetic is the simulator's operation for operation.

The plant state is ``xp = (x, ū, w)``: the plant's n states, its copy of
the input chain ``ū = (u, ..., u^(m−1))`` and the play operator's output w
(case I; unused, derivative 0, in the other cases).  A sample period starts
from the controller's ``ū(t_k)`` and holds ``v_k = u^(m)(t_k)``; the
wrapper (``templates/plant.c.in``) only moves numbers in and out.
:class:`ExportedPlant` runs the same functions in CasADi's virtual machine.

Cases D and E act on the measurement (random draws of NumPy's generator)
and case G on the controller's gains: they are not plant cases
(:data:`NOT_PLANT_CASES` says what to do instead).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..design import DesignError
from ..errors import OptionError

__all__ = ["ExportedPlant", "PlantCase", "plant_cases", "plant_texts", "case_list", "sample_count"]

#: The case letters whose blocks belong to the plant (docs/equations.md §8): the disturbances B, C and the
#: actuator blocks F, H, I, J.  A alone is the plant itself.
PLANT_LETTERS = ("A", "B", "C", "F", "H", "I", "J")

#: Why the other letters are not plant cases, and what to do instead.
NOT_PLANT_CASES = {
    "D": "case D is measurement noise drawn by NumPy's generator: add it to the y the controller reads",
    "E": "case E is data loss on the measurement link: hold or zero the y the controller reads",
    "G": "case G lowers the controller's gains: export the controller of the lowered design instead",
}


@dataclass(frozen=True)
class PlantCase:
    """One plant-side case of the exported plant.

    Attributes
    ----------
    label : str
        ``"A"``, ``"F"``, ``"B+F"`` (:attr:`fuzzyhinf.scenarios.Scenario.label`).
    scenario : Scenario
        The case's blocks with the design's numbers.
    delay_steps : int
        Case J's delay in plant RK4 steps (``τ / h``), 0 without a delay.
    """

    label: str
    scenario: object
    delay_steps: int


def plant_cases(design, step: float, specs=None) -> tuple[list, dict]:
    """The plant-side cases to export and, for the default list, those left out.

    Parameters
    ----------
    design : Design
    step : float
        The plant's RK4 step h = T_s / Q, s (case J's τ must be a multiple of it).
    specs : sequence of str, optional
        Case specs (``"F"``, ``"B+F"``; ``"A,B F"`` is split like ``compare
        --cases``).  Default: each letter of :data:`PLANT_LETTERS` the design
        can build (a missing ``cases`` section leaves its letter out).

    Returns
    -------
    cases : list of PlantCase
        In the given order (duplicates dropped), A first in the default list.
    skipped : dict of str to str
        Default list only: letter -> why it was left out.

    Raises
    ------
    OptionError
        Option ``--plant-cases`` for a letter that is not a plant case, a case
        the design cannot build, or a delay that is no multiple of h.
    """
    explicit = specs is not None
    tokens = ([t for v in specs for t in str(v).replace(",", " ").split()] if explicit else list(PLANT_LETTERS))
    if explicit and not tokens:
        raise OptionError("--plant-cases", specs, "at least one case, e.g. A F H")
    cases, skipped = {}, {}
    for token in tokens:
        try:
            case = _plant_case(design, token, step)
        except (DesignError, OptionError) as exc:
            if explicit:
                raise OptionError("--plant-cases", token, exc.expected) from None
            skipped[token] = exc.expected
            continue
        cases.setdefault(case.label, case)
    return list(cases.values()), skipped


def _plant_case(design, spec: str, step: float) -> PlantCase:
    """The :class:`PlantCase` of one case spec (OptionError with the reason when it cannot be one)."""
    from ..design import whole_steps
    from ..scenarios import build_scenario, parse_case
    letters = parse_case(spec)
    for letter in letters:
        if letter not in PLANT_LETTERS:
            raise OptionError("case", spec, f"plant cases {', '.join(PLANT_LETTERS)} alone or combined: "
                                            f"{NOT_PLANT_CASES[letter]}")
    scenario = build_scenario(design, letters)
    delay = 0
    if scenario.delay is not None:
        delay = whole_steps(scenario.delay.tau, step, "cases.delay.tau",
                            f"an input delay that is a multiple of the plant's RK4 step h = {step:g} s")
    return PlantCase(scenario.label, scenario, delay)


def plant_parameters(design) -> tuple[tuple, np.ndarray]:
    """The plant parameters that are run-time numbers: ``(names, values)``.

    Those of :func:`fuzzyhinf.plants.plant_values` when the plant's factory
    accepts CasADi symbols (the simulator's parameter column holds them too),
    else none (the numbers are then constants of the expressions).
    """
    from ..plants import accepts_symbols, plant_values
    if not accepts_symbols(design.plant_model):
        return (), np.zeros(0)
    values = plant_values(design.plant_model, design.plant_params)
    return tuple(values), np.array([float(v) for v in values.values()])


def _symbols(ca, prefix: str, names) -> tuple:
    """An SX column of one symbol per name (``prefix.name``) and the dict name -> symbol."""
    column = ca.SX.sym(prefix, len(names))
    return column, {name: column[i] for i, name in enumerate(names)}


def case_functions(design, case: PlantCase, step: float, substeps: int, name: str, index: int = 0) -> tuple:
    """The generated functions of one case: its sample period and case J's initial ring.

    The plant side is :func:`fuzzyhinf.plant_side.plant_state_rhs` (the
    simulator's :func:`~fuzzyhinf.plant_side.plant_stage`), the period
    :func:`fuzzyhinf.plant_side.plant_period` (the RK4 steps of
    :func:`fuzzyhinf.engine.step.rk4_period`, case J's ring a
    :class:`~fuzzyhinf.engine.step.DelayRing`, the simulator's ring description).

    Returns
    -------
    period_fn : casadi.Function
        ``(k, xp, ubar, v, ring, pp) -> (xp_next, ring_next, ok)``: one sample
        period of ``substeps`` RK4 steps of ``h = step`` from the plant step
        ``k`` (step i of the period starts at ``t = h·(k + i)``, the
        simulator's grid), ``ū`` the controller's, ``v`` held; ``ring`` holds
        case J's actuator values of the four stages of the last ``delay``
        steps, oldest first (length 0 without a delay); ``ok`` is 1 when every
        state of the period is finite and within the design's divergence
        bound; ``pp`` the plant parameters, then the case's values
        (:meth:`~fuzzyhinf.scenarios.Scenario.value_names`).  Named
        ``NAME_period<index>`` (its stage ``NAME_stage<index>``).
    init_fn : casadi.Function
        ``(xp, pp) -> ring``: case J's ring before t = τ, every entry what the
        plant sees then (:func:`~fuzzyhinf.plant_side.held_actuator`, u(0)
        held, as the simulator's ``delay_initial_parametric``), named ``NAME_init<index>``.
    """
    import casadi as ca

    from ..engine.step import DelayRing
    from ..plant_side import held_actuator, parametric_case, plant_period, plant_state_function
    from ..plants import get_plant
    n, m, d, na = design.n, design.m, case.delay_steps, design.m + 1
    names, _ = plant_parameters(design)
    values = case.scenario.value_names()
    pp, par = _symbols(ca, "pp", list(names) + list(values))
    numeric = None if names else get_plant(design.plant_model, design.plant_params)
    plant, scenario = parametric_case(design.plant_model, numeric, {k: par[k] for k in names}, case.scenario,
                                      [par[k] for k in values])
    stage_fn = plant_state_function(plant, scenario, pp, bool(d), f"{name}_stage{index}")
    k, xpm, ubm, vm = ca.MX.sym("k"), ca.MX.sym("xp", n + m + 1), ca.MX.sym("ubar", m), ca.MX.sym("v")
    ring, ppm = ca.MX.sym("ring", 4 * na * d), ca.MX.sym("pp", pp.numel())
    delay_ring = DelayRing(ring, na, d, d, lambda items: ca.vertcat(*items)) if d else None
    times = [step * (k + i) for i in range(substeps)]
    nxt, ok = plant_period(stage_fn, times, xpm, ubm, vm, step, n, m, delay_ring, design.divergence_bound, ppm)
    period_fn = ca.Function(f"{name}_period{index}", [k, xpm, ubm, vm, ring, ppm],
                            [nxt, delay_ring.values if d else ca.MX(0, 1), ok],
                            ["k", "xp", "ubar", "v", "ring", "pp"], ["xp_next", "ring_next", "ok"])
    xp = ca.SX.sym("xp", n + m + 1)
    held = held_actuator(scenario, xp[n:n + m], xp[n + m])
    init_fn = ca.Function(f"{name}_init{index}", [xp, pp], [ca.repmat(held, 4 * d, 1)], ["xp", "pp"], ["ring"])
    return period_fn, init_fn


class ExportedPlant:
    """The exported plant of one case in CasADi's virtual machine: what ``PREFIX_plant.c`` computes.

    The functions of :func:`case_functions` behind the C file's API
    (``PREFIX_plant_init``, ``_step``, ``_output``, ``_time``), for closed
    loops in Python with the exported controller or the FMU.

    Parameters
    ----------
    design : Design
    case : str, default "A"
        A plant case (:func:`plant_cases`).
    sample_time : float
        ``T_s``, s.
    substeps : int
        RK4 steps per period.

    Attributes
    ----------
    xp : ndarray, shape (n + m + 1,)
        The plant state ``(x, ū, w)`` at the present time.
    k : int
        RK4 steps taken (t = k·h).
    """

    def __init__(self, design, case: str = "A", *, sample_time: float, substeps: int):
        from ..plant_side import initial_plant_state
        self.h = float(sample_time) / int(substeps)
        (self.case,), _ = plant_cases(design, self.h, [case])
        self.period, init = case_functions(design, self.case, self.h, int(substeps), "plant")
        self.n, self.m, self.substeps = design.n, design.m, int(substeps)
        _, base = plant_parameters(design)
        self.pp = np.concatenate([base, np.asarray(self.case.scenario.values(), float)])
        self.xp, self.k = initial_plant_state(design), 0
        self.ring = np.asarray(init(self.xp, self.pp), float).ravel()

    def step(self, ubar, v: float) -> bool:
        """One sample period with the controller's ``ū(t_k)`` (m values) and ``v_k`` held; False when a
        state of the period left the divergence bound (``PREFIX_PLANT_ERR_DIVERGED``)."""
        nxt, ring, ok = self.period(float(self.k), self.xp, np.asarray(ubar, float), float(v), self.ring, self.pp)
        self.xp, self.ring = np.asarray(nxt, float).ravel(), np.asarray(ring, float).ravel()
        self.k += self.substeps
        return float(ok) != 0

    @property
    def output(self) -> float:
        """``y = x_1`` at the present time."""
        return float(self.xp[0])

    @property
    def time(self) -> float:
        """The present time ``k·h``, s."""
        return self.h * self.k


def reference_function(design, name: str):
    """``(t, rp) -> (y_d, ..., y_d^(n))`` with the reference's run-time values ``rp`` (as the simulator's)."""
    import casadi as ca

    from ..loop_signals import reference_sx
    from ..parameter_column import REFERENCE_VALUES
    keys = REFERENCE_VALUES.get(design.reference["kind"], ())
    rp, par = _symbols(ca, "rp", keys)
    t = ca.SX.sym("t")
    return ca.Function(name, [t, rp], [ca.vertcat(*reference_sx(design.reference, t, design.n, par))],
                       ["t", "rp"], ["r"])


def plant_code(design, cases: list, step: float, substeps: int, prefix: str) -> tuple[str, dict]:
    """CasADi's C code of every case's sample period and initial ring, and of the reference.

    Functions ``PREFIX_plant_cg_period<i>``, ``PREFIX_plant_cg_init<i>`` (case i
    of ``cases``, :func:`case_functions`) and ``PREFIX_plant_cg_reference``.

    Returns
    -------
    code : str
        The generated C, parameters silenced.
    sizes : dict
        ``"ARG"``, ``"RES"``, ``"IW"``, ``"W"``: the largest work sizes of the
        case functions (at least 1); ``"REF"``: those of the reference, a tuple.
    """
    import casadi as ca

    from .ctext import silence_unused_parameters
    gen = ca.CodeGenerator(f"{prefix}_plant_cg", {"with_header": False, "with_export": False, "verbose": False})
    largest = [1, 1, 1, 1]
    for i, case in enumerate(cases):
        functions = case_functions(design, case, step, substeps, f"{prefix}_plant_cg", i)
        check_first_period(design, case, *functions)
        for fn in functions:
            gen.add(fn)
            largest = [max(a, int(b)) for a, b in zip(largest, _sizes(fn))]
    ref = reference_function(design, f"{prefix}_plant_cg_reference")
    gen.add(ref)
    sizes = dict(zip(("ARG", "RES", "IW", "W"), largest))
    sizes["REF"] = tuple(max(1, int(b)) for b in _sizes(ref))
    return silence_unused_parameters(gen.dump()), sizes


def check_first_period(design, case: PlantCase, period_fn, init_fn) -> None:
    """Refuse a plant whose first sample period from x(0) is not finite (a plant CasADi cannot represent).

    A plant written with NumPy or ``math`` functions may build from CasADi
    symbols without an error and still be garbage (NaN constants).

    Raises
    ------
    OptionError
        Option ``--with-plant``.
    """
    _, base = plant_parameters(design)
    pp = np.concatenate([base, np.asarray(case.scenario.values(), float)])
    from ..plant_side import initial_plant_state
    xp0 = initial_plant_state(design)
    nxt, _, _ = period_fn(0.0, xp0, design.u0, 0.0, init_fn(xp0, pp), pp)
    if not np.all(np.isfinite(np.asarray(nxt, float))):
        raise OptionError("--with-plant", design.plant_model,
                          f"a plant whose expressions CasADi can evaluate: its sample period from x(0) under case "
                          f"{case.label} is not finite (f or g built with NumPy or math functions in place of "
                          f"CasADi's?)")


def _sizes(fn) -> tuple:
    return fn.sz_arg(), fn.sz_res(), fn.sz_iw(), fn.sz_w()


def plant_texts(part, prefix: str, cases: list) -> dict:
    """The texts of ``PREFIX_plant.h`` and ``PREFIX_plant.c`` (keys ``plant_header``, ``plant_source``)."""
    from ..parameter_column import reference_values
    from ..plant_side import initial_plant_state
    from .ctext import c_array, c_number, header_values, render
    d = part.design
    step = part.sample_time / part.substeps
    code, sizes = plant_code(d, cases, step, part.substeps, prefix)
    _, base = plant_parameters(d)
    data, table, switch = [], [], []
    for i, case in enumerate(cases):
        pp = np.concatenate([base, np.asarray(case.scenario.values(), float)])
        data.append(f"static const double {prefix}_plant_pp{i}[{max(1, pp.size)}] = {{\n"
                    f"{c_array(pp) if pp.size else '    0.0'}\n}};")
        table.append(f'    {{"{case.label}", {case.delay_steps}L, {prefix}_plant_pp{i}}},')
        for which, fn in enumerate(("period", "init")):
            switch.append(f"    case {2 * i + which}:\n"
                          f"        return {prefix}_plant_cg_{fn}{i}(p->arg, p->res, p->iw, p->w, 0);")
    rp = reference_values(d)
    ring = max([4 * c.delay_steps * (d.m + 1) for c in cases] + [1])
    values = {**header_values(part, prefix, False), "GUARD": f"{prefix.upper()}_PLANT_H_INCLUDED",
              "GENERATED": code, "CASE_DATA": "\n".join(data), "CASE_TABLE": "\n".join(table),
              "CASE_SWITCH": "\n".join(switch),
              "CASE_LIST": case_list(cases), "NCASES": len(cases), "NXP": d.n + d.m + 1,
              "XP0": c_array(initial_plant_state(d)), "NRP": max(1, rp.size),
              "RP": ", ".join(c_number(v) for v in rp) if rp.size else "0.0",
              "SAMPLES": sample_count(part), "BOUND": f"{d.divergence_bound:g}",
              "BOUND_C": c_number(d.divergence_bound),
              "H_C": c_number(step), "RING": ring,
              **{f"SZ_{k}": v for k, v in sizes.items() if k != "REF"},
              **{f"SZ_{k}_REF": v for k, v in zip(("ARG", "RES", "IW", "W"), sizes["REF"])}}
    return {"plant_header": render("plant.h.in", values), "plant_source": render("plant.c.in", values)}


def case_list(cases: list) -> str:
    """``"A (ideal), F (dead-zone), ..."``: the labels with what each letter is, for comments and the README."""
    from ..scenarios import CASE_LETTERS
    short = {"A": "the plant alone", "B": "sine disturbance", "C": "pulse disturbance", "F": "dead-zone",
             "H": "saturation", "I": "backlash", "J": "input delay"}
    out = []
    for case in cases:
        what = " + ".join(short.get(x, CASE_LETTERS[x][1]) for x in case.label.split("+"))
        out.append(f"{case.label} ({what})")
    return ", ".join(out)


def sample_count(part) -> int:
    """The design's horizon in sample periods, ``round(T / T_s)`` (at least 1)."""
    return max(1, int(round(part.design.T / part.sample_time)))
