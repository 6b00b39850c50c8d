"""The sampled-data check (docs/equations.md §7 with the hold of §14, §16 (h)): the loop over one period.

A deployed controller samples: at ``t_k = k·T_s`` it reads ``y_m(t_k)``,
computes ``v_k`` and holds ``y_m``, the reference and ``v_k`` over the
period while its own states (x̂, ū, θ, filters) run ``q`` RK4 substeps of
``T_s/q`` (docs/equations.md §14).  The paper's argument is in continuous time; this
module gives the linear check of the sampled loop: the exact map over one
period of the frozen-θ linearised loop of docs/equations.md §7 with that hold, its
spectral radius and a verdict.

The linear model (docs/guarantees.md, "Sampled data"):

* **Operating point**: the nominal plant (the design's ``plant`` section) at
  the reference's equilibrium, ``x* = (y*, 0, …, 0)`` with ``y*`` the step
  value (0 for a sine), ``ū* = (u*, 0, …)`` with ``f(x*, ū*) = 0`` (m ≥ 1,
  ``v* = 0``), or ``u* = v* = −f(x*)/g(x*)`` (m = 0).
* **At a sample** §7's assumption r = 0 holds: the plant's ``f + g v_k``
  equals what the law asks, ``w_k = y_d⁽ⁿ⁾ + Kᵀê_k − u_h,k − u_s,k``
  (the controller's f̂, ĝ equal the plant's f, g there), so
  ``δv_k = (w_k − J·(δx_k, δū_k)) / g*``.
* **Between samples** v_k is held while the plant moves: ``x_n' = f + g v_k``
  is the nominal plant linearised at the operating point,
  ``δx_n' = J·(δx, δū) + g* δv_k`` with ``J = ∂(f + g v)/∂(x, ū)`` there,
  integrated exactly (matrix exponential); the input chain integrates the
  held v_k.  (Why this model: it is the only plant information a design
  holds, it is what §7 neglects in the limit, and for T_s → 0 the map
  tends to ``exp(T_s·M)`` with M §7's loop plus the input chain's zero
  dynamics, so the check refines §7's and does not contradict it.)
* **The controller** runs its q RK4 substeps with the held ``y_m,k`` (and
  reference): error form ``x̂' = A0x̂ + B(y_d⁽ⁿ⁾ + Kᵀê) − K0ẽ1``; model form
  ``x̂' = A0x̂ + B(f̂ + ĝv_k) − K0ẽ1`` with f̂, ĝ at frozen θ moving with
  (x̂, ū) as the plant's f, g do (the same J).  θ and the filters are frozen:
  they do not enter the linear loop.  ``frozen_theta="initial"`` freezes θ
  at the design's θ(0) instead (scalar θ_f0, θ_g0: f̂ = θ_f0 and ĝ = θ_g0
  are constants), so the plant's own dynamics stay in the loop uncancelled —
  what the loop looks like before adaptation has learned f and g.

The state of the map is ``s = (δx, δx̂, δū)`` (2n + m), deviations from the
operating point; ``s_{k+1} = Φ s_k``.  The loop is stable when the spectral
radius of Φ is below 1.  Like §7's check, an unstable map rules a sample
time out; a stable one proves nothing about the adaptive nonlinear loop.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import linear
from .design import Design, DesignError
from .errors import OptionError

__all__ = ["OperatingPoint", "SampledCheck", "operating_point", "sampled_loop_matrix", "check_sampled_loop",
           "rk4_step_matrix", "FROZEN_THETA"]


@dataclass(frozen=True)
class OperatingPoint:
    """The nominal plant at the reference's equilibrium (the linear plant of the sampled check).

    Attributes
    ----------
    x : ndarray, shape (n,)
        ``x* = (y*, 0, …, 0)``.
    ubar : ndarray, shape (m,)
        ``ū* = (u*, 0, …, 0)`` (empty for m = 0).
    v : float
        ``v* = u^(m)*``: 0 for m ≥ 1, ``u*`` for m = 0.
    g : float
        ``g(x*, ū*) > 0``.
    jacobian : ndarray, shape (n + m,)
        ``J = ∂(f + g v)/∂(x, ū)`` at ``(x*, ū*, v*)``.
    """

    x: np.ndarray
    ubar: np.ndarray
    v: float
    g: float
    jacobian: np.ndarray

    def to_dict(self) -> dict:
        return {"x": self.x.tolist(), "ubar": self.ubar.tolist(), "v": float(self.v), "g": float(self.g),
                "jacobian": self.jacobian.tolist()}


def _reference_level(design: Design) -> float:
    """``y*``: the step's value, 0 (the centre) for a sine."""
    ref = design.reference
    return float(ref.get("value", 0.0)) if ref["kind"] == "step" else float(ref.get("offset", 0.0))


