#!/usr/bin/env python3
"""peclet and upstream stepping the page's column in turn, for a ratio that holds (development).

    .venv/bin/python tools/perf/lockstep.py --upstream /tmp/upstream-venv/bin/python
    ... --threads 2 --rounds 40 --peclet-steps 20
    ... --phase settle                     # the 700 settling steps from the fill

On a shared VM the host's load moves a step's time by tens of per cent within minutes,
and ``benchmarks/column.py --upstream`` times the two codes minutes apart, so one run's
ratio can be far off. Here both stir at once in separate processes that take turns: each round,
upstream runs one stirring step and peclet ``--peclet-steps`` (about as long), and the
round's ratio is upstream's step over peclet's mean step. Whatever the host does during a
round falls on both. A turn starts only once the other code's threads are idle: after a
2-thread step upstream's libgomp thread keeps spinning, and peclet's crew spins and yields
before it sleeps, either of which would take a core from the start of the other's turn.
Printed per thread count: the median step of each code over the rounds and the median of
the rounds' ratios; written to ``benchmarks/results/<hostname>-lockstep-<phase>.json``,
which tools/perf/render_performance.py renders into docs/performance.md. Both start from their own settled column
(column.py's caches, made here if missing) and stir ``--warmup`` untimed steps first;
peclet stirs more steps than upstream in the same rounds, so the two drift apart in
impeller angle, which the stirring cost does not depend on once the blades have cut in.

Settling (``--phase settle``) cannot drift apart like that: a step's cost changes along the
settle (the lattice fill, then a compacting bed), so both codes must time the same steps.
Upstream settles from the fill ``--segment`` steps a round; peclet keeps ``--copies``
identical simulations of the same fill, and each round steps every copy through the same
segment, so the round's ratio is upstream's mean step over peclet's on the same steps of
the settle. The copies stay identical (peclet is deterministic), which is checked at the
end. Printed besides the rounds' median: the whole settle's time, upstream's over the
mean of peclet's copies. Switching between copies costs peclet some cache warmth, which
only lowers its ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parents[1] / "benchmarks")]
import _machine  # noqa: E402
import _scene  # noqa: E402
from column import Peclet, upstream_env, upstream_spec, upstream_state  # noqa: E402


def upstream_server(python, col, fill, threads, warmup, tmp, phase="stir"):
    """Upstream in its own process, waiting for requests: settled (cached) and warmed up to
    stir, or at the fill to settle."""
    fill_path = Path(tmp) / "fill.npy"
    np.save(fill_path, fill)
    state = upstream_state(_machine.CACHE, fill, 700, threads)
    state.parent.mkdir(parents=True, exist_ok=True)
    spec = upstream_spec(col, fill_path, state, [phase], 700, 0, warmup, 1, serve=phase)
    spec_path = Path(tmp) / f"spec{threads}.json"
    spec_path.write_text(json.dumps(spec))
    proc = subprocess.Popen([python, str(HERE / "_upstream.py"), "--spec", str(spec_path)], env=upstream_env(threads),
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    for line in proc.stdout:
        if line.strip() == "READY":
            return proc
    raise RuntimeError(f"upstream at {threads} threads did not start (exit {proc.wait()})")


def upstream_mean_step(up, steps, spins):
    """Has the upstream server run `steps` steps; their mean wall-clock seconds. Each code's
    turn starts once the other's threads are idle (_machine.wait_until_idle); the seconds
    waited for peclet's crew, then for upstream's threads, are appended to `spins`."""
    ours = _machine.wait_until_idle(os.getpid(), skip=threading.get_native_id())
    up.stdin.write(f"{steps}\n")
    up.stdin.flush()
    mean = float(np.mean(json.loads(up.stdout.readline())))
    spins.append((ours, _machine.wait_until_idle(up.pid)))
    return mean


def spin_note(spins):
    """The median waits of a run, for its summary line."""
    ours, theirs = (1e3 * statistics.median(w) for w in zip(*spins))
    return f"waits for idle threads, median: peclet's {ours:.1f} ms, upstream's {theirs:.1f} ms"


def stop_server(up):
    up.stdin.write("\n")
    up.stdin.flush()
    up.wait()


def summary(ours, theirs, ratios, load0, t0) -> dict:
    """One thread count's rounds: each code's median step, the rounds' ratios, the load."""
    med = statistics.median
    return {"peclet_ms": 1e3 * med(ours), "upstream_ms": 1e3 * med(theirs), "ratio_median": med(ratios),
            "ratio_quartiles": [float(np.percentile(ratios, 25)), float(np.percentile(ratios, 75))],
            "rounds": len(ratios), "seconds": round(time.time() - t0, 1), "load": [load0, _machine.load()]}


