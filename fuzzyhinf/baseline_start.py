"""A baseline design from any design of the same plant, by documented rules (docs/equations.md §15.4).

The rules are in docs/baselines.md.

:func:`baseline_design` turns a design of any kind into a ``pid``, ``smc``
or ``fl`` design for the same plant, simulation and cases (the starting
design of a tuning, the studio's controller buttons, a benchmark):

- **pid** (:func:`pid_start`): the phase-margin rule on the linearised
  nominal model (:func:`linearised_nominal`): crossover ``ω_c = 20/T`` (the
  loop's time constant a twentieth of the horizon, so the step settles in
  about its first fifth), phase margin 60°, the classical ideal-PID shape
  ``T_i = 4 T_d``, derivative filter ``T_f = T_d/10``, roll-off
  ``T_r = 1/(10 ω_c)`` (m ≥ 1); ``T_d`` solves the phase condition at ω_c,
  and ``K_P`` makes ``|L(jω_c)| = 1``.  The PID's phase is at least that of
  ``T_d = 0.25/ω_c`` (the integral's corner at ω_c): a plant that needs less
  lead gets a larger margin than 60°, never an integrator faster than the
  crossover.
- **smc** (:func:`smc_start`): the tracking poles of the design it starts
  from (A1's for ohinf, oiaftsfc and fl; smc's own), else n poles at ``−ω_c``;
  sorted by magnitude, the n − 1 smallest give the sliding poles (real, of
  the same magnitudes) and the largest ``k_l``; ``φ = 0.01 c_1 max(|y_d|, 1)``
  (a hundredth of s on the step, ``s ≈ c_1 ê_1``), ``k_s = k_l φ`` (the boundary
  layer doubles the linear reaching gain); K0 the design's realisable
  observer gain when it has one, else the observer poles at 5× the tracking
  poles' largest magnitude.
- **fl** (:func:`fl_start`): K of the same tracking poles.
"""
from __future__ import annotations

import math

import numpy as np

from .design import Design, parse_design, to_json_number
from .errors import OptionError
from .kinds import BASELINE_KINDS

__all__ = ["linearised_nominal", "crossover_frequency", "pid_start", "smc_start", "fl_start", "baseline_design",
           "tracking_poles", "PHASE_MARGIN", "TI_OVER_TD", "DERIVATIVE_FILTER", "CROSSOVER_HORIZONS"]

#: The rule's phase margin, degrees.
PHASE_MARGIN = 60.0
#: ``T_i / T_d`` of the rule (the classical ideal-PID ratio, equal zeros of the PID).
TI_OVER_TD = 4.0
#: ``N`` of ``T_f = T_d / N``.
DERIVATIVE_FILTER = 10.0
#: ``ω_c = CROSSOVER_HORIZONS / T``.
CROSSOVER_HORIZONS = 20.0


def _nominal_parameters(design: Design) -> dict:
    """The nominal model's parameters: smc's ``controller.smc.nominal``, else ``plant.params``."""
    return dict(design.smc.nominal) if design.smc is not None else dict(design.plant_params)


def _end_value(design: Design) -> float:
    ref = design.reference
    return float(ref.get("value", 1.0)) if ref["kind"] == "step" else float(ref.get("offset", 0.0))


def linearised_nominal(design: Design) -> tuple:
    """``(num, den)`` of the nominal plant linearised at the reference's end point (highest power first).

    The equilibrium ``x* = (r, 0, ..., 0)``, ``r`` the step's value (the
    sine's offset), with ``u^(m) = 0`` and ``u*`` solving ``f(x*, (u*, 0, …)) = 0``
    (m ≥ 1; Newton from 0) or ``u* = −f(x*)/g(x*)`` (m = 0).  Then
    ``G(s) = N(s)/D(s)``, ``D(s) = s^n − Σ a_i s^(i−1)`` with ``a_i = ∂(f + g u^(m))/∂x_i``
    and ``N(s) = g* s^m + Σ_k ∂f/∂u^(k) s^k`` (``N = g*`` for m = 0).
    """
    import casadi as ca

    from .plants import get_plant

    plant = get_plant(design.plant_model, _nominal_parameters(design))
    n, m = design.n, design.m
    x, ub, w = ca.SX.sym("x", n), ca.SX.sym("ub", m), ca.SX.sym("w")
    rhs = ca.SX(plant.f(x, ub)) + ca.SX(plant.g(x, ub)) * w  # x_n' with w = u^(m)
    fun = ca.Function("lin", [x, ub, w], [rhs, ca.jacobian(rhs, x), ca.jacobian(rhs, ub), ca.SX(plant.g(x, ub))])
    xs = np.zeros(n)
    xs[0] = _end_value(design)
    u_star = _equilibrium_input(fun, xs, m)
    ubs = np.zeros(m)
    if m:
        ubs[0] = u_star
    _, jx, ju, g = (np.array(v, float).ravel() for v in fun(xs, ubs, 0.0 if m else u_star))
    den = np.concatenate([[1.0], -jx[::-1]])  # s^n − a_n s^(n−1) − … − a_1
    num = np.concatenate([[float(g[0])], ju[::-1]]) if m else np.array([float(g[0])])
    return num, den


