"""docs/materials.md's examples run as written, one after the other."""

from __future__ import annotations

import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[2] / "docs" / "materials.md"


def test_materials_doc_examples_run(capsys, monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)
    assert len(blocks) == 4
    ns: dict = {}
    for code in blocks:
        exec(compile(code, str(DOC), "exec"), ns)   # noqa: S102 - our own documentation
    out = capsys.readouterr().out
    assert "bonded contacts" in out and int(out.split(" bonded")[0].split()[-1]) > 0
    assert ns["poured"].not_inserted == 0 and len(ns["poured"].indices) == 200
    assert abs(ns["packing"].packing_fraction - 0.55) < 0.01
