"""Runs tables for ensembles (docs/equations.md §13): dotted design paths and their distributions.

An ensemble varies design values given by *dotted paths* into the design
document — ``"controller.lambda"``, ``"plant.params.m"``, ``"simulation.x0"``,
one component with an index, ``"controller.K[0]"`` — and the noise seed
``"seed"``.  :func:`sample` draws a runs table from distributions:

``uniform(a, b)``
    a + (b − a)·U on [a, b).
``loguniform(a, b)``
    log-uniform on [a, b), ``0 < a < b``.
``normal(mu, sigma)`` or ``normal(mu, sigma, lo, hi)``
    Gaussian, truncated to [lo, hi] when the bounds are given.
``list(v1, v2, ...)`` (or a Python list)
    one of the values, each with probability 1/k (the values may be numbers
    or, for a vector path, vectors).

A distribution is written as text (``"uniform(0.8, 1.2)"``, what the command
line takes; parsed by a small grammar, never evaluated) or as a tuple
``("uniform", 0.8, 1.2)``.  Latin hypercube sampling (``method="lhs"``,
:class:`scipy.stats.qmc.LatinHypercube`) or plain Monte Carlo
(``"random"``), both from a seeded generator, so a table is reproducible.
"""
from __future__ import annotations

import copy
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .design import Design, DesignError
from .errors import OptionError
from .extras import require
from .formatting import number_text, shown

__all__ = ["Distribution", "parse_distribution", "resolve_path", "set_path", "split_path", "path_keys", "sample",
           "apply_run", "unit_draws", "table_of_draws"]

_PATH = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\[\d+\])*(\.[A-Za-z_][A-Za-z0-9_]*(\[\d+\])*)*$")
_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")
_CALL = re.compile(r"^\s*([a-z]+)\s*\((.*)\)\s*$", re.S)
_KINDS = {"uniform": (2, 2), "loguniform": (2, 2), "normal": (2, 4), "list": (1, None)}


@dataclass(frozen=True)
class Distribution:
    """One distribution of :mod:`fuzzyhinf.sampling`.

    Attributes
    ----------
    kind : {"uniform", "loguniform", "normal", "list"}
    args : tuple
        ``(a, b)``; ``(a, b)``; ``(mu, sigma[, lo, hi])``; the values.
    """

    kind: str
    args: tuple

    def ppf(self, u: np.ndarray) -> list:
        """Map uniform draws ``u`` in [0, 1) to values of the distribution (a list, one per draw)."""
        u = np.asarray(u, float)
        if self.kind == "uniform":
            a, b = self.args
            return list(a + (b - a) * u)
        if self.kind == "loguniform":
            a, b = self.args
            return list(np.exp(math.log(a) + (math.log(b) - math.log(a)) * u))
        if self.kind == "normal":
            from scipy.stats import truncnorm
            mu, sigma, lo, hi = (tuple(self.args) + (-math.inf, math.inf))[:4]
            return list(truncnorm.ppf(u, (lo - mu) / sigma, (hi - mu) / sigma, loc=mu, scale=sigma))
        k = len(self.args)
        return [self.args[min(int(x * k), k - 1)] for x in u]

    def support(self) -> tuple:
        """The values at the ends of the support (what the domain check of :func:`sample` tries)."""
        if self.kind in ("uniform", "loguniform"):
            return self.args
        if self.kind == "normal":
            return tuple(x for x in self.args[2:4] if math.isfinite(x))
        return self.args


