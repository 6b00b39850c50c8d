"""Uncertainty scenarios: the paper's cases A–G (docs/equations.md §8) as composable objects.

A :class:`Scenario` is a tuple of components, each one of

* :class:`SineDisturbance` (case B) and :class:`PulseDisturbance` (case C):
  an additive disturbance ``d(t)`` on ``x_n'``, an SX expression of t
  evaluated at the RK4 stage times;
* :class:`MeasurementNoise` (case D): white Gaussian ν with
  ``σ² = P_s / 10^(SNR/10)``, ``P_s = mean(y_d²)`` over the time grid;
* :class:`DataLoss` (case E): Bernoulli arrival of the measurement with
  probability ``p``; a lost sample is replaced by the last arrived one
  (``on_loss="hold"``) or by 0 (``"zero"``);
* :class:`DeadZone` (case F): the asymmetric actuator dead-zone ``D(u)``;
* :class:`Sensitivity` (case G): every gain of the design lowered by a
  factor (``fuzzyhinf.design.sensitivity_variant``);
* :class:`Saturation` (case H): the actuator output clipped to
  ``[u_min, u_max]``;
* :class:`Backlash` (case I): a play operator of width 2h on the actuator,
  its output w an extra state of the closed loop (the last entry of the
  state column);
* :class:`Delay` (case J): the plant sees the actuator output of τ = q·dt
  ago, exactly (a ring buffer of the RK4 stage values in the integrator).

Actuator blocks compose in one fixed order, whatever the letters' order:
the controller's u passes the play operator (I) first, then the dead-zone
(F), then the saturation (H): the plant sees ``sat(D(w))`` and the input
derivatives multiplied by every block's slope (chain rule,
:meth:`Scenario.actuator`).

Random inputs are drawn once per run from ``numpy.random.default_rng(seed)``
(noise first, then arrivals, always both, so composing cases never shifts
the random stream), one value per integration step and held over the step.

Use :func:`build_scenario` to turn a case spec (``"A"``, ``"D+F"``,
``["D", "F"]``) and a design into a scenario; ``scenario_a + scenario_b``
composes two scenarios.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from .design import Design, DesignError, sensitivity_variant, whole_steps
from .errors import OptionError

__all__ = [
    "CASE_LETTERS",
    "SineDisturbance",
    "PulseDisturbance",
    "MeasurementNoise",
    "DataLoss",
    "DeadZone",
    "Sensitivity",
    "Saturation",
    "Backlash",
    "Delay",
    "Scenario",
    "parse_case",
    "build_scenario",
    "noise_standard_deviation",
    "backlash_half_width",
    "SECTIONS",
    "PARAMETER_FIELDS",
    "RUN_TIME_FIELDS",
    "COMMON_CASE_DEFAULTS",
    "PLANT_CASE_DEFAULTS",
    "default_case_section",
    "case_section",
    "horizon_dependent",
]

#: Case letter -> (design ``cases`` section it reads, description).
#: The paper's seven cases (docs/equations.md §8 A–G), the default scenario set of comparisons and tuning.
PAPER_CASES = ("A", "B", "C", "D", "E", "F", "G")

CASE_LETTERS = {
    "A": (None, "ideal: no disturbance, noise, loss or dead-zone"),
    "B": ("sine_disturbance", "sinusoidal disturbance d(t) = a sin(ω t)"),
    "C": ("pulse_disturbance", "pulse disturbance d = a on [start, end]"),
    "D": ("noise", "white Gaussian measurement noise at a given SNR"),
    "E": ("data_loss", "lossy measurement link (Bernoulli arrivals)"),
    "F": ("dead_zone", "asymmetric actuator dead-zone"),
    "G": ("sensitivity", "all gains, α and λ lowered by a factor"),
    "H": ("saturation", "actuator saturation sat(u) = min(max(u, u_min), u_max)"),
    "I": ("backlash", "actuator backlash: play operator of width 2h"),
    "J": ("delay", "input delay: the plant sees the actuator output of tau seconds ago"),
}

#: Default input delay of case J in RK4 steps when the design has no ``cases.delay`` section (docs/equations.md §8 J).
DELAY_STEPS_DEFAULT = 10
#: Default length in steps of case J's ring (the largest delay a compiled loop serves) when the design
#: declares no ``cases.delay.max_tau``: runs of one build may have any delay up to it.
DELAY_MAX_STEPS_DEFAULT = 100

#: Default backlash half-width h as a fraction of the u universe's half-width (docs/equations.md §8 I).
BACKLASH_FRACTION = 0.05

#: Defaults of docs/equations.md §8 that hold for every plant: case B ``d(t) = 3 sin(20 t)``, case G factor 0.9
#: (numbers as the design file would write them; docs/simulation.md, "Case parameters a design leaves out").
COMMON_CASE_DEFAULTS = {"sine_disturbance": {"amplitude": 3, "omega": 20}, "sensitivity": {"factor": "0.9"}}

#: Defaults of docs/equations.md §8 for the paper's two plants (cases C–F), by ``plant.model``.
PLANT_CASE_DEFAULTS = {
    "trolley": {"pulse_disturbance": {"amplitude": 1, "start": 0.3, "end": 0.6}, "noise": {"snr_db": 40},
                "data_loss": {"arrival_probability": 0.65, "on_loss": "hold"},
                "dead_zone": {"m_r": 0.4, "m_l": 0.4, "b_r": 0.5, "b_l": -0.9}},
    "third_order": {"pulse_disturbance": {"amplitude": 1, "start": 0.5, "end": 2.5}, "noise": {"snr_db": 45},
                    "data_loss": {"arrival_probability": 0.98, "on_loss": "hold"},
                    "dead_zone": {"m_r": 0.3, "m_l": 0.3, "b_r": 0.5, "b_l": -0.8}},
}
#: Why case I is refused for a plant with m = 0 (docs/equations.md §1).
BACKLASH_NEEDS_RATE = ("a case other than I for a design with m = 0: the backlash play operator of case I "
                       "moves with the input rate u' (w' = u' when the play is taken up), and with m = 0 the "
                       "controller has no input chain, so u' is not a signal of the loop (docs/equations.md §1); "
                       "cases F (dead-zone) and H (saturation) act on u itself, J delays it")


@dataclass(frozen=True)
class SineDisturbance:
    """``d(t) = amplitude · sin(omega · t)`` (case B).

    Attributes
    ----------
    amplitude : float
        Same unit as ``x_n'``.
    omega : float
        Angular frequency, rad/s (design field ``cases.sine_disturbance.omega``;
        case B's default is ``3 sin(20 t)``, docs/simulation.md).
    """

    amplitude: float
    omega: float

    def expression(self, t) -> ca.SX:
        return self.amplitude * ca.sin(self.omega * t)


@dataclass(frozen=True)
class PulseDisturbance:
    """``d(t) = amplitude`` for ``start ≤ t ≤ end`` (closed interval), else 0 (case C). Times in s."""

    amplitude: float
    start: float
    end: float

    def expression(self, t) -> ca.SX:
        return ca.if_else(ca.logic_and(t >= self.start, t <= self.end), self.amplitude, 0.0)


@dataclass(frozen=True)
class MeasurementNoise:
    """White Gaussian measurement noise at ``snr_db`` dB (case D)."""

    snr_db: float


@dataclass(frozen=True)
class DataLoss:
    """Lossy measurement link (case E).

    Attributes
    ----------
    arrival_probability : float
        Probability that a step's measurement arrives (the paper's α).
    on_loss : {"hold", "zero"}
        What the controller sees for a lost step: the value taken at the
        start of the last step that arrived, or 0.
    """

    arrival_probability: float
    on_loss: str = "hold"

    def __post_init__(self):
        if self.on_loss not in ("hold", "zero"):
            raise DesignError("cases.data_loss.on_loss", self.on_loss, "'hold' or 'zero'")
        if not 0.0 <= self.arrival_probability <= 1.0:
            raise DesignError("cases.data_loss.arrival_probability", self.arrival_probability,
                              "a probability in [0, 1]")


@dataclass(frozen=True)
class DeadZone:
    """Asymmetric actuator dead-zone (case F).

    ``D(u) = m_r (u − b_r)`` for ``u ≥ b_r``, ``0`` for ``b_l < u < b_r``,
    ``m_l (u − b_l)`` for ``u ≤ b_l``; ``D'(u)`` takes the closed branch at a
    breakpoint (``m_r`` at ``b_r``, ``m_l`` at ``b_l``).  The plant sees
    ``D(u)`` in place of u in f and g and ``D'(u) u^(k)`` in place of the
    input derivatives (k = 1..m, including ``v = u^(m)``).
    """

    m_r: float
    m_l: float
    b_r: float
    b_l: float

    def __post_init__(self):
        if _numbers(self.b_l, self.b_r) and not self.b_l < self.b_r:
            raise DesignError("cases.dead_zone.b_l", self.b_l, f"a left breakpoint b_l < b_r = {self.b_r}")

    def output(self, u) -> ca.SX:
        """``D(u)`` as an SX expression."""
        return ca.if_else(u >= self.b_r, self.m_r * (u - self.b_r),
                          ca.if_else(u <= self.b_l, self.m_l * (u - self.b_l), 0.0))

    def slope(self, u) -> ca.SX:
        """``D'(u)`` as an SX expression (closed branch at the breakpoints)."""
        return ca.if_else(u >= self.b_r, self.m_r, ca.if_else(u <= self.b_l, self.m_l, 0.0))

    def function(self) -> ca.Function:
        """``casadi.Function`` ``u -> (D(u), D'(u))`` for NumPy use."""
        u = ca.SX.sym("u")
        return ca.Function("dead_zone", [u], [self.output(u), self.slope(u)], ["u"], ["D", "dD"])


