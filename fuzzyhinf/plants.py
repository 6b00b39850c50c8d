"""Plant models of the class of docs/equations.md §1, as symbolic CasADi objects.

A plant of order ``n`` whose dynamics contain the ``m``-th input derivative:

    x_i' = x_{i+1}  (i = 1..n−1),   x_n' = f(x, ū) + g(x, ū) u^(m) + d(t),   y = x_1,

with ``ū = (u, u', ..., u^(m−1))``.  ``m = 0`` (docs/equations.md §1) is the classic
affine plant ``x_n' = f(x) + g(x) u + d``: ū is empty (f and g receive an SX
column of length 0) and the control is u itself (:func:`pendulum`).  A :class:`Plant` holds ``f`` and ``g`` as
Python functions of CasADi SX symbols, so the closed loop
(:mod:`fuzzyhinf.closedloop`) builds every signal from one expression.

Registering a plant of your own
-------------------------------
Write a factory ``factory(params) -> Plant`` and register it under a name;
a design then selects it with ``"plant": {"model": NAME, "params": {...}}``::

    import casadi as ca
    from fuzzyhinf.plants import Plant, register_plant

    def motor(params):
        p = {"a": 2.0, "b": 0.5}                       # documented defaults
        p.update(params)                               # unknown keys rejected by get_plant
        return Plant(
            name="motor", n=2, m=0, params=p,          # x2' = -a x2 + b u: m = 0, u is the control
            f=lambda x, ubar: -p["a"] * x[1],
            g=lambda x, ubar: p["b"] + 0 * x[0],
        )

    register_plant("motor", motor, defaults={"a": 2.0, "b": 0.5})

``f(x, ubar)`` and ``g(x, ubar)`` receive SX columns of length n and m and
must return scalar SX expressions built from CasADi operations (``ca.sin``,
``ca.cos``, ``ca.exp``, ``**``, ``ca.if_else``, ...); ``g`` must be positive on
the operating set (docs/equations.md §1).

Plants written in the design file
---------------------------------
``"plant": {"model": "expression", "f": "...", "g": "...", "params": {...}}``
needs no Python: :func:`expression_plant` parses the two texts
(:mod:`fuzzyhinf.expression`, no ``eval``) and registers the plant under
``"expression:<hash>"``; the design loader calls it and checks g > 0 on the
fuzzy universes (docs/design-files.md).

Plant parameters are run-time values
------------------------------------
The closed loop calls the factory a second time with CasADi SX symbols in
place of the numbers (``params["a"]`` is the symbol ``plant.a``), so that f
and g are expressions of the parameter column and one compiled loop serves
every value of ``plant.params`` (:func:`accepts_symbols`).  Write the
factory with CasADi operations on the parameters and check values only when
they are numbers (as :func:`trolley` does with ``m, f > 0``): a factory that
branches on a parameter in Python (``if params["a"] > 0``), converts it
(``float(params["a"])``, ``math.sin``) or otherwise gives other numbers with
symbols is detected once per plant (its f and g with the symbols replaced by
the defaults must equal its f and g built from the defaults at a few test
points) and then built with the numbers baked in: designs of that plant
which differ in ``plant.params`` get a build each.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from numbers import Real

import casadi as ca
import numpy as np

from .errors import DesignError

__all__ = ["Plant", "register_plant", "get_plant", "known_plants", "plant_defaults", "plant_units", "UNKNOWN_UNIT",
           "plant_values", "plant_order", "check_order", "accepts_symbols", "symbolic_plant", "trolley",
           "third_order", "rate_actuator", "pendulum", "expression_plant", "EXPRESSION_PREFIX"]


@dataclass(frozen=True)
class Plant:
    """A plant of the class of :ref:`§1 <eq-s1>`.

    Attributes
    ----------
    name : str
        Registry name.
    n : int
        Plant order (number of states, ``y = x_1``).
    m : int
        Order of the highest input derivative (``v = u^(m)`` is the control).
    f, g : callable
        ``f(x, ubar) -> SX`` and ``g(x, ubar) -> SX`` with ``x`` an SX column of
        length n and ``ubar = (u, ..., u^(m−1))`` an SX column of length m
        (length 0 for m = 0); scalar results.
    params : dict of str to float
        The parameter values used (defaults merged with the design's).
    """

    name: str
    n: int
    m: int
    f: Callable
    g: Callable
    params: dict = field(default_factory=dict)

    def dynamics(self, x, ubar, v, d=0.0) -> ca.SX:
        """Right-hand side ``x'`` of the plant, SX column of length n.

        Parameters
        ----------
        x : SX (n, 1)
            Plant state.
        ubar : SX (m, 1)
            ``(u, ..., u^(m−1))`` as seen by the plant (empty for m = 0).
        v : SX scalar
            ``u^(m)`` as seen by the plant (u itself for m = 0).
        d : SX scalar or float
            Additive disturbance ``d(t)`` on ``x_n'``.
        """
        x = ca.SX(x)
        rows = [x[i + 1] for i in range(self.n - 1)]
        rows.append(self.f(x, ubar) + self.g(x, ubar) * v + d)
        return ca.vertcat(*rows)

    def functions(self):
        """``(f, g)`` as ``casadi.Function`` objects ``(x, ubar) -> scalar`` for NumPy use."""
        x = ca.SX.sym("x", self.n)
        ub = ca.SX.sym("ubar", self.m)
        return (ca.Function("f", [x, ub], [ca.SX(self.f(x, ub))], ["x", "ubar"], ["f"]),
                ca.Function("g", [x, ub], [ca.SX(self.g(x, ub))], ["x", "ubar"], ["g"]))


_REGISTRY: dict[str, tuple[Callable, dict]] = {}
#: Units ``(of y, of u)`` of each registered plant that declared them (:func:`plant_units`).
_UNITS: dict[str, tuple[str, str]] = {}
#: The unit axis labels show for a plant that did not declare its units: arbitrary units.
UNKNOWN_UNIT = "a.u."
#: :func:`accepts_symbols` of each registered plant, decided once (cleared by :func:`register_plant`).
_ACCEPTS_SYMBOLS: dict[str, bool] = {}
#: :func:`plant_order` of each registered plant (cleared by :func:`register_plant`).
_ORDERS: dict[str, tuple | None] = {}


def register_plant(name: str, factory: Callable[[dict], Plant], defaults: Mapping | None = None,
                   replace: bool = False, units: tuple[str, str] | None = None) -> None:
    """Register a plant model under ``name``.

    Parameters
    ----------
    name : str
        Value of the design field ``plant.model`` that selects it.
    factory : callable
        ``factory(params: dict) -> Plant``; receives the defaults updated with
        the design's ``plant.params``.
    defaults : mapping, optional
        Parameter names and default values.  ``get_plant`` rejects a
        parameter not listed here (a misspelt parameter must not be ignored).
    replace : bool, default False
        Allow replacing an existing entry.
    units : (str, str), optional
        Units of the output y and of the input u, e.g. ``("m", "m")`` for the
        trolley, ``("rad", "N·m")``; ``""`` for a dimensionless signal.  Axis
        labels derive every other unit from them
        (:func:`fuzzyhinf.plotting.signal_units`); without, they say "a.u.".
    """
    if not replace and name in _REGISTRY:
        raise ValueError(f"a plant named {name!r} is already registered (pass replace=True)")
    if units is not None and (len(units) != 2 or not all(isinstance(u, str) for u in units)):
        raise ValueError(f"units = {units!r}: expected two strings, the units of y and of u")
    _REGISTRY[name] = (factory, dict(defaults or {}))
    _ACCEPTS_SYMBOLS.pop(name, None)
    _UNITS.pop(name, None)
    if units is not None:
        _UNITS[name] = (str(units[0]), str(units[1]))
    _ORDERS.pop(name, None)


def known_plants() -> list[str]:
    """Names of the registered plants, sorted (without the plants written in design files,
    ``"expression:<hash>"``, :func:`expression_plant`)."""
    return sorted(k for k in _REGISTRY if not k.startswith(EXPRESSION_PREFIX))


def plant_defaults(name: str) -> dict:
    """Default parameters of a registered plant.

    Parameters
    ----------
    name : str
        Registered model name (``"trolley"``, ``"third_order"``, ``"rate_actuator"`` or your own).

    Returns
    -------
    dict of str to float
        A copy of the defaults given to :func:`register_plant`.

    Raises
    ------
    DesignError
        Field ``plant.model`` for a name that is not registered.
    """
    return dict(_lookup(name)[1])


def plant_units(name: str | None) -> tuple[str, str]:
    """Units ``(of y, of u)`` of a plant, as registered (:func:`register_plant`'s ``units``).

    The one source of a plant's units: reports, the demo and
    :mod:`fuzzyhinf.plotting` label their axes from it.  ``""`` is
    dimensionless; a plant that declared no units (a plant written in a
    design file, one registered without ``units``, or None) gives
    :data:`UNKNOWN_UNIT` for both.
    """
    return _UNITS.get(name, (UNKNOWN_UNIT, UNKNOWN_UNIT)) if name is not None else (UNKNOWN_UNIT, UNKNOWN_UNIT)


def _lookup(name: str):
    if name not in _REGISTRY:
        raise DesignError("plant.model", name,
                          "a registered plant model: " + ", ".join(repr(k) for k in known_plants())
                          + " (or register one with fuzzyhinf.plants.register_plant), or 'expression' "
                          "with plant.f and plant.g written in the file")
    return _REGISTRY[name]


def _merged_params(name: str, params: Mapping | None) -> tuple[Callable, dict]:
    """The factory of ``name`` and its defaults updated with ``params`` (known keys, finite floats)."""
    factory, defaults = _lookup(name)
    merged = dict(defaults)
    for key, value in dict(params or {}).items():
        if key not in defaults:
            raise DesignError(f"plant.params.{key}", value,
                              f"a parameter of plant {name!r}: " + (", ".join(sorted(defaults)) or "none"))
        try:
            merged[key] = float(value)
        except (TypeError, ValueError, OverflowError):
            merged[key] = math.nan
        if not math.isfinite(merged[key]) or isinstance(value, bool):
            raise DesignError(f"plant.params.{key}", value, "a finite number")
    return factory, merged


def get_plant(name: str, params: Mapping | None = None) -> Plant:
    """Build a registered plant with the given parameters.

    Parameters
    ----------
    name : str
        Registered model name (``"trolley"``, ``"third_order"`` or your own).
    params : mapping, optional
        Overrides of the defaults (the design's ``plant.params``).

    Raises
    ------
    DesignError
        Field ``plant.model`` for an unknown model (the message lists the
        known ones), ``plant.params.<key>`` for an unknown parameter, a value
        that is not a finite number or one the factory refuses.
    """
    factory, merged = _merged_params(name, params)
    return _built(name, factory, merged)


def _built(name: str, factory: Callable, merged: dict) -> Plant:
    """``factory(merged)``, its arithmetic and value errors as a DesignError on ``plant.params``."""
    try:
        return factory(dict(merged))
    except DesignError:
        raise
    except (ArithmeticError, ValueError, TypeError) as exc:
        raise DesignError("plant.params", merged, f"parameters plant {name!r} can be built with "
                          f"({type(exc).__name__}: {exc})") from None


def plant_order(name: str) -> tuple[int, int] | None:
    """``(n, m)`` of a registered plant (built once with its defaults), None for an unknown name
    or a factory that cannot be built with its defaults."""
    if name not in _REGISTRY:
        return None
    if name not in _ORDERS:
        factory, defaults = _REGISTRY[name]
        try:
            built = factory(dict(defaults))
            _ORDERS[name] = (int(built.n), int(built.m))
        except Exception:  # noqa: BLE001 -- a probe: the build with the design's values reports the error
            _ORDERS[name] = None
    return _ORDERS[name]


def check_order(name: str, order: tuple, n: int, m: int) -> None:
    """Refuse a design whose ``n`` or ``m`` differs from its plant's ``order = (n, m)``.

    Raises
    ------
    DesignError
        Field ``n`` (or ``m`` when only m differs), with the plant's order.
    """
    if tuple(order) == (n, m):
        return
    key, value, want = ("n", n, order[0]) if order[0] != n else ("m", m, order[1])
    hint = (" (m = 0: x_n' = f(x) + g(x)·u, no input derivative; the fuzzy inputs are x̂1..x̂n)"
            if key == "m" and want == 0 else "")
    raise DesignError(key, value, f"{key} = {want}, as plant {name!r} has (n = {order[0]}, m = {order[1]}; "
                      f"the design says n = {n}, m = {m}){hint}")


def plant_values(name: str, params: Mapping | None = None) -> dict:
    """The parameter values of a plant: its defaults updated with ``params``, checked.

    The checks of :func:`get_plant` (the factory is called with the numbers,
    so its own checks run, e.g. the trolley's ``m, f > 0``).

    Returns
    -------
    dict of str to float
        One entry per default, in the order of the registered defaults.
    """
    factory, merged = _merged_params(name, params)
    _built(name, factory, merged)
    return merged


def accepts_symbols(name: str) -> bool:
    """Whether the factory of a registered plant can be called with SX symbols as parameters.

    Decided once per registration: the factory is called with the defaults
    and with symbols ``plant.<key>``; it accepts symbols when both builds
    succeed with the same n and m and the symbolic f and g, evaluated with
    the defaults, equal the numeric ones (to 1e-12 relative, NaN = NaN) at a
    few test points.  False for an unknown name.
    """
    if name not in _ACCEPTS_SYMBOLS:
        _ACCEPTS_SYMBOLS[name] = name in _REGISTRY and _symbolic_build_agrees(*_REGISTRY[name])
    return _ACCEPTS_SYMBOLS[name]


def _symbolic_build_agrees(factory: Callable, defaults: dict) -> bool:
    symbols = {key: ca.SX.sym(f"plant.{key}") for key in defaults}
    try:
        numeric, symbolic = factory(dict(defaults)), factory(dict(symbols))
        if (symbolic.n, symbolic.m) != (numeric.n, numeric.m):
            return False
        x, ub = ca.SX.sym("x", numeric.n), ca.SX.sym("ubar", numeric.m)
        q = ca.vertcat(*symbols.values()) if symbols else ca.SX(0, 1)
        of_q = ca.Function("probe_q", [x, ub, q], [ca.SX(symbolic.f(x, ub)), ca.SX(symbolic.g(x, ub))])
        baked = ca.Function("probe", [x, ub], [ca.SX(numeric.f(x, ub)), ca.SX(numeric.g(x, ub))])
        values = [float(v) for v in defaults.values()]
        # a few fixed test points (x, ū) in [-1.5, 1.5]
        for point in np.random.default_rng(20240607).uniform(-1.5, 1.5, size=(3, numeric.n + numeric.m)):
            xp, up = point[:numeric.n], point[numeric.n:numeric.n + numeric.m]
            got = np.array([float(v) for v in of_q(xp, up, values)])
            want = np.array([float(v) for v in baked(xp, up)])
            if not np.allclose(got, want, rtol=1e-12, atol=0.0, equal_nan=True):
                return False
    except Exception:  # noqa: BLE001 -- a probe: any failure means "build with numbers"
        return False
    return True


def symbolic_plant(name: str, symbols: Mapping) -> Plant:
    """The registered plant built with ``symbols`` (SX, one per default) in place of its parameters.

    Only for a plant whose :func:`accepts_symbols` is True; f and g are then
    expressions of the symbols.
    """
    factory, defaults = _lookup(name)
    missing = set(defaults) - set(symbols)
    if missing:
        raise ValueError(f"symbolic_plant({name!r}): no symbol for {', '.join(sorted(missing))}")
    return factory({key: symbols[key] for key in defaults})


def _require_positive(params: Mapping, names, why: str) -> None:
    """DesignError for the first of ``names`` whose number is not > 0 (SX symbols are skipped)."""
    for key in names:
        value = params[key]
        if isinstance(value, Real) and not value > 0:  # a symbol (SX) is checked as a number elsewhere
            raise DesignError(f"plant.params.{key}", value, f"a positive number ({why})")


# --- the paper's examples (docs/equations.md §10) ----------------------------------------

TROLLEY_DEFAULTS = {"m": 1.0, "k": 10.0, "f": 200.0}


def trolley(params: Mapping | None = None) -> Plant:
    """Ogata's spring–mass–damper on a cart (docs/equations.md §10), n = 2, m = 1.

    ``x2' = −(k/m) x1 − (f/m) x2 + (k/m) u + (f/m) u' + d``, so
    ``f(x, u) = −(k/m) x1 − (f/m) x2 + (k/m) u`` and ``g = f/m``.

    Parameters (defaults): ``m`` = 1 kg mass, ``k`` = 10 N/m spring,
    ``f`` = 200 N·s/m damper.
    """
    p = dict(TROLLEY_DEFAULTS)
    p.update(params or {})
    _require_positive(p, ("m", "f"), "a mass and a damping; g = f/m must be > 0, docs/equations.md §1")
    mass, k, fr = p["m"], p["k"], p["f"]
    return Plant(
        name="trolley", n=2, m=1, params=p,
        f=lambda x, ub: -(k / mass) * x[0] - (fr / mass) * x[1] + (k / mass) * ub[0],
        g=lambda x, ub: (fr / mass) + 0.0 * x[0],
    )


THIRD_ORDER_DEFAULTS = {"a1": 1.0, "a2": 2.0, "a3": 3.0, "s": 0.5, "c": 0.2, "h": 0.5}


def third_order(params: Mapping | None = None) -> Plant:
    """The project's third-order stand-in (docs/equations.md §10), n = 3, m = 1.

    ``x3' = −a1 x1 − a2 x2 − a3 x3 + s sin(x1 x2) + (1 + c cos x1) u
    + (1 + h / (1 + x1² + u²)) u' + d``.

    Parameters (defaults): ``a1 = 1``, ``a2 = 2``, ``a3 = 3``, ``s = 0.5``,
    ``c = 0.2``, ``h = 0.5`` (dimensionless).
    """
    p = dict(THIRD_ORDER_DEFAULTS)
    p.update(params or {})
    return Plant(
        name="third_order", n=3, m=1, params=p,
        f=lambda x, ub: (-p["a1"] * x[0] - p["a2"] * x[1] - p["a3"] * x[2]
                         + p["s"] * ca.sin(x[0] * x[1]) + (1 + p["c"] * ca.cos(x[0])) * ub[0]),
        g=lambda x, ub: 1 + p["h"] / (1 + x[0] ** 2 + ub[0] ** 2),
    )


RATE_ACTUATOR_DEFAULTS = {"a1": 4.0, "a2": 1.2, "s": 0.5, "b0": 2.0, "b1": 0.5, "c": 0.4,
                          "g0": 0.8, "g1": 0.4}


def rate_actuator(params: Mapping | None = None) -> Plant:
    """The rate-dependent actuator stage of docs/equations.md §10.3, n = 2, m = 2.

    ``x2' = −a1 x1 − a2 x2 + s sin(x1) + (b0 + b1 tanh(u')) u + c u'
    + (g0 + g1 / (1 + u²)) u'' + d``: f is nonaffine in u and u' (through
    ``tanh(u') u``) and g depends on u, so the fuzzy inputs are
    ``(x̂1, x̂2, u, u')`` and the control is ``v = u''``.

    Parameters (defaults, dimensionless): ``a1 = 4`` stiffness, ``a2 = 1.2``
    damping, ``s = 0.5`` weight of ``sin(x1)``, ``b0 = 2`` static input gain,
    ``b1 = 0.5`` its rate-dependent part (``tanh(u')``), ``c = 0.4`` weight of
    ``u'``, ``g0 = 0.8`` and ``g1 = 0.4`` in ``g(u) = g0 + g1/(1 + u²)``, which
    lies between ``g0`` and ``g0 + g1`` (both must be > 0: g > 0 for every u,
    docs/equations.md §1).
    """
    p = dict(RATE_ACTUATOR_DEFAULTS)
    p.update(params or {})
    _require_positive(p, ("g0",), "g = g0 + g1/(1 + u²) tends to g0 for large |u| and must be > 0, "
                                     "docs/equations.md §1")
    if isinstance(p["g0"], Real) and isinstance(p["g1"], Real) and not p["g0"] + p["g1"] > 0:
        raise DesignError("plant.params.g1", p["g1"], "g0 + g1 > 0 (g(u = 0) = g0 + g1 must be > 0, "
                         "docs/equations.md §1)")
    return Plant(
        name="rate_actuator", n=2, m=2, params=p,
        f=lambda x, ub: (-p["a1"] * x[0] - p["a2"] * x[1] + p["s"] * ca.sin(x[0])
                         + (p["b0"] + p["b1"] * ca.tanh(ub[1])) * ub[0] + p["c"] * ub[1]),
        g=lambda x, ub: p["g0"] + p["g1"] / (1 + ub[0] ** 2),
    )


PENDULUM_DEFAULTS = {"a": 9.81, "b": 0.5, "c0": 2.0, "c1": 0.5}


def pendulum(params: Mapping | None = None) -> Plant:
    """The torque-driven pendulum of docs/equations.md §10.4, n = 2, m = 0.

    ``x2' = −a sin(x1) − b x2 + (c0 + c1 cos x1) u + d``, ``y = x1`` the angle
    from the hanging position (rad), ``x2`` the angular velocity (rad/s), ``u``
    the torque (N·m).  So ``f(x) = −a sin(x1) − b x2`` and
    ``g(x) = c0 + c1 cos(x1)``, with no input derivative: the control is u
    itself (docs/equations.md §1, m = 0).

    Parameters (defaults): ``a = 9.81`` 1/s² gravity term (g/l of a pendulum
    of length 1 m), ``b = 0.5`` 1/s viscous damping, ``c0 = 2`` and
    ``c1 = 0.5`` rad/(N·m·s²) in the input gain ``g = c0 + c1 cos x1``, which
    lies in ``[c0 − |c1|, c0 + |c1|] = [1.5, 2.5]``; ``c0 > |c1|`` is required
    (g > 0 for every angle, docs/equations.md §1).
    """
    p = dict(PENDULUM_DEFAULTS)
    p.update(params or {})
    c0, c1 = p["c0"], p["c1"]
    if isinstance(c0, Real) and isinstance(c1, Real) and not c0 > abs(c1):
        raise DesignError("plant.params.c0", c0, f"c0 > |c1| = {abs(c1):g} (g = c0 + c1 cos x1 must be "
                          "> 0 for every angle x1, docs/equations.md §1)")
    return Plant(
        name="pendulum", n=2, m=0, params=p,
        f=lambda x, ub: -p["a"] * ca.sin(x[0]) - p["b"] * x[1],
        g=lambda x, ub: p["c0"] + p["c1"] * ca.cos(x[0]),
    )


# --- plants written in the design file ("model": "expression") -------------

#: Registry names of the expression plants start with this (the rest is a hash of f, g, n, m
#: and the parameter names, so designs that write the same plant share one entry).
EXPRESSION_PREFIX = "expression:"


def expression_plant(f: str, g: str, n: int, m: int, params: Mapping) -> tuple[str, Plant]:
    """Register (once) and build a plant written as expressions (``plant.model = "expression"``).

    ``x_n' = f + g u^(m) + d`` with ``f`` and ``g`` texts in the grammar of
    :mod:`fuzzyhinf.expression` over ``x1..xn``, ``u, du, ..., d{m-1}u`` and
    the names of ``params``.  The plant is registered under
    ``"expression:<hash>"`` with ``params`` as its defaults (the parameter
    order is that of the design), so its parameters are run-time entries
    ``plant.<name>`` of the closed loop's ``q`` like those of the built-in
    plants (the expressions are CasADi operations, so
    :func:`accepts_symbols` holds).

    Returns
    -------
    name : str
        The registry name (the design's ``plant_model``).
    plant : Plant
        Built with the numbers of ``params``.

    Raises
    ------
    DesignError
        ``plant.f`` / ``plant.g`` with the column of a syntax error, an
        unknown name or a wrong arity; ``plant.params.<name>`` for a name
        that reads as a signal or a function.
    """
    import hashlib
    import json

    from . import expression as ex

    for key in params:
        ex.check_parameter_name(key, f"plant.params.{key}")
    names = ex.variable_names(n, m) + tuple(params)
    trees = (ex.parse_expression(f, "plant.f", names), ex.parse_expression(g, "plant.g", names))
    digest = hashlib.sha256(json.dumps([f, g, n, m, list(params)]).encode()).hexdigest()[:16]
    name = EXPRESSION_PREFIX + digest
    if name not in _REGISTRY:
        register_plant(name, _expression_factory(name, f, g, n, m, trees),
                       {k: float(v) for k, v in params.items()})
    return name, get_plant(name, params)


def _expression_factory(name: str, f: str, g: str, n: int, m: int, trees) -> Callable:
    """``factory(params) -> Plant`` of an expression plant (trees parsed once)."""
    from . import expression as ex

    signals = ex.variable_names(n, m)

    def factory(params):
        p = dict(params)

        def env(x, ub):
            values = dict(zip(signals, [x[i] for i in range(n)] + [ub[j] for j in range(m)]))
            values.update(p)
            return values

        return Plant(name=name, n=n, m=m, params=p,
                     f=lambda x, ub: ex.to_casadi(trees[0], env(x, ub), "plant.f", f),
                     g=lambda x, ub: ex.to_casadi(trees[1], env(x, ub), "plant.g", g))

    return factory


# The trolley is Ogata's spring–mass–damper: y is the mass position and u the cart position, both in
# metres; the third-order stand-in of docs/equations.md §10 and the rate_actuator of §10.3 are dimensionless; the
# pendulum of §10.4 has its angle y in radians and its torque u in newton metres.
register_plant("trolley", trolley, TROLLEY_DEFAULTS, units=("m", "m"))
register_plant("third_order", third_order, THIRD_ORDER_DEFAULTS, units=("", ""))
register_plant("rate_actuator", rate_actuator, RATE_ACTUATOR_DEFAULTS, units=("", ""))
register_plant("pendulum", pendulum, PENDULUM_DEFAULTS, units=("rad", "N·m"))