def _number(text: str, option: str, spec: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise OptionError(option, spec, f"numbers as the arguments (got {text.strip()!r})") from None
    if not math.isfinite(value):
        raise OptionError(option, spec, "finite numbers as the arguments")
    return value


def _list_values(args: Sequence, option: str, spec) -> tuple:
    values = []
    for v in args:
        if isinstance(v, (list, tuple)):
            values.append(tuple(_checked_number(x, option, spec) for x in v))
        else:
            values.append(_checked_number(v, option, spec))
    return tuple(values)


def _checked_number(v, option, spec) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise OptionError(option, spec, f"numbers as the values (got {shown(v)})")
    return _number(str(float(v)), option, spec)


def _parse_text(spec: str, option: str) -> tuple:
    """``"kind(a, b, ...)"`` -> ``(kind, args)`` (a ``list`` may hold ``[..]`` vectors as JSON)."""
    m = _CALL.match(spec)
    if not m:
        raise OptionError(option, spec, "a distribution such as 'uniform(0.8, 1.2)', 'loguniform(1e-3, 1e-1)', "
                                        "'normal(1, 0.1, 0.5, 1.5)' or 'list(1, 2, 3)'")
    kind, body = m.group(1), m.group(2)
    if kind == "list":
        try:
            values = json.loads("[" + body + "]")
        except json.JSONDecodeError:
            raise OptionError(option, spec, "list(...) of numbers or of [..] vectors") from None
        return kind, _list_values(values, option, spec)
    parts = [p for p in body.split(",")] if body.strip() else []
    return kind, tuple(_number(p, option, spec) for p in parts)


def parse_distribution(spec: Any, option: str = "vary") -> Distribution:
    """A :class:`Distribution` from text, a tuple ``(kind, *args)`` or a list of values.

    Raises
    ------
    OptionError
        Naming ``option``: unknown kind, wrong number of arguments, bounds in
        the wrong order, a non-positive loguniform bound or sigma.
    """
    if isinstance(spec, Distribution):
        return spec
    if isinstance(spec, str):
        kind, args = _parse_text(spec, option)
    elif isinstance(spec, list):
        kind, args = "list", _list_values(spec, option, spec)
    elif isinstance(spec, tuple) and spec and isinstance(spec[0], str):
        kind = spec[0]
        args = _list_values(spec[1:], option, spec) if kind == "list" else tuple(
            _checked_number(v, option, spec) for v in spec[1:])
    else:
        raise OptionError(option, spec, "a distribution: text such as 'uniform(0.8, 1.2)', a tuple "
                                        "('uniform', 0.8, 1.2) or a list of values")
    _check_arguments(kind, args, option, spec)
    return Distribution(kind, args)


def _check_arguments(kind: str, args: tuple, option: str, spec) -> None:
    if kind not in _KINDS:
        raise OptionError(option, spec, "one of " + ", ".join(_KINDS) + f" (not {kind!r})")
    lo, hi = _KINDS[kind]
    if len(args) < lo or (hi is not None and len(args) > hi) or (kind == "normal" and len(args) == 3):
        counts = {"uniform": "2", "loguniform": "2", "normal": "2 or 4", "list": "at least 1"}[kind]
        raise OptionError(option, spec, f"{counts} arguments for {kind}")
    if kind in ("uniform", "loguniform") and not args[0] < args[1]:
        raise OptionError(option, spec, f"{kind}(a, b) with a < b")
    if kind == "loguniform" and not args[0] > 0:
        raise OptionError(option, spec, "loguniform(a, b) with 0 < a")
    if kind == "normal" and (not args[1] > 0 or (len(args) == 4 and not args[2] < args[3])):
        raise OptionError(option, spec, "normal(mu, sigma[, lo, hi]) with sigma > 0 and lo < hi")


def split_path(path: str) -> tuple[str, int | None]:
    """``"a.b[2]"`` -> ``("a.b", 2)``; ``"a.b"`` -> ``("a.b", None)``; only a final index is split off
    (``"fuzzy.inputs[0].range[1]"`` -> ``("fuzzy.inputs[0].range", 1)``)."""
    if path.endswith("]") and "[" in path:
        base, _, idx = path[:-1].rpartition("[")
        return base, int(idx)
    return path, None


def path_keys(path: str) -> list:
    """The keys of a dotted design path, field names and list indices in order:
    ``"fuzzy.inputs[0].width"`` -> ``["fuzzy", "inputs", 0, "width"]``."""
    return [name if name else int(index) for name, index in _TOKEN.findall(path)]


def resolve_path(document: Mapping, path: str) -> Any:
    """The value at a dotted ``path`` of a design document (OptionError naming the path if absent).

    A path names fields with dots and list items with ``[i]``: ``"controller.lambda"``,
    ``"plant.params.m"``, ``"controller.K[0]"``, ``"fuzzy.inputs[1].width"``.
    """
    if path == "seed":
        return 0
    if not isinstance(path, str) or not _PATH.match(path):
        raise OptionError(path, path, "a dotted design path such as 'controller.lambda', 'plant.params.m', "
                                      "'controller.K[0]' or 'fuzzy.inputs[1].width'")
    value: Any = document
    keys = path_keys(path)
    for i, key in enumerate(keys):
        where = _path_text(keys[:i]) or "the design"
        if isinstance(key, int):
            if not isinstance(value, list) or key >= len(value):
                raise OptionError(path, path, f"an index into a vector of the design (field {where} has "
                                              f"{len(value) if isinstance(value, list) else 'no'} entries)")
        elif not isinstance(value, Mapping) or key not in value:
            no_chain = (" (m = 0: there is no input chain ū, so no u0 to vary)"
                        if keys[:2] == ["simulation", "u0"] and document.get("m") == 0 else "")
            raise OptionError(path, path, f"a path of the design ({key!r} is not a field of {where}){no_chain}")
        value = value[key]
    return value


def _path_text(keys: list) -> str:
    """``["fuzzy", "inputs", 0]`` -> ``"fuzzy.inputs[0]"``."""
    return "".join(f"[{k}]" if isinstance(k, int) else (f".{k}" if i else k) for i, k in enumerate(keys))


def set_path(changes: dict, document: Mapping, path: str, value: Any) -> None:
    """Write ``value`` at ``path`` into the nested ``changes`` mapping (for :meth:`Design.with_changes`).

    A list on the way (``controller.K``, ``fuzzy.inputs``) is copied from the
    document once (a list replaces, it does not merge) and the entry set in the copy.
    """
    keys = path_keys(path)
    node: Any = changes
    source: Any = document
    for key in keys[:-1]:
        source = source[key]
        if isinstance(node, dict) and key not in node:  # a list enters whole, a mapping merges
            node[key] = copy.deepcopy(source) if isinstance(source, list) else {}
        node = node[key]
    node[keys[-1]] = list(value) if isinstance(value, tuple) else value


def apply_run(design: Design, run: Mapping) -> tuple[Design, int | None]:
    """The design of one row of a runs table and its seed (None when the row has none).

    Every key but ``"seed"`` is a dotted path; the result is validated like
    a loaded file.

    Parameters
    ----------
    design : Design
        The design the runs table was drawn for.
    run : mapping
        One row: ``{"plant.params.m": 1.1, "controller.K[0]": 900.0, "seed": 3}``.

    Returns
    -------
    design : Design
        The design with the row's values written in.
    seed : int or None
        The row's ``"seed"``, or None when it has none.
    """
    changes: dict = {}
    seed = None
    for path, value in run.items():
        if path == "seed":
            seed = value
            continue
        resolve_path(design.document, path)
        set_path(changes, design.document, path, _plain(value))
    return (design.with_changes(changes) if changes else design), seed


def _plain(value):
    """numpy scalars and tuples as JSON-ready Python values."""
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, (tuple, np.ndarray)):
        return [_plain(v) for v in value]
    return value