@dataclass(frozen=True)
class Saturation:
    """Actuator saturation (case H): ``sat(u) = min(max(u, u_min), u_max)``.

    ``sat'(u) = 1`` on the closed interval ``[u_min, u_max]``, 0 outside; the
    plant sees ``sat(u)`` in place of u in f and g and ``sat'(u) u^(k)`` in
    place of the input derivatives (k = 1..m).  The controller does not know
    it (no anti-windup).  Same unit as u.
    """

    u_min: float
    u_max: float

    def __post_init__(self):
        if _numbers(self.u_min, self.u_max) and not self.u_min < self.u_max:
            raise DesignError("cases.saturation.u_max", self.u_max, f"a bound u_max > u_min = {self.u_min}")

    def output(self, u) -> ca.SX:
        """``sat(u)`` as an SX expression."""
        return ca.fmin(ca.fmax(u, self.u_min), self.u_max)

    def slope(self, u) -> ca.SX:
        """``sat'(u)``: 1 on ``[u_min, u_max]`` (closed), else 0."""
        return ca.if_else(ca.logic_and(u >= self.u_min, u <= self.u_max), 1.0, 0.0)


@dataclass(frozen=True)
class Backlash:
    """Actuator backlash (case I): the play operator of width 2h.

    ``w' = u'`` when ``u − w ≥ h`` and ``u' > 0`` or ``w − u ≥ h`` and
    ``u' < 0``, else ``w' = 0``; ``w(0) = u(0)``.  w is an extra state of the
    closed loop integrated by the same RK4; the plant sees w in place of u
    and ``gate · u^(k)`` in place of the input derivatives (the rate gate of
    :meth:`gate` multiplies every one, k = 1..m).  h in the unit of u.
    """

    h: float

    def __post_init__(self):
        if _numbers(self.h) and not self.h > 0:
            raise DesignError("cases.backlash.h", self.h, "a half-width h > 0")

    def gate(self, u, w, du) -> ca.SX:
        """1 where the play moves w (``w' = du``), else 0; ``du = u'``."""
        push = ca.logic_and(u - w >= self.h, du > 0)
        pull = ca.logic_and(w - u >= self.h, du < 0)
        return ca.if_else(ca.logic_or(push, pull), 1.0, 0.0)

    def rate(self, u, w, du) -> ca.SX:
        """``w'`` of the play operator, SX expression."""
        return self.gate(u, w, du) * du


