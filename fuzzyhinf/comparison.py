"""The paper's comparison: OH∞IAZTSFC against OIAFTSFC over cases A–G (Tables 1–2).

:func:`competitor_of` turns a design into its OIAFTSFC twin (docs/equations.md §11: same
plant, observer form, gains, filters and adaptation; first-order TS
approximators over x̂; no H∞ and no compensation term).  :func:`compare`
runs both over the cases and returns a :class:`Comparison` whose table gives
MSE, MSÊ, J1, J2 and Ts per controller and case, and the improvement of the
proposed method, ``100·(competitor − proposed)/competitor`` (positive: the
proposed controller is lower, as the paper states its results).  The
paper's own claimed improvements (seed, Section 6) are kept in
:data:`PAPER_CLAIMS` for reference; they are printed beside the measured
values, never used to produce them.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from .design import Design
from .errors import OptionError
from .formatting import percent_text, short_text
from .progress import ProgressBar
from .scenarios import PAPER_CASES

__all__ = ["METRICS", "CASES", "PAPER_CLAIMS", "Run", "Comparison", "competitor_of", "compare",
           "improvement", "format_table", "tune_both", "type1_twin", "controller_label", "COMPETITOR_GAINS"]

METRICS = ("MSE", "MSEhat", "J1", "J2", "Ts")
CASES = PAPER_CASES
METRIC_LABELS = {"MSE": "MSE", "MSEhat": "MSÊ", "J1": "J1", "J2": "J2", "Ts": "Ts"}

#: Improvements (%) of OH∞IAZTSFC over OIAFTSFC claimed in the paper's text
#: (Section 6.1 for the trolley, 6.2 for the third-order system), in the
#: order MSE, MSÊ, J1, J2, Ts.  The trolley's case F MSÊ is "no significant
#: change (1.9 %)"; its sign is not stated.
PAPER_CLAIMS = {
    "trolley": {
        "A": (60.3, 32.7, 2.9, 75.0, 48.6),
        "B": (60.3, 32.7, 2.9, 74.9, 48.6),
        "C": (60.3, 32.7, 2.8, 75.0, 48.1),
        "D": (60.2, 32.7, 2.9, 79.3, 48.1),
        "E": (98.2, 29.6, 62.7, 88.1, 29.0),
        "F": (88.5, 1.9, 29.5, 86.3, 95.7),
        "G": (59.7, 29.5, 13.4, 73.6, 97.2),
    },
    "third_order": {
        "A": (36.6, 35.9, 70.0, 85.4, 36.3),
        "B": (37.9, 37.0, 23.7, 68.4, 40.5),
        "C": (36.4, 35.5, 79.4, 85.4, 53.1),
        "D": (30.5, 30.1, 68.6, 53.3, 49.8),
        "E": (33.3, 32.7, 42.8, 78.5, 48.3),
        "F": (23.4, 23.1, 18.7, 36.0, 53.5),
        "G": (35.2, 34.4, 69.5, 91.7, 48.9),
    },
}


#: How the competitor's K is chosen (``compare --competitor-gain``): the design's K (the paper's
#: comparison) or the feedback the proposed law really applies, ``K + P0K0′`` (docs/equations.md §4).
COMPETITOR_GAINS = ("paper", "effective")


def competitor_of(design: Design, gain: str = "paper") -> Design:
    """The OIAFTSFC twin of a design (:ref:`§11 <eq-s11>`).

    Same document with ``controller.kind = "oiaftsfc"`` and the fuzzy
    partition restricted to the x̂ inputs (the first n entries of
    ``fuzzy.inputs``), so the rule antecedents use the design's x̂
    universes.  Scalar ``theta_f0``/``theta_g0`` carry over (θ_g(0) has
    θ_g0 in each rule's constant-term entry and 0 in the affine entries);
    per-rule lists cannot, and are replaced by their mean with a note in the
    document.

    The competitor stays type-1 (:ref:`§3.1 <eq-s3-1>`): the twin of an interval type-2
    design is that of its :func:`type1_twin` (the sets of width δ, the
    footprints and the type reducer dropped).

    Parameters
    ----------
    design : Design
        A proposed-controller (``"ohinf"``) design.
    gain : {"paper", "effective"}, default "paper"
        The twin's K: the design's K (the paper's comparison, "the same gains"), or
        ``K + P0K0′`` (K0′ the realisable gain), the feedback the proposed law
        applies with its compensation term on (:ref:`§4 <eq-s4>`), so that both
        controllers feed back the same linear gain on ê.

    Returns
    -------
    Design
    """
    if gain not in COMPETITOR_GAINS:
        raise OptionError("--competitor-gain", gain, "'paper' or 'effective'")
    if design.kind == "oiaftsfc":
        return design
    if design.is_baseline:
        raise OptionError("--rival", None, f"a rival design file for a {design.kind} design (the OIAFTSFC twin is "
                          "made from a fuzzy design's partition; --rival takes a design of any kind)")
    if design.interval_type2:  # the competitor stays type-1 (docs/equations.md §3.1, §11): the sets of width δ
        design = type1_twin(design)
    doc = design.to_document()
    n = design.n
    changes = {"name": design.name, "controller": {"kind": "oiaftsfc"},
               "fuzzy": {"inputs": doc["fuzzy"]["inputs"][:n]}}
    fz = doc["fuzzy"]
    if "g_inputs" in fz:
        changes["fuzzy"]["g_inputs"] = fz["g_inputs"][:n]
    ad = doc["adaptation"]
    for key in ("theta_f0", "theta_g0"):
        if isinstance(ad[key], list):
            changes.setdefault("adaptation", {})[key] = sum(float(v) for v in ad[key]) / len(ad[key])
    from .scenarios import backlash_half_width, default_case_section
    if design.m and "h" not in doc.get("cases", {}).get("backlash", {}):
        # case I's default h comes from the u universe, which the twin no longer has: pin it
        # (m = 0 has neither a u universe nor a case I, docs/equations.md §1)
        changes["cases"] = {"backlash": {"h": backlash_half_width(design)}}
    if "dead_zone" not in doc.get("cases", {}):  # so is case F's default for a plant without paper values
        changes.setdefault("cases", {})["dead_zone"] = default_case_section(design, "dead_zone")
    if gain == "effective":
        changes["controller"]["K"] = _effective_gain(design)
    new = design.with_changes(changes)
    return new


def _effective_gain(design: Design) -> list:
    """``K + P0K0′`` as JSON numbers (K itself when the design has no compensation term)."""
    from .design import to_json_number
    from .linear import compensation_gain

    K = design.K_array
    if design.compensation:
        K = K + compensation_gain(design.K, design.observer_gain, design.Q0)
    return [to_json_number(float(k)) for k in K]


def type1_twin(design: Design) -> Design:
    """The type-1 design of an interval type-2 one (docs/equations.md §3.1): same document without ``fuzzy.type``,
    ``type_reduction``, ``bmm_weight`` and the inputs' ``fou``, so every set is the Gaussian of width
    ``width``; a type-1 design is returned as it is."""
    from .design import parse_design

    if not design.interval_type2:
        return design
    doc = design.to_document()
    fz = {k: v for k, v in doc["fuzzy"].items() if k not in ("type", "type_reduction", "bmm_weight")}
    for key in ("inputs", "g_inputs"):
        if key in fz:
            fz[key] = [{k: v for k, v in item.items() if k != "fou"} for item in fz[key]]
    doc["fuzzy"] = fz
    return parse_design(doc, source=design.source)


def controller_label(design: Design) -> str:
    """How a table names a design's controller: ``"OIAFTSFC"`` (docs/equations.md §11), ``"OH∞IAZTSFC"`` (type-1),
    ``"IT2 OH∞IAZTSFC (Nie–Tan)"`` / ``"IT2 OH∞IAZTSFC (BMM η = 0.5)"`` (docs/equations.md §3.1), or a baseline's label
    (docs/equations.md §15: ``"PID"``, ``"SMC"``, ``"FL (bound)"``, :data:`fuzzyhinf.kinds.KIND_FACTS`)."""
    if design.is_baseline:
        from .kinds import kind_facts
        return kind_facts(design.kind).label
    if design.kind == "oiaftsfc":
        return "OIAFTSFC"
    if not design.interval_type2:
        return "OH∞IAZTSFC"
    reducer = "Nie–Tan" if design.type_reduction == "nie_tan" else f"BMM η = {design.bmm_weight:g}"
    return f"IT2 OH∞IAZTSFC ({reducer})"


def improvement(proposed: float | None, competitor: float | None) -> float | None:
    """``100·(competitor − proposed)/competitor``, %; None when undefined."""
    if proposed is None or competitor is None or competitor == 0:
        return None
    if not (math.isfinite(proposed) and math.isfinite(competitor)):
        return None
    return 100.0 * (competitor - proposed) / competitor


@dataclass
class Run:
    """Metrics of one run (or how it failed)."""

    controller: str
    case: str
    metrics: dict = field(default_factory=dict)
    diverged: bool = False
    message: str = ""

    def value(self, key: str):
        return None if self.diverged else self.metrics.get(key)

    def to_dict(self) -> dict:
        return {"controller": self.controller, "case": self.case, "diverged": self.diverged,
                "message": self.message, **{k: self.value(k) for k in (*METRICS, "MSEtilde")}}


@dataclass
class Comparison:
    """Both controllers over a set of cases for one design (what :func:`compare` returns).

    Attributes
    ----------
    design : str
        The design's name.
    cases : tuple of str
        The case letters run, in order (``"A"``, ``"D+F"``, ...).
    seed : int
        Seed of the random signals of every run.
    proposed, competitor : dict of str to Run
        ``{case: Run}`` of the OH∞IAZTSFC and of the OIAFTSFC competitor
        (:ref:`§11 <eq-s11>`): each run's metrics, or how it diverged.
    ablation : dict
        ``{variant: {case: Run}}`` of :mod:`fuzzyhinf.ablation` (empty unless
        ``compare(..., ablation=True)``).
    labels : tuple of str
        How the tables name the design's controller and its rival
        (:func:`controller_label`; default ``("OH∞IAZTSFC", "OIAFTSFC")``).
    kinds : tuple of str
        ``controller.kind`` of the design and of its rival (what each knows and whether it is realisable:
        :data:`fuzzyhinf.kinds.KIND_FACTS`).
    competitor_gain : str
        ``"paper"`` (the twin runs with the design's K) or ``"effective"`` (with ``K + P0K0′``).
    """

    design: str
    cases: tuple
    seed: int
    proposed: dict
    competitor: dict
    ablation: dict = field(default_factory=dict)
    """``{variant: {case: Run}}`` of :mod:`fuzzyhinf.ablation` (empty unless ``compare(..., ablation=True)``)."""
    labels: tuple = ("OH∞IAZTSFC", "OIAFTSFC")
    """How the tables name the design's controller and its rival (:func:`controller_label`)."""
    competitor_gain: str = "paper"
    """The twin's K: the design's (``"paper"``) or ``K + P0K0′`` (``"effective"``)."""
    kinds: tuple = ("ohinf", "oiaftsfc")
    """``controller.kind`` of the design and of its rival."""

    def rows(self) -> list[dict]:
        """One dict per case with both controllers' metrics, the improvements and the paper's claims
        (and ``"ablation"``: ``{variant: run}`` when the comparison has the ablation runs).  The
        paper's claims are those against OIAFTSFC: none when the rival is another controller."""
        paper = self.labels[1] == "OIAFTSFC" and self.competitor_gain == "paper"
        claims = PAPER_CLAIMS.get(self.design, {}) if paper else {}
        out = []
        for c in self.cases:
            p, q = self.proposed[c], self.competitor[c]
            claim = claims.get(c)
            out.append({
                "case": c,
                "proposed": p.to_dict(),
                "competitor": q.to_dict(),
                "improvement": {k: improvement(p.value(k), q.value(k)) for k in METRICS},
                "paper_claim": None if claim is None else dict(zip(METRICS, claim)),
            })
            if self.ablation:
                out[-1]["ablation"] = {v: runs[c].to_dict() for v, runs in self.ablation.items()}
        return out

    def to_dict(self) -> dict:
        """The comparison as JSON-ready data: design, seed, cases, the improvement's definition and
        :meth:`rows` (what ``fuzzyhinf compare --json`` prints)."""
        from .kinds import kind_facts
        return {"design": self.design, "seed": self.seed, "cases": list(self.cases),
                "labels": {"proposed": self.labels[0], "competitor": self.labels[1]},
                "controllers": {"proposed": kind_facts(self.kinds[0]).to_dict(),
                                "competitor": kind_facts(self.kinds[1]).to_dict()},
                "competitor_gain": self.competitor_gain,
                "improvement_definition": "100*(competitor - proposed)/competitor; positive = proposed lower",
                "rows": self.rows()}


def compare(design: Design, cases: Iterable[str] = CASES, seed: int = 0, *,
            progress: bool | Callable = False, ablation: bool = False, rival: Design | None = None,
            competitor_gain: str = "paper", **simulate_options) -> Comparison:
    """Run the proposed controller and the competitor over ``cases``.

    Parameters
    ----------
    design : Design
        A proposed-controller design; its competitor is :func:`competitor_of`.
    cases : iterable of str, default "A".."G"
        Case letters (each may be a combination such as ``"D+F"``), the
        paper's A–G and the actuator cases H (saturation) and I (backlash);
        a run that diverges is recorded as such (:class:`Run`), not raised.
    seed : int, default 0
        Seed of every run (both controllers see the same noise and arrivals).
    progress : bool or callable, default False
        Print a progress bar on stderr (or call ``progress(i, total, label)``).
    ablation : bool, default False
        Also run the proposed controller's ablation variants
        (:data:`fuzzyhinf.ablation.VARIANTS`) on every case.
    rival : Design, optional
        The competitor to run (default :func:`competitor_of` the design; a
        tuned competitor for :func:`tune_both`; or another design of the
        proposed controller, such as the type-1 twin of an interval type-2
        design, :func:`type1_twin`).
    competitor_gain : {"paper", "effective"}, default "paper"
        The default rival's K (:func:`competitor_of`): the design's, or ``K + P0K0′``;
        not with ``rival``.
    **simulate_options
        Passed to :func:`fuzzyhinf.simulate` (``T``, ``compile`` ...).

    Returns
    -------
    Comparison
    """
    from .ablation import VARIANTS, run_variant
    from .simulation import SimulationDiverged, simulate

    if ablation and design.kind != "ohinf":
        raise OptionError("--ablation", design.kind, "a design of the proposed controller (controller.kind 'ohinf'); "
                          "the ablation takes terms away from its law")
    cases = tuple(cases)
    if rival is not None and competitor_gain != "paper":
        raise OptionError("--competitor-gain", competitor_gain, "'paper' with a rival design of your own")
    rival = competitor_of(design, competitor_gain) if rival is None else rival
    variants = VARIANTS if ablation else ()
    total = (2 + len(variants)) * len(cases)
    report = progress if callable(progress) else (ProgressBar() if progress else None)
    results = {"proposed": {}, "competitor": {}}
    i = 0
    for c in cases:
        for role, d in (("proposed", design), ("competitor", rival)):
            label = f"{design.name} {role} case {c}"
            if report:
                report(i, total, label)
            try:
                r = simulate(d, case=c, seed=seed, **{"outputs": (), **simulate_options})  # the metrics alone
            except SimulationDiverged as exc:
                results[role][c] = Run(role, c, diverged=True, message=str(exc))
            else:
                results[role][c] = Run(role, c, metrics={k: getattr(r, k) for k in (*METRICS, "MSEtilde")})
            i += 1
        for v in variants:
            if report:
                report(i, total, f"{design.name} proposed {v} case {c}")
            results.setdefault(v, {})[c] = Run(v, c, **run_variant(design, v, case=c, seed=seed, **simulate_options))
            i += 1
    if report:
        report(total, total, f"{design.name} done")
    return Comparison(design.name, cases, seed, results["proposed"], results["competitor"],
                      ablation={v: results[v] for v in variants}, labels=_labels(design, rival),
                      competitor_gain=competitor_gain, kinds=(design.kind, rival.kind))


def _labels(design: Design, rival: Design) -> tuple:
    """:func:`controller_label` of both, told apart by the design names when they coincide."""
    a, b = controller_label(design), controller_label(rival)
    return (a, b) if a != b else (f"{a} {design.name}", f"{b} {rival.name}")


def tune_both(design: Design, cases: Iterable[str] = CASES, *, trials: int = 200, seed: int = 0,
              objective: str | None = None, workers: int = 1, progress: bool | Callable = False) -> tuple:
    """Tune the proposed controller and its competitor with the same objective, cases, budget and seed
    (docs/equations.md §12, fairness).

    Each is tuned from its own starting design (the design and
    :func:`competitor_of` it) by :func:`fuzzyhinf.tune`, so each objective is
    normalised by its own starting values; compare the tuned pair with
    ``compare(tuned.design, rival=tuned_rival.design)``.

    Returns
    -------
    (Tuning, Tuning)
        The proposed controller's and the competitor's.
    """
    from .tuning import DEFAULT_OBJECTIVE, tune

    options = dict(cases=tuple(cases), objective=objective or DEFAULT_OBJECTIVE, trials=trials, seed=seed,
                   workers=workers, progress=progress)
    return tune(design, **options), tune(competitor_of(design), **options)


def format_table(comparison: Comparison, markdown: bool = False) -> str:
    """The paper's table form: per case, both controllers' metrics, the improvement and the claim.

    ``Ts`` is "not settled" when the output never stays in the ±2 % band;
    the "paper claims %" row is left out when the rival is not OIAFTSFC;
    a diverged run is shown as "diverged".  With ablation runs, the proposed
    controller's row is followed by one row per variant
    (:data:`fuzzyhinf.ablation.VARIANT_LABELS`); the improvement row stays
    the full proposed controller against the competitor.

    Parameters
    ----------
    comparison : Comparison
        What :func:`compare` returned.
    markdown : bool, default False
        A Markdown table (``fuzzyhinf compare --markdown``) instead of aligned text.

    Returns
    -------
    str
        The table, a header line first.
    """
    head = ["case", "controller", *[METRIC_LABELS[m] for m in METRICS]]
    from .ablation import VARIANT_LABELS

    lines = []
    mine, theirs = comparison.labels
    if comparison.competitor_gain == "effective":
        theirs = f"{theirs} (K + P0K0')"
    for row in comparison.rows():
        roles = [("proposed", mine)] + [(v, f"  {VARIANT_LABELS[v]}") for v in row.get("ablation", {})]
        for role, name in roles + [("competitor", theirs)]:
            r = row[role] if role in row else row["ablation"][role]
            if r["diverged"]:
                cells = ["diverged"] + [""] * (len(METRICS) - 1)
            else:
                cells = [short_text(r[m]) if not (m == "Ts" and r[m] is None) else "not settled" for m in METRICS]
            lines.append([row["case"], name, *cells])
        lines.append([row["case"], "improvement %", *[percent_text(row["improvement"][m]) for m in METRICS]])
        if theirs != "OIAFTSFC":  # the paper's claims are against OIAFTSFC with the design's K only
            continue
        claim = row["paper_claim"]
        lines.append([row["case"], "paper claims %",
                      *([percent_text(claim[m]) for m in METRICS] if claim else ["—"] * len(METRICS))])
    if markdown:
        out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        out += ["| " + " | ".join(r) + " |" for r in lines]
        return "\n".join(out)
    widths = [max(len(str(x)) for x in col) for col in zip(head, *lines)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    out = [fmt.format(*head), fmt.format(*["-" * w for w in widths])]
    prev = None
    for r in lines:
        if prev is not None and r[0] != prev:
            out.append("")
        out.append(fmt.format(*r))
        prev = r[0]
    return "\n".join(out)