def _draws(dims: int, n: int, method: str, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if method == "lhs":
        from scipy.stats import qmc
        return qmc.LatinHypercube(d=dims, seed=rng).random(n)
    if method == "random":
        return rng.random((n, dims))
    raise OptionError("method", method, "'lhs' or 'random'")


UNBOUNDED_PROBE = 1e100
"""Stand-in for the ends of an unbounded support (``normal(mu, sigma)`` without bounds) in the domain
check of :func:`sample`: a field that refuses ±1e100 has a bounded domain on that side (λ > 0, a mass
> 0, ε·sqrt(M) < M_g ...), and the normal needs bounds ``normal(mu, sigma, lo, hi)`` that keep it inside."""


def _refused(design: Design, path: str, value):
    """The DesignError the design raises for ``path = value`` (None when it takes it)."""
    try:
        candidate, _ = apply_run(design, {path: value})
        if path.startswith("plant.params."):
            from .plants import get_plant
            get_plant(candidate.plant_model, candidate.plant_params)
    except DesignError as exc:
        return exc
    return None


def _check_domain(design: Design, path: str, dist: Distribution, drawn: list) -> None:
    """Refuse a distribution whose support leaves the values the design can take (a negative mass, an
    unbounded normal for λ), whatever was drawn: the ends of the support are tried, an unbounded end as
    ±:data:`UNBOUNDED_PROBE`, and then the drawn extremes."""
    spec = f"{dist.kind}{dist.args}"
    if dist.kind == "normal" and len(dist.args) == 2:
        for far in (-UNBOUNDED_PROBE, UNBOUNDED_PROBE):
            exc = _refused(design, path, far)
            if exc is not None:
                raise DesignError(path, spec, f"a distribution inside the values the design can take: "
                                              f"normal(mu, sigma) without bounds reaches every number and "
                                              f"{far:g} is refused ({exc.expected}); give bounds that keep it "
                                              f"inside, normal(mu, sigma, lo, hi)") from None
    finite = [v for v in drawn if not isinstance(v, tuple)]
    ends = list(dist.support()) + ([min(finite), max(finite)] if finite else [])
    for value in dict.fromkeys(ends):  # each end once, in order
        exc = _refused(design, path, value)
        if exc is not None:
            raise DesignError(path, spec, f"values the design can take; {number_text(value)} is refused: {exc}") from None


def sample(design: Design, vary: Mapping, n: int, method: str = "lhs", seed: int = 0):
    """Draw a runs table: one row per run, one column per varied path.

    Parameters
    ----------
    design : Design
        The nominal design (paths are checked against its document).
    vary : mapping of str to distribution
        Dotted path (or ``"seed"``) -> distribution (see the module docstring).
    n : int
        Number of runs, >= 1.
    method : {"lhs", "random"}, default "lhs"
        Latin hypercube (``scipy.stats.qmc``) or plain Monte Carlo.
    seed : int, default 0
        Seed of the draws.

    Returns
    -------
    pandas.DataFrame
        ``n`` rows; a vector path holds tuples.  A ``"seed"`` column, when
        varied, holds integers.

    Raises
    ------
    OptionError
        A bad distribution (naming ``vary[PATH]``), ``n``, ``vary`` or ``method``,
        a path that is not one of the design (naming it).
    DesignError
        A distribution whose support leaves the design's domain (its ends, ±:data:`UNBOUNDED_PROBE`
        for a normal without bounds, and the drawn extremes are tried on the
        design), naming the path.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise OptionError("n", n, "a positive number of runs")
    if not vary:
        raise OptionError("vary", vary, "at least one path and its distribution")
    paths = list(vary)
    dists = [parse_distribution(vary[p], f"vary[{p!r}]") for p in paths]
    for path in paths:
        resolve_path(design.document, path)
    return table_of_draws(design, dict(zip(paths, dists)), _draws(len(paths), int(n), method, seed))


def unit_draws(dims: int, n: int, method: str = "lhs", seed: int = 0) -> np.ndarray:
    """The uniform draws of :func:`sample`, shape (n, dims), in [0, 1): Latin hypercube or plain Monte Carlo."""
    return _draws(int(dims), int(n), method, seed)


def table_of_draws(design: Design, vary: Mapping, u: np.ndarray, check_domain: bool = True):
    """The runs table of uniform draws ``u`` (n, len(vary)): column j is ``vary``'s j-th distribution's
    :meth:`Distribution.ppf` of ``u[:, j]``, domain-checked as in :func:`sample` (which is this function
    on :func:`unit_draws`) unless ``check_domain`` is False (a caller that checked the distributions
    already)."""
    pd = require("pandas")
    paths = list(vary)
    dists = [parse_distribution(vary[p], f"vary[{p!r}]") for p in paths]
    u = np.asarray(u, dtype=float)
    if u.ndim != 2 or u.shape[1] != len(paths):
        raise OptionError("u", list(u.shape), f"uniform draws of shape (runs, {len(paths)})")
    table = {}
    for j, (path, dist) in enumerate(zip(paths, dists)):
        values = dist.ppf(u[:, j])
        if path == "seed":
            values = [int(abs(v)) for v in values]
        elif check_domain:
            _check_domain(design, path, dist, values)
        table[path] = values
    return pd.DataFrame(table)
