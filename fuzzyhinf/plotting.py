"""Figures of a design and of a run (matplotlib, Agg backend).

Each function takes plain objects (a :class:`~fuzzyhinf.checks.DesignCheck`
or a simulation ``Result``) and returns a :class:`matplotlib.figure.Figure`;
:func:`save_figure` writes it as PNG.  The run figures are those of the
paper's Figs. 3–4: output tracking, observer states, inputs ``u`` and
``u^(m)``, and the fuzzy estimates against the true functions along the
trajectory.
"""
from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["pole_map", "re_g_plot", "tracking_plot", "observer_plot", "input_plot",
           "estimate_plot", "run_figures", "save_figure", "figure_png"]


def _fig(rows: int = 1, cols: int = 1, height: float = 3.2):
    fig, axes = plt.subplots(rows, cols, figsize=(7.0, height * rows), squeeze=False, layout="constrained")
    return fig, axes


def pole_map(check):
    """Eigenvalues of A1, A2 and of the linearised error loop in the complex plane."""
    fig, axes = _fig(1, 2, 3.4)
    ax = axes[0, 0]
    for eigs, marker, label in ((check.A1_eigenvalues, "x", "A1 = A0 − B Kᵀ"),
                                (check.A2_eigenvalues, "o", "A2 = A0 − K0 Cᵀ")):
        ax.scatter(np.real(eigs), np.imag(eigs), marker=marker, label=label)
    ax.axvline(0, color="k", lw=0.8)
    ax.set(xlabel="Re (1/s)", ylabel="Im (1/s)", title="Poles of A1 and A2")
    ax.legend(fontsize=8)
    ax = axes[0, 1]
    for form, eigs in check.error_loop_eigenvalues.items():
        ax.scatter(np.real(eigs), np.imag(eigs), marker="x" if form == "error" else "+", label=f"{form} form")
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xscale("symlog", linthresh=1.0)
    ax.set(xlabel="Re (1/s)", ylabel="Im (1/s)", title="Linearised error loop")
    ax.legend(fontsize=8)
    return fig


def re_g_plot(check):
    """``Re H(jω)L(jω)`` over frequency (the numeric sweep), with its minimum marked."""
    sw = check.sweep
    fig, axes = _fig(1, 1, 3.4)
    ax = axes[0, 0]
    om, re = np.asarray(sw.omega), np.asarray(sw.re_g)
    keep = om > 0
    ax.semilogx(om[keep], re[keep], label="Re G(jω)")
    ax.axhline(0, color="k", lw=0.8)
    ax.plot([sw.omega_at_min], [sw.min_re_g], "rv", label=f"min {sw.min_re_g:.3g}")
    for w in check.proof.witness_omegas:
        if w > 0:
            ax.axvline(w, color="r", ls="--", lw=0.8)
    ax.set(xlabel="ω (rad/s)", ylabel="Re G(jω)", title=f"H(s)L(s): {'SPR' if check.spr else 'not SPR'}")
    ax.legend(fontsize=8)
    return fig


def tracking_plot(result):
    """Output ``y`` and reference ``y_d`` (and the measured ``y_m`` when it differs)."""
    fig, axes = _fig(1, 1)
    ax = axes[0, 0]
    ax.plot(result.t, result.yd, "k--", lw=1, label=r"$y_d$")
    if not np.allclose(result.y_m, result.y):
        ax.plot(result.t, result.y_m, color="0.7", lw=0.5, label=r"$y_m$ (measured)")
    ax.plot(result.t, result.y, label=r"$y$")
    ax.set(xlabel="t (s)", ylabel="y", title="Tracking")
    ax.legend(fontsize=8)
    return fig


def observer_plot(result):
    """Observer states ``x̂_i`` against the plant states ``x_i``."""
    n = result.x.shape[1]
    fig, axes = _fig(n, 1, 2.2)
    for i in range(n):
        ax = axes[i, 0]
        ax.plot(result.t, result.x[:, i], label=rf"$x_{{{i + 1}}}$")
        ax.plot(result.t, result.xhat[:, i], "--", label=rf"$\hat{{x}}_{{{i + 1}}}$")
        ax.legend(fontsize=8, loc="best")
        ax.set_ylabel(rf"$x_{{{i + 1}}}$")
    axes[-1, 0].set_xlabel("t (s)")
    axes[0, 0].set_title("Observer")
    return fig


def input_plot(result):
    """Input ``u`` (and its derivatives held as states) and the computed ``v = u^(m)``."""
    fig, axes = _fig(2, 1, 2.4)
    for j in range(result.u.shape[1]):
        axes[0, 0].plot(result.t, result.u[:, j], label=r"$u$" if j == 0 else rf"$u^{{({j})}}$")
    axes[0, 0].legend(fontsize=8)
    axes[0, 0].set(ylabel="u", title="Inputs")
    axes[1, 0].plot(result.t, result.v, color="C1")
    axes[1, 0].set(xlabel="t (s)", ylabel=r"$v = u^{(m)}$")
    return fig


def estimate_plot(result):
    """Fuzzy estimates ``f̂``, ``ĝ`` against the true ``f``, ``g`` along the trajectory."""
    fig, axes = _fig(2, 1, 2.4)
    axes[0, 0].plot(result.t, result.f, label=r"$f$ (true)")
    axes[0, 0].plot(result.t, result.fhat, "--", label=r"$\hat{f}$")
    axes[0, 0].legend(fontsize=8)
    axes[0, 0].set(ylabel=r"$f$, $\hat{f}$", title="Fuzzy estimates")
    axes[1, 0].plot(result.t, result.g, label=r"$g$ (true)")
    axes[1, 0].plot(result.t, result.ghat, "--", label=r"$\hat{g}$")
    axes[1, 0].legend(fontsize=8)
    axes[1, 0].set(xlabel="t (s)", ylabel=r"$g$, $\hat{g}$")
    return fig


def run_figures(result) -> dict:
    """The four run figures, keyed ``tracking``, ``observer``, ``inputs``, ``estimates``."""
    return {"tracking": tracking_plot(result), "observer": observer_plot(result),
            "inputs": input_plot(result), "estimates": estimate_plot(result)}


def figure_png(fig, dpi: int = 110) -> bytes:
    """PNG bytes of a figure (the figure is closed)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return buf.getvalue()


def save_figure(fig, path: str | Path, dpi: int = 110) -> Path:
    """Write a figure as PNG (atomically) and close it."""
    from .files import atomic_write_bytes
    return atomic_write_bytes(path, figure_png(fig, dpi))
