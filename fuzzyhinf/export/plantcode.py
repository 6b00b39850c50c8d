"""The design's plant as C for software-in-the-loop tests (``fuzzyhinf export c --with-plant``).

``PREFIX_plant.c`` holds CasADi's code generation of the plant of a design,
behind the actuator and disturbance blocks of each plant-side case of spec §8
(A, B, C, F, H, I, J, alone or combined), advanced over one RK4 step by
:func:`fuzzyhinf.engine.step.rk4_step` — the one RK4 step of the
toolbox — from the expressions the simulator integrates:
:meth:`fuzzyhinf.plants.Plant.dynamics`,
:meth:`fuzzyhinf.scenarios.Scenario.actuator`,
:meth:`~fuzzyhinf.scenarios.Scenario.disturbance`,
:meth:`~fuzzyhinf.scenarios.Scenario.backlash_rate` and
:func:`fuzzyhinf.closedloop.input_chain_rhs`.  The plant parameters, every
value of the case (:meth:`fuzzyhinf.scenarios.Scenario.value_names`: the
disturbances' amplitudes and times, the dead-zone, saturation and backlash
parameters) and the reference values enter as run-time numbers (``static
const`` arrays), as in the simulator's parameter column ``q``, so the
generated arithmetic is the simulator's operation for operation.

The plant state is ``xp = (x, ū, w)``: the plant's n states, its copy of
the input chain ``ū = (u, ..., u^(m−1))`` and the play operator's output w
(case I; unused, derivative 0, in the other cases).  Over a sample period
the wrapper (``templates/plant.c.in``) sets ``ū(t_k)`` to the controller's,
holds ``v_k = u^(m)(t_k)`` and repeats the generated RK4 step ``Q`` times,
keeping the ring buffer of case J's delayed actuator values exactly as the
simulator's driver does (stage j of step k sees stage j of step k − q).

Cases D and E act on the measurement (random draws of NumPy's generator)
and case G on the controller's gains: they are not plant cases
(:data:`NOT_PLANT_CASES` says what to do instead).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..design import DesignError
from ..errors import OptionError

#: The case letters whose blocks belong to the plant (spec §8): the disturbances B, C and the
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


def built_plant(design, symbols: dict):
    """The design's plant with ``symbols`` for its run-time parameters (else its numbers)."""
    from ..plants import get_plant, symbolic_plant
    return symbolic_plant(design.plant_model, symbols) if symbols else get_plant(design.plant_model,
                                                                                  design.plant_params)


def case_functions(design, case: PlantCase, step: float, name: str) -> tuple:
    """The generated functions of one case: the RK4 step and the initial actuator values.

    Returns
    -------
    step_fn : casadi.Function
        ``(t, xp, v, delayed, pp) -> (xp_next, act)``: one RK4 step of
        ``h = step`` from ``t`` (the plant's stage times ``t, t + h/2, t + h``)
        with ``v`` held; ``delayed`` holds case J's actuator values ``(ū_plant, v_plant)`` of
        the four stages of the step q steps earlier, ``act`` those of this
        step's four stages; ``pp`` the plant parameters, then the case's
        values (:meth:`~fuzzyhinf.scenarios.Scenario.value_names`).
    init_fn : casadi.Function
        ``(xp, pp) -> act0``: what the plant sees before t = τ in case J (u(0)
        held with zero derivatives, behind the other actuator blocks), as the
        simulator's ``delay_initial_parametric``.
    """
    import casadi as ca

    from .. import closedloop
    from ..engine.step import rk4_step
    n, m, scenario = design.n, design.m, case.scenario
    names, _ = plant_parameters(design)
    pp, par = _symbols(ca, "pp", list(names) + list(scenario.value_names()))
    plant = built_plant(design, {k: par[k] for k in names})
    if scenario.value_names():  # every case value a run-time number, as in the simulator's q
        scenario = scenario.with_values([par[k] for k in scenario.value_names()])
    na = m + 1
    t, v = ca.SX.sym("t"), ca.SX.sym("v")
    xp, delayed = ca.SX.sym("xp", n + m + 1), ca.SX.sym("delayed", 4 * na)
    acts = [None] * 4

    def stage(j, tt, z):
        """Stage j (0..3) of the RK4 step: the plant's derivative, this stage's actuator values in acts[j]."""
        x, ub, w = z[:n], z[n:n + m], z[n + m]
        ub_p, v_p = scenario.actuator(ub, v, w if scenario.backlash is not None else None)
        acts[j] = ca.vertcat(ub_p, v_p)
        if case.delay_steps:  # case J: the plant sees stage j of the step delay_steps steps earlier
            ub_p, v_p = delayed[j * na:j * na + m], delayed[j * na + m]
        dw = scenario.backlash_rate(ub, v, w) if scenario.backlash is not None else ca.SX(0.0)
        chain = closedloop.input_chain_rhs(ub, v) if m else ca.SX(0, 1)
        return ca.vertcat(plant.dynamics(x, ub_p, v_p, scenario.disturbance(tt)), chain, dw), None

    nxt, _ = rk4_step(stage, t, xp, step)  # the one RK4 of the package
    step_fn = ca.Function(f"{name}_step", [t, xp, v, delayed, pp], [nxt, ca.vertcat(*acts)],
                          ["t", "xp", "v", "delayed", "pp"], ["xp_next", "act"])
    ub0 = ca.vertcat(xp[n:n + min(m, 1)], ca.SX.zeros(max(m - 1, 0)))
    a_u, a_v = scenario.actuator(ub0, ca.SX(0.0), xp[n + m] if scenario.backlash is not None else None)
    init_fn = ca.Function(f"{name}_init", [xp, pp], [ca.vertcat(a_u, a_v)], ["xp", "pp"], ["act0"])
    return step_fn, init_fn