@dataclass(frozen=True)
class Delay:
    """Input delay (case J): the plant sees the actuator output of ``steps`` RK4 steps ago.

    ``τ = steps · dt``; stage j of step k sees the actuator values (u, its
    derivatives, v, after the other actuator blocks) of stage j of step
    k − steps, kept in a ring buffer of the last ``max_steps`` steps by the
    engine (exact, no Padé approximation); before t = τ the plant sees the
    initial input held (the actuator output of u(0) with zero derivatives).
    ``steps`` is a run-time value (an entry of the parameter column, any
    1 ≤ steps ≤ max_steps); ``max_steps`` is structure (the ring's length).

    Attributes
    ----------
    steps : int
        q ≥ 1.
    tau : float
        ``q · dt``, s (informative).
    max_steps : int
        The declared largest delay in steps (``cases.delay.max_tau / dt``,
        default the larger of q and :data:`DELAY_MAX_STEPS_DEFAULT`).
    """

    steps: int
    tau: float
    max_steps: int = 0

    def __post_init__(self):
        if not _numbers(self.steps):
            return
        if isinstance(self.steps, bool) or int(self.steps) != self.steps or self.steps < 1:
            raise DesignError("cases.delay.tau", self.tau, "a delay of at least one step dt")
        if self.max_steps and self.steps > self.max_steps:
            raise DesignError("cases.delay.tau", self.tau, f"a delay of at most cases.delay.max_tau "
                              f"({self.max_steps} steps dt); declare a larger max_tau")


