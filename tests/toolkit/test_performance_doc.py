"""docs/performance.md's measured tables are those the result files give.

Every figure of the page is rendered by tools/perf/render_performance.py from
benchmarks/results/*.json; a result file changed without re-rendering, or a table edited
by hand, fails here.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _renderer():
    spec = importlib.util.spec_from_file_location("render_performance", ROOT / "tools" / "perf" / "render_performance.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_performance_page_tables_are_current_with_the_result_files():
    rp = _renderer()
    text = rp.PAGE.read_text()
    assert rp.render(text) == text, "run .venv/bin/python tools/perf/render_performance.py"


def test_every_column_scaling_and_lockstep_file_is_rendered():
    rp = _renderer()
    text = rp.PAGE.read_text()
    files = [p for pattern in ("*-column.json", "*-scaling.json", "*-lockstep-*.json") for p in rp.RESULTS.glob(pattern)]
    assert files, "no result files to render"
    for path in sorted(files):
        assert f"benchmarks/results/{path.name}" in text, f"{path.name} is not rendered into {rp.PAGE.name}"
