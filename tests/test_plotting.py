"""Figures: no backend forced, units on the axes, pole maps that show every pole, run panels."""
import subprocess
import sys
from types import SimpleNamespace

import matplotlib.figure
import numpy as np
import pytest

from fuzzyhinf.plotting import (
    estimate_plot,
    input_plot,
    observer_plot,
    pole_map,
    run_figures,
    signal_units,
    tracking_plot,
)


def fake_result(n=2, m=1, T=1.0, dt=1e-3, disturbance=False, dead_zone=False):
    """A Result-like object with hand-made signals (the plots read only these attributes)."""
    t = np.arange(0.0, T + dt / 2, dt)
    y = 1 - np.exp(-5 * t)
    u = np.column_stack([np.sin(t + j) for j in range(m)])
    signals = {"d": 3 * np.sin(20 * t) if disturbance else np.zeros_like(t),
               "u_plant": np.clip(u[:, 0], -0.5, 0.5) if dead_zone else u[:, 0].copy()}
    return SimpleNamespace(t=t, y=y, y_m=y, yd=np.ones_like(t), x=np.column_stack([y] * n),
                           xhat=np.column_stack([y + 0.01] * n), u=u, v=np.cos(t), f=-y, g=1 + 0 * t,
                           fhat=0 * t, ghat=1 + 0 * t, theta_f=np.zeros((t.size, 3)), theta_g=np.ones((t.size, 3)),
                           signals=signals, design="demo", case="B")


def test_importing_the_modules_loads_no_matplotlib_and_plots_select_no_backend():
    code = ("import sys, fuzzyhinf.plotting, fuzzyhinf.report\n"
            "assert 'matplotlib' not in sys.modules, 'matplotlib loaded at import'\n"
            "from types import SimpleNamespace as N\n"
            "fuzzyhinf.plotting.pole_map(N(A1_eigenvalues=[-1], A2_eigenvalues=[-2],"
            " error_loop_eigenvalues={'error': [-3]}))\n"
            "import matplotlib\n"
            "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'\n"
            "assert matplotlib.rcParams._get_backend_or_none() is None, 'a backend was selected'\n")
    env = {k: v for k, v in __import__("os").environ.items() if k != "MPLBACKEND"}
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert run.returncode == 0, run.stderr


def test_signal_units_follow_from_the_units_of_y_and_u():
    trolley = signal_units(SimpleNamespace(plant_model="trolley", n=2, m=1))
    # y, u in m; x2 = y' in m/s; x2' = f + g u' + d, so f, d in m/s² and g in 1/s
    assert trolley["x"] == ["m", "m/s"] and trolley["ubar"] == ["m"] and trolley["v"] == "m/s"
    assert (trolley["f"], trolley["g"], trolley["d"], trolley["t"]) == ("m/s²", "1/s", "m/s²", "s")
    third = signal_units(SimpleNamespace(plant_model="third_order", n=3, m=1))
    assert third["x"] == ["–", "1/s", "1/s²"] and third["f"] == "1/s³" and third["g"] == "1/s²"
    other = signal_units(SimpleNamespace(plant_model="my_plant", n=2, m=1))
    assert other["x"] == ["a.u.", "a.u./s"] and other["g"] == "a.u./s"


def points(ax):
    return np.concatenate([c.get_offsets() for c in ax.collections if len(c.get_offsets())])


def test_pole_map_keeps_every_pole_inside_the_frame_on_a_labelled_log_axis():
    check = SimpleNamespace(A1_eigenvalues=np.array([-0.5, -400.0]),
                            A2_eigenvalues=np.array([-400 + 30j, -400 - 30j]),
                            error_loop_eigenvalues={"error": np.array([38 + 70j, 38 - 70j, -1000]),
                                                    "model": np.array([-3.0, -0.9])})
    fig = pole_map(check, title="demo")
    for ax in fig.axes[:2]:
        assert ax.get_xscale() == "symlog" and "log" in ax.get_xlabel()
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        pts = points(ax)
        assert np.all((pts[:, 0] > x0) & (pts[:, 0] < x1) & (pts[:, 1] > y0) & (pts[:, 1] < y1))
        sizes = [float(c.get_sizes()[0]) for c in ax.collections if len(c.get_offsets())]
        assert len(set(sizes)) == len(sizes)  # coinciding poles of two groups stay visible
        assert len(ax.get_legend().get_texts()) == len(sizes)