def write_results(args, pc, per_threads: dict) -> None:
    """benchmarks/results/<hostname>-lockstep-<phase>.json, for render_performance.py."""
    if args.no_write:
        return
    info = {"machine": _machine.machine(), "git": _machine.git_state(), "peclet": pc.version,
            "peclet_simd": pc.simd, "note": args.note, "grains": int(len(pc.fill)), "phase": args.phase,
            "args": {k: v for k, v in vars(args).items() if k != "upstream"}, "threads": per_threads}
    name = f"{info['machine']['hostname']}-lockstep-{args.phase}.json"
    print(f"wrote {_machine.write_json(_machine.RESULTS / name, info)}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--upstream", metavar="PYTHON", required=True,
                    help="interpreter of a venv with peclet-dem + peclet-geom")
    ap.add_argument("--threads", default="1,2", help="thread counts (1,2)")
    ap.add_argument("--rounds", type=int, default=40, help="turns per thread count (40)")
    ap.add_argument("--peclet-steps", type=int, default=20, help="peclet's steps per turn (20)")
    ap.add_argument("--warmup", type=int, default=10, help="untimed stirring steps first (10)")
    ap.add_argument("--phase", choices=("stir", "settle"), default="stir", help="stir (default) or settle")
    ap.add_argument("--settle-steps", type=int, default=700, help="settle: steps from the fill (700)")
    ap.add_argument("--segment", type=int, default=10, help="settle: upstream's steps per round (10)")
    ap.add_argument("--copies", type=int, default=8, help="settle: peclet's simulations per round (8)")
    ap.add_argument("--no-write", action="store_true", help="print only")
    ap.add_argument("--note", default="", help="free text stored in the JSON (e.g. the commit built)")
    args = ap.parse_args(argv)
    for name in ("rounds", "peclet_steps", "settle_steps", "segment", "copies"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be at least 1")
    col = _scene.Column()
    pc = Peclet(col, _machine.CACHE)
    if args.phase == "settle":
        return settle_in_lockstep(args, col, pc)
    ckpt = pc.checkpoint(700)
    if not ckpt.exists():
        sim, _ = pc.settle(2, 700)
        ckpt.parent.mkdir(parents=True, exist_ok=True)
        sim.save_checkpoint(ckpt)
    print(f"stirred column: {len(pc.fill)} grains, {_machine.cpu_model()}, nproc {os.cpu_count()}; "
          f"{args.rounds} rounds of 1 upstream step and {args.peclet_steps} peclet steps")
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for threads in (int(t) for t in args.threads.split(",")):
            up = upstream_server(args.upstream, col, pc.fill, threads, args.warmup, tmp)
            sim = pc.dem.Simulation.load_checkpoint(ckpt)
            sim.set_num_threads(threads)
            _, theta = _scene.stir_steps(sim, pc.w_imp, col, args.warmup)
            ours, theirs, ratios, spins = [], [], [], []
            load0, t0 = _machine.load(), time.time()
            for _ in range(args.rounds):
                u = upstream_mean_step(up, 1, spins)
                secs, theta = _scene.stir_steps(sim, pc.w_imp, col, args.peclet_steps, theta)
                p = float(np.mean(secs))
                ours.append(p)
                theirs.append(u)
                ratios.append(u / p)
            stop_server(up)
            r = results[str(threads)] = summary(ours, theirs, ratios, load0, t0)
            print(f"threads {threads}: peclet {r['peclet_ms']:.2f} ms/step, upstream {r['upstream_ms']:.2f}; "
                  f"upstream / peclet, median of rounds {r['ratio_median']:.1f}x "
                  f"(quartiles {r['ratio_quartiles'][0]:.1f}..{r['ratio_quartiles'][1]:.1f}); "
                  f"{r['seconds']:.0f} s, load {load0[0]} -> {_machine.load()[0]}; {spin_note(spins)}", flush=True)
    write_results(args, pc, results)
    return 0


def settle_in_lockstep(args, col, pc):
    """Both codes settle the fill, the same segment of steps each round (see the docstring)."""
    rounds = (args.settle_steps + args.segment - 1) // args.segment
    print(f"stirred column: {len(pc.fill)} grains, {_machine.cpu_model()}, nproc {os.cpu_count()}; "
          f"settling {rounds * args.segment} steps from the fill, {args.segment} a round: "
          f"upstream once, peclet on {args.copies} identical copies")
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for threads in (int(t) for t in args.threads.split(",")):
            up = upstream_server(args.upstream, col, pc.fill, threads, 0, tmp, phase="settle")
            copies = []
            for _ in range(args.copies):
                sim, _, _ = pc.new()
                _scene.place_grains(sim, pc.fill)
                sim.set_num_threads(threads)
                copies.append(sim)
            theirs, ours, ratios, spins = [], [], [], []  # per round: mean step
            load0, t0 = _machine.load(), time.time()
            for _ in range(rounds):
                u = upstream_mean_step(up, args.segment, spins)
                p = float(np.mean([_scene.time_steps(sim, col.dt, args.segment) for sim in copies]))
                theirs.append(u)
                ours.append(p)
                ratios.append(u / p)
            stop_server(up)
            first = np.asarray(copies[0].get_positions())
            same = all(np.array_equal(first, np.asarray(sim.get_positions())) for sim in copies[1:])
            third = max(1, rounds // 3)
            r = results[str(threads)] = summary(ours, theirs, ratios, load0, t0)
            r["whole_settle_ratio"] = sum(theirs) / sum(ours)
            print(f"threads {threads}: settle {1e3 * float(np.mean(ours)):.2f} ms/step, upstream "
                  f"{1e3 * float(np.mean(theirs)):.2f}; upstream / peclet, whole settle "
                  f"{r['whole_settle_ratio']:.1f}x (first third {sum(theirs[:third]) / sum(ours[:third]):.1f}x, "
                  f"last {sum(theirs[-third:]) / sum(ours[-third:]):.1f}x), median of rounds "
                  f"{r['ratio_median']:.1f}x (quartiles {r['ratio_quartiles'][0]:.1f}..{r['ratio_quartiles'][1]:.1f}); "
                  f"copies {'identical' if same else 'DIFFER'}; {r['seconds']:.0f} s, "
                  f"load {load0[0]} -> {_machine.load()[0]}; {spin_note(spins)}", flush=True)
            if not same:
                return 1
    write_results(args, pc, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
