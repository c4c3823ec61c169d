#!/usr/bin/env python3
"""Benchmark: builds of peclet against each other on the same stirring steps, in turn.

    tools/dev_build.sh mine                      # and a baseline, e.g. from a git worktree
    .venv/bin/python benchmarks/compare_builds.py /path/to/base/stage build/dev-mine/stage
    ... --threads 1 --repeats 6 --steps 100      # defaults: 2 threads, 5 repeats, 100 steps
    ... build/dev-mine/stage:10000               # the same build with GOMP_SPINCOUNT=10000

A build is a directory that holds an importable ``peclet`` (tools/dev_build.sh stages one);
``DIR:N`` runs it with ``GOMP_SPINCOUNT=N``. Every repeat runs each build once, in turn,
in a fresh interpreter: the page's column is settled (column.py's cached checkpoint, made
here with the first build if missing), stirred 200 untimed steps, then ``--steps`` timed
stirring steps with both wall calls before each, as on the page. Printed per build: the
median and the minimum over repeats of the mean ms/step, the median of every stage's
``stage_times()`` per step, and a hash of the positions, velocities and spins after the
timed steps. Builds that claim to compute the same thing must print the same hash, at
any thread count. Taking the builds in turn cancels slow drifts of a shared machine's
load, not its noise: compare medians of several repeats.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

WARM_STIR_STEPS = 200  # untimed stirring before the window: the impeller has cut into the bed


def worker(threads: int, steps: int) -> dict:
    """In a fresh interpreter whose peclet is the build under test: one timed window."""
    import numpy as np

    import _machine
    import _scene
    from column import Peclet

    col = _scene.Column()
    pc = Peclet(col, _machine.CACHE)
    settled = pc.checkpoint(700)
    stirred = _machine.CACHE / f"column-{pc.key}-settled700-stirred{WARM_STIR_STEPS}.ckpt"
    if not stirred.exists():
        if not settled.exists():
            sim, _ = pc.settle(threads, 700)
            settled.parent.mkdir(parents=True, exist_ok=True)
            sim.save_checkpoint(settled)
        sim = pc.dem.Simulation.load_checkpoint(settled)
        sim.set_num_threads(threads)
        _scene.stir_steps(sim, pc.w_imp, col, WARM_STIR_STEPS)
        sim.save_checkpoint(stirred)
    sim = pc.dem.Simulation.load_checkpoint(stirred)
    sim.set_num_threads(threads)
    sim.reset_stage_times()
    seconds, _ = _scene.stir_steps(sim, pc.w_imp, col, steps, WARM_STIR_STEPS * col.omega * col.dt)
    digest = hashlib.sha256()
    for a in (sim.get_positions(), sim.get_velocities(), sim.get_angular_velocities()):
        digest.update(np.ascontiguousarray(a).tobytes())
    return {"ms_per_step": 1e3 * float(np.mean(seconds)),
            "stages": {k: 1e3 * v / steps for k, v in sim.stage_times().items()},
            "hash": digest.hexdigest()[:16], "module": pc.module}


def run_one(build: str, threads: int, steps: int) -> dict:
    path, _, spins = build.partition(":")
    env = dict(os.environ, PYTHONPATH=str(Path(path).resolve()))
    if spins:
        env["GOMP_SPINCOUNT"] = spins
    out = subprocess.run([sys.executable, __file__, "--worker", "--threads", str(threads), "--steps", str(steps)],
                         env=env, capture_output=True, text=True, cwd=HERE)
    if out.returncode != 0:
        raise SystemExit(f"{build}: the worker failed\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("builds", nargs="*", help="directories holding a peclet package, DIR or DIR:GOMP_SPINCOUNT")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=100, help="timed stirring steps per run")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(args.threads, args.steps)))
        return 0
    if not args.builds:
        ap.error("name at least one build")
    runs = {b: [] for b in args.builds}
    for rep in range(args.repeats):
        for b in args.builds:
            r = run_one(b, args.threads, args.steps)
            runs[b].append(r)
            print(f"  repeat {rep + 1}/{args.repeats}  {b}: {r['ms_per_step']:.2f} ms/step", flush=True)
    print(f"\n{args.steps} stirring steps of the page's column, {args.threads} thread(s), "
          f"{args.repeats} repeats; load {[round(x, 2) for x in os.getloadavg()]}")
    for b, rs in runs.items():
        ms = [r["ms_per_step"] for r in rs]
        stages = {k: statistics.median(r["stages"][k] for r in rs) for k in rs[0]["stages"]}
        hashes = sorted({r["hash"] for r in rs})
        print(f"{b}\n  median {statistics.median(ms):.2f} ms/step (min {min(ms):.2f}), state hash {', '.join(hashes)}")
        print("  " + ", ".join(f"{k} {v:.2f}" for k, v in stages.items()))
    if len({r["hash"] for rs in runs.values() for r in rs}) > 1:
        print("\nthe builds computed different states")
    return 0


if __name__ == "__main__":
    sys.exit(main())
