"""`fuzzyhinf demo`, the README's main job."""
import json

from fuzzyhinf.cli import main


def test_demo_checks_simulates_and_writes_figures(tmp_path, capsys, monkeypatch):
    from conftest import ROOT
    monkeypatch.chdir(ROOT)
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    names = [d["design"] for d in data["designs"]]
    assert names == ["trolley", "third_order"]
    for d in data["designs"]:
        assert d["check_spr"]["passed"] is True
        assert d["case_A"]["MSE"] < 0.2 and d["case_A"]["Ts"] is not None
        assert len(d["figures"]) == 4
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert len(pngs) == 8 and all((out / p).stat().st_size > 5000 for p in pngs)
