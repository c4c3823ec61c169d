"""Run logs: the scalars of a run, one row per sample, to CSV or Parquet.

``peclet.dem.run(sim, n, log="run.csv", log_every=50)`` writes a row after every
``log_every`` steps; ``read_log("run.csv")`` gives it back as a pandas DataFrame to plot.
The columns are chosen by name (``log_columns``; default: all of them):

=====================  ==========================================================
``step``, ``time``     steps the simulation has taken (``stats()["steps"]``), its time
``kinetic_energy``     translational + rotational, of the grains that have mass
``max_overlap``        the committed state's largest overlap (``max_overlap()``)
``margin``             the last step's largest contact-search reach (docs/solver.md)
``num_particles``      grains in the simulation
``wall_force``         ``wall<k>_fx``, ``_fy``, ``_fz`` for every wall k (grains on wall)
``wall_torque``        ``wall<k>_tx``, ``_ty``, ``_tz`` about the origin, every wall
``outlets``            ``outlet<k>_number``, ``_mass`` removed since outlet k was added,
                       and ``escaped_number``, ``_mass`` (``on_escape="remove"``)
=====================  ==========================================================

Wall loads are those of the last step before the sample (``get_wall_force``), as a
callback would read them; sampling every step (``log_every=1``) gives a faithful mean. A
removed wall (``remove_wall``) keeps its columns, at zero load. Outlet counts are totals,
so the discharge between two rows is their difference, whatever ``log_every`` is.

**Adding a column** is one line in ``COLUMNS``: a name, and a function of the simulation
that returns a dict of column name to number (several columns, e.g. one per wall, come
from one entry). The column set is fixed by the first row; a wall added during a run is
refused rather than silently left out.

**Formats.** The suffix chooses: ``.csv`` is written with the standard library, a row at
a time and flushed, so a run that stops (a refused step, an interrupt) leaves every row it
sampled; ``.parquet`` needs pyarrow and is written when the run ends, however it ends.
``read_log`` needs pandas for both (and pyarrow for Parquet: the ``log`` extra,
``pip install "peclet[log]"``, has both); a CSV log is also plain text for any other tool, e.g.
``numpy.genfromtxt(path, delimiter=",", names=True)``.
"""

from __future__ import annotations

import csv
import numbers
import os
from pathlib import Path
from typing import Callable

__all__ = ["COLUMNS", "RunLog", "read_log"]


def _kinetic(sim) -> dict:
    from peclet.dem.analysis import kinetic_energy
    return {"kinetic_energy": kinetic_energy(sim).total}


def _per_wall(sim, read, letter: str) -> dict:
    return {f"wall{w}_{letter}{a}": float(v) for w in range(sim.num_walls)
            for a, v in zip("xyz", (0.0, 0.0, 0.0) if sim.wall_removed(w) else read(w))}


def _outlets(sim) -> dict:
    row = {}
    for k in range(sim.num_outlets):
        c = sim.get_outlet_counts(k)
        row[f"outlet{k}_number"], row[f"outlet{k}_mass"] = c.total_number, c.total_mass
    c = sim.get_escape_counts()
    row["escaped_number"], row["escaped_mass"] = c.total_number, c.total_mass
    return row


COLUMNS: dict[str, Callable] = {
    "step": lambda sim: {"step": sim.stats()["steps"]},
    "time": lambda sim: {"time": sim.time},
    "kinetic_energy": _kinetic,
    "max_overlap": lambda sim: {"max_overlap": sim.max_overlap()},
    "margin": lambda sim: {"margin": sim.stats()["margin"]},
    "num_particles": lambda sim: {"num_particles": sim.num_particles},
    "wall_force": lambda sim: _per_wall(sim, sim.get_wall_force, "f"),
    "wall_torque": lambda sim: _per_wall(sim, sim.get_wall_torque, "t"),
    "outlets": _outlets,
}

_FORMATS = {".csv": "csv", ".parquet": "parquet", ".pq": "parquet"}


class RunLog:
    """Rows of chosen columns, appended by :meth:`sample` and written to ``path``."""

    def __init__(self, path, columns=None):
        self.path = Path(os.fspath(path))
        self.format = _FORMATS.get(self.path.suffix.lower())
        if self.format is None:
            raise ValueError(f"log {str(self.path)!r}: the suffix must be .csv or .parquet "
                             f"(it chooses the format), got {self.path.suffix or 'none'!r}")
        names = list(COLUMNS) if columns is None else ([columns] if isinstance(columns, str) else list(columns))
        unknown = [c for c in names if c not in COLUMNS]
        if unknown or not names:
            raise ValueError(f"log_columns: unknown {unknown} (known: {', '.join(COLUMNS)})" if unknown
                             else "log_columns is empty: name at least one column")
        self.columns = names
        if self.format == "parquet":
            try:
                import pyarrow  # noqa: F401
            except ImportError:
                raise ImportError(f"a .parquet log needs pyarrow (pip install pyarrow); "
                                  f"or log to {self.path.with_suffix('.csv').name}") from None
        self.header: list[str] | None = None
        self.rows: list[list] = []   # Parquet: held until close
        self._file = None
        self._csv = None
        self._once = _here  # how the file is written (sample takes it from the simulation)

    def sample(self, sim) -> None:
        # a simulation over MPI ranks: every rank computes the row (its getters are
        # collective), one writes the file, and a failure to write raises on every rank
        self._once = getattr(sim, "_on_one_rank", _here)
        row: dict = {}
        for name in self.columns:
            row.update(COLUMNS[name](sim))
        if self.header is None:
            self.header = list(row)
            if self.format == "csv":
                self._once(self._open_csv)
        elif list(row) != self.header:
            raise ValueError(f"the log's columns changed during the run (a wall or an outlet added?): "
                             f"{self.header} "
                             f"became {list(row)}; start a new log")
        values = [int(v) if isinstance(v, numbers.Integral) else float(v) for v in row.values()]
        if self.format == "csv":
            self._once(lambda: self._write_csv(values))
        else:
            self.rows.append(values)

    def _open_csv(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "w", newline="", encoding="utf-8")
        self._csv = csv.writer(self._file)
        self._csv.writerow(self.header)

    def _write_csv(self, values) -> None:
        self._csv.writerow([repr(v) for v in values])   # repr: every digit of a float
        self._file.flush()

    def close(self) -> None:
        self._once(self._close)

    def _close(self) -> None:
        if self.format == "csv":
            if self._file is not None:
                self._file.close()
                self._file = None
            return
        if self.header is None:
            return
        import pyarrow as pa
        import pyarrow.parquet as pq
        table = pa.table({name: [r[k] for r in self.rows] for k, name in enumerate(self.header)})
        self.path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(table, self.path)


def _here(write: Callable) -> None:
    write()


def read_log(path):
    """A run log (CSV or Parquet, by suffix) as a pandas DataFrame, one row per sample."""
    p = Path(os.fspath(path))
    fmt = _FORMATS.get(p.suffix.lower())
    if fmt is None:
        raise ValueError(f"{str(p)!r} is not a run log: the suffix must be .csv or .parquet")
    try:
        import pandas as pd
    except ImportError:
        raise ImportError("read_log needs pandas (pip install pandas); a CSV log also reads with "
                          "numpy.genfromtxt(path, delimiter=',', names=True)") from None
    if fmt == "csv":
        return pd.read_csv(p)
    return pd.read_parquet(p)