@dataclass(frozen=True)
class Sensitivity:
    """Case G: K, K0, γ, α and λ multiplied by ``factor`` (exactly, as written)."""

    factor: str


#: Design section (``cases.<section>``) of each component that enters the closed loop's equations.
SECTIONS = {SineDisturbance: "sine_disturbance", PulseDisturbance: "pulse_disturbance", DeadZone: "dead_zone",
            Saturation: "saturation", Backlash: "backlash", Delay: "delay"}

#: Component fields that are entries of the closed loop's parameter column ``q`` (docs/equations.md §13: run-time
#: values, named ``<section>.<field>``, :meth:`Scenario.value_names`).
PARAMETER_FIELDS = {SineDisturbance: ("amplitude", "omega"), PulseDisturbance: ("amplitude", "start", "end"),
                    DeadZone: ("m_r", "m_l", "b_r", "b_l"), Saturation: ("u_min", "u_max"), Backlash: ("h",),
                    Delay: ("steps",)}

#: Component fields that are run-time values (not part of :meth:`Scenario.key`): the parameter
#: column's, and the arrival probability (used only when the arrivals are drawn).
RUN_TIME_FIELDS = {**PARAMETER_FIELDS, Delay: ("steps", "tau"), DataLoss: ("arrival_probability",)}


def _numbers(*values) -> bool:
    """Whether every value is a plain number (not a CasADi symbol of the parameter column)."""
    return all(isinstance(v, (int, float)) for v in values)


def noise_standard_deviation(snr_db: float, yd) -> float:
    """Noise σ for a signal-to-noise ratio: ``σ² = P_s / 10^(SNR/10)``, ``P_s = mean(y_d²)``.

    Parameters
    ----------
    snr_db : float
        SNR in dB.
    yd : array_like, shape (N+1,)
        Reference on the time grid.
    """
    ps = float(np.mean(np.asarray(yd, float) ** 2))
    return math.sqrt(ps / 10.0 ** (float(snr_db) / 10.0))


