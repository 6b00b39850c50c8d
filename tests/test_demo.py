"""`fuzzyhinf demo`, the README's main job."""
import json

from fuzzyhinf.cli import main


def test_demo_checks_simulates_and_writes_figures(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # any folder: the shipped examples are package data (fuzzyhinf.examples)
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    names = [d["design"] for d in data["designs"]]
    assert names == ["trolley", "third_order"]
    from fuzzyhinf.examples import example_path
    assert [d["file"] for d in data["designs"]] == [str(example_path(n)) for n in names]
    for d in data["designs"]:
        assert d["check_spr"]["passed"] is True
        assert d["case_A"]["MSE"] < 0.2 and d["case_A"]["Ts"] is not None
        assert len(d["figures"]) == 4
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert len(pngs) == 8 and all((out / p).stat().st_size > 5000 for p in pngs)


def test_demo_labels_the_axes_with_the_plants_units(tmp_path, monkeypatch):
    # the trolley is in metres (fuzzyhinf.plants.plant_units), as the report says; the demo said "a.u."
    from conftest import DESIGNS

    import fuzzyhinf.plotting as plotting
    from fuzzyhinf.design import load_design, save_design

    path = tmp_path / "short.json"
    save_design(load_design(DESIGNS / "trolley.json").with_changes({"simulation": {"T": 0.02}}), path)
    labels, real = [], plotting.save_figure

    def spy(fig, target, dpi=110):
        labels.extend(ax.get_ylabel() for ax in fig.axes)
        return real(fig, target, dpi)

    monkeypatch.setattr(plotting, "save_figure", spy)
    assert main(["demo", "--designs", str(path), "--out", str(tmp_path / "demo")]) == 0
    assert "y, $y_d$ (m)" in labels and "$x_{2}$ (m/s)" in labels and "u (m)" in labels
    assert not any("a.u." in label for label in labels), labels