def reference_function(design, name: str):
    """``(t, rp) -> (y_d, ..., y_d^(n))`` with the reference's run-time values ``rp`` (as the simulator's)."""
    import casadi as ca

    from ..closedloop import REFERENCE_VALUES, reference_sx
    keys = REFERENCE_VALUES.get(design.reference["kind"], ())
    rp, par = _symbols(ca, "rp", keys)
    t = ca.SX.sym("t")
    return ca.Function(name, [t, rp], [ca.vertcat(*reference_sx(design.reference, t, design.n, par))],
                       ["t", "rp"], ["r"])


def reference_values(design) -> np.ndarray:
    """The numbers of ``rp`` (:func:`reference_function`), as :meth:`ClosedLoop.parameter_values` reads them."""
    from ..closedloop import REFERENCE_VALUES
    defaults = {"value": 1.0, "offset": 0.0}
    keys = REFERENCE_VALUES.get(design.reference["kind"], ())
    return np.array([float(design.reference.get(k, defaults.get(k))) for k in keys])


def initial_plant_state(design) -> np.ndarray:
    """``xp(0) = (x(0), ū(0), w(0) = u(0))`` (w as the simulator starts the play operator, spec §8 I)."""
    w0 = design.u0[:1] if design.m else np.zeros(1)
    return np.concatenate([design.x0, design.u0, w0]).astype(float)


def plant_code(design, cases: list, step: float, prefix: str) -> tuple[str, dict]:
    """CasADi's C code of every case's RK4 step and initial actuator values, and of the reference.

    Functions ``PREFIX_plant_cg_step<i>``, ``PREFIX_plant_cg_init<i>`` (case i
    of ``cases``) and ``PREFIX_plant_cg_reference``.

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
        functions = case_functions(design, case, step, f"{prefix}_plant_cg")
        check_first_step(design, case, *functions)
        for fn in functions:
            named = ca.Function(f"{fn.name()}{i}", fn.sx_in(), fn.call(fn.sx_in()), fn.name_in(), fn.name_out())
            gen.add(named)
            largest = [max(a, int(b)) for a, b in zip(largest, _sizes(named))]
    ref = reference_function(design, f"{prefix}_plant_cg_reference")
    gen.add(ref)
    sizes = dict(zip(("ARG", "RES", "IW", "W"), largest))
    sizes["REF"] = tuple(max(1, int(b)) for b in _sizes(ref))
    return silence_unused_parameters(gen.dump()), sizes


def check_first_step(design, case: PlantCase, step_fn, init_fn) -> None:
    """Refuse a plant whose first RK4 step from x(0) is not finite (a plant CasADi cannot represent).

    A plant written with NumPy or ``math`` functions may build from CasADi
    symbols without an error and still be garbage (NaN constants).

    Raises
    ------
    OptionError
        Option ``--with-plant``.
    """
    _, base = plant_parameters(design)
    pp = np.concatenate([base, np.asarray(case.scenario.values(), float)])
    xp0 = initial_plant_state(design)
    act0 = np.asarray(init_fn(xp0, pp), float).ravel()
    nxt, _ = step_fn(0.0, xp0, 0.0, np.tile(act0, 4), pp)
    if not np.all(np.isfinite(np.asarray(nxt, float))):
        raise OptionError("--with-plant", design.plant_model,
                          f"a plant whose expressions CasADi can evaluate: its RK4 step from x(0) under case "
                          f"{case.label} is not finite (f or g built with NumPy or math functions in place of "
                          f"CasADi's?)")


def _sizes(fn) -> tuple:
    return fn.sz_arg(), fn.sz_res(), fn.sz_iw(), fn.sz_w()


def plant_texts(part, prefix: str, cases: list) -> dict:
    """The texts of ``PREFIX_plant.h`` and ``PREFIX_plant.c`` (keys ``plant_header``, ``plant_source``)."""
    from .ctext import c_array, c_number, header_values, render
    d = part.design
    step = part.sample_time / part.substeps
    code, sizes = plant_code(d, cases, step, prefix)
    _, base = plant_parameters(d)
    data, table, switch = [], [], []
    for i, case in enumerate(cases):
        pp = np.concatenate([base, np.asarray(case.scenario.values(), float)])
        data.append(f"static const double {prefix}_plant_pp{i}[{max(1, pp.size)}] = {{\n"
                    f"{c_array(pp) if pp.size else '    0.0'}\n}};")
        table.append(f'    {{"{case.label}", {case.delay_steps}L, {prefix}_plant_pp{i}}},')
        for which, fn in enumerate(("step", "init")):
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