@dataclass(frozen=True)
class Scenario:
    """A composition of scenario components (docs/equations.md §8).

    Attributes
    ----------
    components : tuple
        Any of the component classes of this module; at most one noise, one
        data loss, one dead-zone, one sensitivity, one saturation and one
        backlash component.
    letters : tuple of str
        The case letters it was built from (informative).
    """

    components: tuple = ()
    letters: tuple = ("A",)

    def __post_init__(self):
        for kind in (MeasurementNoise, DataLoss, DeadZone, Sensitivity, Saturation, Backlash, Delay):
            if sum(isinstance(c, kind) for c in self.components) > 1:
                raise OptionError("case", self.label, f"at most one {kind.__name__} component")

    def __add__(self, other: Scenario) -> Scenario:
        letters = tuple(dict.fromkeys(x for x in self.letters + other.letters if x != "A")) or ("A",)
        return Scenario(self.components + other.components, letters)

    @property
    def label(self) -> str:
        """Case label such as ``"D+F"``."""
        return "+".join(self.letters)

    def _find(self, kind):
        for c in self.components:
            if isinstance(c, kind):
                return c
        return None

    @property
    def noise(self) -> MeasurementNoise | None:
        return self._find(MeasurementNoise)

    @property
    def data_loss(self) -> DataLoss | None:
        return self._find(DataLoss)

    @property
    def dead_zone(self) -> DeadZone | None:
        return self._find(DeadZone)

    @property
    def sensitivity(self) -> Sensitivity | None:
        return self._find(Sensitivity)

    @property
    def saturation(self) -> Saturation | None:
        return self._find(Saturation)

    @property
    def backlash(self) -> Backlash | None:
        return self._find(Backlash)

    @property
    def delay(self) -> Delay | None:
        return self._find(Delay)

    @property
    def delay_steps(self) -> int:
        """The input delay in RK4 steps (case J), 0 without one."""
        d = self.delay
        return int(d.steps) if d is not None else 0

    @property
    def delay_max(self) -> int:
        """The length in steps of case J's ring (the largest delay of the build), 0 without a delay."""
        d = self.delay
        return int(d.max_steps) if d is not None else 0

    @property
    def has_actuator(self) -> bool:
        """Whether the plant sees anything else than the controller's ū (cases F, H, I)."""
        return any(isinstance(c, (DeadZone, Saturation, Backlash)) for c in self.components)

    @property
    def on_loss(self) -> str:
        """``"hold"`` or ``"zero"`` (``"hold"`` when there is no data loss)."""
        dl = self.data_loss
        return dl.on_loss if dl is not None else "hold"

    def disturbance(self, t) -> ca.SX:
        """``d(t)``: the sum of the disturbance components, SX expression of t."""
        d = ca.SX(0.0)
        for c in self.components:
            if isinstance(c, (SineDisturbance, PulseDisturbance)):
                d = d + c.expression(t)
        return d

    def actuator(self, ubar, v, w=None):
        """What the plant sees of the controller's ``(ū, v)``.

        The blocks in their fixed order: play operator (case I: its output
        ``w`` in place of u, the rate gate times every derivative), dead-zone
        (case F: ``D(·)``, ``D'(·)`` times every derivative), saturation
        (case H: ``sat(·)``, ``sat'(·)`` times every derivative).  Without
        any of them ``(ubar, v)`` are returned unchanged.

        Parameters
        ----------
        ubar : SX (m, 1)
            ``(u, ..., u^(m−1))`` of the controller (empty for m = 0).
        v : SX scalar
            ``u^(m)`` (u itself for m = 0).
        w : SX scalar, optional
            The play operator's state (required with a backlash component).

        Returns
        -------
        ubar_plant : SX (m, 1)
            The actuator output and its derivatives, e.g.
            ``(D(u), D'(u) u', ..., D'(u) u^(m−1))`` for case F.
        v_plant : SX scalar
            Its m-th derivative, e.g. ``D'(u) v``; for m = 0 the actuator
            output itself, ``D(u)`` or ``sat(u)`` (docs/equations.md §1).
        """
        if not self.has_actuator:
            return ubar, v
        if ubar.numel() == 0:  # m = 0: the blocks act on u = v itself, which has no derivatives here
            return ca.SX(0, 1), self._static_actuator(v)
        a = ubar[0]
        derivs = [ubar[k] for k in range(1, ubar.numel())] + [v]
        bl = self.backlash
        if bl is not None:
            if w is None:
                raise ValueError("a scenario with backlash needs the play operator's state w")
            gate = bl.gate(a, w, derivs[0])
            a, derivs = w, [gate * d for d in derivs]
        for block in (self.dead_zone, self.saturation):
            if block is not None:
                slope = block.slope(a)
                a, derivs = block.output(a), [slope * d for d in derivs]
        return ca.vertcat(a, *derivs[:-1]), derivs[-1]

    def _static_actuator(self, u) -> ca.SX:
        """``sat(D(u))`` for m = 0 (cases F, H; the play operator of case I needs u', refused)."""
        if self.backlash is not None:
            raise OptionError("case", self.label, BACKLASH_NEEDS_RATE)
        for block in (self.dead_zone, self.saturation):
            if block is not None:
                u = block.output(u)
        return u

    def backlash_rate(self, ubar, v, w) -> ca.SX:
        """``w'`` of the play operator driven by the controller's u (``u' = ū_2``, or v when m = 1)."""
        du = ubar[1] if ubar.numel() > 1 else v
        return self.backlash.rate(ubar[0], w, du)

    def apply_to_design(self, design: Design) -> Design:
        """The design the run uses: the sensitivity variant for case G, else ``design``."""
        s = self.sensitivity
        if s is None:
            return design
        return sensitivity_variant(design, s.factor)

    @property
    def draws(self) -> bool:
        """Whether :meth:`sample` draws random numbers (noise or data loss); without, its ``rng`` may be None."""
        return self.noise is not None or self.data_loss is not None

    def draw_parameters(self, yd) -> tuple:
        """``(σ, p)`` of :meth:`sample`: the noise's standard deviation and the arrival probability.

        Each is None when its component is absent.  :meth:`sample` draws, from
        one generator, N + 1 standard normal numbers z (whenever :attr:`draws`)
        and then, with data loss, N + 1 uniform numbers u, and returns
        ``ν = σ·z`` (zeros without noise) and ``arrival = 1.0 if u < p else 0.0``
        (ones without data loss).  The compiled batch draws the same numbers
        with NumPy's own C functions (``RK4Integrator.run_batch(..., draws=)``).

        Parameters
        ----------
        yd : array_like, shape (N+1,), or None
            Reference on the grid (for the noise power); may be None without noise.
        """
        nz, dl = self.noise, self.data_loss
        sigma = noise_standard_deviation(nz.snr_db, yd) if nz is not None else None
        return sigma, (float(dl.arrival_probability) if dl is not None else None)

    def sample(self, rng: np.random.Generator | None, steps: int, yd) -> tuple[np.ndarray, np.ndarray]:
        """Pre-sample the per-step random inputs (see :meth:`draw_parameters`).

        Parameters
        ----------
        rng : numpy.random.Generator, or None when nothing is drawn (:attr:`draws` false)
        steps : int
            N; N + 1 samples are drawn (the last one defines ``y_m`` at ``t_N``).
        yd : array_like, shape (N+1,), or None
            Reference on the grid (for the noise power); may be None when
            the scenario has no noise component.

        Returns
        -------
        noise : ndarray, shape (N+1,)
            ν_k, held over step k.
        arrival : ndarray of float, shape (N+1,)
            1.0 when step k's measurement arrives, 0.0 when it is lost.
        """
        # The normal draws come first in the stream, then the uniform ones; a draw that no
        # component uses is skipped only where no later draw depends on its place in the stream.
        if self.draws and rng is None:
            raise ValueError("Scenario.sample: this scenario draws noise or arrivals; an rng is needed")
        sigma, p = self.draw_parameters(yd)
        standard = rng.standard_normal(steps + 1) if self.draws else None
        noise = np.zeros(steps + 1) if sigma is None else sigma * standard
        arrival = np.ones(steps + 1) if p is None else (rng.random(steps + 1) < p).astype(float)
        return noise, arrival

    def key(self) -> tuple:
        """Hashable description of what the compiled step depends on.

        The components without their run-time values (:data:`RUN_TIME_FIELDS`:
        the entries of the parameter column, and the arrival probability, used
        only when sampling): which components are present, and the delay
        ring's length.  Noise, sensitivity and a data loss that holds the
        last sample do not change the step's equations (the measurement and
        the arrival flag are stage inputs of every closed loop): they are
        left out, so cases A, D, E and G share one compiled library.
        """
        return tuple(sorted((type(c).__name__, tuple(sorted((k, v) for k, v in vars(c).items()
                                                            if k not in RUN_TIME_FIELDS.get(type(c), ()))))
                            for c in self.components
                            if not isinstance(c, (MeasurementNoise, Sensitivity, DataLoss)) or
                            (isinstance(c, DataLoss) and c.on_loss != "hold")))

    def value_names(self) -> tuple:
        """Names of the component values in the parameter column, in component order.

        ``"<section>.<field>"`` for the fields of :data:`PARAMETER_FIELDS`
        (``"sine_disturbance.amplitude"``, ``"sine_disturbance.omega"``,
        ``"dead_zone.b_r"``, ``"backlash.h"`` ...); a second component of the
        same kind is ``"sine_disturbance[1].amplitude"``.
        """
        names, seen = [], {}
        for c in self.components:
            section = SECTIONS.get(type(c))
            if section is None:
                continue
            count = seen[section] = seen.get(section, -1) + 1
            head = section if count == 0 else f"{section}[{count}]"
            names += [f"{head}.{key}" for key in PARAMETER_FIELDS[type(c)]]
        return tuple(names)

    def values(self) -> tuple:
        """The component values, in the order of :meth:`value_names` (floats)."""
        return tuple(float(getattr(c, key)) for c in self.components if type(c) in PARAMETER_FIELDS
                     for key in PARAMETER_FIELDS[type(c)])

    def with_values(self, values) -> Scenario:
        """The scenario with the component values replaced (numbers or SX symbols, in the order of
        :meth:`value_names`)."""
        values = list(values)
        if len(values) != len(self.value_names()):
            raise ValueError(f"{len(values)} values given, the scenario has {len(self.value_names())} "
                             f"({', '.join(self.value_names()) or 'none'})")
        it = iter(values)
        comps = tuple(replace(c, **{key: next(it) for key in PARAMETER_FIELDS[type(c)]})
                      if type(c) in PARAMETER_FIELDS else c for c in self.components)
        return Scenario(comps, self.letters)


