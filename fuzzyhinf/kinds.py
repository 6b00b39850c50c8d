"""The controller kinds a design can select and what each one is (docs/equations.md §11, §15).

``controller.kind`` names one of five controllers: the two observer-based
adaptive fuzzy controllers (the proposed OH∞IAZTSFC, ``"ohinf"``, and the
first-order TS competitor, ``"oiaftsfc"``) and the three baselines of docs/equations.md
§15 an engineer would use instead: a filtered PID (``"pid"``), a sliding-mode
controller on the nominal model (``"smc"``) and feedback linearisation with
the exact model and the true state (``"fl"``, the bound of model-based
control, not a realisable controller).

:data:`KIND_FACTS` holds, per kind, what a table or a report says of it
(:class:`KindFacts`: its label, what it knows of the plant, whether it can be
built, whether it has an observer).  The equations of each kind are
:mod:`fuzzyhinf.controller` (the fuzzy controllers) and
:mod:`fuzzyhinf.baselines`; this module is light (no CasADi), so the design
loader and the reports read it freely.
"""
from __future__ import annotations

from dataclasses import dataclass

from .errors import DesignError

__all__ = ["KindFacts", "KIND_FACTS", "FUZZY_KINDS", "BASELINE_KINDS", "CONTROLLER_KIND_NAMES", "kind_facts",
           "KNOWS"]

#: What a controller knows of the plant (docs/equations.md §15.4: the benchmark's ``knows`` field).
KNOWS = ("nothing", "the nominal model", "the exact model and state")


@dataclass(frozen=True)
class KindFacts:
    """What one controller kind is (see the module docstring).

    Attributes
    ----------
    kind : str
        ``controller.kind``.
    label : str
        How a table names it (``"PID"``, ``"SMC"``, ...).
    title : str
        One line saying what it is, for reports.
    knows : str
        One of :data:`KNOWS`: ``"nothing"`` (the fuzzy controllers learn the
        plant, the PID ignores it), ``"the nominal model"`` (smc), ``"the
        exact model and state"`` (fl).
    realisable : bool
        Whether a deployed controller can compute it from the measured y
        alone (False for fl, which feeds back the true state x): the C and FMU
        exports refuse it, and a benchmark never names it a winner.
    observer : bool
        Whether it has an observer x̂ (so MSÊ and MSẼ of :ref:`§9 <eq-s9>` exist).
    adaptive : bool
        Whether it adapts parameters (θ_f, θ_g).
    """

    kind: str
    label: str
    title: str
    knows: str
    realisable: bool
    observer: bool
    adaptive: bool

    def sentence(self) -> str:
        """``PID (pid; knows nothing of the plant)``; for fl also that it is the bound, not realisable."""
        knows = "nothing of the plant" if self.knows == "nothing" else self.knows
        tail = "; the bound of model-based control, NOT a realisable controller" if not self.realisable else ""
        return f"{self.label} ({self.kind}; knows {knows}{tail})"

    def to_dict(self) -> dict:
        """The facts as JSON-ready data."""
        return {"kind": self.kind, "label": self.label, "title": self.title, "knows": self.knows,
                "realisable": self.realisable, "observer": self.observer, "adaptive": self.adaptive}


#: ``controller.kind`` -> :class:`KindFacts`, in the order tables list them.
KIND_FACTS = {
    "ohinf": KindFacts("ohinf", "OH∞IAZTSFC", "the proposed observer-based H∞ indirect adaptive zero-order TS "
                       "fuzzy controller (docs/equations.md §2–6)", "nothing", True, True, True),
    "oiaftsfc": KindFacts("oiaftsfc", "OIAFTSFC", "the first-order TS competitor (docs/equations.md §11)", "nothing", True,
                          True, True),
    "pid": KindFacts("pid", "PID", "filtered PID with the input chain as its roll-off filter (docs/baselines.md)",
                     "nothing", True, False, False),
    "smc": KindFacts("smc", "SMC", "sliding-mode control with a model-form observer on the nominal model "
                     "(docs/baselines.md)", "the nominal model", True, True, False),
    "fl": KindFacts("fl", "FL (bound)", "feedback linearisation with the exact model and the true state "
                    "(docs/baselines.md): the bound of model-based control, not a realisable controller", "the exact model and state",
                    False, False, False),
}
FUZZY_KINDS = ("ohinf", "oiaftsfc")
BASELINE_KINDS = ("pid", "smc", "fl")
CONTROLLER_KIND_NAMES = tuple(KIND_FACTS)


def kind_facts(kind: str) -> KindFacts:
    """The :class:`KindFacts` of ``controller.kind``: what the controller knows, whether it is realisable.

    Parameters
    ----------
    kind : {"ohinf", "oiaftsfc", "pid", "smc", "fl"}
        A design's ``controller.kind`` (``Design.kind``).

    Returns
    -------
    KindFacts

    Raises
    ------
    DesignError
        Field ``controller.kind`` when ``kind`` is none of them.
    """
    if kind not in KIND_FACTS:
        raise DesignError("controller.kind", kind, "one of " + ", ".join(repr(k) for k in KIND_FACTS))
    return KIND_FACTS[kind]
