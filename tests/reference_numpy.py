"""Independent plain-NumPy reference of the trolley closed loop (spec §1–§6, §10), case A.

Written from the spec text only, for n = 2, m = 1 (Ogata's trolley): nothing
is taken from the package — the design *document* (the JSON dict) is read
here, and P0, the realisable observer gain K0′, the rule grid, the fuzzy
basis, the filters, both θ_g laws, Wang's projection inside the right-hand
side and the v2 step projection after every RK4 step are all derived or
written out below.  The state is laid out as this module likes it
(``x, x̂, u, θ_f, θ_g, ζ_f, ζ_g``), not as the package does.

Every projection rule counts how often it was active
(:attr:`Reference.fired`), so a test can make sure a run really exercised
each rule.
"""
from __future__ import annotations

import itertools
from collections import Counter

import numpy as np
import scipy.linalg

__all__ = ["Reference", "realisable_gain", "lyapunov_P0", "rule_grid"]


def realisable_gain(K, K0_printed) -> np.ndarray:
    """K0′ = coefficients of det(sI − A1 + K0 Cᵀ) (spec §5), n = 2.

    With A2 = A0 − K0′Cᵀ = [[−k1, 1], [−k2, 0]], det(sI − A2) = s² + k1 s + k2,
    so K0′ is the characteristic polynomial of A1 − K0 Cᵀ without its leading 1.
    """
    A1 = np.array([[0.0, 1.0], [-float(K[0]), -float(K[1])]])
    C = np.array([[1.0, 0.0]])
    M = A1 - np.outer(np.asarray(K0_printed, float), C)
    return np.poly(M)[1:].real


def lyapunov_P0(K, Q0=None) -> np.ndarray:
    """P0 with A1ᵀP0 + P0A1 = −Q0 (spec §4), A1 = A0 − B Kᵀ, K = (k_2, k_1)."""
    A1 = np.array([[0.0, 1.0], [-float(K[0]), -float(K[1])]])
    Q0 = np.eye(2) if Q0 is None else np.asarray(Q0, float)
    # scipy solves a X + X aᴴ = q: a = A1ᵀ, q = −Q0
    return scipy.linalg.solve_continuous_lyapunov(A1.T, -Q0)


def rule_grid(inputs) -> tuple[np.ndarray, np.ndarray]:
    """Rule centres (M, d) in itertools.product order (first input slowest) and widths (d,)."""
    lists = [np.linspace(float(fi["range"][0]), float(fi["range"][1]), int(fi["sets"])) for fi in inputs]
    centres = np.array(list(itertools.product(*lists)), dtype=float)
    return centres, np.array([float(fi["width"]) for fi in inputs])


def basis(z, centres, widths) -> np.ndarray:
    """ξ(z) over the full rule list: largest rule exponent subtracted before exp (spec §3)."""
    a = -np.sum(((np.asarray(z, float) - centres) / widths) ** 2, axis=1)
    w = np.exp(a - a.max())
    return w / w.sum()


