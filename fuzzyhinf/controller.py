"""The controller of the closed loop, one function per section of docs/equations.md (§2–§6, §11).

§2 errors: :func:`tracking_errors` · §3 / §11 fuzzy systems:
:func:`fuzzy_regressors` (basis in :mod:`fuzzyhinf.fuzzy`) · §4 / §11 control
law, H∞ and compensation terms: :func:`control_law` · §5 observer:
:func:`observer_rhs` · §6 filters L⁻¹(s): :func:`filter_bank_rhs`; adaptive
laws: :func:`adaptive_laws` with :func:`wang_projection` (θ_f and θ_g) and
:func:`epsilon_rule`; the step projection after every integration step:
:func:`step_projection`.  :func:`controller_dynamics` wires them once: the
controller's law and its states' derivative, which the closed loop
(:class:`fuzzyhinf.closedloop.ClosedLoop`) and the controller on its own
(:class:`fuzzyhinf.controller_part.ControllerPart`) both use.

Controller kinds
----------------
What the closed loop needs of a controller is one :class:`ControllerKind`:
its state blocks, its entries of the parameter column, their numbers, its
initial state, its law and states' derivative (:func:`controller_dynamics`
for the adaptive fuzzy controllers) and the blocks its step projection and
adaptation flag act on.  :data:`CONTROLLER_KINDS` maps ``controller.kind`` to
it; the builders wire a kind with the one plant side
(:mod:`fuzzyhinf.plant_side`), so a new kind of controller is one
:class:`ControllerKind` added there.  The equations of a kind read the design
through a :class:`ControllerStructure`, resolved once
(:func:`controller_structure`).  Five kinds: :data:`ADAPTIVE_FUZZY` (``ohinf``,
``oiaftsfc``) and the baselines of docs/equations.md §15 (:data:`PID`, :data:`SMC`,
:data:`FL`, their equations in :mod:`fuzzyhinf.baselines`); what each knows of
the plant and whether it is realisable: :data:`fuzzyhinf.kinds.KIND_FACTS`.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from . import baselines, fuzzy
from .design import Design, DesignError
from .layout import controller_blocks
from .linear import input_vector, shift_matrix
from .parameter_column import controller_parameter_names, controller_parameter_values
from .plant_side import input_chain_rhs
from .rule_loops import rule_dots, rule_map

__all__ = ["tracking_errors", "fuzzy_regressors", "control_law", "observer_rhs", "filter_bank_rhs",
           "SPHERE_TOLERANCE", "wang_projection", "epsilon_rule", "adaptive_laws", "step_projection",
           "controller_dynamics", "ControllerStructure", "controller_structure", "ControllerKind",
           "ADAPTIVE_FUZZY", "PID", "SMC", "FL", "CONTROLLER_KINDS", "controller_kind", "OBSERVER_FORMS"]

#: The observer forms of docs/equations.md §5.
OBSERVER_FORMS = ("error", "model")


@dataclass(frozen=True)
class ControllerStructure:
    """What a controller's equations need of a design, resolved once (:func:`controller_structure`).

    The attributes are the :class:`~fuzzyhinf.design.Design`'s of the same
    names (so the section functions take either), with ``observer_form``
    the one the loop is built with.  The baselines (docs/equations.md §15) add
    ``plant_model``, ``nominal`` (smc: the nominal model's parameters, every
    one of the plant's, as ``(key, value)`` pairs), ``symbolic_nominal``
    (those are entries ``nominal.<key>`` of ``q``, the plant taking run-time
    parameters; else numbers of the loop) and ``anti_windup`` (pid).
    """

    kind: str
    n: int
    m: int
    observer_form: str
    compensation: bool
    fuzzy_inputs: tuple
    g_inputs: tuple | None
    interval_type2: bool
    type_reduction: str
    bmm_weight: float
    g_regressor: str
    own_g_bank: bool
    step_projection: bool
    regressor_size: int
    theta_g_size: int
    eps_indices: tuple
    plant_model: str = ""
    nominal: tuple = ()
    symbolic_nominal: bool = False
    anti_windup: bool = False

    def epsilon_indices(self) -> np.ndarray:
        """The entries of θ_g the ε rule applies to (:meth:`Design.epsilon_indices`)."""
        return np.asarray(self.eps_indices, int)


def controller_structure(design: Design, observer_form: str | None = None) -> ControllerStructure:
    """The :class:`ControllerStructure` of a design (``observer_form`` overrides the design's).

    Raises
    ------
    DesignError
        Field ``controller.observer_form`` when it is not ``"error"`` or ``"model"``.
    """
    if design.is_baseline:
        return _baseline_structure(design, observer_form)
    form = observer_form or design.observer_form
    if form not in OBSERVER_FORMS:
        raise DesignError("controller.observer_form", form, "'error' or 'model'")
    d = design
    return ControllerStructure(
        kind=d.kind, n=d.n, m=d.m, observer_form=form, compensation=d.compensation, fuzzy_inputs=d.fuzzy_inputs,
        g_inputs=d.g_inputs, interval_type2=d.interval_type2, type_reduction=d.type_reduction,
        bmm_weight=float(d.bmm_weight), g_regressor=d.g_regressor, own_g_bank=d.own_g_bank,
        step_projection=d.step_projection, regressor_size=d.regressor_size, theta_g_size=d.theta_g_size,
        eps_indices=tuple(int(i) for i in d.epsilon_indices()))


def _baseline_structure(design: Design, observer_form: str | None) -> ControllerStructure:
    """:func:`controller_structure` of a baseline (docs/equations.md §15): no fuzzy system; smc's nominal model."""
    from .plants import accepts_symbols, plant_values
    if observer_form is not None and observer_form != design.observer_form:
        raise DesignError("controller.observer_form", observer_form,
                          f"no observer form for controller.kind {design.kind!r} (smc's observer is the model form "
                          "of docs/baselines.md; pid and fl have none)")
    d, nominal = design, ()
    if d.kind == "smc":
        try:
            nominal = tuple(plant_values(d.plant_model, d.smc.nominal).items())
        except DesignError as exc:  # the nominal model is checked as a plant's parameters are
            raise DesignError(exc.field.replace("plant.params", "controller.smc.nominal"), exc.value,
                              exc.expected) from None
    return ControllerStructure(
        kind=d.kind, n=d.n, m=d.m, observer_form=d.observer_form, compensation=False, fuzzy_inputs=(),
        g_inputs=None, interval_type2=False, type_reduction="nie_tan", bmm_weight=0.5, g_regressor=d.g_regressor,
        own_g_bank=False, step_projection=False, regressor_size=0, theta_g_size=0, eps_indices=(),
        plant_model=d.plant_model, nominal=nominal, symbolic_nominal=accepts_symbols(d.plant_model),
        anti_windup=d.kind == "pid" and d.pid.anti_windup is not None)


def tracking_errors(Yd: list, xhat, ym):
    """docs/equations.md §2: ``ê = Y_d − x̂`` (column) and the measured ``ẽ1 = x̂1 − y_m``."""
    n = xhat.numel()
    ehat = ca.vertcat(*Yd[:n]) - xhat
    return ehat, xhat[0] - ym


def fuzzy_regressors(design: Design, xhat, ubar, par: dict | None = None):
    """docs/equations.md §3 (zero-order TS basis ξ(z), z = (x̂, ū)), §3.1 (interval type-2) or §11 (first order).

    ``par`` is :func:`unpack_parameters` of the parameter column: the set
    centres and widths, the footprints and η are its entries
    (``par["fuzzy"]``); without it, the numbers of the design.

    Returns
    -------
    xi_f, xi_g : SX columns
        Regressors of f̂ and ĝ; the same object when ĝ shares f̂'s partition.
    """
    values = (par or {}).get("fuzzy", {})
    inputs_f, inputs_g = design.fuzzy_inputs, design.g_inputs
    if design.kind == "oiaftsfc":
        xi_f = fuzzy.first_order_regressor_sx(xhat, ubar, inputs_f, values.get("inputs"))
        xi_g = xi_f if inputs_g is None else fuzzy.first_order_regressor_sx(xhat, ubar, inputs_g,
                                                                             values.get("g_inputs"))
    else:
        z = ca.vertcat(xhat, ubar)
        reducer = design.type_reduction if design.interval_type2 else None
        eta = values.get("bmm_weight", float(design.bmm_weight))
        xi_f = fuzzy.basis_sx(z, inputs_f, values.get("inputs"), reducer, eta)
        xi_g = xi_f if inputs_g is None else fuzzy.basis_sx(z, inputs_g, values.get("g_inputs"), reducer, eta)
    return xi_f, xi_g


def control_law(design: Design, fhat, ghat, yd_n, ehat, et1, par: dict) -> dict:
    """docs/equations.md §4 (OH∞IAZTSFC) or §11 (competitor): v = u^(m) and its robust terms.

    ``v = (−f̂ + y_d^(n) + Kᵀê − u_h − u_s) / ĝ`` with ``u_h = −ẽ1/λ`` and
    ``u_s = −(P0K0)ᵀê`` (``P0K0`` from the parameter column, 0 when the
    compensation term is off); v is NaN where ĝ ≤ 0 (``guard = ĝ``, reported
    as a divergence).  The competitor has neither term and floors ĝ at ε
    (``guard = 1``).

    Returns
    -------
    dict
        ``v``, ``uh``, ``us``, ``guard``, ``Kt_e`` (Kᵀê, which the error-form
        observer reuses).
    """
    Kt_e = ca.dot(par["K"], ehat)
    if design.kind == "oiaftsfc":
        v = (-fhat + yd_n + Kt_e) / ca.fmax(ghat, par["epsilon"])
        return {"v": v, "uh": ca.SX(0.0), "us": ca.SX(0.0), "guard": ca.SX(1.0), "Kt_e": Kt_e}
    uh = -et1 / par["lambda"]
    us = -ca.dot(par["P0K0"], ehat) if design.compensation else ca.SX(0.0)
    num = -fhat + yd_n + Kt_e - uh - us
    v = ca.if_else(ghat > 0, num / ghat, np.nan)
    return {"v": v, "uh": uh, "us": us, "guard": ghat, "Kt_e": Kt_e}


def observer_rhs(form: str, xhat, yd_n, Kt_e, fhat, ghat, v, K0, et1):
    """docs/equations.md §5: ``x̂'`` of the "error" or the "model" observer form.

    ``error``: ``A0 x̂ + B (y_d^(n) + Kᵀê) − K0 ẽ1``;
    ``model``: ``A0 x̂ + B (f̂ + ĝ v) − K0 ẽ1`` (K0 the realisable gain).
    """
    n = xhat.numel()
    A0 = ca.DM(shift_matrix(n))
    B = ca.DM(input_vector(n))
    drive = (yd_n + Kt_e) if form == "error" else (fhat + ghat * v)
    return ca.mtimes(A0, xhat) + B * drive - K0 * et1


def filter_bank_rhs(states, regressor, alpha, order: int, factor=None):
    """docs/equations.md §6: every component of ``regressor`` (times ``factor``) through ``1/L(s) = 1/(s + α)^order``.

    The realisation is the cascade of ``order`` first-order lags ``1/(s + α)``:

        z_1' = −α z_1 + ξ,    z_k' = −α z_k + z_{k−1} (k = 2..order),    L⁻¹(s) ξ = z_order,

    so state ``z_k`` is ``ξ`` filtered k times.  α enters each state once and
    linearly (no binomial coefficients, no powers of α: every α is exact, and
    the states are scaled alike for a large α), and α is a run-time entry of
    the parameter column (docs/equations.md §13); the realisation is the same
    ``1/(s + α)^order`` as any other (RK4 is invariant under a linear change
    of the state coordinates, so another realisation differs in rounding only).

    Parameters
    ----------
    states : SX, shape (order·M,)
        Filter states, component by component: entries ``j·order .. j·order
        + order − 1`` are ``z_1 .. z_order`` of regressor component j.
    regressor : SX, shape (M,)
    alpha : SX or float
        The filter pole −α (rad/s).
    order : int
        n − 1; 0 means no filter (n = 1).
    factor : SX, optional
        A scalar every component is multiplied by before the filter (v, for
        the θ_g regressor ``L⁻¹(s)(ξ_g v)``); default none.

    Returns
    -------
    filtered, dstates : SX
        ``L⁻¹(s) (regressor·factor)`` (shape (M,)) and the filter states'
        derivative, one per-rule Function for every component
        (:func:`fuzzyhinf.rule_loops.rule_map`: a loop over the rules).
    """
    if order == 0:
        return (regressor if factor is None else regressor * factor), ca.SX(0, 1)
    rules = regressor.numel()
    if factor is None:
        rates = rule_map(_lag_cascade, rules, [states, regressor], [alpha])[0]
    else:
        rates = rule_map(_lag_cascade_of_product, rules, [states, regressor], [alpha, factor])[0]
    return states[order - 1::order], rates


def _lag_cascade(z, drive, alpha):
    """One component's cascade ``z_1' = −α z_1 + drive``, ``z_k' = −α z_k + z_{k−1}``."""
    gain = -alpha
    inputs = [drive] + [z[k] for k in range(z.numel() - 1)]
    return [ca.vertcat(*(gain * z[k] + inputs[k] for k in range(z.numel())))]


def _lag_cascade_of_product(z, component, alpha, factor):
    """:func:`_lag_cascade` of ``component·factor``."""
    return _lag_cascade(z, component * factor, alpha)


#: Relative band ``|θ|² ≥ M²(1 − SPHERE_TOLERANCE)`` in which the norm rules treat θ as on the
#: sphere when the step projection is on (see :func:`wang_projection`).
SPHERE_TOLERANCE = 1e-12


def wang_projection(theta, rate, regressor, bound, sphere_tolerance: float = 0.0):
    """docs/equations.md §6: the law ``θ' = −rate · regressor`` kept inside the ball ``|θ| ≤ bound``.

    When ``|θ| ≥ bound`` and the law points outward (``rate·θᵀregressor < 0``)
    its radial part is removed: ``θ' = −rate·regressor + rate·θ θᵀregressor/|θ|²``.
    ``rate = γ1 ẽ1`` with the regressor ξ_f' for θ_f; ``γ2 ẽ1 v`` with ξ_g'
    (v1 law) or ``γ2 ẽ1`` with φ_g = L⁻¹(ξ_g v) (v2 law) for θ_g.

    ``sphere_tolerance`` widens the test to ``|θ|² ≥ bound²(1 − tol)``.  With
    the step projection on, θ is put back *on* the sphere after every step,
    exact only to rounding; read literally, the rule would then be decided by
    the last bit of |θ|², and the choice changes the next step at first order
    (the θ_g retraction is not radial).  The closed loop passes
    :data:`SPHERE_TOLERANCE` then, and 0 (the literal v1 rule) otherwise.
    """
    norm2, along = rule_dots([(theta, theta), (theta, regressor)])
    limit = bound ** 2 if sphere_tolerance == 0 else bound ** 2 * (1.0 - sphere_tolerance)
    outward = ca.logic_and(norm2 >= limit, rate * along < 0)
    radial = rate * along / ca.fmax(norm2, 1e-300)
    return rule_map(_projected_law, theta.numel(), [regressor, theta], [rate, outward, radial])[0]


def _projected_law(regressor, theta, rate, outward, radial):
    """One component of :func:`wang_projection`'s law (``coef·θ`` is SX's ``outward ? radial·θ : 0``)."""
    coef = ca.if_else(outward, radial, 0.0)
    return [(-rate) * regressor + coef * theta]


def epsilon_rule(theta, law, indices, eps):
    """docs/equations.md §6: a component ``θ_i ≤ ε`` (i in ``indices``) whose law would decrease it stays put."""
    rows = [law[i] for i in range(law.numel())]
    indices = [int(i) for i in indices]
    if indices:
        kept = rule_map(_epsilon_row, len(indices), [theta[indices], law[indices]], [eps])[0]
        for j, i in enumerate(indices):
            rows[i] = kept[j]
    return ca.vertcat(*rows)


def _epsilon_row(theta, law, eps):
    """One component of :func:`epsilon_rule`."""
    return [ca.if_else(ca.logic_or(theta > eps, law >= 0), law, 0.0)]


def adaptive_laws(design: Design, theta_f, theta_g, xif_filt, phi_g, et1, v, par: dict):
    """docs/equations.md §6: ``θ_f'`` and ``θ_g'`` with the Wang projection (norm rule first, ε rule last).

    ``phi_g`` is ``ξ_g'`` (``g_regressor = "spec"``, multiplied by v in the
    law) or ``φ_g = L⁻¹(s)(ξ_g v)`` (``"filtered_product"``, the v2 default).
    """
    et1_g2 = par["gamma2"] * et1
    rate_g = et1_g2 if design.g_regressor == "filtered_product" else et1_g2 * v
    tol = SPHERE_TOLERANCE if design.step_projection else 0.0
    dthf = wang_projection(theta_f, par["gamma1"] * et1, xif_filt, par["M_f"], tol)
    dthg = wang_projection(theta_g, rate_g, phi_g, par["M_g"], tol)
    return dthf, epsilon_rule(theta_g, dthg, design.epsilon_indices(), par["epsilon"])


def step_projection(theta_f, theta_g, eps_indices, par: dict):
    """docs/equations.md §6 "step projection": retract θ onto its constraint sets after a step.

    θ_f: ``θ_f·M_f/|θ_f|`` when ``|θ_f| > M_f``.  θ_g: ``max(θ_g,i, ε)`` on
    ``eps_indices``; then, when ``|θ_g| > M_g``, ``b + r w`` with ``b`` = ε on
    those components and 0 elsewhere, ``w = θ_g − b`` and ``r`` the larger
    root of ``|b + r w|² = M_g²`` (needs ``|b| < M_g``, which the design
    loader ensures).

    Returns
    -------
    theta_f, theta_g : SX
        The retracted parameter vectors.
    """
    Mf, Mg, eps = par["M_f"], par["M_g"], par["epsilon"]
    nf = ca.sqrt(rule_dots([(theta_f, theta_f)])[0])  # |θ_f|, casadi.norm_2's sum
    scale = ca.if_else(nf > Mf, Mf / nf, 1.0)  # θ_f · 1.0 = θ_f: one scale for every component
    thf = rule_map(_scaled, theta_f.numel(), [theta_f], [scale])[0]
    mask = np.zeros(theta_g.numel())
    indices = [int(i) for i in eps_indices]
    mask[indices] = 1.0
    rows = [theta_g[i] for i in range(theta_g.numel())]
    if indices:
        raised = rule_map(_floor, len(indices), [theta_g[indices]], [eps])[0]
        for j, i in enumerate(indices):
            rows[i] = raised[j]
    floored = ca.vertcat(*rows)
    b = ca.DM(mask) * eps
    w = floored - b
    a, beta, c = ca.dot(w, w), ca.dot(b, w), ca.dot(b, b) - Mg ** 2
    root = ca.sqrt(beta ** 2 - a * c)
    # larger root of a r² + 2 β r + c = 0 (c < 0), in the form without cancellation
    r = ca.if_else(beta >= 0, -c / (beta + root), (root - beta) / ca.fmax(a, 1e-300))
    thg = ca.if_else(rule_dots([(floored, floored)])[0] > Mg ** 2, b + r * w, floored)
    return thf, thg


def _scaled(theta, scale):
    """One component of the θ_f retraction of :func:`step_projection`."""
    return [theta * scale]


def _floor(theta, eps):
    """One component's floor ``max(θ_g,i, ε)`` of :func:`step_projection`."""
    return [ca.fmax(theta, eps)]


def controller_dynamics(design: Design | ControllerStructure, block: dict, ym, Yd: list, par: dict,
                        v_held=None, plant=None) -> dict:
    """The controller part of the loop (docs/equations.md §2–§6) wired once: its law and its states' derivative.

    Parameters
    ----------
    design : ControllerStructure or Design
        The loop's controller (:func:`controller_structure`; a design is read
        with its own observer form).
    block : dict of str to SX
        The controller's state blocks ``xhat``, ``ubar``, ``theta_f``,
        ``theta_g``, ``zf``, ``zg`` (see :func:`state_layout`).
    ym : SX
        The measurement the controller sees.
    Yd : list of SX, length n + 1
        ``(y_d, ..., y_d^(n))``.
    par : dict
        :func:`unpack_parameters` of the parameter column (gains, α, the fuzzy
        systems' centres and widths ...).
    v_held : SX, optional
        The v the states are integrated with; default the law's own v (the
        continuous loop).  A sampled-data controller (docs/equations.md §14) holds the v of
        the last sample.
    plant : Plant, optional
        The loop's plant (not read: the fuzzy controllers know nothing of it;
        :func:`fuzzyhinf.baselines.fl_equations` needs it).

    Returns
    -------
    dict
        ``ds`` (the derivative of ``(x̂, ū, θ_f, θ_g, z_f, z_g)``, in the
        state order), ``v`` (the v the states see), ``guard`` (ĝ, or 1 for the
        competitor: :func:`control_law`), ``law`` (:func:`control_law`),
        ``fhat``, ``ghat``, ``ehat``, ``et1``, and ``signals``: the
        controller's outputs of :data:`fuzzyhinf.loop_signals.SIGNALS`
        (``ehat1``, ``etilde1``, ``fhat``, ``ghat``, ``uh``, ``us``) and
        ``output_estimate`` (x̂1, of which the loop's ``etilde1_true`` is the
        error).
    """
    n = design.n
    xh, ub, thf, thg = (block[k] for k in ("xhat", "ubar", "theta_f", "theta_g"))
    ehat, et1 = tracking_errors(Yd, xh, ym)
    xi_f, xi_g = fuzzy_regressors(design, xh, ub, par)
    fhat, ghat = _approximators(thf, thg, xi_f, xi_g)
    law = control_law(design, fhat, ghat, Yd[n], ehat, et1, par)
    v = law["v"] if v_held is None else v_held
    dxh = observer_rhs(design.observer_form, xh, Yd[n], law["Kt_e"], fhat, ghat, v, par["K0"], et1)
    xif_filt, dzf = filter_bank_rhs(block["zf"], xi_f, par["alpha"], n - 1)
    if design.own_g_bank:  # with g_regressor "filtered_product" this bank filters ξ_g·v
        product = design.g_regressor == "filtered_product"
        phi_g, dzg = filter_bank_rhs(block["zg"], xi_g, par["alpha"], n - 1, v if product else None)
    else:
        phi_g, dzg = xif_filt, ca.SX(0, 1)
    dthf, dthg = adaptive_laws(design, thf, thg, xif_filt, phi_g, et1, v, par)
    ds = ca.vertcat(dxh, input_chain_rhs(ub, v), dthf, dthg, dzf, dzg)
    signals = {"ehat1": ehat[0], "etilde1": et1, "fhat": fhat, "ghat": ghat, "uh": law["uh"], "us": law["us"],
               "output_estimate": xh[0]}
    return {"ds": ds, "v": v, "guard": law["guard"], "law": law, "fhat": fhat, "ghat": ghat, "ehat": ehat,
            "et1": et1, "signals": signals}


def _approximators(theta_f, theta_g, xi_f, xi_g) -> tuple:
    """docs/equations.md §3: ``f̂ = θ_fᵀξ_f``, ``ĝ = θ_gᵀξ_g`` (one reduction over the rules when the sizes agree)."""
    if theta_f.numel() == theta_g.numel():
        fhat, ghat = rule_dots([(theta_f, xi_f), (theta_g, xi_g)])
        return fhat, ghat
    return rule_dots([(theta_f, xi_f)])[0], rule_dots([(theta_g, xi_g)])[0]


@dataclass(frozen=True)
class ControllerKind:
    """One kind of controller as the closed loop wires it (see the module docstring).

    Attributes
    ----------
    blocks : callable
        ``blocks(cs) -> ((name, size), ...)``: the controller's state, in order,
        between the plant's ``x`` and the ``sampled`` block.  It has a block
        ``ubar``, the input chain ``(u, ..., u^(m−1))`` of docs/equations.md §1 that the
        plant side reads (length 0 for m = 0).
    parameter_names : callable
        ``parameter_names(cs) -> tuple of str``: its entries of ``q`` (the first
        ones; :func:`fuzzyhinf.parameter_column.parameter_names` appends the
        plant's, the reference's and the scenario's).
    parameter_values : callable
        ``parameter_values(design) -> ndarray``: their numbers.
    initial_state : callable
        ``initial_state(design) -> dict`` block name -> initial values (blocks
        left out start at 0).
    equations : callable
        ``equations(cs, block, ym, Yd, par, v_held=None, plant=None) -> dict``
        with ``ds`` (the derivative of its blocks, in order), ``v`` (the v its
        states see), ``guard`` (a stage with ``guard ≤ 0`` is a divergence)
        and ``signals`` (see :func:`controller_dynamics`).  ``block`` holds
        every block of the state column (the plant's ``x`` too, which only fl
        reads), ``plant`` the loop's plant with its run-time parameters.
    adaptive : tuple of str
        Consecutive blocks of adapted parameters: frozen by the exported
        controller's adaptation flag, retracted by ``projection``.
    projection : callable or None
        ``projection(cs, block, par) -> dict`` block -> the ``adaptive``
        blocks after a step (docs/equations.md §6 step projection), or None when the
        design has none.
    initial_state_paths : tuple of str
        Design paths other than the initial-state fields whose values enter
        ``initial_state`` (pid's ``x_D(0) = y_d(0) − y(0)`` reads ``simulation.x0``
        and the reference): an ensemble that varies one of them builds each
        run's initial state from its design.
    needs_plant_state : bool
        Whether the equations read the plant's true state and model (fl): no
        controller part of its own, so no export.
    """

    blocks: Callable
    parameter_names: Callable
    parameter_values: Callable
    initial_state: Callable
    equations: Callable
    adaptive: tuple = ()
    projection: Callable | None = None
    initial_state_paths: tuple = ()
    needs_plant_state: bool = False


def _fuzzy_blocks(cs) -> tuple:
    return controller_blocks(cs.n, cs.m, cs.regressor_size, cs.theta_g_size, cs.own_g_bank)


def _fuzzy_initial_state(design: Design) -> dict:
    """x̂(0), ū(0) from ``simulation``; θ_f(0), θ_g(0) from ``adaptation`` (filters at 0)."""
    return {"xhat": design.xhat0, "ubar": design.u0, "theta_f": design.initial_theta_f(),
            "theta_g": design.initial_theta_g()}


def _fuzzy_projection(cs, block: dict, par: dict):
    """:func:`step_projection` of θ_f and θ_g when the design has it on, else None."""
    if not cs.step_projection:
        return None
    thf, thg = step_projection(block["theta_f"], block["theta_g"], cs.epsilon_indices(), par)
    return {"theta_f": thf, "theta_g": thg}


#: The observer-based adaptive fuzzy controllers: the proposed OH∞IAZTSFC (``"ohinf"``, docs/equations.md §2–§6)
#: and the first-order TS competitor (``"oiaftsfc"``, docs/equations.md §11), one set of equations.
ADAPTIVE_FUZZY = ControllerKind(blocks=_fuzzy_blocks, parameter_names=controller_parameter_names,
                                parameter_values=controller_parameter_values, initial_state=_fuzzy_initial_state,
                                equations=controller_dynamics, adaptive=("theta_f", "theta_g"),
                                projection=_fuzzy_projection)

#: The filtered PID of docs/equations.md §15.1 (``"pid"``): states ``x_I``, ``x_D`` and the roll-off chain ū.
PID = ControllerKind(blocks=baselines.kind_blocks, parameter_names=baselines.baseline_parameter_names,
                     parameter_values=baselines.baseline_parameter_values,
                     initial_state=baselines.baseline_initial_state, equations=baselines.pid_equations,
                     initial_state_paths=("simulation.x0", "simulation.reference"))
#: Sliding mode with the model-form observer on the nominal model, docs/equations.md §15.2 (``"smc"``): states x̂, ū.
SMC = ControllerKind(blocks=baselines.kind_blocks, parameter_names=baselines.baseline_parameter_names,
                     parameter_values=baselines.baseline_parameter_values,
                     initial_state=baselines.baseline_initial_state, equations=baselines.smc_equations)
#: Feedback linearisation with the exact model and the true state, docs/equations.md §15.3 (``"fl"``; the bound, not
#: realisable): state ū only.
FL = ControllerKind(blocks=baselines.kind_blocks, parameter_names=baselines.baseline_parameter_names,
                    parameter_values=baselines.baseline_parameter_values, initial_state=baselines.baseline_initial_state,
                    equations=baselines.fl_equations, needs_plant_state=True)

#: ``controller.kind`` -> its :class:`ControllerKind`.
CONTROLLER_KINDS = {"ohinf": ADAPTIVE_FUZZY, "oiaftsfc": ADAPTIVE_FUZZY, "pid": PID, "smc": SMC, "fl": FL}


def controller_kind(kind: str) -> ControllerKind:
    """The :class:`ControllerKind` of ``controller.kind`` (DesignError naming the field when unknown)."""
    if kind not in CONTROLLER_KINDS:
        raise DesignError("controller.kind", kind, "one of " + ", ".join(repr(k) for k in CONTROLLER_KINDS))
    return CONTROLLER_KINDS[kind]