def _equilibrium_input(fun, xs: np.ndarray, m: int) -> float:
    """``u*`` of :func:`linearised_nominal` (0 when Newton does not converge in 50 steps)."""
    if m == 0:
        f = float(fun(xs, np.zeros(0), 0.0)[0])
        g = float(fun(xs, np.zeros(0), 0.0)[3])
        return -f / g if g else 0.0
    u = 0.0
    for _ in range(50):
        ub = np.zeros(m)
        ub[0] = u
        f, _, ju, _ = fun(xs, ub, 0.0)
        slope = float(np.array(ju).ravel()[0])
        if not slope:
            return 0.0
        step = float(f) / slope
        u -= step
        if abs(step) <= 1e-12 * max(1.0, abs(u)):
            return u
    return 0.0


def crossover_frequency(design: Design) -> float:
    """The rule's crossover ``ω_c = 20 / T``, rad/s (T the design's horizon)."""
    return CROSSOVER_HORIZONS / float(design.T)


def _pid_factor(x: float) -> complex:
    """``C(jω_c)/K_P`` of the rule's PID at ``x = ω_c T_d`` (``T_i = 4 T_d``, ``T_f = T_d/10``)."""
    return 1 + 1 / (1j * TI_OVER_TD * x) + 1j * x / (1 + 1j * x / DERIVATIVE_FILTER)


def pid_start(design: Design) -> dict:
    """``controller.pid`` of the phase-margin rule (module docstring), as JSON numbers."""
    num, den = linearised_nominal(design)
    wc = crossover_frequency(design)
    tr = 1 / (10 * wc) if design.m else None
    s = 1j * wc
    loop = np.polyval(num, s) / np.polyval(den, s) / ((tr * s + 1) ** design.m if tr else 1)
    need = math.radians(-180 + PHASE_MARGIN) - np.angle(loop)
    need = (need + math.pi) % (2 * math.pi) - math.pi
    grid = np.geomspace(0.25, 1e3, 4000)
    phases = np.unwrap(np.angle(_pid_factor(grid)))
    top = int(np.argmax(phases))
    if need <= phases[0]:
        x = grid[0]
    elif need >= phases[top]:
        x = grid[top]
    else:  # the phase rises on [grid[0], grid[top]]: bisection
        lo, hi = grid[0], grid[top]
        for _ in range(200):
            mid = math.sqrt(lo * hi)
            lo, hi = (mid, hi) if np.angle(_pid_factor(mid)) < need else (lo, mid)
        x = math.sqrt(lo * hi)
    td = x / wc
    kp = 1 / abs(loop * _pid_factor(x))
    out = {"kp": kp, "ki": kp / (TI_OVER_TD * td), "kd": kp * td, "tf": td / DERIVATIVE_FILTER}
    if tr:
        out["tr"] = tr
    return {k: to_json_number(float(f"{v:.6g}")) for k, v in out.items()}


def tracking_poles(design: Design) -> np.ndarray:
    """The design's tracking poles: A1's (a K), smc's sliding poles with ``−(k_l + k_s/φ)``, else n at −ω_c."""
    if design.kind == "smc":
        c = [float(v) for v in design.smc.coefficients]
        sliding = np.roots([1.0, *c[::-1]]) if c else np.zeros(0)
        reach = float(design.smc.k_linear) + float(design.smc.k_switch) / float(design.smc.boundary)
        return np.concatenate([sliding, [-reach]])
    if len(design.K):
        return np.roots([1.0, *design.K_array[::-1]])
    return np.full(design.n, -crossover_frequency(design))


