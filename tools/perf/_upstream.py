"""Run the benchmark column with upstream peclet-dem, in the interpreter of its own venv.

    OMP_NUM_THREADS=2 /tmp/upstream-venv/bin/python tools/perf/_upstream.py --spec SPEC.json

``benchmarks/column.py --upstream PYTHON`` starts this script once per thread count (upstream's
Kokkos fixes its thread count when it initialises, so one process cannot time both) and
reads back one line ``RESULT {json}``; ``lockstep.py`` starts it with ``"serve": "stir"``
(or ``"settle"``) in the spec and hands it stirring steps (or settling steps from the fill)
a few at a time. The scene and the timed loops are those of
``benchmarks/_scene.py``, unchanged; ``UpstreamSimulation`` translates this project's spellings
into upstream's:

=========================================  ==============================================
this project                               upstream peclet-dem 1.1
=========================================  ==============================================
``enable_periodicity(px, py, pz)``         ``set_periodic(px, py, pz)``
``set_gravity(gx, gy, gz)``                ``set_gravity((gx, gy, gz))``
``set_sphere_shape(r)``                    ``initialize_shape("sphere", r)``
``wall_sdf_at(w, pts)``                    ``diagnostics.wall_sdf_at(w, pts)``
``step(dt)``                               ``set_dt(dt)`` (when dt changes) + ``step(1)``
``max_overlap()``                          the ``max_overlap`` property
=========================================  ==============================================

Everything else the scene calls has the same name and arguments in both. Upstream's
defaults are left alone (island sleeping on, adaptive iteration stops), as on the page.
Upstream has no checkpoint: a settled state is carried as positions, quaternions,
velocities and angular velocities, which loses its warm-start memory; both codes are
given the same untimed warm-up steps before a timed stirring window for that reason.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir, os.pardir, "benchmarks"))
import _scene  # noqa: E402


class UpstreamSimulation:
    """Upstream ``peclet.dem.Simulation`` behind this project's method names."""

    def __init__(self, capacity):
        from peclet import dem
        self._s = dem.Simulation(int(capacity))
        self._dt = None

    def __getattr__(self, name):          # every spelling the two share
        return getattr(self._s, name)

    def enable_periodicity(self, px, py, pz):
        self._s.set_periodic(bool(px), bool(py), bool(pz))

    def set_gravity(self, gx, gy, gz):
        self._s.set_gravity((float(gx), float(gy), float(gz)))

    def set_sphere_shape(self, radius):
        self._s.initialize_shape("sphere", float(radius))

    def wall_sdf_at(self, wall, points):
        return np.asarray(self._s.diagnostics.wall_sdf_at(int(wall), np.ascontiguousarray(points, np.float32)))

    def step(self, dt):
        if dt != self._dt:
            self._s.set_dt(float(dt))
            self._dt = dt
        self._s.step(1)

    def max_overlap(self):
        return float(self._s.max_overlap)

    # state transfer for a cached settled bed (upstream has no checkpoint)
    def save_state(self, path):
        np.savez(path, positions=np.asarray(self._s.get_positions())[:, :3],
                 quaternions=np.asarray(self._s.get_quaternions()),
                 velocities=np.asarray(self._s.get_velocities())[:, :3],
                 angular_velocities=np.asarray(self._s.get_angular_velocities())[:, :3])

    def load_state(self, path):
        z = np.load(path)
        f32 = lambda a: np.ascontiguousarray(a, np.float32)  # noqa: E731
        self._s.set_positions(f32(z["positions"]))
        self._s.set_inv_mass(np.full(len(z["positions"]), 1.0, np.float32))
        self._s.set_quaternions(f32(z["quaternions"]))
        self._s.set_velocities(f32(z["velocities"]))
        self._s.set_angular_velocities(f32(z["angular_velocities"]))


def _version():
    try:
        from importlib.metadata import version
        return {p: version(p) for p in ("peclet-dem", "peclet-geom")}
    except Exception:  # pragma: no cover - metadata missing
        return {}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", required=True, help="JSON written by column.py")
    spec = json.load(open(ap.parse_args(argv).spec))
    from peclet.geom import SceneBuilder

    col = _scene.Column(**spec["column"])
    fill = np.ascontiguousarray(np.load(spec["fill"]), np.float32)
    phases = spec["phases"]
    out = {"threads": int(os.environ.get("OMP_NUM_THREADS", "0")), "versions": _version(),
           "settle": [], "stir": []}
    state = spec["settled_state"]

    def new_sim():
        sim, _, w_imp = _scene.build_column(UpstreamSimulation, SceneBuilder, col)
        return sim, w_imp

    serve = spec.get("serve")  # lockstep.py's: "stir" (or true) or "settle"
    if serve != "settle" and ("settle" in phases or not os.path.exists(state)):
        reps = spec["repeats"] if "settle" in phases else 1
        for rep in range(reps):
            sim, w_imp = new_sim()
            _scene.place_grains(sim, fill)
            per_step = _scene.time_steps(sim, col.dt, spec["settle_steps"])
            out["settle"].append({"seconds": per_step.tolist(), "num_contacts": int(sim.num_contacts),
                                  "max_overlap": sim.max_overlap()})
            if rep == 0:
                sim.save_state(state)
            del sim
        if "settle" not in phases:
            out["settle"] = []          # settled only to make the state; not a measurement
    if serve:
        # lockstep.py: K steps per line read, until an empty line: stirring from the
        # settled state after the warm-up, or settling from the fill
        sim, w_imp = new_sim()
        theta = 0.0
        if serve == "settle":
            _scene.place_grains(sim, fill)
        else:
            sim.load_state(state)
            _, theta = _scene.stir_steps(sim, w_imp, col, spec["warmup"])
        print("READY", flush=True)
        for line in sys.stdin:
            if not line.strip():
                break
            if serve == "settle":
                per_step = _scene.time_steps(sim, col.dt, int(line))
            else:
                per_step, theta = _scene.stir_steps(sim, w_imp, col, int(line), theta)
            print(json.dumps(per_step.tolist()), flush=True)
        return
    if "stir" in phases:
        for rep in range(spec["repeats"]):
            sim, w_imp = new_sim()
            sim.load_state(state)
            _, theta = _scene.stir_steps(sim, w_imp, col, spec["warmup"])
            per_step, _ = _scene.stir_steps(sim, w_imp, col, spec["steps"], theta)
            out["stir"].append({"seconds": per_step.tolist(), "num_contacts": int(sim.num_contacts),
                                "max_overlap": sim.max_overlap()})
            del sim
    print("RESULT " + json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
