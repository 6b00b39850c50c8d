"""The controller of the closed loop, one function per spec section (§2–§6, §11).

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
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from . import fuzzy
from .design import Design
from .linear import input_vector, shift_matrix
from .plant_side import input_chain_rhs

__all__ = ["tracking_errors", "fuzzy_regressors", "control_law", "observer_rhs", "filter_bank_rhs",
           "SPHERE_TOLERANCE", "wang_projection", "epsilon_rule", "adaptive_laws", "step_projection",
           "controller_dynamics"]


def tracking_errors(Yd: list, xhat, ym):
    """Spec §2: ``ê = Y_d − x̂`` (column) and the measured ``ẽ1 = x̂1 − y_m``."""
    n = xhat.numel()
    ehat = ca.vertcat(*Yd[:n]) - xhat
    return ehat, xhat[0] - ym


def fuzzy_regressors(design: Design, xhat, ubar, par: dict | None = None):
    """Spec §3 (zero-order TS basis ξ(z), z = (x̂, ū)), §3.1 (interval type-2) or §11 (first-order regressor).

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
    """Spec §4 (OH∞IAZTSFC) or §11 (competitor): v = u^(m) and its robust terms.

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
    """Spec §5: ``x̂'`` of the "error" or the "model" observer form.

    ``error``: ``A0 x̂ + B (y_d^(n) + Kᵀê) − K0 ẽ1``;
    ``model``: ``A0 x̂ + B (f̂ + ĝ v) − K0 ẽ1`` (K0 the realisable gain).
    """
    n = xhat.numel()
    A0 = ca.DM(shift_matrix(n))
    B = ca.DM(input_vector(n))
    drive = (yd_n + Kt_e) if form == "error" else (fhat + ghat * v)
    return ca.mtimes(A0, xhat) + B * drive - K0 * et1


def filter_bank_rhs(states, regressor, alpha, order: int):
    """Spec §6: every component of ``regressor`` through ``1/L(s) = 1/(s + α)^order`` (state space).

    The realisation is the cascade of ``order`` first-order lags ``1/(s + α)``:

        z_1' = −α z_1 + ξ,    z_k' = −α z_k + z_{k−1} (k = 2..order),    L⁻¹(s) ξ = z_order,

    so state ``z_k`` is ``ξ`` filtered k times.  α enters each state once and
    linearly (no binomial coefficients, no powers of α: every α is exact, and
    the states are scaled alike for a large α), and α is a run-time entry of
    the parameter column (spec §13); the realisation is the same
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

    Returns
    -------
    filtered, dstates : SX
        ``L⁻¹(s) regressor`` (shape (M,)) and the filter states' derivative.
    """
    if order == 0:
        return regressor, ca.SX(0, 1)
    gain = -alpha
    filtered, rates = [], []
    for j in range(regressor.numel()):
        z = [states[j * order + k] for k in range(order)]
        drive = [regressor[j]] + z[:-1]
        rates += [gain * z[k] + drive[k] for k in range(order)]
        filtered.append(z[-1])
    return ca.vertcat(*filtered), ca.vertcat(*rates)


#: Relative band ``|θ|² ≥ M²(1 − SPHERE_TOLERANCE)`` in which the norm rules treat θ as on the
#: sphere when the step projection is on (see :func:`wang_projection`).
SPHERE_TOLERANCE = 1e-12


def wang_projection(theta, rate, regressor, bound, sphere_tolerance: float = 0.0):
    """Spec §6: the law ``θ' = −rate · regressor`` kept inside the ball ``|θ| ≤ bound``.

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
    norm2 = ca.dot(theta, theta)
    along = ca.dot(theta, regressor)
    limit = bound ** 2 if sphere_tolerance == 0 else bound ** 2 * (1.0 - sphere_tolerance)
    outward = ca.logic_and(norm2 >= limit, rate * along < 0)
    coef = ca.if_else(outward, rate * along / ca.fmax(norm2, 1e-300), 0.0)
    return (-rate) * regressor + coef * theta