def _gain_of(poles) -> list:
    """``K = (k_n, ..., k_1)`` with ``det(sI − A1) = Π (s − p)``."""
    return [to_json_number(float(f"{v:.12g}")) for v in np.real(np.poly(poles))[1:][::-1]]


def fl_start(design: Design) -> dict:
    """``controller`` of fl with K of :func:`tracking_poles`."""
    return {"kind": "fl", "K": _gain_of(tracking_poles(design))}


def smc_start(design: Design) -> dict:
    """``controller`` of smc by the rule of the module docstring."""
    sizes = np.sort(np.abs(tracking_poles(design)))
    n = design.n
    sliding, reach = sizes[:n - 1], float(sizes[-1])
    phi = 0.01 * float(np.prod(sliding)) * max(abs(_end_value(design)), 1.0)  # c_1 = Π |sliding poles|
    if len(design.observer_gain):
        K0 = [to_json_number(float(v)) for v in design.observer_gain_array]
    else:
        K0 = [to_json_number(float(f"{v:.12g}")) for v in np.real(np.poly(np.full(n, -5 * sizes[-1])))[1:]]
    smc = {"poles": [to_json_number(float(f"{-p:.6g}")) for p in sliding], "k_linear": to_json_number(float(f"{reach:.6g}")),
           "k_switch": to_json_number(float(f"{reach * phi:.6g}")), "boundary": to_json_number(float(f"{phi:.6g}")),
           "nominal": {k: to_json_number(v) for k, v in _nominal_parameters(design).items()}}
    return {"kind": "smc", "smc": smc, "K0": K0}


def baseline_design(design: Design, kind: str, name: str | None = None) -> Design:
    """The ``kind`` baseline (``"pid"``, ``"smc"``, ``"fl"``) of a design: same plant, n, m, simulation
    and cases, the controller by the rules of the module docstring; no fuzzy and adaptation sections.

    Parameters
    ----------
    design : Design
        A design of any kind for the plant (a design of ``kind`` itself is returned as it is).
    kind : {"pid", "smc", "fl"}
        The baseline of :ref:`§15 <eq-s15>`.
    name : str, optional
        The new design's name (default ``"<design name>_<kind>"``).

    Returns
    -------
    Design
        The baseline design (docs/baselines.md: pid by the phase-margin rule on the linearised nominal
        model, smc and fl from the design's tracking poles).

    Raises
    ------
    OptionError
        ``kind`` when it is not a baseline.

    Examples
    --------
    >>> import fuzzyhinf as fh
    >>> pid = fh.baseline_design(fh.load_design("design/trolley.json"), "pid")   # doctest: +SKIP
    >>> pid.document["controller"]["pid"]                                          # doctest: +SKIP
    {'kp': 0.80452, 'ki': 16.0904, 'kd': 0.0100565, 'tf': 0.00125, 'tr': 0.005}
    """
    if kind not in BASELINE_KINDS:
        raise OptionError("kind", kind, "one of " + ", ".join(repr(k) for k in BASELINE_KINDS))
    if design.kind == kind:
        return design
    doc = {k: v for k, v in design.to_document().items() if k not in ("fuzzy", "adaptation", "tuning", "notes")}
    doc["name"] = name or f"{design.name}_{kind}"
    doc["controller"] = {"kind": "pid", "pid": pid_start(design)} if kind == "pid" else \
        smc_start(design) if kind == "smc" else fl_start(design)
    sim = dict(doc["simulation"])
    if kind == "smc" and "xhat0" not in sim:
        sim["xhat0"] = [to_json_number(float(v)) for v in design.x0]
    if kind != "smc":
        sim.pop("xhat0", None)
    doc["simulation"] = sim
    cases = dict(doc.get("cases", {}))
    if not design.is_baseline:  # case I's and F's defaults come from the u universe, which goes: pin them
        from .scenarios import backlash_half_width, default_case_section
        if design.m and "h" not in cases.get("backlash", {}):
            cases["backlash"] = dict(cases.get("backlash", {}), h=to_json_number(backlash_half_width(design)))
        if "dead_zone" not in cases:
            cases["dead_zone"] = default_case_section(design, "dead_zone")
        doc["cases"] = cases
    doc["description"] = (f"The {kind} baseline of design {design.name!r} (fuzzyhinf.baseline_design, the rules "
                          "of docs/baselines.md).")
    return parse_design(doc, source=design.source)