def test_pole_map_is_linear_when_the_poles_share_a_decade():
    check = SimpleNamespace(A1_eigenvalues=np.array([-30 + 10j, -30 - 10j]), A2_eigenvalues=np.array([-20.0, -50]),
                            error_loop_eigenvalues={"error": np.array([-10 + 30j, -10 - 30j])})
    ax = pole_map(check).axes[0]
    assert ax.get_xscale() == "linear" and ax.get_xlim()[0] < -50 and ax.get_xlim()[1] > 0


def ylabels_have_units(fig):
    return all("(" in ax.get_ylabel() and ax.get_ylabel().endswith(")") for ax in fig.axes)


def test_tracking_plot_has_a_start_up_zoom_and_a_disturbance_panel():
    units = signal_units(SimpleNamespace(plant_model="trolley", n=2, m=1))
    fig = tracking_plot(fake_result(disturbance=True), units=units, title="trolley, case B")
    assert len(fig.axes) == 3 and fig.get_suptitle() == "trolley, case B: tracking"
    dist = next(ax for ax in fig.axes if ax.get_ylabel().startswith("d "))
    zoom = next(ax for ax in fig.axes if ax.get_xlim()[1] < 0.25)
    full = next(ax for ax in fig.axes if ax not in (dist, zoom))
    assert full.get_xlim()[1] > 0.9 and "first 0.2 s" in zoom.get_title()
    assert dist.get_ylabel() == "d (m/s²)" and full.get_ylabel() == "y, $y_d$ (m)"
    assert all(ax.get_xlabel() == "t (s)" for ax in fig.axes) and ylabels_have_units(fig)
    assert len(tracking_plot(fake_result()).axes) == 2                  # no d(t) when d = 0
    assert len(tracking_plot(fake_result(T=0.3), zoom=0.2).axes) == 1   # run too short to zoom


def test_input_plot_shows_the_actuator_output_only_when_it_differs():
    top = input_plot(fake_result(dead_zone=True)).axes[0]
    assert [ln.get_label() for ln in top.get_lines()] == ["$u$ (controller)", "$D(u)$ (actuator output)"]
    assert len(input_plot(fake_result()).axes[0].get_lines()) == 1


@pytest.mark.parametrize("n, m", [(2, 1), (3, 2)])
def test_every_run_figure_has_units_a_title_and_displays(n, m):
    figs = run_figures(fake_result(n=n, m=m), title="demo, case B")
    for fig in figs.values():
        assert isinstance(fig, matplotlib.figure.Figure)
        assert fig.get_suptitle().startswith("demo, case B: ")
        assert ylabels_have_units(fig) and any(ax.get_xlabel() == "t (s)" for ax in fig.axes)
        assert fig._repr_png_().startswith(b"\x89PNG")  # what Jupyter shows for a returned figure
    assert len(figs["observer"].axes) == n and len(figs["inputs"].axes) == m + 1


def test_default_titles_name_the_design_and_the_case():
    r = fake_result()
    for plot in (tracking_plot, observer_plot, input_plot, estimate_plot):
        assert plot(r).get_suptitle().startswith("demo, case B: ")


def test_run_figures_take_the_units_of_the_results_plant():
    # no units given: the Result names its plant (Result.plant_model), whose registered units label the axes
    trolley = SimpleNamespace(**vars(fake_result(disturbance=True)), plant_model="trolley")
    labels = [ax.get_ylabel() for fig in run_figures(trolley).values() for ax in fig.axes]
    assert "y, $y_d$ (m)" in labels and "d (m/s²)" in labels and "$v = u^{(1)}$ (m/s)" in labels
    assert not any("a.u." in label for label in labels)
    unknown = [ax.get_ylabel() for ax in tracking_plot(fake_result()).axes]  # a plant without declared units
    assert "y, $y_d$ (a.u.)" in unknown


def test_plant_units_are_registered_with_the_plant():
    from fuzzyhinf.plants import plant_units, register_plant, trolley
    assert plant_units("trolley") == ("m", "m") and plant_units("third_order") == ("", "")
    assert plant_units("expression:0123") == ("a.u.", "a.u.")
    register_plant("units_test", trolley, {}, replace=True, units=("rad", "N·m"))
    assert signal_units(SimpleNamespace(plant_model="units_test", n=2, m=1))["g"] == "rad/(N·m·s)"
    with pytest.raises(ValueError, match="units"):
        register_plant("units_test", trolley, {}, replace=True, units=("rad",))