def parse_case(case: str | Iterable[str]) -> tuple:
    """Case letters of a case spec: ``"A"``, ``"D+F"``, ``"DF"`` or ``["D", "F"]``.

    Raises
    ------
    OptionError
        Option ``case`` for an unknown letter or an empty spec.
    """
    if isinstance(case, str):
        parts = [p for chunk in case.replace(",", "+").split("+") for p in chunk.strip()]
    else:
        try:
            parts = [str(p).strip() for p in case]
        except TypeError:
            raise OptionError("case", case, f"a case letter {_letter_range()} or a combination such as 'D+F'") from None
    letters = []
    for p in parts:
        u = p.upper()
        if u not in CASE_LETTERS:
            raise OptionError("case", case,
                              f"case letters {_letter_range()}, alone or combined (e.g. 'D+F' or ['D', 'F'])")
        if u not in letters:
            letters.append(u)
    if not letters:
        raise OptionError("case", case, f"case letters {_letter_range()}, alone or combined (e.g. 'D+F' or ['D', 'F'])")
    if len(letters) > 1 and "A" in letters:
        letters.remove("A")
    return tuple(sorted(letters))


def _letter_range() -> str:
    """``"A..J"`` (say): the first and last of :data:`CASE_LETTERS`."""
    letters = sorted(CASE_LETTERS)
    return f"{letters[0]}..{letters[-1]}"


