"""The uncertainty box of the robustness certificates: :class:`Uncertain`, :func:`uncertain_inputs`.

Each uncertain input is a dotted design path with a distribution of bounded
support (``--vary``), and the design's own value at that path, the centre
about which the degradation scales the box (:meth:`Uncertain.scaled`).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from .design import Design
from .errors import OptionError
from .sampling import Distribution, parse_distribution, resolve_path

__all__ = ["Uncertain", "uncertain_inputs"]


@dataclass(frozen=True)
class Uncertain:
    """One uncertain input: a dotted design path, its distribution (bounded support) and the design's value.

    Attributes
    ----------
    path : str
    dist : Distribution
        ``uniform(a, b)``, ``loguniform(a, b)`` or ``normal(mu, sigma, lo, hi)``.
    nominal : float
        The design's own value at ``path`` (the centre of the degradation scaling).
    """

    path: str
    dist: Distribution
    nominal: float

    @property
    def box(self) -> tuple:
        """``(low, high)`` of the support."""
        return tuple(self.dist.args[2:4]) if self.dist.kind == "normal" else tuple(self.dist.args)

    def scaled(self, s: float) -> Distribution:
        """The distribution with its range scaled about :attr:`nominal` by ``s`` > 0.

        ``uniform`` and ``normal`` (mean, σ and bounds): ``x → nominal + s (x − nominal)``;
        ``loguniform``: the same in log scale, ``x → nominal (x / nominal)^s``.  At s = 1 the
        distribution itself.
        """
        if s == 1:
            return self.dist
        c, args = self.nominal, self.dist.args
        if self.dist.kind == "loguniform":
            return Distribution("loguniform", tuple(c * (a / c) ** s for a in args))
        if self.dist.kind == "uniform":
            return Distribution("uniform", tuple(c + s * (a - c) for a in args))
        mu, sigma, lo, hi = args
        return Distribution("normal", (c + s * (mu - c), s * sigma, c + s * (lo - c), c + s * (hi - c)))

    def unit(self, value: float) -> float:
        """The unit coordinate of ``value`` (the inverse of the distribution's quantile function)."""
        kind, args = self.dist.kind, self.dist.args
        if kind == "uniform":
            u = (value - args[0]) / (args[1] - args[0])
        elif kind == "loguniform":
            u = math.log(value / args[0]) / math.log(args[1] / args[0])
        else:
            from scipy.stats import truncnorm
            mu, sigma, lo, hi = args
            u = float(truncnorm.cdf(value, (lo - mu) / sigma, (hi - mu) / sigma, loc=mu, scale=sigma))
        return min(max(u, 0.0), 1.0)


def uncertain_inputs(design: Design, vary: Mapping, option: str = "--vary", degradation: bool = False) -> tuple:
    """The :class:`Uncertain` inputs of ``vary`` (path -> distribution), checked.

    Raises
    ------
    OptionError
        Naming ``option`` and ``PATH=DIST``: ``seed`` (runs take the seeds of
        their own), a path that is not one number of the design, a list or a
        normal without bounds (the worst case, s* and the indices need a
        bounded box), and with ``degradation`` a design value outside its range.
    """
    if not vary:
        raise OptionError(option, vary, "at least one PATH=DIST")
    out = []
    for path, spec in vary.items():
        text = f"{path}={spec}"
        dist = parse_distribution(spec, option)
        if path == "seed":
            raise OptionError(option, text, "design paths only: run i of the Monte Carlo stage has the noise seed "
                                            "--seed + i, the searches the seed of the run they start from")
        value = resolve_path(design.document, path)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise OptionError(option, text, f"a path to one number of the design ({path} holds {value!r}; give one "
                                            "component, e.g. simulation.x0[0])")
        if dist.kind == "list" or (dist.kind == "normal" and len(dist.args) == 2):
            raise OptionError(option, text, "a distribution on a bounded interval: uniform(a, b), loguniform(a, b) "
                                            "or normal(mu, sigma, lo, hi) (the worst-case search, s* and the Sobol "
                                            "indices need a box)")
        item = Uncertain(path, dist, float(value))
        low, high = item.box
        if degradation and not low <= item.nominal <= high:
            raise OptionError(option, text, f"a range that holds the design's value {item.nominal:g} of {path} "
                                            "(--degradation scales the range about it)")
        out.append(item)
    return tuple(out)