def operating_point(design: Design) -> OperatingPoint:
    """The reference's equilibrium of the nominal plant and ``J = ∂(f + g v)/∂(x, ū)`` there.

    Parameters
    ----------
    design : Design

    Returns
    -------
    OperatingPoint

    Raises
    ------
    DesignError
        Field ``plant`` when no input holds the plant at ``x*`` (no root of
        ``f(x*, (u, 0, …)) = 0`` found) or ``g(x*, ū*) ≤ 0``.
    """
    import casadi as ca

    from .plants import get_plant

    plant = get_plant(design.plant_model, design.plant_params)
    n, m = design.n, design.m
    xs = np.zeros(n)
    xs[0] = _reference_level(design)
    x, ub, v = ca.SX.sym("x", n), ca.SX.sym("ubar", m), ca.SX.sym("v")
    f, g = ca.SX(plant.f(x, ub)), ca.SX(plant.g(x, ub))
    drive = f + g * v
    fun = ca.Function("point", [x, ub, v], [f, g, ca.jacobian(drive, ca.vertcat(x, ub)), ca.jacobian(f, ub)])
    if m == 0:
        f0, g0 = (float(a) for a in fun(xs, np.zeros(0), 0.0)[:2])
        us, vs = np.zeros(0), (-f0 / g0 if g0 > 0 else math.nan)
    else:
        us, vs = _equilibrium_input(fun, xs, m), 0.0
    f0, g0, J, _ = fun(xs, us, vs)
    if not float(g0) > 0:
        raise DesignError("plant", design.plant_model, f"g(x*, ū*) > 0 at the reference's equilibrium x* = "
                          f"{xs.tolist()} (got g = {float(g0):g})")
    return OperatingPoint(xs, np.asarray(us, float), float(vs), float(g0), np.asarray(J, float).ravel())


def _equilibrium_input(fun, xs: np.ndarray, m: int) -> np.ndarray:
    """``ū* = (u*, 0, …)`` with ``f(x*, ū*) = 0``: Newton from 0, then from a wider set of starts."""
    def residual(u):
        ub = np.r_[u, np.zeros(m - 1)]
        out = fun(xs, ub, 0.0)
        return float(out[0]), float(np.asarray(out[3]).ravel()[0])

    for start in (0.0, 1.0, -1.0, 10.0, -10.0, 100.0, -100.0):
        u = start
        for _ in range(100):
            r, dr = residual(u)
            if not (math.isfinite(r) and math.isfinite(dr)) or dr == 0:
                break
            step = r / dr
            u -= step
            if abs(step) <= 1e-14 * max(1.0, abs(u)):
                break
        r, _ = residual(u)
        if math.isfinite(u) and abs(r) <= 1e-9 * max(1.0, abs(u)):
            return np.r_[u, np.zeros(m - 1)]
    raise DesignError("plant", None, f"an input u* that holds the nominal plant at the reference's equilibrium "
                      f"x* = {xs.tolist()} (f(x*, (u*, 0, ...)) = 0; none found by Newton's method)")


def rk4_step_matrix(M: np.ndarray) -> np.ndarray:
    """One RK4 step of ``z' = A z`` with ``M = h·A``: ``I + M + M²/2 + M³/6 + M⁴/24``."""
    M = np.asarray(M, float)
    out, term = np.eye(M.shape[0]), np.eye(M.shape[0])
    for k in range(1, 5):
        term = term @ M / k
        out = out + term
    return out


#: Where θ is frozen (``check_sampled_loop(..., frozen_theta=...)``): at the ideal θ* (f̂ = f, ĝ = g, the
#: checks' exact approximation) or at the design's θ(0).
FROZEN_THETA = ("ideal", "initial")


def _controller_model(design: Design, point: OperatingPoint, frozen_theta: str) -> tuple:
    """``(Jc, gc)``: the controller's ∂(f̂ + ĝ v)/∂(x̂, ū) and ĝ at the operating point.

    ``"ideal"``: the nominal plant's J and g*.  ``"initial"``: θ(0) with scalar ``theta_f0`` and
    ``theta_g0`` makes f̂ = θ_f0 and ĝ = θ_g0 constants (Σξ = 1): ``(0, θ_g0)``.
    """
    if frozen_theta == "ideal":
        return point.jacobian, point.g
    if frozen_theta != "initial":
        raise OptionError("frozen_theta", frozen_theta, "'ideal' or 'initial'")
    scalar = np.ndim(design.theta_f0) == 0 and np.ndim(design.theta_g0) == 0
    if not scalar or (design.kind != "ohinf" and float(design.theta_f0) != 0):
        raise DesignError("adaptation.theta_f0", design.theta_f0,
                          "scalar theta_f0 and theta_g0 (0 for the competitor's theta_f0) for the sampled check "
                          "at theta(0): f-hat and g-hat are then constants")
    return np.zeros(design.n + design.m), float(design.theta_g0)


