#!/usr/bin/env python3
"""Benchmark: what a grain shape costs, against spheres of its volume in the same bed.

    PYTHONPATH=build/dev-NAME/stage .venv/bin/python benchmarks/shapes.py
    ... benchmarks/shapes.py --sizes 1e3,1e4 --threads 2 --steps 100

The scene: N cylinders of aspect ratio 1 (diameter 1, default surface samples) poured from
a jittered lattice 8 layers deep onto a flat floor, periodic in x and z, the footprint
growing with N; beside it the same pour of spheres of the cylinders' volume. Both settle
for ``--settle`` steps, then the two simulations take turns, ``--turn`` steps at a time, in
one process, until each has run ``--steps``: the load of any moment falls on both alike.
Printed and written per size: each scene's median ms per step and ns per grain-step, and
the median over neighbouring turns of cylinders / spheres (issue 30 asks for at most 8x,
and a cost per grain-step flat within 25 % from 10^3 to 10^5 shaped grains).

Results: ``benchmarks/results/<hostname>-shapes.json``, with the machine and load.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent / "tools" / "perf")]
import _machine  # noqa: E402

from peclet import dem  # noqa: E402
from peclet.core import geom  # noqa: E402

LAYERS, PITCH, DT = 8, 1.6, 2e-3
SPHERE_RADIUS = 0.5 * 1.5 ** (1.0 / 3.0)  # the volume of a cylinder of diameter and length 1


def pour(n: int, threads: int, cylinders: bool) -> dem.Simulation:
    side = max(2, int(round((n / LAYERS) ** 0.5)))
    width = side * PITCH
    n = side * side * LAYERS
    sim = dem.Simulation(n)
    sim.set_num_threads(threads)
    sim.set_domain((-width / 2, -1.0, -width / 2), (width / 2, 4.0 + PITCH * LAYERS, width / 2))
    sim.enable_periodicity(True, False, True)
    sim.set_gravity(0.0, -9.81, 0.0)
    sim.set_sphere_shape(SPHERE_RADIUS)
    sim.set_material_params(0.3, 0.0, 0.5)
    b = geom.SceneBuilder()
    floor = b.add_leaf("half_space", [0.0, 1.0, 0.0, 0.0])
    ints, reals = b.encode()[:2]
    sim.add_analytic_wall(ints, reals, floor, False, 0.3, 0.5)
    g = (np.arange(side) + 0.5) * PITCH - width / 2
    rng = np.random.default_rng(1)
    pos = np.array([[x, 1.0 + PITCH * k, z] for k in range(LAYERS) for x in g for z in g])
    sim.set_positions(pos + rng.uniform(-0.05, 0.05, pos.shape))
    sim.set_inv_mass(np.ones(n))
    if cylinders:
        c = geom.SceneBuilder()
        root = c.add_leaf("cylinder", [0.5, 0.5])
        ints, reals = c.encode()[:2]
        sim.set_grain_shapes(np.full(n, sim.add_grain_shape(ints, reals, root)))
    return sim


def measure(n: int, threads: int, settle: int, steps: int, turn: int) -> dict:
    sims = {"cylinders": pour(n, threads, True), "spheres": pour(n, threads, False)}
    for sim in sims.values():
        sim.run(settle, DT)
    per_turn = {k: [] for k in sims}
    for _ in range(max(1, steps // turn)):
        for name, sim in sims.items():
            t0 = time.perf_counter()
            sim.run(turn, DT)
            per_turn[name].append((time.perf_counter() - t0) * 1e3 / turn)
    grains = sims["cylinders"].num_particles
    out = {"grains": grains, "threads": threads}
    for name, ms in per_turn.items():
        out[name] = {"ms_per_step": statistics.median(ms), "ns_per_grain_step": statistics.median(ms) * 1e6 / grains}
    out["ratio"] = statistics.median(c / s for c, s in zip(per_turn["cylinders"], per_turn["spheres"]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="1e3,1e4")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--settle", type=int, default=500)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--turn", type=int, default=5)
    args = ap.parse_args()
    rows = []
    for size in (int(float(s)) for s in args.sizes.split(",")):
        row = measure(size, args.threads, args.settle, args.steps, args.turn)
        row["load"] = _machine.load()
        rows.append(row)
        print(f"{row['grains']:>7} grains, {row['threads']} threads: cylinders {row['cylinders']['ms_per_step']:.2f} "
              f"ms/step ({row['cylinders']['ns_per_grain_step']:.0f} ns/grain-step), spheres "
              f"{row['spheres']['ms_per_step']:.2f} ({row['spheres']['ns_per_grain_step']:.0f}): "
              f"{row['ratio']:.1f}x; load {row['load']}", flush=True)
    _machine.RESULTS.mkdir(parents=True, exist_ok=True)
    path = _machine.RESULTS / f"{_machine.machine().get('hostname', 'host')}-shapes.json"
    path.write_text(json.dumps({"machine": _machine.machine(), "git": _machine.git_state(), "rows": rows}, indent=1))
    print("wrote", path)


if __name__ == "__main__":
    main()
