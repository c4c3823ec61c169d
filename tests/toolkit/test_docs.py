"""README.md's and docs/toolkit.md's examples run as written (toolkit.md's with the step
counts scaled down)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "toolkit.md"


def test_toolkit_doc_examples_run(tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    from peclet import dem

    real_run = dem.run

    def short_run(sim, n_steps, *args, every=100, **kwargs):
        # a hundredth of the steps, a tenth of the interval: every callback still fires
        return real_run(sim, max(1, n_steps // 100), *args, every=max(1, every // 10), **kwargs)

    monkeypatch.setattr(dem, "run", short_run)
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    monkeypatch.chdir(tmp_path)
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)
    assert len(blocks) >= 8
    ns: dict = {}
    for code in blocks:
        exec(compile(code, str(DOC), "exec"), ns)   # noqa: S102 - our own documentation
    assert ns["later"].num_particles == ns["sim"].num_particles
    assert (tmp_path / "out" / "run.pvd").exists()
    assert len(ns["rec"]) > 0 and len(ns["peaks"]) > 0


def test_readme_example_prints_what_its_comment_says(capsys):
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    assert len(blocks) == 1
    exec(compile(blocks[0], "README.md", "exec"), {})   # noqa: S102 - our own documentation
    assert capsys.readouterr().out.strip() == "1.000"
