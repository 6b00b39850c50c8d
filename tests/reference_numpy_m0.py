"""Independent plain-NumPy reference of the pendulum closed loop (spec v3 §1 m = 0, §2–§6, §10.4).

Written from the spec text only, for n = 2, m = 0 (the torque-driven pendulum
``x2' = −a sin x1 − b x2 + (c0 + c1 cos x1) u``): there is no input chain, the
control law's v *is* the torque u, and the fuzzy inputs are ``z = x̂``.
Nothing is taken from the package: the design document (the JSON dict) is
read here, and P0, the rule grid, ξ, the error-form observer, u_h, u_s, the
L⁻¹(s) = 1/(s + α) filters, the v2 θ_g law (φ_g = L⁻¹(ξ v)), Wang's
projection inside the right-hand side and the step projection after every
RK4 step are written out below (the small helpers of the trolley reference,
:mod:`reference_numpy`, are reused: they are written from the spec too).

Actuator cases on u itself (spec v3 §1): F (the plant sees D(u)), H (sat(u))
and J (the plant sees u(t − τ), τ = q·dt: at stage j of step k the u of stage
j of step k − q; u = 0 before t = τ, the actuator at rest, as there is no
u(0) state for m = 0).  The state is laid out as this module likes it
(``x, x̂, θ_f, θ_g, ζ_f, ζ_g``).
"""
from __future__ import annotations

import numpy as np
from reference_numpy import basis, lyapunov_P0, rule_grid

__all__ = ["PendulumReference"]

DEFAULTS = {"a": 9.81, "b": 0.5, "c0": 2.0, "c1": 0.5}


