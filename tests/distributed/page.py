"""The page's code, Steps 1 to 7, as a script: ``python page.py`` runs it in one process,
``mpiexec -n N python page.py mpi`` on N ranks with only ``comm=MPI.COMM_WORLD`` added to
its one ``Simulation(capacity)``. Every process prints ``RESULT {"rank", "result"}`` with
the digest of the final state (test_distributed.py::test_page_code_runs_on_two_ranks)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "dem"))
sys.path.insert(0, str(ROOT / "tools"))

import matplotlib  # noqa: E402

matplotlib.use("Agg")

import render_page  # noqa: E402

PAGE = ROOT / "examples" / "stirred-column" / "index.qmd"
SIMULATION = "pdem.Simulation(capacity)"


def page_code(distributed: bool) -> str:
    """The code cells from the top to the animation (Steps 1-7), with comm= added."""
    _, chunks = render_page.parse_qmd(PAGE.read_text())
    cells = []
    for chunk in chunks:
        if chunk["kind"] == "markdown" and chunk["text"].lstrip().startswith("## The mixing, animated"):
            break
        if chunk["kind"] == "code":
            cells.append(chunk["source"])
    code = "\n\n".join(cells)
    if code.count(SIMULATION) != 1:
        raise SystemExit(f"the page no longer makes its simulation as {SIMULATION}")
    return code.replace(SIMULATION, "pdem.Simulation(capacity, comm=COMM)" if distributed else SIMULATION)


if __name__ == "__main__":
    distributed = sys.argv[1:] == ["mpi"]
    namespace = {"__name__": "page"}
    if distributed:
        from mpi4py import MPI
        namespace["COMM"] = MPI.COMM_WORLD
    exec(compile(page_code(distributed), str(PAGE), "exec"), namespace)
    import dem_scenes
    rank = namespace["sim"].rank if distributed else 0
    print("RESULT " + json.dumps({"rank": rank, "result": dem_scenes.state_digest(namespace["sim"])}), flush=True)
