"""The controller of a design on its own (docs/equations.md §14): what a deployed controller computes.

The controller's state is ``x_c = (x̂, ū, θ_f, θ_g, z_f, z_g)`` (a baseline's:
pid ``(x_I, x_D, ū)``, smc ``(x̂, ū)``, docs/equations.md §15), the blocks of the
closed-loop state column after the plant's ``x`` (same order, same names;
:func:`fuzzyhinf.closedloop.state_layout`).  fl, which feeds back the true
state, has no controller part (refused: it is the bound, not realisable).  Its inputs are the
measured output ``y`` and the reference column ``r = (y_d, ..., y_d^(n))``;
its outputs ``u = ū_1`` and ``v = u^(m)`` (for m = 0 there is no ū and
``u = v``).  Every expression comes from the design's controller kind
(:func:`fuzzyhinf.controller.controller_kind`: its law and states'
derivative, :func:`fuzzyhinf.controller.controller_dynamics`, and its step
projection, :func:`fuzzyhinf.controller.step_projection`), the one the
simulator's closed loop is wired from, so the exported C code, the FMU, the
python-control systems and the simulator compute one controller.

The sampled-data controller of docs/equations.md §14 reads ``y_k`` and ``r_k`` at the
sample ``t_k``, computes ``v_k`` from its state at ``t_k``, and integrates its
states over ``[t_k, t_k + T_s)`` with ``y_k``, ``r_k`` and ``v_k`` held, by
``substeps`` RK4 steps of ``T_s / substeps`` each, the step projection of §6
after every step (when the design has it on).
"""
from __future__ import annotations

import math
import numbers

import numpy as np

from .design import Design
from .engine.step import rk4_period
from .errors import OptionError
from .rule_loops import rules_written_out

__all__ = ["ControllerPart", "substep_count"]

#: Blocks of the adaptive fuzzy controllers' state, in order (:func:`fuzzyhinf.layout.controller_blocks`).
CONTROLLER_BLOCKS = ("xhat", "ubar", "theta_f", "theta_g", "zf", "zg")


def substep_count(design: Design, sample_time: float, substeps: int | None = None) -> int:
    """RK4 steps per sample period: ``substeps``, or ``T_s / dt`` when it is an integer.

    Raises
    ------
    OptionError
        Option ``sample_time`` when ``T_s`` is not positive, or (no
        ``substeps`` given) not an integer multiple of the design's dt (to
        1e-9 relative); option ``substeps`` when it is not a positive integer.
    """
    try:
        ts = float(sample_time)
    except (TypeError, ValueError):
        ts = math.nan
    if isinstance(sample_time, bool) or not np.isfinite(ts) or ts <= 0:
        raise OptionError("sample_time", sample_time, "a positive number of seconds")
    if substeps is not None:
        if isinstance(substeps, bool) or not isinstance(substeps, numbers.Real) or int(substeps) != substeps \
                or int(substeps) < 1:
            raise OptionError("substeps", substeps, "a positive integer")
        return int(substeps)
    ratio = ts / design.dt
    if not np.isfinite(ratio):
        raise OptionError("sample_time", sample_time, f"an integer multiple of dt = {design.dt:g} s, or give substeps")
    q = int(round(ratio))
    if q < 1 or abs(ratio - q) > 1e-9 * max(1.0, ratio):
        if ratio < 1:
            raise OptionError("sample_time", sample_time,
                              f"an integer multiple of dt = {design.dt:g} s; {ts:g} s is shorter than one step "
                              f"(the shortest multiple is dt itself), or give substeps")
        lower, upper = int(np.floor(ratio)), int(np.ceil(ratio))
        raise OptionError("sample_time", sample_time,
                          f"an integer multiple of dt = {design.dt:g} s (nearest: {lower * design.dt:g} s "
                          f"or {upper * design.dt:g} s), or give substeps")
    return q


