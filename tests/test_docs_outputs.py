"""Every command output quoted in docs/*.md is what the command prints now."""
import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("refresh_outputs", ROOT / "docs" / "refresh_outputs.py")
refresh = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(refresh)

BLOCKS = [(p.name, cmd, fenced, text) for p in sorted((ROOT / "docs").glob("*.md"))
          for cmd, fenced, text in refresh.blocks(p)]


def test_docs_quote_commands():
    assert any("compare design/trolley.json" in c for _, c, _, _ in BLOCKS)
    assert any("compare design/third_order.json" in c for _, c, _, _ in BLOCKS)
    assert any("design validate design/trolley.json" in c for _, c, _, _ in BLOCKS)


@pytest.mark.parametrize("doc,command,fenced,text", BLOCKS, ids=[f"{d}:{c}" for d, c, _, _ in BLOCKS])
def test_quoted_output_is_current(doc, command, fenced, text, monkeypatch):
    monkeypatch.chdir(ROOT)
    assert refresh.render(refresh.run(command), fenced) == text, \
        f"{doc}: the output of '{command}' changed; run python docs/refresh_outputs.py"


def _verdict_table():
    """Rows of the reference-verdict table of docs/checks.md: (design, K0 used, p(w), verdict)."""
    text = (ROOT / "docs" / "checks.md").read_text(encoding="utf-8")
    part = text.split("Reference verdicts", 1)[1]
    rows = [line for line in part.splitlines() if line.startswith("| ")][1:]  # after the header
    out = []
    for line in rows:
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) != 4:
            break
        out.append(cells)
    return out


def _poly_text(coefficients):
    """Ascending integer coefficients as the docs write them: '21240 + 41 w', '40 − 19 w', '... + 136 w²'."""
    terms = []
    for power, c in enumerate(coefficients):
        c = int(c)
        if c == 0:
            continue
        mono = {0: "", 1: " w", 2: " w²"}[power]
        if not terms:
            terms.append(f"{c}{mono}")
        else:
            terms.append(("+ " if c > 0 else "− ") + f"{abs(c)}{mono}")
    return " ".join(terms)


def test_checks_doc_verdict_table_is_what_check_spr_computes():
    from fuzzyhinf.checks import check_design
    from fuzzyhinf.design import load_design

    rows = _verdict_table()
    assert len(rows) == 4
    for label, k0_used, poly, verdict in rows:
        name = "trolley" if label.startswith("trolley") else "third_order"
        convention = "realizable" if "realizable" in label or "realisable" in label else "paper"
        check = check_design(load_design(ROOT / "design" / f"{name}.json"), convention, kyp=False)
        d = check.to_dict()
        assert k0_used == "(" + ", ".join(str(int(v)) for v in d["K0_realizable"]) + ")", label
        assert poly == _poly_text(d["re_numerator"]), label
        assert verdict.startswith("SPR") == d["spr"], label
        for w in d["witnesses"]:
            assert f"w = {w}" in verdict, label
