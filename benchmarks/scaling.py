#!/usr/bin/env python3
"""Benchmark: cost and memory per grain from 10^3 to 10^6 grains, periodic bed and column.

    PYTHONPATH=build/dev-bench/stage .venv/bin/python benchmarks/scaling.py
    ... benchmarks/scaling.py --big              # adds 10^6 grains
    ... benchmarks/scaling.py --threads 1,2 --scenes bed --sizes 1e3,1e4,1e5

Two scenes (``_scene.py``):

* ``bed``: N grains on a jittered lattice 16 layers deep, periodic in x and z, on a flat
  analytic floor; the square footprint grows with N. It settles under gravity for
  ``--settle`` steps, then ``step(dt)`` is timed on the settled random packing.
* ``column``: the page's stirred column widened (column and impeller radius times f,
  angular speed over f so the tip speed stays 24, bed depth unchanged), so N grows as f²;
  it settles, then the stirring loop (both wall controls every step) is timed.

Every (scene, size, threads) point runs in a fresh child process, so its memory is its
own: ``rss_delta`` is VmRSS after the timed steps minus VmRSS just before the Simulation
was created (the fill array already allocated), ``peak_delta`` the same for VmHWM, which
is reset at that moment. The Simulation is created with capacity = N. Per grain: each
point's delta / N, and the slope of delta against N (the marginal cost of a grain,
free of fixed overheads). Cost: ms/step and ns per grain-step (ms/step * 1e6 / N).

Results: ``benchmarks/results/<hostname>-scaling.json``, rendered into docs/performance.md
by tools/perf/render_performance.py.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent / "tools" / "perf")]
import _machine  # noqa: E402
import _scene  # noqa: E402

DEFAULT_SIZES = [1_000, 3_000, 10_000, 30_000, 100_000, 300_000]
BIG = 1_000_000
N_PAGE = 22121          # grains of the page's column at widen = 1


def timed_steps_for(n):
    """Enough timed steps for ~3e6 grain-steps, at least 30 and at most 1000."""
    return int(min(1000, max(30, 3e6 / n)))


# ----------------------------------------------------------------------------------------
# the child: one (scene, size, threads) point
# ----------------------------------------------------------------------------------------

def child(spec):
    from peclet import dem
    from peclet.core import geom
    scene, n, threads = spec["scene"], spec["n"], spec["threads"]
    if scene == "bed":
        bed = _scene.PeriodicBed(n=n)
        pts = _scene.bed_fill(bed)
        dt = bed.dt
    else:
        # widen until the fill holds about n grains (the shaft and hub do not scale, so
        # N is not exactly proportional to f^2 for small columns)
        f = float(np.sqrt(n / N_PAGE))
        for _ in range(4):
            col = _scene.Column().widened(f)
            probe, _, w_imp = _scene.build_column(dem.Simulation, geom.SceneBuilder, replace(col, capacity=1))
            pts = _scene.column_fill(probe, w_imp, col)
            del probe
            if abs(len(pts) / n - 1.0) < 0.03:
                break
            f *= float(np.sqrt(n / len(pts)))
        col = replace(col, capacity=len(pts))
        dt = col.dt
    gc.collect()
    rss0 = _machine.rss_kib("VmRSS")
    hwm_reset = _machine.reset_peak_rss()
    t_build = time.perf_counter()
    if scene == "bed":
        sim, _ = _scene.build_bed(dem.Simulation, geom.SceneBuilder, replace(bed, n=len(pts)))
    else:
        sim, _, w_imp = _scene.build_column(dem.Simulation, geom.SceneBuilder, col)
    _scene.place_grains(sim, pts)
    sim.set_num_threads(threads)
    rss_placed = _machine.rss_kib("VmRSS")
    settle = _scene.time_steps(sim, dt, spec["settle"])
    t_build = time.perf_counter() - t_build
    sim.reset_stage_times()
    if scene == "bed":
        timed = _scene.time_steps(sim, dt, spec["steps"])
    else:
        _, theta = _scene.stir_steps(sim, w_imp, col, 10)
        sim.reset_stage_times()
        timed, _ = _scene.stir_steps(sim, w_imp, col, spec["steps"], theta)
    st = sim.stage_times()
    rss1 = _machine.rss_kib("VmRSS")
    hwm = _machine.rss_kib("VmHWM")
    stats = sim.stats()
    n_real = int(sim.num_particles)
    ms = 1e3 * float(np.mean(timed))
    return {
        "scene": scene, "n": n_real, "threads": threads, "capacity": int(sim.capacity),
        "settle_steps": spec["settle"], "settle_ms_per_step": 1e3 * float(np.mean(settle)),
        "steps": spec["steps"], "ms_per_step": ms, "ms_step_median": 1e3 * float(np.median(timed)),
        "ns_per_grain_step": ms * 1e6 / n_real,
        "stages_ms": {k: 1e3 * v / spec["steps"] for k, v in st.items()},
        "rss_before_kib": rss0, "rss_placed_delta_kib": rss_placed - rss0,
        "rss_delta_kib": rss1 - rss0, "peak_delta_kib": (hwm - rss0) if hwm_reset else None,
        "bytes_per_grain": 1024.0 * (rss1 - rss0) / n_real,
        "peak_bytes_per_grain": (1024.0 * (hwm - rss0) / n_real) if hwm_reset else None,
        "contacts_per_grain": (stats.get("particle_contacts", 0) + stats.get("wall_contacts", 0)) / n_real,
        "stats": stats, "max_overlap": sim.max_overlap(), "load": _machine.load(),
        "build_and_settle_seconds": t_build,
    }


# ----------------------------------------------------------------------------------------
# the parent
# ----------------------------------------------------------------------------------------

def _sizes(text):
    return [int(float(x)) for x in text.split(",") if x.strip()]


def _slope(points):
    """Least-squares bytes per grain of rss delta against N over the given points."""
    if len(points) < 2:
        return None
    n = np.array([p["n"] for p in points], float)
    m = np.array([1024.0 * p["rss_delta_kib"] for p in points], float)
    return float(np.polyfit(n, m, 1)[0])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--sizes", type=_sizes, default=None, help="grain counts, e.g. 1e3,1e4,1e5")
    ap.add_argument("--big", action="store_true", help="add 10^6 grains")
    ap.add_argument("--threads", default="2", help="thread counts, e.g. 1,2 (default 2)")
    ap.add_argument("--scenes", default="bed,column", help="bed, column or both")
    ap.add_argument("--settle", type=int, default=200, help="untimed-for-cost settling steps (200)")
    ap.add_argument("--steps", type=int, default=None, help="timed steps (default ~3e6 grain-steps)")
    ap.add_argument("--wait-load", type=float, default=None, metavar="L")
    ap.add_argument("--wait-quiet", type=float, default=None, metavar="C",
                    help="also wait until other processes use fewer than C cores (10 s sample)")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument("--note", default="", help="free text stored in the JSON (e.g. the commit built)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print("RESULT " + json.dumps(child(json.loads(args.child))), flush=True)
        return 0

    sizes = args.sizes or list(DEFAULT_SIZES)
    if args.big and BIG not in sizes:
        sizes.append(BIG)
    threads = [int(t) for t in args.threads.split(",") if t.strip()]
    scenes = [s.strip() for s in args.scenes.split(",") if s.strip()]
    if not set(scenes) <= {"bed", "column"}:
        ap.error("--scenes takes bed, column or both")
    import peclet
    info = {"machine": _machine.machine(), "git": _machine.git_state(), "note": args.note,
            "peclet_simd": peclet.simd, "peclet_module": str(Path(peclet.__file__).resolve().parent), "args": {
        k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items() if k not in ("child", "note")}}
    _machine.wait_for_load(args.wait_load, quiet=args.wait_quiet)
    info["load_start"] = _machine.load()
    print(f"scaling sweep: scenes {scenes}, sizes {sizes}, threads {threads}; "
          f"{info['machine']['cpu_model']}, nproc {info['machine']['nproc']}, load {info['load_start']}",
          flush=True)
    points = []
    t0 = time.time()
    for scene in scenes:
        for n in sizes:
            for t in threads:
                spec = {"scene": scene, "n": n, "threads": t, "settle": args.settle,
                        "steps": args.steps or timed_steps_for(n)}
                env = dict(os.environ, OMP_NUM_THREADS=str(t))
                with _machine.OtherLoad() as other:
                    proc = subprocess.run([sys.executable, __file__, "--child", json.dumps(spec)],
                                          env=env, capture_output=True, text=True)
                line = [x for x in proc.stdout.splitlines() if x.startswith("RESULT ")]
                if proc.returncode or not line:
                    sys.stderr.write(proc.stdout[-3000:] + proc.stderr[-3000:])
                    print(f"  {scene} N={n} threads={t}: FAILED (exit {proc.returncode})", flush=True)
                    continue
                p = json.loads(line[-1][len("RESULT "):])
                p["other_cores"] = other.cores
                points.append(p)
                peak = p["peak_bytes_per_grain"]
                print(f"  {scene:6s} N={p['n']:>8d} t={t}  {p['ms_per_step']:9.2f} ms/step  "
                      f"{p['ns_per_grain_step']:7.0f} ns/grain-step  {p['bytes_per_grain']:6.0f} B/grain "
                      f"(peak {peak if peak is None else round(peak)})  load {p['load'][0]}  others {other.cores:.2f} cores",
                      flush=True)
    info["load_end"] = _machine.load()
    info["wall_seconds"] = round(time.time() - t0, 1)

    summary = {}
    print(f"\nload {info['load_start']} -> {info['load_end']}, {info['wall_seconds']:.0f} s")
    print("scene    threads        N   ms/step   ns/grain-step   B/grain (RSS)   B/grain (peak)  contacts/grain  others")
    for scene in scenes:
        for t in threads:
            pts = sorted((p for p in points if p["scene"] == scene and p["threads"] == t), key=lambda p: p["n"])
            for p in pts:
                pk = p["peak_bytes_per_grain"]
                print(f"{scene:8s} {t:7d} {p['n']:8d} {p['ms_per_step']:9.2f} {p['ns_per_grain_step']:15.0f}"
                      f" {p['bytes_per_grain']:15.0f} {('%.0f' % pk) if pk is not None else '-':>16s}"
                      f" {p['contacts_per_grain']:15.2f} {p['other_cores']:7.2f}")
            if not pts:
                continue
            big = [p for p in pts if p["n"] >= 10_000]
            ns = [p["ns_per_grain_step"] for p in big] or [pts[-1]["ns_per_grain_step"]]
            s = {"ns_per_grain_step_min": min(ns), "ns_per_grain_step_max": max(ns),
                 "flatness_max_over_min_n_ge_1e4": max(ns) / min(ns),
                 "bytes_per_grain_largest": pts[-1]["bytes_per_grain"],
                 "bytes_per_grain_slope": _slope(pts[-3:]),
                 "peak_bytes_per_grain_largest": pts[-1]["peak_bytes_per_grain"]}
            summary[f"{scene}/{t}"] = s
            print(f"  {scene}, {t} thread(s): ns/grain-step {s['ns_per_grain_step_min']:.0f}..."
                  f"{s['ns_per_grain_step_max']:.0f} for N >= 1e4 (max/min {s['flatness_max_over_min_n_ge_1e4']:.2f});"
                  f" memory {s['bytes_per_grain_largest']:.0f} B/grain at N = {pts[-1]['n']},"
                  f" marginal {s['bytes_per_grain_slope'] or float('nan'):.0f} B/grain")
    if not args.no_write:
        out = args.out or _machine.RESULTS / f"{info['machine']['hostname']}-scaling.json"
        print(f"\nwrote {_machine.write_json(out, {**info, 'summary': summary, 'points': points})}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