class ControllerPart:
    """The controller of one design, continuous and sampled (:ref:`§2 <eq-s2>`–:ref:`§6 <eq-s6>`, :ref:`§14 <eq-s14>`).

    Parameters
    ----------
    design : Design
    sample_time : float, optional
        ``T_s``, s.  Default: the design's ``simulation.sampling.period`` if
        it has one, else ``dt`` (one RK4 step per sample).
    substeps : int, optional
        RK4 steps per period (default ``T_s / dt``, see :func:`substep_count`).
    observer_form : {"error", "model"}, optional
        Overrides the design's.

    Attributes
    ----------
    n, m : int
    state_size : int
        Length of ``x_c``.
    state_names : list of str
        ``"xhat[0]"``, ``"theta_g[3]"`` ..., as in the closed loop.
    slices : dict of str to slice
        Where each block lives in ``x_c``.
    parameter_names : tuple of str
        :func:`~fuzzyhinf.closedloop.controller_parameter_names`: gains, α, λ,
        γ, the projection bounds and the fuzzy systems' centres and widths.
    parameters : ndarray, shape (len(parameter_names),)
        The controller's numbers (:func:`~fuzzyhinf.closedloop.controller_parameter_values`),
        the ``q`` input of the Functions below.
    sample_time : float
        ``T_s``, s.
    substeps : int
    law : casadi.Function
        ``(xc, y, r, q) -> (v, guard, u, fhat, ghat)``: the control law at
        the state ``xc`` (``guard`` is ĝ for the proposed controller, whose v
        is NaN when ĝ ≤ 0; 1 for the competitor).
    rhs : casadi.Function
        ``(xc, y, r, v, q) -> dxc``: the controller states' derivative with
        ``v`` held (``v`` = the law's own gives the continuous controller).
    period_step : casadi.Function
        ``(xc, y, r, q) -> (xc_next, u, v)``: one sample period of the
        sampled-data controller; ``u = ū_1`` and ``v`` at ``t_k``.
    adaptive_period_step : casadi.Function
        ``(xc, y, r, q, adapt) -> (xc_next, u, v)``: the same with a run-time
        adaptation flag (1: as ``period_step``; 0: θ_f and θ_g frozen — their
        derivatives multiplied by 0 and no step projection, so θ stays
        bitwise constant).  ``period_step`` is this Function with ``adapt = 1``;
        the exported C code and the FMU use it (the simulator does not).
    approximators : casadi.Function
        ``(xc, q) -> (fhat, ghat)``: f̂ and ĝ at the state ``xc``.
    """

    def __init__(self, design: Design, sample_time: float | None = None, substeps: int | None = None,
                 observer_form: str | None = None):
        from .controller import controller_kind, controller_structure
        self.design = design
        self.n, self.m = design.n, design.m
        self.kind = controller_kind(design.kind)
        if self.kind.needs_plant_state:  # fl (docs/equations.md §15.3): the bound, not a controller of y alone
            from .design import DesignError
            raise DesignError("controller.kind", design.kind, "a realisable controller (ohinf, oiaftsfc, pid, smc): "
                              f"{design.kind!r} feeds back the true state x and the exact model, which a deployed "
                              "controller does not have (it measures y only); it is the bound of model-based "
                              "control, not a controller to deploy (docs/baselines.md)")
        self.controller = controller_structure(design, observer_form)
        self.observer_form = self.controller.observer_form
        if sample_time is None:
            sample_time = getattr(design, "sample_period", None) or design.dt
        self.substeps = substep_count(design, sample_time, substeps)
        self.sample_time = float(sample_time)
        self.slices, self.state_names, start = {}, [], 0
        for key, size in self.kind.blocks(self.controller):  # the closed loop's blocks after x, same order
            self.slices[key], start = slice(start, start + size), start + size
            self.state_names += [f"{key}[{i}]" for i in range(size)]
        self.state_size = start
        self.parameter_names = tuple(self.kind.parameter_names(self.controller))
        self.parameters = self.kind.parameter_values(design)
        self._build()

    def _build(self) -> None:
        """The law, the right-hand side and the one-period step as casadi Functions.

        Built with the per-rule Functions written out
        (:func:`fuzzyhinf.rule_loops.rules_written_out`, the same numbers as
        the closed loop's loops): CasADi's code generator emits a per-rule
        call as a call with its argument set-up, which made the exported C
        2.2 times longer, and its virtual machine pays for each call.
        """
        with rules_written_out():
            self._build_written_out()

    def _build_written_out(self) -> None:
        import casadi as ca

        from .parameter_column import unpack_parameters
        from .plant_side import control_input
        cs, kind, n = self.controller, self.kind, self.n
        xc = ca.SX.sym("xc", self.state_size)
        y, r, v = ca.SX.sym("y"), ca.SX.sym("r", n + 1), ca.SX.sym("v")
        q = ca.SX.sym("q", len(self.parameter_names))
        par = unpack_parameters(q, self.parameter_names)
        block = {k: xc[sl] for k, sl in self.slices.items()}
        Yd = [r[i] for i in range(n + 1)]
        own = kind.equations(cs, block, y, Yd, par)
        held = kind.equations(cs, block, y, Yd, par, v_held=v)
        self.law = ca.Function("controller_law", [xc, y, r, q],
                               [own["v"], own["guard"], control_input(block["ubar"], own["v"]),
                                own["signals"]["fhat"], own["signals"]["ghat"]],
                               ["xc", "y", "r", "q"], ["v", "guard", "u", "fhat", "ghat"])
        self.rhs = ca.Function("controller_rhs", [xc, y, r, v, q], [held["ds"]],
                               ["xc", "y", "r", "v", "q"], ["dxc"])
        self.approximators = ca.Function("controller_approximators", [xc, q],
                                         [own["signals"]["fhat"], own["signals"]["ghat"]], ["xc", "q"],
                                         ["fhat", "ghat"])
        adapt = ca.SX.sym("adapt")
        th = (slice(self.slices[kind.adaptive[0]].start, self.slices[kind.adaptive[-1]].stop) if kind.adaptive
              else slice(0, 0))
        ds = held["ds"]
        self._rhs_adapt = ca.Function("controller_rhs_adapt", [xc, y, r, v, q, adapt],
                                      [ca.vertcat(ds[:th.start], adapt * ds[th], ds[th.stop:])],
                                      ["xc", "y", "r", "v", "q", "adapt"], ["dxc"])
        self.project = None
        projected = kind.projection(cs, block, par) if kind.projection else None
        if projected is not None:
            projected = ca.vertcat(xc[:th.start], *(projected[k] for k in kind.adaptive), xc[th.stop:])
            self.project = ca.Function("controller_project", [xc, q], [projected], ["xc", "q"], ["xc_projected"])
            self._select = ca.Function("controller_project_if", [xc, q, adapt],
                                       [ca.if_else(adapt != 0, projected, xc)], ["xc", "q", "adapt"], ["xc_next"])
        self.adaptive_period_step = self._period(ca)
        self.period_step = self._adapting(ca, "controller_period", self.adaptive_period_step)

    @staticmethod
    def _adapting(ca, name: str, fn):
        """``fn`` (last input the adaptation flag) with the flag fixed to 1, as a Function ``name``."""
        ins = [ca.MX.sym(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in() - 1)]
        return ca.Function(name, ins, fn.call(ins + [ca.MX(1.0)]), fn.name_in()[:-1], fn.name_out())

    def _period(self, ca):
        """``(xc, y, r, q, adapt) -> (xc_next, u, v)``: v from the law at t_k, then one sample period.

        The period is :func:`fuzzyhinf.engine.step.rk4_period` (the package's
        one period: ``substeps`` steps of the one RK4, with ``y``, ``r`` and
        ``v`` held, the step projection after each step), so a period here and
        the simulator's agree to the last bit.  With ``adapt = 0`` the θ
        derivatives are 0 and the projection is skipped (θ frozen).  An MX
        Function calling the SX right-hand side at every stage (generated C
        holds the right-hand side once).
        """
        xc = ca.MX.sym("xc", self.state_size)
        y, r = ca.MX.sym("y"), ca.MX.sym("r", self.n + 1)
        q = ca.MX.sym("q", len(self.parameter_names))
        adapt = ca.MX.sym("adapt")
        v, _, u, _, _ = self.law(xc, y, r, q)
        project = (lambda z: self._select(z, q, adapt)) if self.project is not None else None
        nxt = rk4_period(lambda j, _, z: (self._rhs_adapt(z, y, r, v, q, adapt), None), [0.0] * self.substeps, xc,
                         self.sample_time / self.substeps, project=project)
        return ca.Function("controller_period_adapt", [xc, y, r, q, adapt], [nxt, u, v],
                           ["xc", "y", "r", "q", "adapt"], ["xc_next", "u", "v"])

    def initial_state(self) -> np.ndarray:
        """``x_c(0)`` from the design, shape (state_size,): x̂(0), ū(0), θ_f(0), θ_g(0), filters 0
        (the kind's initial blocks, :attr:`fuzzyhinf.controller.ControllerKind.initial_state`)."""
        xc = np.zeros(self.state_size)
        for key, value in self.kind.initial_state(self.design).items():
            xc[self.slices[key]] = value
        return xc

    def step(self, xc, y: float, r) -> tuple[np.ndarray, float, float]:
        """One sample period numerically (CasADi's virtual machine).

        Parameters
        ----------
        xc : array_like, shape (state_size,)
        y : float
            Measured output at ``t_k``.
        r : array_like, shape (n + 1,)
            ``(y_d, ..., y_d^(n))`` at ``t_k``.

        Returns
        -------
        xc_next : ndarray, shape (state_size,)
        u, v : float
            ``u(t_k)`` and the held ``v_k``.
        """
        nxt, u, v = self.period_step(np.asarray(xc, float), float(y), np.asarray(r, float), self.parameters)
        return np.asarray(nxt, float).ravel(), float(u), float(v)