def _law_rows(design: Design, point: OperatingPoint, frozen_theta: str = "ideal") -> tuple:
    """``(Lw, Lv)``: ``w_k = Lw·s_k`` and ``δv_k = Lv·s_k`` for ``s = (δx, δx̂, δū)``."""
    n, m = design.n, design.m
    N = 2 * n + m
    K = design.K_array
    proposed = design.kind == "ohinf"
    comp = (linear.compensation_gain(design.K, design.observer_gain, design.Q0)
            if proposed and design.compensation else np.zeros(n))
    Lw = np.zeros(N)
    Lw[n:2 * n] = -(K + comp)                      # Kᵀê − u_s with ê = −δx̂ (constant reference)
    if proposed:                                   # −u_h = ẽ1/λ = (δx̂1 − δx1)/λ
        inv_lam = 1.0 / float(design.lam)
        Lw[n] += inv_lam
        Lw[0] -= inv_lam
    Jc, gc = _controller_model(design, point, frozen_theta)
    Lv = Lw.copy()
    Lv[:n] -= Jc[:n]                               # ideal: r = 0 at the sample, J·(δx_k, δū_k) + g* δv_k = w_k
    Lv[2 * n:] -= Jc[n:]
    return Lw, Lv / gc


def sampled_loop_matrix(design: Design, sample_time: float, substeps: int | None = None,
                        point: OperatingPoint | None = None, frozen_theta: str = "ideal") -> np.ndarray:
    """Φ of ``s_{k+1} = Φ s_k``, ``s = (δx, δx̂, δū)``: the linear loop over one sample period.

    Parameters
    ----------
    design : Design
    sample_time : float
        ``T_s``, s.
    substeps : int, optional
        RK4 substeps of the controller per period (default ``T_s/dt``, which
        must then be an integer: :func:`fuzzyhinf.controller_part.substep_count`).
    point : OperatingPoint, optional
        Default :func:`operating_point`.
    frozen_theta : {"ideal", "initial"}, default "ideal"
        θ frozen at the ideal θ* (the controller's f̂, ĝ are the nominal plant's f, g: the
        approximation is exact) or at θ(0) (scalar ``theta_f0``, ``theta_g0``: f̂, ĝ constants,
        the plant's own dynamics stay in the loop uncancelled).

    Returns
    -------
    ndarray, shape (2n + m, 2n + m)
    """
    import scipy.linalg

    from .controller_part import substep_count

    q = substep_count(design, sample_time, substeps)
    point = operating_point(design) if point is None else point
    n, m = design.n, design.m
    N = 2 * n + m
    Ts = float(sample_time)
    A0, B, C = linear.shift_matrix(n), linear.input_vector(n), linear.output_vector(n)
    Am, Bm = linear.shift_matrix(m), (linear.input_vector(m) if m else np.zeros((0, 1)))
    K0 = design.observer_gain_array.reshape(n, 1)
    J = point.jacobian.reshape(1, n + m)
    Jx, Ju = J[:, :n], J[:, n:]
    Jc = _controller_model(design, point, frozen_theta)[0].reshape(1, n + m)
    Jcx, Jcu = Jc[:, :n], Jc[:, n:]
    Lw, Lv = (row.reshape(1, N) for row in _law_rows(design, point, frozen_theta))
    x1 = np.zeros((1, N))
    x1[0, 0] = 1.0
    # the plant over the period, exact: (δx, δū, s_k)
    P = np.zeros((n + m + N, n + m + N))
    P[:n, :n] = A0 + B @ Jx
    P[:n, n:n + m] = B @ Ju
    P[:n, n + m:] = point.g * (B @ Lv)
    P[n:n + m, n:n + m] = Am
    P[n:n + m, n + m:] = Bm @ Lv
    # the controller over the period, q RK4 substeps: (δx̂, δū, s_k)
    Q = np.zeros_like(P)
    if design.observer_form == "error":
        Q[:n, :n] = linear.state_feedback_matrix(design.K) - K0 @ C.T
        Q[:n, n + m:] = K0 @ x1
    else:  # f̂ + ĝ v_k = w_k at the sample, moving with (x̂, ū) by the controller's Jacobian
        sel_xh, sel_u = np.zeros((n, N)), np.zeros((m, N))
        sel_xh[:, n:2 * n] = np.eye(n)
        sel_u[:, 2 * n:] = np.eye(m)
        Q[:n, :n] = A0 + B @ Jcx - K0 @ C.T
        Q[:n, n:n + m] = B @ Jcu
        Q[:n, n + m:] = B @ (Lw - Jcx @ sel_xh - Jcu @ sel_u) + K0 @ x1
    Q[n:n + m, n:n + m] = Am
    Q[n:n + m, n + m:] = Bm @ Lv
    plant_map = scipy.linalg.expm(Ts * P)
    controller_map = np.linalg.matrix_power(rk4_step_matrix(Ts / q * Q), q)
    start_p, start_c = np.zeros((n + m + N, N)), np.zeros((n + m + N, N))
    start_p[:n, :n] = np.eye(n)
    start_c[:n, n:2 * n] = np.eye(n)
    for start in (start_p, start_c):
        start[n:n + m, 2 * n:] = np.eye(m)
        start[n + m:, :] = np.eye(N)
    Phi = np.empty((N, N))
    Phi[:n] = (plant_map @ start_p)[:n]
    Phi[n:] = (controller_map @ start_c)[:n + m]  # ū: RK4 is exact on the chain (polynomial in t)
    return Phi