def _u_half_width(design: Design) -> float | None:
    """Half-width of the u universe (``fuzzy.inputs[n]``), None when the design has none."""
    if len(design.fuzzy_inputs) <= design.n:
        return None
    u = design.fuzzy_inputs[design.n]
    return (u.hi - u.lo) / 2.0


def default_case_section(design: Design, name: str) -> dict | None:
    """The ``cases.<name>`` section a design gets when it leaves it out (docs/equations.md §8), or None.

    Cases B (``3 sin(20 t)``) and G (factor 0.9) have one default for every
    plant; C–F take the paper's values of the trolley and the third-order
    plant (:data:`PLANT_CASE_DEFAULTS`).  Any other plant gets the trolley's
    values, with the pulse of C on ``[0.3 T, 0.6 T]`` of the design's horizon
    and the dead-zone breakpoints of F at ``0.25 w`` and ``−0.45 w``, ``w``
    the half-width of the u universe (the trolley's 0.5 and −0.9 for its
    ``u ∈ [−2, 2]``; ``w = 2`` without a u universe).  Case H (saturation)
    has no default (None); I and J have theirs in :func:`backlash_half_width`
    and the delay of ``DELAY_STEPS_DEFAULT`` steps.

    Returns
    -------
    dict or None
        A section as the design file would write it (a fresh copy).
    """
    if name in COMMON_CASE_DEFAULTS:
        return dict(COMMON_CASE_DEFAULTS[name])
    plant = PLANT_CASE_DEFAULTS.get(design.plant_model)
    if plant is not None:
        return dict(plant[name]) if name in plant else None
    w = _u_half_width(design) or 2.0
    generic = {"pulse_disturbance": {"amplitude": 1, "start": 0.3 * design.T, "end": 0.6 * design.T},
               "noise": {"snr_db": 40}, "data_loss": {"arrival_probability": 0.65, "on_loss": "hold"},
               "dead_zone": {"m_r": 0.4, "m_l": 0.4, "b_r": 0.25 * w, "b_l": -0.45 * w}}
    return generic.get(name)


def horizon_dependent(design: Design, scenario: Scenario) -> bool:
    """Whether the values of a scenario built from ``design`` depend on the design's horizon T.

    Only the default pulse of case C for a plant without the paper's values
    does (on ``[0.3 T, 0.6 T]``, :func:`default_case_section`): a run of
    another horizon needs its scenario built again from a design of that
    horizon (:func:`fuzzyhinf.simulate`'s ``T``).
    """
    return (any(isinstance(c, PulseDisturbance) for c in scenario.components)
            and "pulse_disturbance" not in (design.cases or {}) and design.plant_model not in PLANT_CASE_DEFAULTS)


def case_section(design: Design, name: str) -> tuple:
    """``(section, is_default)``: the design's ``cases.<name>``, else :func:`default_case_section`.

    ``section`` is None when the design has no such section and the case no default (H).
    """
    cases = design.cases or {}
    if name in cases:
        return cases[name], False
    default = default_case_section(design, name)
    return default, default is not None


def _section(design: Design, name: str, letter: str) -> dict:
    sec, _ = case_section(design, name)
    if sec is None:
        raise DesignError(f"cases.{name}", None,
                          f"a '{name}' section in the design's cases (needed by case {letter}: "
                          f"{CASE_LETTERS[letter][1]}; it has no default)")
    return sec


