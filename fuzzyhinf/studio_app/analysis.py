"""What the studio computes for a state: the placed design, the checks, the run.

Nothing here is the page: plain functions over :class:`~fuzzyhinf.design.Design`
objects that call the library (:func:`fuzzyhinf.placement.place_design`,
:func:`fuzzyhinf.checks.check_design`, :func:`fuzzyhinf.spr.spr_frequency_sweep`,
:func:`fuzzyhinf.simulate`, :func:`fuzzyhinf.comparison.competitor_of`) and
turn their results into the numbers and texts the page shows.

The checks come in two passes.  :func:`quick_check` takes a few milliseconds
(eigenvalues, the exact Routh test, the float64 frequency sweep, the error
loop) and gives the *numeric* SPR verdict; :func:`exact_check` is
:func:`~fuzzyhinf.checks.check_design` of docs/equations.md §7 (the exact proof with the
Re G(jω) numerator) and :func:`kyp_certificate` its KYP certificate, both run
off the page's thread.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..design import Design, DesignError
from ..errors import OptionError
from ..exact import as_rational
from ..formatting import metric_text
from .state import StudioState

__all__ = ["Placed", "place", "QuickCheck", "quick_check", "exact_check", "kyp_certificate", "run", "metric_text",
           "METRIC_ROWS", "decimate", "frequency_curve", "placement_message", "with_sampling", "sampled_check"]

#: The metrics table's rows: (label, Result attribute), docs/equations.md §9.
METRIC_ROWS = (("MSE", "MSE"), ("MSÊ", "MSEhat"), ("MSẼ", "MSEtilde"), ("J1", "J1"), ("J2", "J2"),
               ("Ts", "Ts"))


@dataclass(frozen=True)
class Placed:
    """The designs of a state.

    Attributes
    ----------
    design : Design
        The placed design of the base's kind: the document "Save design" downloads and
        ``fuzzyhinf design place`` writes (:attr:`command`).
    run_design : Design
        The design the chosen controller runs: ``design``, its OIAFTSFC twin, or its baseline
        (:func:`fuzzyhinf.baseline_design`: pid by the rule from the nominal model, smc and fl from
        the placed poles), sampled every ``state.sample_time`` seconds (:func:`with_sampling`).
    command : tuple of str
        The ``fuzzyhinf design place`` arguments that write :attr:`design` (``-o`` last, with
        ``OUT.json`` for the output).
    """

    design: Design
    run_design: Design
    command: tuple


def _differs(text: str, exact) -> bool:
    """Whether the number ``text`` differs from the exact value (texts that are no number differ)."""
    try:
        return as_rational(text) != exact
    except ValueError:
        return True


def place(base: Design, state: StudioState, source: str) -> Placed:
    """The placed design of ``state`` on ``base`` and the design its controller runs.

    α is always written (as ``design place`` does); λ and γ are passed (and so written) only
    when they differ from the base's values, exactly as the command :attr:`Placed.command`
    does without ``--lambda``/``--gamma``.

    The sample time is, as the case, a value of the run and of the checks, not of the saved
    design: ``design place`` has no such option, so :attr:`Placed.design` keeps the base's
    ``simulation.sampling`` and only :attr:`Placed.run_design` samples as the state says.

    Raises
    ------
    OptionError
        Naming ``poles``, ``observer_poles``, ``alpha``, ``lambda``, ``gamma`` or ``sample_time``.
    DesignError
        A placed design the validation refuses.
    """
    from ..comparison import competitor_of
    from ..placement import place_design

    lam = state.lam if _differs(state.lam, base.lam) else None
    gamma = (state.gamma if any(_differs(g, b) for g, b in zip(state.gamma, base.gamma)) or
             len(state.gamma) != len(base.gamma) else None)
    alpha = state.alpha if _differs(state.alpha, base.alpha) else None
    design = place_design(base, state.poles, state.observer_poles, alpha=alpha, lam=lam, gamma=gamma,
                          source=source)
    command = ["design", "place", source, "--poles", *state.poles, "--observer-poles", *state.observer_poles]
    for option, value in (("--alpha", alpha), ("--lambda", lam)):
        if value is not None:
            command += [option, value]
    if gamma is not None:
        command += ["--gamma", *gamma]
    command += ["-o", "OUT.json"]
    if state.controller == "competitor" and design.kind != "oiaftsfc":
        run_design = competitor_of(design)
    elif state.controller in ("pid", "smc", "fl"):
        from ..baseline_start import baseline_design
        run_design = baseline_design(design, state.controller)
    else:
        run_design = design
    run_design = with_sampling(run_design, state.sample_time)
    return Placed(design=design, run_design=run_design, command=tuple(command))


def with_sampling(design: Design, sample_time: str) -> Design:
    """``design`` with the sampled-data controller of period ``sample_time`` (s; ``""``: continuous).

    Raises
    ------
    OptionError
        Option ``sample_time`` when it is not a positive integer multiple of dt no longer than T
        (:func:`fuzzyhinf.simulation.with_sample_time`).
    """
    from ..design import parse_design
    from ..simulation import with_sample_time

    if sample_time:
        try:
            return with_sample_time(design, float(sample_time))
        except OptionError as err:  # the value as typed, not as a float
            raise OptionError("sample_time", sample_time, err.expected) from None
    if design.sample_period is None:
        return design
    document = design.to_document()
    del document["simulation"]["sampling"]
    return parse_design(document, source=design.source)


@dataclass(frozen=True)
class QuickCheck:
    """The cheap checks of a design (no exact proof, no LMI).

    Attributes
    ----------
    A1_eigenvalues, A2_eigenvalues : ndarray of complex, shape (n,)
    A1_hurwitz, A2_hurwitz : bool
        Exact Routh tests of ``det(sI - A1)`` and ``det(sI - A2)``.
    sweep : fuzzyhinf.spr.SPRSweep
        The float64 frequency sweep of ``Re H(jω)L(jω)``; ``sweep.verdict`` is the numeric
        SPR verdict (None: inconclusive).
    error_loop_eigenvalues : ndarray of complex, shape (2n,) or (0,)
        Of the linearised error loop in the design's observer form (empty when A1 is not Hurwitz).
    error_loop_stable : bool
    observer_form : str
    effective_eigenvalues : ndarray of complex, shape (n,), or None
        The effective tracking poles, eigenvalues of ``A0 − B(K + P0K0)ᵀ`` (docs/equations.md §4); None
        without the compensation term (:func:`fuzzyhinf.checks.effective_poles`).
    compensation_gain : ndarray, shape (n,), or None
        ``P0K0``.
    sampled : fuzzyhinf.sampled_check.SampledCheck or None
        The sampled-data check at the design's sample period (None: continuous, or not computable).
    sampled_error : str or None
        Why the sampled-data check could not be computed.
    """

    A1_eigenvalues: np.ndarray
    A2_eigenvalues: np.ndarray
    A1_hurwitz: bool
    A2_hurwitz: bool
    sweep: object
    error_loop_eigenvalues: np.ndarray
    error_loop_stable: bool
    observer_form: str
    effective_eigenvalues: np.ndarray | None = None
    compensation_gain: np.ndarray | None = None
    sampled: object = None
    sampled_error: str | None = None


def quick_check(design: Design) -> QuickCheck:
    """The checks of docs/equations.md §7 that take milliseconds: Hurwitz, the numeric SPR sweep, the error loop,
    the effective tracking poles (a Lyapunov solve) and, for a sampled design, the sampled-data
    check (a matrix exponential)."""
    from .. import linear, spr
    from ..checks import effective_poles, error_loops, hurwitz_exact

    K, K0 = design.K, design.observer_gain
    A1_hurwitz = hurwitz_exact(tuple(K[::-1]))
    _, loops, stable = error_loops(design, A1_hurwitz)
    gain, effective = effective_poles(design)
    sampled, sampled_error = sampled_check(design)
    return QuickCheck(
        A1_eigenvalues=np.linalg.eigvals(linear.state_feedback_matrix(K)),
        A2_eigenvalues=np.linalg.eigvals(linear.observer_matrix(K0)),
        A1_hurwitz=A1_hurwitz, A2_hurwitz=hurwitz_exact(K0),
        sweep=spr.spr_frequency_sweep(K0, design.alpha),
        error_loop_eigenvalues=loops.get(design.observer_form, np.zeros(0, complex)),
        error_loop_stable=stable, observer_form=design.observer_form, effective_eigenvalues=effective,
        compensation_gain=gain, sampled=sampled, sampled_error=sampled_error)


def sampled_check(design: Design) -> tuple:
    """``(SampledCheck, None)`` of the design's sample period, ``(None, None)`` for continuous control, or
    ``(None, why)`` when the check cannot be computed (:func:`fuzzyhinf.sampled_check.check_sampled_loop`,
    θ frozen at θ*, the run's RK4 substeps ``T_s/dt``)."""
    from ..sampled_check import check_sampled_loop

    if design.sample_period is None:
        return None, None
    try:
        return check_sampled_loop(design, design.sample_period), None
    except (DesignError, OptionError) as err:
        return None, str(err)


def exact_check(design: Design):
    """:func:`fuzzyhinf.checks.check_design` without the KYP search: the exact proof, Hurwitz, the error loop,
    and for a sampled design the sampled-data check at its period (left out when it cannot be computed:
    :func:`sampled_check` says why).

    The proof takes milliseconds for the paper's designs; the KYP certificate (an LMI solved with
    cvxpy, 0.1–1 s) comes separately from :func:`kyp_certificate`.
    """
    from ..checks import check_design

    if design.sample_period is not None:
        try:
            return check_design(design, kyp=False, sample_time=design.sample_period)
        except (DesignError, OptionError):
            pass  # the sampled part: the page shows sampled_check's reason
    return check_design(design, kyp=False)


def kyp_certificate(check):
    """The KYP certificate ``check_design`` would attach (:func:`fuzzyhinf.spr.kyp_certificate_for`); None unless SPR."""
    from .. import spr

    if not check.spr:
        return None
    return spr.kyp_certificate_for(check.K0_realizable, check.design.alpha)


def run(design: Design, case: str):
    """:func:`fuzzyhinf.simulate` of ``design`` under ``case`` with seed 0 (the command line's default).

    Raises
    ------
    fuzzyhinf.SimulationDiverged
        When the run diverges.
    OptionError
        When the case cannot run with this design (e.g. case I for m = 0).
    DesignError
        When the design's case section is missing or bad.
    """
    from ..simulation import simulate

    return simulate(design, case, seed=0)


def decimate(count: int, limit: int = 2000) -> slice:
    """The slice that keeps at most about ``limit`` of ``count`` samples, evenly (the last one kept by the caller)."""
    step = max(1, -(-count // limit))
    return slice(0, count, step)


def frequency_curve(sweep, points: int = 600) -> tuple:
    """``(ω, Re G(jω))`` of a sweep for a log-ω plot: ω > 0, finite values, about ``points`` samples.

    Keeps the sweep's own grid (no new evaluation), evenly in index over it plus the minimum
    of ``Re G``, so that a dip below zero stays visible.
    """
    omega, re_g = np.asarray(sweep.omega, float), np.asarray(sweep.re_g, float)
    keep = (omega > 0) & np.isfinite(re_g)
    omega, re_g = omega[keep], re_g[keep]
    if omega.size == 0:
        return omega, re_g
    index = np.unique(np.concatenate([np.linspace(0, omega.size - 1, min(points, omega.size)).astype(int),
                                      [int(np.argmin(re_g))]]))
    return omega[index], re_g[index]


def placement_message(err: DesignError | OptionError) -> str:
    """A DesignError or OptionError of :func:`place` as one sentence for the page."""
    names = {"poles": "Poles of A1", "observer_poles": "Observer poles", "alpha": "α", "lambda": "λ",
             "gamma": "γ", "sample_time": "Sample time"}
    if err.field not in names:
        return str(err)
    what = names[err.field]
    for prefix in ("poles: ", "observer poles: "):  # placement's own sentence names the poles already
        if err.expected.startswith(prefix):
            return f"{what}: {err.expected[len(prefix):]}"
    shown = ", ".join(err.value) if isinstance(err.value, (list, tuple)) else err.value
    return f"{what}: got {shown}; expected {err.expected}"