class PendulumReference:
    """The m = 0 closed loop of one pendulum design document, integrated with RK4.

    Parameters
    ----------
    doc : dict
        A design document (``design/pendulum_reference.json`` with changes):
        n = 2, m = 0, error-form observer, step reference, v2 laws.
    case : {"A", "F", "H", "J"}
        The actuator the plant sees (no disturbance, noise or loss).
    """

    def __init__(self, doc: dict, case: str = "A"):
        ctl, ad, sim = doc["controller"], doc["adaptation"], doc["simulation"]
        assert (doc["n"], doc["m"], ctl.get("observer_form", "error")) == (2, 0, "error")
        assert doc["plant"]["model"] == "pendulum" and ctl.get("observer_convention", "realizable") == "realizable"
        assert ad.get("g_regressor", "filtered_product") == "filtered_product"
        self.p = {**DEFAULTS, **{k: float(v) for k, v in doc["plant"].get("params", {}).items()}}
        self.K = np.array([float(k) for k in ctl["K"]])
        self.K0 = np.array([float(k) for k in ctl["K0"]])
        self.P0K0 = lyapunov_P0(self.K, ctl.get("Q0")) @ self.K0 if ctl.get("compensation", True) else np.zeros(2)
        self.alpha, self.lam = float(ctl["alpha"]), float(ctl["lambda"])
        self.g1, self.g2 = (float(g) for g in ctl["gamma"])
        self.centres, self.widths = rule_grid(doc["fuzzy"]["inputs"])   # over (x̂1, x̂2) only
        self.M = M = len(self.centres)
        self.Mf, self.Mg, self.eps = float(ad["M_f"]), float(ad["M_g"]), float(ad["epsilon"])
        self.step_projection = bool(ad.get("step_projection", True))
        self.yd = float(sim.get("reference", {}).get("value", 1.0))
        self.dt = float(sim["dt"])
        self.case = case
        cases = doc.get("cases", {})
        self.dz = cases.get("dead_zone") if case == "F" else None
        self.sat = cases.get("saturation") if case == "H" else None
        self.delay = int(round(float(cases.get("delay", {}).get("tau", 10 * self.dt)) / self.dt)) if case == "J" else 0
        s0 = np.zeros(4 + 4 * M)
        s0[0:2], s0[2:4] = sim["x0"], sim["xhat0"]
        s0[4:4 + M] = ad["theta_f0"]
        s0[4 + M:4 + 2 * M] = ad["theta_g0"]
        self.s0 = s0
        self.stage_u = []       # the u of every RK4 stage, for case J
        self.stage = 0          # index of the stage being evaluated (4 per step)

    def split(self, s):
        M = self.M
        return s[0:2], s[2:4], s[4:4 + M], s[4 + M:4 + 2 * M], s[4 + 2 * M:4 + 3 * M], s[4 + 3 * M:]

    def control(self, s) -> dict:
        """The law at state s (spec §2–§4 with m = 0): v = u = (−f̂ + y_d'' + Kᵀê − u_h − u_s)/ĝ."""
        x, xh, thf, thg, _, _ = self.split(s)
        ehat = np.array([self.yd, 0.0]) - xh
        et1 = xh[0] - x[0]                               # case A: y_m = y
        xi = basis(xh, self.centres, self.widths)        # z = x̂ (no ū)
        fhat, ghat = thf @ xi, thg @ xi
        uh, us = -et1 / self.lam, -self.P0K0 @ ehat
        u = (-fhat + 0.0 + self.K @ ehat - uh - us) / ghat
        return {"ehat": ehat, "et1": et1, "xi": xi, "fhat": fhat, "ghat": ghat, "u": u}

    def actuator(self, u: float) -> float:
        """What the plant sees of u at the stage being evaluated (spec §8 F, H, J acting on u)."""
        if self.dz is not None:
            dz = {k: float(v) for k, v in self.dz.items()}
            u = dz["m_r"] * (u - dz["b_r"]) if u >= dz["b_r"] else dz["m_l"] * (u - dz["b_l"]) if u <= dz["b_l"] else 0.0
        if self.sat is not None:
            u = min(max(u, float(self.sat["u_min"])), float(self.sat["u_max"]))
        if self.delay:
            self.stage_u.append(u)
            back = self.stage - 4 * self.delay           # the same stage, delay steps earlier
            u = self.stage_u[back] if back >= 0 else 0.0
        return u

    def law(self, th, rate, reg, bound):
        """``−rate·reg`` with Wang's norm rule (spec §6)."""
        d = -rate * reg
        if th @ th >= bound ** 2 * (1 - 1e-12) and rate * (th @ reg) < 0:
            d = d + rate * th * (th @ reg) / (th @ th)
        return d

    def rhs(self, s) -> np.ndarray:
        x, xh, thf, thg, zf, zg = self.split(s)
        c = self.control(s)
        u, et1 = c["u"], c["et1"]
        up = self.actuator(u)
        p = self.p
        dx = [x[1], -p["a"] * np.sin(x[0]) - p["b"] * x[1] + (p["c0"] + p["c1"] * np.cos(x[0])) * up]
        dxh = np.array([xh[1], self.K @ c["ehat"]]) - self.K0 * et1      # error-form observer
        dthf = self.law(thf, self.g1 * et1, zf, self.Mf)
        dthg = self.law(thg, self.g2 * et1, zg, self.Mg)                 # φ_g = L⁻¹(ξ u)
        dthg = np.where((thg <= self.eps) & (dthg < 0), 0.0, dthg)       # ε rule last
        self.stage += 1
        return np.concatenate([dx, dxh, dthf, dthg, -self.alpha * zf + c["xi"], -self.alpha * zg + c["xi"] * u])

    def project_step(self, s) -> np.ndarray:
        """Spec §6 v2: θ_f into its ball, θ_g to ≥ ε then onto its ball from b = ε·1."""
        s, M = s.copy(), self.M
        thf, thg = s[4:4 + M], np.maximum(s[4 + M:4 + 2 * M], self.eps)
        nf = np.sqrt(thf @ thf)
        if nf > self.Mf:
            s[4:4 + M] = thf * (self.Mf / nf)
        if np.sqrt(thg @ thg) > self.Mg:
            b = np.full(M, self.eps)
            w = thg - b
            qa, qb, qc = w @ w, 2 * (b @ w), b @ b - self.Mg ** 2
            thg = b + (-qb + np.sqrt(qb * qb - 4 * qa * qc)) / (2 * qa) * w
        s[4 + M:4 + 2 * M] = thg
        return s

    def run(self, steps: int) -> dict:
        """RK4 over ``steps`` steps; signals at the start of each step (spec §9).

        Returns
        -------
        dict of ndarray
            ``t, y, xhat1, u, fhat, ghat, theta_f, theta_g`` on the N + 1 grid points.
        """
        h = self.dt
        S = np.empty((steps + 1, self.s0.size))
        S[0] = s = self.s0
        for k in range(steps):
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
        return {"t": h * np.arange(steps + 1), "y": S[:, 0], "xhat1": S[:, 2],
                "u": np.array([c["u"] for c in sig]), "fhat": np.array([c["fhat"] for c in sig]),
                "ghat": np.array([c["ghat"] for c in sig]),
                "theta_f": S[:, 4:4 + M], "theta_g": S[:, 4 + M:4 + 2 * M]}
