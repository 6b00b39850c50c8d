"""Several Clopper–Pearson bounds at once (docs/equations.md §13.1): the union bound, and the tuning seed.

``robustness`` gives, per case, ``p_U = Beta⁻¹(c; k + 1, N − k)``: the
probability of violating the requirement in that case is below p_U with
confidence c.  Over C cases the C statements hold **together** only with
confidence ``≥ 1 − C(1 − c)`` (the union, or Bonferroni, bound: each fails
with probability ≤ 1 − c); a joint confidence c needs each case's bound at
``1 − (1 − c)/C``.  :func:`joint_statement` computes both.

A bound computed from runs the design was chosen on is optimistic:
:func:`tuning_seed_warning` says so when the noise seeds of the certifying
runs include the seed the design was tuned with (a tuned design file
records it in ``tuning.seed``).
"""
from __future__ import annotations

__all__ = ["joint_statement", "joint_text", "tuning_seed_warning", "robustness_statements"]


def joint_statement(results: dict, confidence: float) -> dict:
    """The union bound over the cases of a robustness result.

    Parameters
    ----------
    results : dict of str to dict
        Per case ``{"runs": N, "violations": k, "p_upper": p_U, ...}``
        (``Robustness.results``).
    confidence : float
        The per-case confidence c, 0 < c < 1.

    Returns
    -------
    dict
        ``cases`` (C), ``confidence`` (c), ``joint_confidence``
        (``max(0, 1 − C(1 − c))``), ``per_case_confidence_for_joint``
        (``1 − (1 − c)/C``) and ``p_upper_for_joint`` (each case's
        Clopper–Pearson bound at that confidence, so that all hold together
        with confidence c).
    """
    from .certificates import clopper_pearson_upper

    C = len(results)
    per_case = 1.0 - (1.0 - confidence) / C
    return {"cases": C, "confidence": confidence, "joint_confidence": max(0.0, 1.0 - C * (1.0 - confidence)),
            "per_case_confidence_for_joint": per_case,
            "p_upper_for_joint": {case: clopper_pearson_upper(int(r["violations"]), int(r["runs"]), per_case)
                                  for case, r in results.items()}}


def joint_text(joint: dict) -> str:
    """One sentence of :func:`joint_statement` for the command line."""
    C, c = joint["cases"], joint["confidence"]
    bounds = ", ".join(f"{case} {p:.4g}" for case, p in joint["p_upper_for_joint"].items())
    return (f"joint (union bound over {C} cases): the {C} per-case bounds hold together with confidence >= "
            f"1 - {C}(1 - {c:g}) = {100 * joint['joint_confidence']:.4g} %; for {100 * c:g} % jointly each case "
            f"needs its bound at {100 * joint['per_case_confidence_for_joint']:.4g} %: p_upper {bounds}")


def tuning_seed_warning(document: dict, seed: int, runs: int) -> str | None:
    """A warning when the certifying runs' noise seeds ``seed .. seed + runs − 1`` include the tuning seed.

    Parameters
    ----------
    document : dict
        The design's document; a tuned design has ``tuning.seed``.
    seed : int
        ``robustness --seed``: Monte Carlo run i uses the noise seed ``seed + i``.
    runs : int
        Monte Carlo runs per case.

    Returns
    -------
    str or None
    """
    tuning = document.get("tuning")
    if not isinstance(tuning, dict) or not isinstance(tuning.get("seed"), int):
        return None
    tuned = tuning["seed"]
    if not seed <= tuned < seed + runs:
        return None
    which = "the certifying seed is the tuning seed" if tuned == seed else \
        f"Monte Carlo run {tuned - seed} uses the tuning seed"
    lo = max(0, tuned - runs + 1)
    avoid = f"other than {tuned}" if lo == tuned else f"outside {lo}..{tuned}"
    return (f"the design was tuned with seed {tuned} (tuning.seed) and {which}: runs that saw the noise the "
            f"design was chosen on make the bounds optimistic; certify with a --seed {avoid}")


def robustness_statements(robust) -> dict:
    """What ``robustness`` says beside the per-case bounds (robustness.json, the text and report.html).

    Parameters
    ----------
    robust : fuzzyhinf.certificates.Robustness

    Returns
    -------
    dict
        ``joint`` (:func:`joint_statement` at the per-case confidence, only over two cases or more)
        and ``warnings`` (a list: :func:`tuning_seed_warning`'s, when there is one).
    """
    options = robust.options
    out = {}
    if len(robust.cases) > 1:
        out["joint"] = joint_statement({c: robust.results[c] for c in robust.cases}, options["confidence"])
    warning = tuning_seed_warning(robust.design.document, options["seed"], options["runs"])
    out["warnings"] = [warning] if warning else []
    return out