class Reference:
    """The closed loop of one trolley design document, integrated with RK4.

    Parameters
    ----------
    doc : dict
        A design document (``design/trolley.json`` with changes), n = 2, m = 1,
        error-form observer, step reference, case A.
    sphere_tol : float, default 0
        The norm rules fire when ``|θ|² ≥ M²(1 − sphere_tol)``.  0 is the
        spec's text; a small positive value makes the decision at a grid point
        that the step projection put on the sphere independent of rounding.
    """

    def __init__(self, doc: dict, sphere_tol: float = 0.0):
        self.sphere = 1.0 - sphere_tol
        self.step = 0                 # index of the RK4 step being taken
        self.first_fired = {}         # rule -> first step in which it was active
        self.first_ambiguous = None   # first step with a norm-rule decision made on the sphere to rounding
        ctl, ad, sim = doc["controller"], doc["adaptation"], doc["simulation"]
        assert (doc["n"], doc["m"], ctl.get("observer_form", "error")) == (2, 1, "error")
        assert doc["plant"]["model"] == "trolley"
        par = {"m": 1.0, "k": 10.0, "f": 200.0, **doc["plant"].get("params", {})}
        self.k_m, self.f_m = par["k"] / par["m"], par["f"] / par["m"]   # k/m (1/s²), f/m (1/s)
        self.K = np.array([float(k) for k in ctl["K"]])
        K0 = np.array([float(k) for k in ctl["K0"]])
        self.K0 = realisable_gain(self.K, K0) if ctl.get("observer_convention") == "paper" else K0
        self.P0K0 = lyapunov_P0(self.K, ctl.get("Q0")) @ self.K0 if ctl.get("compensation", True) else np.zeros(2)
        self.alpha, self.lam = float(ctl["alpha"]), float(ctl["lambda"])
        self.g1, self.g2 = (float(g) for g in ctl["gamma"])
        self.centres, self.widths = rule_grid(doc["fuzzy"]["inputs"])
        self.M = len(self.centres)
        self.Mf, self.Mg, self.eps = float(ad["M_f"]), float(ad["M_g"]), float(ad["epsilon"])
        self.product = ad["g_regressor"] == "filtered_product"
        self.step_projection = bool(ad["step_projection"])
        self.yd = float(sim.get("reference", {}).get("value", 1.0))
        self.dt = float(sim["dt"])
        M = self.M
        s0 = np.zeros(5 + 4 * M)
        s0[0:2], s0[2:4], s0[4] = sim["x0"], sim["xhat0"], sim.get("u0", [0])[0]
        s0[5:5 + M] = ad["theta_f0"]
        s0[5 + M:5 + 2 * M] = ad["theta_g0"]
        self.s0 = s0
        self.fired = Counter()

    def _fire(self, rule: str) -> None:
        self.fired[rule] += 1
        self.first_fired.setdefault(rule, self.step)

    def _on_sphere(self, th, bound: float, outward: bool) -> None:
        """Record a norm-rule decision that rounding could flip (|θ|² within 1e-12 of M², law outward)."""
        if outward and abs(th @ th / bound ** 2 - 1.0) < 1e-12 and self.first_ambiguous is None:
            self.first_ambiguous = self.step

    # -- pieces of the state ---------------------------------------------------
    def split(self, s):
        M = self.M
        return (s[0:2], s[2:4], s[4], s[5:5 + M], s[5 + M:5 + 2 * M], s[5 + 2 * M:5 + 3 * M],
                s[5 + 3 * M:5 + 4 * M])

    def control(self, s) -> dict:
        """Signals of the control law at state s (spec §2–§4): ẽ1, ê, ξ, f̂, ĝ, u_h, u_s, v."""
        x, xh, u, thf, thg, _, _ = self.split(s)
        ehat = np.array([self.yd, 0.0]) - xh            # Y_d = (y_d, y_d') of a step
        et1 = xh[0] - x[0]                               # case A: y_m = y
        xi = basis([xh[0], xh[1], u], self.centres, self.widths)
        fhat, ghat = thf @ xi, thg @ xi
        uh = -et1 / self.lam
        us = -self.P0K0 @ ehat
        v = (-fhat + 0.0 + self.K @ ehat - uh - us) / ghat   # y_d'' = 0
        return {"ehat": ehat, "et1": et1, "xi": xi, "fhat": fhat, "ghat": ghat, "uh": uh, "us": us, "v": v}

    def law_f(self, thf, et1, reg):
        """θ_f' with Wang's norm rule (spec §6)."""
        d = -self.g1 * et1 * reg
        self._on_sphere(thf, self.Mf, et1 * (thf @ reg) < 0)
        if thf @ thf >= self.Mf ** 2 * self.sphere and et1 * (thf @ reg) < 0:
            self._fire("f_norm")
            d = d + self.g1 * et1 * thf * (thf @ reg) / (thf @ thf)
        return d

    def law_g(self, thg, et1, reg):
        """θ_g' with the norm rule first and the ε rule last (spec §6); reg = ξ_g'·v or φ_g."""
        d = -self.g2 * et1 * reg
        self._on_sphere(thg, self.Mg, et1 * (thg @ reg) < 0)
        if thg @ thg >= self.Mg ** 2 * self.sphere and et1 * (thg @ reg) < 0:
            self._fire("g_norm")
            d = d + self.g2 * et1 * thg * (thg @ reg) / (thg @ thg)
        stop = (thg <= self.eps) & (d < 0)
        if stop.any():
            self._fire("g_eps")
            d = np.where(stop, 0.0, d)
        return d

    def rhs(self, s) -> np.ndarray:
        x, xh, u, thf, thg, zf, zg = self.split(s)
        c = self.control(s)
        v, et1 = c["v"], c["et1"]
        # spec §10: x2' = −(k/m) x1 − (f/m) x2 + (k/m) u + (f/m) u', u' = v, d = 0
        dx = [x[1], -self.k_m * x[0] - self.f_m * x[1] + self.k_m * u + self.f_m * v]
        # error-form observer (spec §5): x̂' = A0 x̂ + B (y_d'' + Kᵀê) − K0′ ẽ1
        dxh = np.array([xh[1], self.K @ c["ehat"]]) - self.K0 * et1
        reg_g = zg if self.product else zf * v           # φ_g = L⁻¹(ξ v), or ξ_g' v
        return np.concatenate([dx, dxh, [v], self.law_f(thf, et1, zf), self.law_g(thg, et1, reg_g),
                               -self.alpha * zf + c["xi"], -self.alpha * zg + c["xi"] * v])

    # -- step projection (spec §6, v2) -------------------------------------------
    def project_step(self, s) -> np.ndarray:
        s = s.copy()
        M = self.M
        thf, thg = s[5:5 + M], s[5 + M:5 + 2 * M]
        nf = np.sqrt(thf @ thf)
        if nf > self.Mf:
            self._fire("f_step")
            s[5:5 + M] = thf * (self.Mf / nf)
        low = thg < self.eps
        if low.any():
            self._fire("g_step_eps")
            thg = np.maximum(thg, self.eps)
        if np.sqrt(thg @ thg) > self.Mg:
            self._fire("g_step_norm")
            b = np.full(M, self.eps)
            w = thg - b
            # |b + r w|² = M_g²:  (w·w) r² + 2 (b·w) r + (b·b − M_g²) = 0, larger root
            qa, qb, qc = w @ w, 2 * (b @ w), b @ b - self.Mg ** 2
            r = (-qb + np.sqrt(qb * qb - 4 * qa * qc)) / (2 * qa)
            assert 0 < r < 1
            thg = b + r * w
        s[5 + M:5 + 2 * M] = thg
        return s

    def run(self, steps: int) -> dict:
        """RK4 over ``steps`` steps; signals at the start of each step (spec §9).

        Returns
        -------
        dict of ndarray
            ``t, y, u, v, fhat, ghat, xhat1, theta_f, theta_g`` on the N + 1 grid points.
        """
        h = self.dt
        S = np.empty((steps + 1, self.s0.size))
        S[0] = s = self.s0
        for k in range(steps):
            self.step = k
            k1 = self.rhs(s)
            k2 = self.rhs(s + h / 2 * k1)
            k3 = self.rhs(s + h / 2 * k2)
            k4 = self.rhs(s + h * k3)
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            if self.step_projection:
                s = self.project_step(s)
            S[k + 1] = s
        sig = [self.control(si) for si in S]
        M = self.M
        return {"t": h * np.arange(steps + 1), "y": S[:, 0], "xhat1": S[:, 2], "u": S[:, 4],
                "v": np.array([c["v"] for c in sig]), "fhat": np.array([c["fhat"] for c in sig]),
                "ghat": np.array([c["ghat"] for c in sig]),
                "theta_f": S[:, 5:5 + M], "theta_g": S[:, 5 + M:5 + 2 * M]}