def epsilon_rule(theta, law, indices, eps):
    """Spec §6: a component ``θ_i ≤ ε`` (i in ``indices``) whose law would decrease it stays put."""
    rows = [law[i] for i in range(law.numel())]
    for i in indices:
        i = int(i)
        rows[i] = ca.if_else(ca.logic_or(theta[i] > eps, rows[i] >= 0), rows[i], 0.0)
    return ca.vertcat(*rows)


def adaptive_laws(design: Design, theta_f, theta_g, xif_filt, phi_g, et1, v, par: dict):
    """Spec §6: ``θ_f'`` and ``θ_g'`` with the Wang projection (norm rule first, ε rule last).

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
    """Spec §6 "step projection": retract θ onto its constraint sets after a step.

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
    nf = ca.norm_2(theta_f)
    thf = theta_f * ca.if_else(nf > Mf, Mf / nf, 1.0)  # θ_f · 1.0 = θ_f: one scale for every component
    mask = np.zeros(theta_g.numel())
    mask[np.asarray(eps_indices, int)] = 1.0
    rows = [ca.fmax(theta_g[i], eps) if mask[i] else theta_g[i] for i in range(theta_g.numel())]
    floored = ca.vertcat(*rows)
    b = ca.DM(mask) * eps
    w = floored - b
    a, beta, c = ca.dot(w, w), ca.dot(b, w), ca.dot(b, b) - Mg ** 2
    root = ca.sqrt(beta ** 2 - a * c)
    # larger root of a r² + 2 β r + c = 0 (c < 0), in the form without cancellation
    r = ca.if_else(beta >= 0, -c / (beta + root), (root - beta) / ca.fmax(a, 1e-300))
    thg = ca.if_else(ca.dot(floored, floored) > Mg ** 2, b + r * w, floored)
    return thf, thg


def controller_dynamics(design: Design, observer_form: str, block: dict, ym, Yd: list, par: dict,
                        v_held=None) -> dict:
    """The controller part of the loop (spec §2–§6) wired once: its law and its states' derivative.

    Parameters
    ----------
    design : Design
    observer_form : {"error", "model"}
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
        continuous loop).  A sampled-data controller (spec §14) holds the v of
        the last sample.

    Returns
    -------
    dict
        ``ds`` (the derivative of ``(x̂, ū, θ_f, θ_g, z_f, z_g)``, in the
        state order), ``v`` (the v the states see), ``law``
        (:func:`control_law`), ``fhat``, ``ghat``, ``ehat``, ``et1``.
    """
    n = design.n
    xh, ub, thf, thg = (block[k] for k in ("xhat", "ubar", "theta_f", "theta_g"))
    ehat, et1 = tracking_errors(Yd, xh, ym)
    xi_f, xi_g = fuzzy_regressors(design, xh, ub, par)
    fhat, ghat = ca.dot(thf, xi_f), ca.dot(thg, xi_g)
    law = control_law(design, fhat, ghat, Yd[n], ehat, et1, par)
    v = law["v"] if v_held is None else v_held
    dxh = observer_rhs(observer_form, xh, Yd[n], law["Kt_e"], fhat, ghat, v, par["K0"], et1)
    xif_filt, dzf = filter_bank_rhs(block["zf"], xi_f, par["alpha"], n - 1)
    if design.own_g_bank:  # with g_regressor "filtered_product" this bank filters ξ_g·v
        product = design.g_regressor == "filtered_product"
        phi_g, dzg = filter_bank_rhs(block["zg"], xi_g * v if product else xi_g, par["alpha"], n - 1)
    else:
        phi_g, dzg = xif_filt, ca.SX(0, 1)
    dthf, dthg = adaptive_laws(design, thf, thg, xif_filt, phi_g, et1, v, par)
    ds = ca.vertcat(dxh, input_chain_rhs(ub, v), dthf, dthg, dzf, dzg)
    return {"ds": ds, "v": v, "law": law, "fhat": fhat, "ghat": ghat, "ehat": ehat, "et1": et1}
