"""Run by every rank: ``mpiexec -n N python ranks.py SCENE ARGS...`` runs scenes.SCENE over
MPI.COMM_WORLD and prints ``RESULT {"rank": r, "result": ...}`` on every rank
(test_distributed.py reads them)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "dem"))

from mpi4py import MPI  # noqa: E402

import scenes  # noqa: E402


def _arg(text: str):
    try:
        return int(text)
    except ValueError:
        return text


if __name__ == "__main__":
    comm = MPI.COMM_WORLD
    scene = getattr(scenes, sys.argv[1])
    result = scene(comm, *map(_arg, sys.argv[2:]))
    print("RESULT " + json.dumps({"rank": comm.Get_rank(), "result": result}), flush=True)