def _num(value, field: str) -> float:
    try:
        return float(getattr(value, "text", value)) if not isinstance(value, str) else float(_ratio(value))
    except (TypeError, ValueError):
        raise DesignError(field, value, "a number") from None


def _ratio(text: str) -> float:
    if "/" in text:
        a, b = text.split("/", 1)
        return float(a) / float(b)
    return float(text)


def backlash_half_width(design: Design) -> float:
    """Case I's h: ``cases.backlash.h``, by default :data:`BACKLASH_FRACTION` × the half-width of
    the u universe (``fuzzy.inputs[n]``, docs/equations.md §8 I), in the unit of u.

    Raises
    ------
    DesignError
        ``cases.backlash.h`` when it is absent and the design has no u input (the competitor).
    """
    sec = (design.cases or {}).get("backlash", {})
    if "h" in sec:
        return _num(sec["h"], "cases.backlash.h")
    w = _u_half_width(design)
    if w is None:
        raise DesignError("cases.backlash.h", None, "a backlash half-width h > 0 (the design has no u "
                          "universe to take the default 0.05 × its half-width from)")
    return BACKLASH_FRACTION * w


def _delay(design: Design) -> Delay:
    """Case J from ``cases.delay.tau`` (an integer multiple of dt, default :data:`DELAY_STEPS_DEFAULT`
    steps) and ``cases.delay.max_tau`` (default the larger of τ and :data:`DELAY_MAX_STEPS_DEFAULT` steps)."""
    sec = (design.cases or {}).get("delay", {})
    steps = (whole_steps(sec["tau"], design.dt, "cases.delay.tau", "an input delay") if "tau" in sec
             else DELAY_STEPS_DEFAULT)
    top = (whole_steps(sec["max_tau"], design.dt, "cases.delay.max_tau", "the largest input delay")
           if "max_tau" in sec else max(steps, DELAY_MAX_STEPS_DEFAULT))
    return Delay(steps, steps * design.dt, top)


def build_scenario(design: Design, case: str | Sequence[str] = "A", on_loss: str | None = None) -> Scenario:
    """The scenario of a case spec, with parameters from the design's ``cases`` section.

    Parameters
    ----------
    design : Design
    case : str or sequence of str, default "A"
        Case letters A–J, alone or combined (``"D+F"``, ``["D", "F"]``).  A
        section the design's ``cases`` leaves out takes its default
        (:func:`default_case_section`).
    on_loss : {"hold", "zero"}, optional
        Overrides ``cases.data_loss.on_loss`` (default ``"hold"``).

    Raises
    ------
    OptionError
        ``case`` for a bad letter or a case the design cannot take (backlash
        without an input derivative), ``on_loss`` for a bad value.
    DesignError
        ``cases.saturation`` when case H is asked of a design without that
        section (the other cases have defaults: :func:`default_case_section`).
    """
    letters = parse_case(case)
    if on_loss is not None and on_loss not in ("hold", "zero"):
        raise OptionError("on_loss", on_loss, "'hold' or 'zero'")
    comps = []
    for letter in letters:
        name = CASE_LETTERS[letter][0]
        if name is None:
            continue
        if letter == "I":
            if design.m == 0:
                raise OptionError("case", "+".join(letters), BACKLASH_NEEDS_RATE)
            comps.append(Backlash(backlash_half_width(design)))
            continue
        if letter == "J":
            comps.append(_delay(design))
            continue
        sec = _section(design, name, letter)
        f = lambda key, sec=sec, name=name: _num(sec[key], f"cases.{name}.{key}")  # noqa: E731
        if letter == "B":
            comps.append(SineDisturbance(f("amplitude"), f("omega")))
        elif letter == "C":
            comps.append(PulseDisturbance(f("amplitude"), f("start"), f("end")))
        elif letter == "D":
            comps.append(MeasurementNoise(f("snr_db")))
        elif letter == "E":
            comps.append(DataLoss(f("arrival_probability"), on_loss or sec.get("on_loss", "hold")))
        elif letter == "F":
            comps.append(DeadZone(f("m_r"), f("m_l"), f("b_r"), f("b_l")))
        elif letter == "G":
            factor = sec["factor"]
            comps.append(Sensitivity(getattr(factor, "text", str(factor))))
        elif letter == "H":
            comps.append(Saturation(f("u_min"), f("u_max")))
    if on_loss is not None and not any(isinstance(c, DataLoss) for c in comps):
        pass  # nothing is lost, the option has no effect
    return Scenario(tuple(comps), letters)