@dataclass
class SampledCheck:
    """Result of :func:`check_sampled_loop`.

    Attributes
    ----------
    sample_time : float
        ``T_s``, s.
    substeps : int
        Controller RK4 substeps per period.
    matrix : ndarray, shape (2n + m, 2n + m)
        Φ (:func:`sampled_loop_matrix`).
    eigenvalues : ndarray of complex
        Eigenvalues of Φ.
    spectral_radius : float
        ``max |eig Φ|``.
    stable : bool
        ``spectral_radius < 1``.
    point : OperatingPoint
        The linear plant's operating point.
    state_names : list of str
        ``x1..xn, xhat1..xhatn, u, u1, …`` (the order of s; ``u1 = u'``).
    frozen_theta : str
        ``"ideal"`` or ``"initial"`` (:func:`sampled_loop_matrix`).
    """

    sample_time: float
    substeps: int
    matrix: np.ndarray
    eigenvalues: np.ndarray
    spectral_radius: float
    stable: bool
    point: OperatingPoint
    state_names: list
    frozen_theta: str = "ideal"

    @property
    def slowest_rate(self) -> float:
        """``ln ρ / T_s``, 1/s: the continuous-time rate of the slowest mode (negative when stable)."""
        return math.log(self.spectral_radius) / self.sample_time if self.spectral_radius > 0 else -math.inf

    def to_dict(self) -> dict:
        return {"sample_time": self.sample_time, "substeps": self.substeps,
                "spectral_radius": self.spectral_radius, "stable": self.stable,
                "slowest_rate": self.slowest_rate,
                "eigenvalues": [[float(z.real), float(z.imag)] for z in self.eigenvalues],
                "operating_point": self.point.to_dict(), "state": self.state_names,
                "frozen_theta": self.frozen_theta,
                "model": "frozen-theta linearised loop with the held y_m, reference and v (docs/guarantees.md, "
                         "'Sampled data'); nominal plant linearised at the reference's equilibrium, integrated "
                         "exactly; controller by its RK4 substeps"}


def check_sampled_loop(design: Design, sample_time: float, substeps: int | None = None,
                       frozen_theta: str = "ideal") -> SampledCheck:
    """The sampled-data check: Φ over one period, its spectral radius and the verdict.

    Parameters
    ----------
    design : Design
    sample_time : float
        ``T_s``, s (an integer multiple of dt unless ``substeps`` is given).
    substeps : int, optional
        Controller RK4 substeps per period (default ``T_s/dt``).
    frozen_theta : {"ideal", "initial"}, default "ideal"
        Where θ is frozen (:func:`sampled_loop_matrix`).

    Returns
    -------
    SampledCheck

    Raises
    ------
    DesignError
        Field ``sample_time`` (not a positive multiple of dt), ``substeps``, ``plant`` (no equilibrium),
        ``frozen_theta`` or ``adaptation.theta_f0`` (``"initial"`` with per-rule θ(0)).
    """
    from .controller_part import substep_count

    q = substep_count(design, sample_time, substeps)
    point = operating_point(design)
    Phi = sampled_loop_matrix(design, sample_time, q, point, frozen_theta)
    eigs = np.linalg.eigvals(Phi)
    rho = float(np.max(np.abs(eigs)))
    chain = ["u" if k == 0 else f"u{k}" for k in range(design.m)]  # u, u1 = u', ... (as Result.to_pandas)
    names = [f"x{i + 1}" for i in range(design.n)] + [f"xhat{i + 1}" for i in range(design.n)] + chain
    return SampledCheck(float(sample_time), q, Phi, eigs, rho, bool(rho < 1.0), point, names, frozen_theta)
