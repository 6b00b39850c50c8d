"""Degradation of the robustness certificates: s*, the largest scale of the box still meeting the requirement.

Every range is scaled about the design's value by s (:meth:`fuzzyhinf.uncertainty.Uncertain.scaled`);
:class:`Degradation` finds the worst case at s and bisects for s*; :func:`degradation_stage` is the
stage of one case.
"""
from __future__ import annotations

import math

import numpy as np

from .case_batches import CaseBatches
from .design import DesignError
from .extras import require
from .requirements import Requirement
from .worst_case import cma_search, json_number, run_scores

__all__ = ["Degradation", "degradation_stage", "corners"]


def corners(d: int) -> np.ndarray:
    """The 2^d corners of the unit cube (d <= 6), else the 2d centres of its faces."""
    if d <= 6:
        return np.array([[(i >> j) & 1 for j in range(d)] for i in range(2 ** d)], dtype=float)
    faces = np.full((2 * d, d), 0.5)
    for j in range(d):
        faces[2 * j, j], faces[2 * j + 1, j] = 0.0, 1.0
    return faces


class Degradation:
    """The worst case at scale s of one case (see the module docstring) and the bisection for s*."""

    def __init__(self, batches: CaseBatches, unc: tuple, requirement: Requirement, starts: list, seed_noise: int,
                 trials: int, seed: int):
        self.batches, self.unc, self.requirement, self.seed_noise = batches, unc, requirement, seed_noise
        self.trials, self.seed = trials, seed
        self.centre = np.array([[x.unit(x.nominal) for x in unc]])
        self.starts = np.vstack([corners(len(unc)), self.centre, *[np.atleast_2d(s) for s in starts]])
        self.steps: list = []
        self.count = 0  # scales tried (the keys of their batches)

    def _score(self, table) -> dict:
        return run_scores(self.requirement, table, self.batches.case)

    def worst_at(self, s: float) -> dict:
        """One step: ``{"s", "value", "metric", "violated", "domain"}`` (``domain``: why the box at s leaves
        the values the design can take, else None)."""
        k, b = self.count, self.batches
        self.count += 1
        distributions = [x.scaled(s) for x in self.unc]
        try:
            rows = b.rows(distributions, self.starts, self.seed_noise)
        except DesignError as exc:
            step = {"s": s, "value": None, "metric": None, "violated": None, "domain": str(exc)}
            self.steps.append(step)
            return step
        table = b.run([f"{b.tag}-scale{k:02d}-start"], [rows])[0]
        score = self._score(table)
        best = int(np.argmax(score["value"]))
        value, metric = float(score["value"][best]), score["metric"][best]
        if self.trials and math.isfinite(value):
            found = cma_search(b, distributions, self.starts[best], self.seed_noise, self.trials,
                            self.seed * 1000003 + 7919 * (k + 1), f"{b.tag}-scale{k:02d}-search-", self._score,
                            f"case {b.case}: worst case at s = {s:.3g}")
            i = int(np.argmax(found["value"].to_numpy()))
            if found["value"].iloc[i] > value:
                value, metric = float(found["value"].iloc[i]), found["score_metric"].iloc[i]
        step = {"s": s, "value": json_number(value), "metric": metric, "violated": bool(value > 1), "domain": None}
        self.steps.append(step)
        return step

    def bisect(self, at_1: dict, resolution: float, max_scale: float) -> dict:
        """s* (the largest s found passing), the steps and what limited it; ``at_1`` is the worst case of
        the box itself (``value``, ``metric``, ``violated``), from the Monte Carlo runs and their search."""
        self.steps.append({"s": 1.0, **at_1, "domain": None})
        passing, failing, limit = 0.0, None, None
        if at_1["violated"]:
            failing = 1.0
            if self._centre_violates():
                return self._result(0.0, "the design's own values (s = 0) violate the requirement", resolution,
                                    max_scale)
        else:
            passing, s = 1.0, 1.0
            while failing is None and s < max_scale:
                s = min(2 * s, max_scale)
                step = self.worst_at(s)
                if step["domain"] or step["violated"]:
                    failing, limit = s, step["domain"]
                else:
                    passing = s
            if failing is None:
                return self._result(passing, f"max_scale = {max_scale:g} (no violation found up to it)",
                                    resolution, max_scale)
        while failing - passing > resolution:
            mid = 0.5 * (passing + failing)
            step = self.worst_at(mid)
            if step["domain"] or step["violated"]:
                failing, limit = mid, step["domain"]
            else:
                passing = mid
        return self._result(passing, f"the values the design can take: {limit}" if limit else None, resolution,
                            max_scale)

    def _centre_violates(self) -> bool:
        b = self.batches
        rows = b.rows([x.dist for x in self.unc], self.centre, self.seed_noise)
        table = b.run([f"{b.tag}-nominal"], [rows])[0]
        score = self._score(table)
        value = float(score["value"][0])
        self.steps.append({"s": 0.0, "value": json_number(value), "metric": score["metric"][0],
                           "violated": bool(value > 1), "domain": None})
        return value > 1

    def _result(self, s_star: float, limited_by, resolution: float, max_scale: float) -> dict:
        return {"s_star": s_star, "resolution": resolution, "max_scale": max_scale, "limited_by": limited_by,
                "steps": sorted(self.steps, key=lambda st: st["s"])}


def degradation_stage(batches, unc, requirement, u_worst, search, evaluations, runs, o, seed, results):
    """s* of one case (into ``results``); the steps as a DataFrame."""
    pd = require("pandas")

    starts = [u_worst] + ([np.array([x.unit(search["inputs"][x.path]) for x in unc])]
                          if search["evaluations"] else [])
    seen = [t for t in (runs, evaluations) if t is not None]  # the box itself: every run so far
    table = pd.concat(seen, ignore_index=True)
    score = run_scores(requirement, table, batches.case)
    i = int(np.argmax(score["value"]))
    first = {"value": json_number(score["value"][i]), "metric": score["metric"][i],
             "violated": bool(score["violated"].any())}
    deg = Degradation(batches, unc, requirement, starts, search["inputs"]["seed"], o["worst_case_trials"], seed)
    found = deg.bisect(first, o["resolution"], o["max_scale"])
    results["s_star"] = found["s_star"]
    results["degradation"] = found
    return pd.DataFrame(found["steps"])
