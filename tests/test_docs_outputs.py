"""Every command output quoted in docs/*.md is what the command prints now."""
import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("refresh_outputs", ROOT / "docs" / "refresh_outputs.py")
refresh = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(refresh)

BLOCKS = [(p.name, cmd, text) for p in sorted((ROOT / "docs").glob("*.md")) for cmd, text in refresh.blocks(p)]


def test_docs_quote_commands():
    assert any("compare design/trolley.json" in c for _, c, _ in BLOCKS)
    assert any("compare design/third_order.json" in c for _, c, _ in BLOCKS)


@pytest.mark.parametrize("doc,command,text", BLOCKS, ids=[f"{d}:{c}" for d, c, _ in BLOCKS])
def test_quoted_output_is_current(doc, command, text, monkeypatch):
    monkeypatch.chdir(ROOT)
    assert refresh.render(refresh.run(command)) == text, \
        f"{doc}: the output of '{command}' changed; run python docs/refresh_outputs.py"
