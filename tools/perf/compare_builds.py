#!/usr/bin/env python3
"""Builds of peclet against each other on the same stirring steps, in turn (development).

    tools/dev_build.sh mine                      # and a baseline, e.g. from a git worktree
    .venv/bin/python tools/perf/compare_builds.py /path/to/base/stage build/dev-mine/stage
    ... --threads 1 --repeats 6 --steps 100      # defaults: 2 threads, 5 repeats, 100 steps

A build is a directory that holds an importable ``peclet`` (tools/dev_build.sh stages one).
Every repeat runs each build once, in turn, in a fresh interpreter: the page's column is
settled (column.py's cached checkpoint, made here with the first build if missing),
stirred 200 untimed steps, then ``--steps`` timed stirring steps with both wall calls
before each, as on the page. Printed per build: the median and the minimum over repeats
of the mean ms/step, the median of every stage's ``stage_times()`` per step, and the state
digest after the timed steps (``peclet.dem.state_digest``, loaded from this checkout's
source so that any two builds, older ones included, are hashed by the same function).
Builds that claim to compute the same thing must print the same digest, at any thread
count. Taking the builds in turn cancels slow drifts of a shared machine's load, not its
noise: compare medians of several repeats.

    ... --interleave 2 BASE/stage build/dev-mine/stage   # two builds, in lockstep

On a shared VM the same build's step time swings by tens of per cent within a minute, so
runs of 100 steps cannot resolve a change of a few per cent. ``--interleave K`` keeps one worker per
build alive, both at the same stirred state, and hands them K steps in turn until each
has run ``--steps``, each turn once the other's crew has stopped spinning: only one works
at a time, and the noise of any moment falls on both builds alike. Printed: each build's
median step, the median of B / A over neighbouring steps (the i-th step of A with the
i-th of B), the same per stage, and the digests (which must agree). On the page's column
it resolves about 1 % (a build against itself reads within 1 % of 1).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parents[1] / "benchmarks")]
import _machine  # noqa: E402

DIGEST_SOURCE = HERE.parents[1] / "python" / "peclet" / "dem" / "_digest.py"

WARM_STIR_STEPS = 200  # untimed stirring before the window: the impeller has cut into the bed


def state_digest(sim) -> str:
    """peclet.dem.state_digest as this checkout defines it, whatever the build under test."""
    spec = importlib.util.spec_from_file_location("peclet_state_digest", DIGEST_SOURCE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.state_digest(sim)[:16]


def worker(threads: int, steps: int) -> dict:
    """In a fresh interpreter whose peclet is the build under test: one timed window."""
    import numpy as np

    import _scene

    pc, col, sim = stirred_sim(threads)
    sim.reset_stage_times()
    seconds, _ = _scene.stir_steps(sim, pc.w_imp, col, steps, WARM_STIR_STEPS * col.omega * col.dt)
    return {"ms_per_step": 1e3 * float(np.mean(seconds)),
            "stages": {k: 1e3 * v / steps for k, v in sim.stage_times().items()},
            "hash": state_digest(sim), "module": pc.module}


def stirred_sim(threads: int):
    """The page's column, settled and stirred WARM_STIR_STEPS (cached in benchmarks/.cache,
    made with the current build if missing), at `threads`."""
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
    return pc, col, sim


def lockstep_worker(threads: int) -> None:
    """Steps the stirred column on request: reads a step count per line, answers each with
    the steps' wall-clock seconds and stage seconds; an empty line ends it with the hash."""
    import _scene

    pc, col, sim = stirred_sim(threads)
    theta = WARM_STIR_STEPS * col.omega * col.dt
    for line in sys.stdin:
        if not line.strip():
            break
        out = []
        for _ in range(int(line)):
            before = sim.stage_times()
            seconds, theta = _scene.stir_steps(sim, pc.w_imp, col, 1, theta)
            after = sim.stage_times()
            out.append({"seconds": float(seconds[0]), "stages": {k: after[k] - before[k] for k in after}})
        print(json.dumps(out), flush=True)
    print(json.dumps({"hash": state_digest(sim)}), flush=True)


def interleave(builds: list, threads: int, steps: int, k: int) -> int:
    """Two builds in lockstep, K steps each in turn (see the module docstring)."""
    run_one(builds[0], threads, 1)  # makes the cached checkpoint if it is missing
    workers = []
    for b in builds:
        env = dict(os.environ, PYTHONPATH=str(Path(b).resolve()))
        workers.append(subprocess.Popen(
            [sys.executable, __file__, "--lockstep-worker", "--threads", str(threads)], env=env, cwd=HERE,
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True))
    runs = [[], []]
    while len(runs[0]) < steps:
        for w, r in zip(workers, runs):
            w.stdin.write(f"{k}\n")
            w.stdin.flush()
            line = w.stdout.readline()
            if not line:
                raise SystemExit("a worker died")
            r.extend(json.loads(line))
            _machine.wait_until_idle(w.pid)  # its crew's spin is not charged to the next
    hashes = []
    for w in workers:
        w.stdin.write("\n")
        w.stdin.flush()
        hashes.append(json.loads(w.stdout.readline())["hash"])
        w.wait()
    med = statistics.median
    a, b = runs
    print(f"{len(a)} stirring steps per build, {k} at a time in turn, {threads} thread(s); "
          f"load {[round(x, 2) for x in os.getloadavg()]}")
    for name, r, h in zip(builds, runs, hashes):
        print(f"{name}\n  median {1e3 * med(x['seconds'] for x in r):.3f} ms/step, state hash {h}")
    print(f"B / A, median over neighbouring steps: {med(y['seconds'] / x['seconds'] for x, y in zip(a, b)):.4f}")
    stages = [s for s in a[0]["stages"] if s in b[0]["stages"]]
    print("  per stage: " + ", ".join(
        f"{s} {med(y['stages'][s] / max(x['stages'][s], 1e-12) for x, y in zip(a, b)):.3f}" for s in stages))
    for name, r, other in ((builds[0], a, b), (builds[1], b, a)):
        only = [s for s in r[0]["stages"] if s not in other[0]["stages"]]
        if only:
            print(f"  only in {name}: " + ", ".join(f"{s} {1e3 * med(x['stages'][s] for x in r):.3f} ms" for s in only))
    if hashes[0] != hashes[1]:
        print("\nthe builds computed different states")
    return 0


def run_one(build: str, threads: int, steps: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(Path(build).resolve()))
    out = subprocess.run([sys.executable, __file__, "--worker", "--threads", str(threads), "--steps", str(steps)],
                         env=env, capture_output=True, text=True, cwd=HERE)
    if out.returncode != 0:
        raise SystemExit(f"{build}: the worker failed\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("builds", nargs="*", help="directories holding a peclet package")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=100, help="timed stirring steps per run")
    ap.add_argument("--interleave", type=int, metavar="K", help="two builds in lockstep, K steps each in turn")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--lockstep-worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(args.threads, args.steps)))
        return 0
    if args.lockstep_worker:
        lockstep_worker(args.threads)
        return 0
    if not args.builds:
        ap.error("name at least one build")
    if args.interleave:
        if len(args.builds) != 2:
            ap.error("--interleave compares exactly two builds")
        return interleave(args.builds, args.threads, args.steps, args.interleave)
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
