#!/usr/bin/env python3
"""Benchmark: ms/step of the stirred-column page (22 121 grains), settle and stir, 1 and 2 threads.

    PYTHONPATH=build/dev-bench/stage .venv/bin/python benchmarks/column.py
    ... benchmarks/column.py --upstream /tmp/upstream-venv/bin/python    # side by side
    ... benchmarks/column.py --phases stir --reuse-settled --steps 400    # stir only

The scene is the page's (``_scene.py``): fill, a settle phase of 700 steps, then
stirring with ``set_wall_transform`` and ``set_wall_velocity`` before every step. Each
timed step includes those two calls and the Python loop around ``step(dt)``.

Method. Every repeat of a phase starts from the same state (the fill for settling, the
settled checkpoint for stirring), and the thread counts are interleaved inside each
repeat, so load drifts on a shared machine hit them alike. Because results do not depend
on the thread count, every thread count runs the same trajectory. A stirring window is
preceded by ``--warmup`` untimed stirring steps. Reported: per phase and thread count the
median over repeats of the mean ms/step (spread min..max), the median and 10th percentile
of single steps (the percentile is the least disturbed by other load on a shared machine,
but it flatters the faster code; ratios use the means), the per-stage breakdown from
``stage_times()`` and what is outside the solver (the wall calls and Python).

With ``--upstream PYTHON`` the same scene runs in upstream peclet-dem
(``tools/perf/_upstream.py``, a subprocess per thread count) between two blocks of this
project's repeats, and the ratio upstream / peclet is printed per phase and thread count.

"others" is how many cores other processes kept busy during a repeat (/proc/stat minus this
process and its children): 0 on an idle machine. Results go to
``benchmarks/results/<hostname>-column.json``; the settled state is cached in
``benchmarks/.cache``. Check ``uptime`` first, or pass ``--wait-load 1.5 --wait-quiet 0.3``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent / "tools" / "perf")]
import _machine  # noqa: E402
import _scene  # noqa: E402

TARGETS = {"stir_ms_2t": 5.0, "page_seconds": 120.0, "one_over_two_threads": 1.7}


def _parse_threads(text):
    t = sorted({int(x) for x in text.split(",") if x.strip()})
    if not t or t[0] < 1:
        raise argparse.ArgumentTypeError("--threads takes a list like 1,2")
    return t


def _summary(per_rep_seconds, steps):
    """Median / min / max over repeats of the mean ms per step, and the per-step median."""
    means = np.array([1e3 * np.sum(s) / steps for s in per_rep_seconds])
    pooled = np.concatenate([np.asarray(s) for s in per_rep_seconds]) * 1e3
    return {"ms_per_step": float(np.median(means)), "ms_min": float(means.min()),
            "ms_max": float(means.max()), "ms_step_median": float(np.median(pooled)),
            "ms_step_p10": float(np.percentile(pooled, 10)), "repeats": len(means), "steps": steps}


def _stage_scaling(phase, one, two):
    """Each stage's 1-thread time over its 2-thread time (medians of the repeats), printed
    and returned: 2.00 where two threads halve a stage, less where they fall short."""
    print(f"\nstage by stage, {phase}, ms/step:   1 thread  2 threads  1 / 2")
    rows = sorted(one["stages_ms"].items(), key=lambda kv: -kv[1])
    ratios = {}
    for name, ms in rows + [("solver", one["solver_ms"])]:
        other = two["solver_ms"] if name == "solver" else two["stages_ms"][name]
        ratios[name] = ms / other if other > 0 else None
        print(f"  {name:28s} {ms:8.3f} {other:10.3f}  " + (f"{ratios[name]:6.2f}" if other > 0 else "     -"))
    return ratios


def _stage_summary(per_rep_stages, steps):
    keys = per_rep_stages[0].keys()
    return {k: float(np.median([1e3 * r[k] / steps for r in per_rep_stages])) for k in keys}


class Peclet:
    """This project's side: builds, settles and stirs in this process."""

    def __init__(self, col, cache_dir):
        from peclet import dem
        from peclet.core import geom
        import peclet
        self.dem, self.geom, self.col = dem, geom, col
        self.version = peclet.__version__
        self.simd = getattr(peclet, "simd", "not reported")  # builds before abc71e4
        self.module = str(Path(peclet.__file__).resolve().parent)
        self.max_threads = peclet.max_threads()
        sim, _, self.w_imp = self.new()
        self.fill = _scene.column_fill(sim, self.w_imp, col)
        key = hashlib.sha256(json.dumps(asdict(col), sort_keys=True, default=list).encode()
                             + self.fill.tobytes()).hexdigest()[:12]
        self.key = key
        self.cache_dir = cache_dir

    def new(self):
        return _scene.build_column(self.dem.Simulation, self.geom.SceneBuilder, self.col)

    def checkpoint(self, settle_steps):
        return self.cache_dir / f"column-{self.key}-settled{settle_steps}.ckpt"

    def settle(self, threads, steps):
        sim, _, _ = self.new()
        _scene.place_grains(sim, self.fill)
        sim.set_num_threads(threads)
        sim.reset_stage_times()
        secs = _scene.time_steps(sim, self.col.dt, steps)
        return sim, {"seconds": secs.tolist(), "stages": sim.stage_times(), "stats": sim.stats(),
                     "max_overlap": sim.max_overlap()}

    def stir(self, threads, ckpt, warmup, steps):
        sim = self.dem.Simulation.load_checkpoint(ckpt)
        sim.set_num_threads(threads)
        _, theta = _scene.stir_steps(sim, self.w_imp, self.col, warmup)
        sim.reset_stage_times()
        secs, _ = _scene.stir_steps(sim, self.w_imp, self.col, steps, theta)
        return {"seconds": secs.tolist(), "stages": sim.stage_times(), "stats": sim.stats(),
                "max_overlap": sim.max_overlap()}


def run_peclet_block(pc, args, raw, label):
    """One block of repeats of every requested phase, thread counts interleaved."""
    ckpt = pc.checkpoint(args.settle_steps)
    need_settle = "settle" in args.phases or not (args.reuse_settled and ckpt.exists())
    if need_settle:
        reps = args.repeats if "settle" in args.phases else 1
        for rep in range(reps):
            for t in args.threads:
                with _machine.OtherLoad() as other:
                    sim, r = pc.settle(t, args.settle_steps)
                r["load"], r["other_cores"] = _machine.load(), other.cores
                if "settle" in args.phases:
                    raw["settle"].setdefault(str(t), []).append(r)
                if not ckpt.exists() or (rep == 0 and t == args.threads[0] and not args.reuse_settled):
                    ckpt.parent.mkdir(parents=True, exist_ok=True)
                    sim.save_checkpoint(ckpt)
                print(f"  [{label}] settle rep {rep + 1}/{reps} threads {t}: "
                      f"{1e3 * np.mean(r['seconds']):.2f} ms/step  load {r['load'][0]}  "
                      f"others {other.cores:.2f} cores", flush=True)
                del sim
    if "stir" in args.phases:
        for rep in range(args.repeats):
            for t in args.threads:
                with _machine.OtherLoad() as other:
                    r = pc.stir(t, ckpt, args.warmup, args.steps)
                r["load"], r["other_cores"] = _machine.load(), other.cores
                raw["stir"].setdefault(str(t), []).append(r)
                print(f"  [{label}] stir   rep {rep + 1}/{args.repeats} threads {t}: "
                      f"{1e3 * np.mean(r['seconds']):.2f} ms/step  load {r['load'][0]}  "
                      f"others {other.cores:.2f} cores", flush=True)


def upstream_state(cache_dir, fill, settle_steps, threads):
    """Where upstream's settled column is cached (it has no checkpoint: tools/perf/_upstream.py)."""
    return cache_dir / (f"upstream-column-{hashlib.sha256(fill.tobytes()).hexdigest()[:12]}"
                        f"-settled{settle_steps}-{threads}t.npz")


def upstream_spec(col, fill_path, state, phases, settle_steps, steps, warmup, repeats, **extra):
    """The JSON spec tools/perf/_upstream.py reads."""
    return {"column": json.loads(json.dumps(asdict(col), default=list)), "fill": str(fill_path),
            "phases": phases, "settle_steps": settle_steps, "steps": steps, "warmup": warmup,
            "repeats": repeats, "settled_state": str(state), **extra}


def upstream_env(threads):
    """Upstream's environment: its thread count, and its own site-packages only."""
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), OMP_PROC_BIND="false")
    env.pop("PYTHONPATH", None)
    return env


def run_upstream(args, col, fill, cache_dir):
    """Upstream, one subprocess per thread count; returns {phase: {threads: [rep, ...]}}."""
    out = {"settle": {}, "stir": {}, "versions": {}, "load": {}, "other_cores": {}}
    adapter = HERE.parent / "tools" / "perf" / "_upstream.py"
    with tempfile.TemporaryDirectory() as tmp:
        fill_path = Path(tmp) / "fill.npy"
        np.save(fill_path, fill)
        for t in args.threads:
            state = upstream_state(cache_dir, fill, args.settle_steps, t)
            state.parent.mkdir(parents=True, exist_ok=True)
            if not args.reuse_settled and "settle" in args.phases and state.exists():
                state.unlink()
            spec = upstream_spec(col, fill_path, state, args.phases, args.settle_steps, args.steps,
                                 args.warmup, args.upstream_repeats)
            spec_path = Path(tmp) / f"spec{t}.json"
            spec_path.write_text(json.dumps(spec))
            env = upstream_env(t)
            load0 = _machine.load()
            t0 = time.time()
            with _machine.OtherLoad() as other:
                proc = subprocess.run([args.upstream, str(adapter), "--spec", str(spec_path)], env=env,
                                      capture_output=True, text=True)
            out["other_cores"][str(t)] = other.cores
            line = [x for x in proc.stdout.splitlines() if x.startswith("RESULT ")]
            if proc.returncode or not line:
                sys.stderr.write(proc.stdout[-4000:] + proc.stderr[-4000:])
                raise RuntimeError(f"upstream run at {t} threads failed (exit {proc.returncode})")
            res = json.loads(line[-1][len("RESULT "):])
            out["versions"] = res["versions"]
            out["load"][str(t)] = [load0, _machine.load()]
            for phase in ("settle", "stir"):
                if res[phase]:
                    out[phase][str(t)] = res[phase]
            print(f"  [upstream] {t} thread(s) done in {time.time() - t0:.0f} s  "
                  f"load {load0[0]} -> {_machine.load()[0]}  others {other.cores:.2f} cores", flush=True)
    return out


def _fmt(x, w=8, p=2):
    return f"{x:{w}.{p}f}" if x is not None else " " * (w - 1) + "-"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--steps", type=int, default=200, help="timed stirring steps per repeat (200)")
    ap.add_argument("--settle-steps", type=int, default=700, help="settling steps, all timed (700)")
    ap.add_argument("--warmup", type=int, default=10, help="untimed stirring steps before the window (10)")
    ap.add_argument("--repeats", type=int, default=3, help="repeats per phase and thread count (3)")
    ap.add_argument("--threads", type=_parse_threads, default=[1, 2], help="thread counts (1,2)")
    ap.add_argument("--phases", default="settle,stir", help="settle,stir (default both)")
    ap.add_argument("--reuse-settled", action="store_true",
                    help="stir from the settled state cached in benchmarks/.cache if there is one")
    ap.add_argument("--upstream", metavar="PYTHON", help="interpreter of a venv with peclet-dem + peclet-geom")
    ap.add_argument("--upstream-repeats", type=int, default=1, help="repeats for upstream (1)")
    ap.add_argument("--widen", type=float, default=1.0, help="radial scale of the column (tests: 0.3)")
    ap.add_argument("--fill-top", type=float, default=None, help="top of the fill lattice (page: 11)")
    ap.add_argument("--wait-load", type=float, default=None, metavar="L",
                    help="wait until the 1-minute load average is below L before measuring")
    ap.add_argument("--wait-quiet", type=float, default=None, metavar="C",
                    help="also wait until other processes use fewer than C cores (10 s sample)")
    ap.add_argument("--out", type=Path, default=None, help="result JSON (default results/<host>-column.json)")
    ap.add_argument("--no-write", action="store_true", help="print only")
    ap.add_argument("--note", default="", help="free text stored in the JSON (e.g. the commit built)")
    args = ap.parse_args(argv)
    args.phases = [p.strip() for p in args.phases.split(",") if p.strip()]
    if not set(args.phases) <= {"settle", "stir"} or not args.phases:
        ap.error("--phases takes settle, stir or both")

    col = _scene.Column()
    if args.widen != 1.0:
        col = col.widened(args.widen)
    if args.fill_top is not None:
        from dataclasses import replace
        col = replace(col, fill_top=args.fill_top)
    page = args.widen == 1.0 and args.fill_top is None

    pc = Peclet(col, _machine.CACHE)
    if max(args.threads) > pc.max_threads:
        print(f"note: {max(args.threads)} threads asked, {pc.max_threads} available", flush=True)
    info = {"machine": _machine.machine(), "git": _machine.git_state(), "peclet": pc.version,
            "peclet_simd": pc.simd, "peclet_module": pc.module, "note": args.note,
            "grains": int(len(pc.fill)), "page_scene": page, "column": asdict(col),
            "args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}}
    print(f"stirred column: {len(pc.fill)} grains, threads {args.threads}, phases {args.phases}, "
          f"{args.repeats} repeats; {info['machine']['cpu_model']}, nproc {info['machine']['nproc']}",
          flush=True)
    _machine.wait_for_load(args.wait_load, quiet=args.wait_quiet)
    info["load_start"] = _machine.load()
    print(f"load average at start: {info['load_start']}", flush=True)

    raw = {"settle": {}, "stir": {}}
    t_start = time.time()
    run_peclet_block(pc, args, raw, "peclet")
    up = None
    if args.upstream:
        up = run_upstream(args, col, pc.fill, _machine.CACHE)
        run_peclet_block(pc, args, raw, "peclet, after upstream")
    info["load_end"] = _machine.load()
    info["wall_seconds"] = round(time.time() - t_start, 1)

    steps_of = {"settle": args.settle_steps, "stir": args.steps}
    summary = {}
    for phase in args.phases:
        for t in args.threads:
            reps = raw[phase].get(str(t), [])
            if not reps:
                continue
            s = _summary([r["seconds"] for r in reps], steps_of[phase])
            s["stages_ms"] = _stage_summary([r["stages"] for r in reps], steps_of[phase])
            s["solver_ms"] = sum(s["stages_ms"].values())
            s["outside_solver_ms"] = s["ms_per_step"] - s["solver_ms"]
            s["stats"] = reps[-1]["stats"]
            s["max_overlap"] = reps[-1]["max_overlap"]
            s["other_cores"] = float(np.median([r.get("other_cores", np.nan) for r in reps]))
            if up and up[phase].get(str(t)):
                u = _summary([r["seconds"] for r in up[phase][str(t)]], steps_of[phase])
                u["other_cores"] = up["other_cores"].get(str(t))
                s["upstream"] = u
                s["upstream_over_peclet"] = u["ms_per_step"] / s["ms_per_step"]
            summary[f"{phase}/{t}"] = s

    # ---- the table ----------------------------------------------------------------------
    print()
    print(f"{len(pc.fill)} grains, load {info['load_start']} -> {info['load_end']} "
          f"(1, 5, 15 min), {info['machine']['nproc']} cores")
    hdr = "phase   threads   peclet ms/step  (min..max)    per-step median  p10   others"
    if up:
        hdr += "   upstream ms/step (others)  upstream/peclet"
    print(hdr)
    for key, s in summary.items():
        phase, t = key.split("/")
        row = (f"{phase:7s} {t:>7s}   {_fmt(s['ms_per_step'], 10)}  ({s['ms_min']:.2f}..{s['ms_max']:.2f})"
               f"   {_fmt(s['ms_step_median'], 10)} {_fmt(s['ms_step_p10'], 7)}  {s['other_cores']:5.2f}")
        if up:
            u = s.get("upstream")
            row += (f"   {_fmt(u and u['ms_per_step'], 14)} ({(u or {}).get('other_cores') or 0:4.2f})  "
                    f"{_fmt(s.get('upstream_over_peclet'), 8, 1)}x")
        print(row)
    derived = {}
    for phase in args.phases:
        a, b = summary.get(f"{phase}/1"), summary.get(f"{phase}/2")
        if a and b:
            derived[f"{phase}_1t_over_2t"] = a["ms_per_step"] / b["ms_per_step"]
            print(f"{phase}: 1 thread / 2 threads = {derived[f'{phase}_1t_over_2t']:.2f}")
    tmax = str(max(args.threads))
    if page and f"settle/{tmax}" in summary and f"stir/{tmax}" in summary:
        n_settle, n_stir = col.page_steps
        est = 1e-3 * (n_settle * summary[f"settle/{tmax}"]["ms_per_step"]
                      + n_stir * summary[f"stir/{tmax}"]["ms_per_step"])
        derived["page_steps_seconds"] = est
        print(f"the page's {n_settle} + {n_stir} steps at {tmax} threads: {est:.0f} s of stepping "
              "(without the page's sampling, figures and determinism check)")
    for key, s in summary.items():
        print(f"\nwhere the time goes, {key.replace('/', ', ')} thread(s), ms/step "
              f"(solver {s['solver_ms']:.2f}, outside it {s['outside_solver_ms']:.2f}):")
        tot = max(s["ms_per_step"], 1e-12)
        for name, ms in sorted(s["stages_ms"].items(), key=lambda kv: -kv[1]):
            print(f"  {name:18s} {ms:8.3f}  {100 * ms / tot:5.1f} %")
        print(f"  {'(wall calls, Python)':18s} {s['outside_solver_ms']:8.3f}  "
              f"{100 * s['outside_solver_ms'] / tot:5.1f} %")
    for phase in args.phases:
        one, two = summary.get(f"{phase}/1"), summary.get(f"{phase}/2")
        if one and two:
            derived[f"{phase}_stage_1t_over_2t"] = _stage_scaling(phase, one, two)
    if page:
        checks = []
        s2 = summary.get("stir/2")
        if s2:
            checks.append(("stirring <= 5 ms/step at 2 threads", s2["ms_per_step"] <= TARGETS["stir_ms_2t"]))
            if "upstream_over_peclet" in s2:
                checks.append(("stirring >= 29x upstream at 2 threads", s2["upstream_over_peclet"] >= 29))
        if "stir_1t_over_2t" in derived:
            checks.append(("1 thread <= 1.7x 2 threads (stir)", derived["stir_1t_over_2t"] <= 1.7))
        if "page_steps_seconds" in derived:
            checks.append(("page stepping < 2 min", derived["page_steps_seconds"] < TARGETS["page_seconds"]))
        print()
        for text, ok in checks:
            print(f"  {'met    ' if ok else 'NOT met'}  {text}")
        derived["targets"] = {text: bool(ok) for text, ok in checks}

    if not args.no_write:
        out = args.out or _machine.RESULTS / f"{info['machine']['hostname']}-column.json"
        payload = {**info, "summary": summary, "derived": derived,
                   "upstream": ({"versions": up["versions"], "load": up["load"]} if up else None),
                   "raw": {ph: {t: [{k: v for k, v in r.items() if k != "seconds"}
                                    | {"ms_per_step": 1e3 * float(np.mean(r["seconds"]))} for r in reps]
                                for t, reps in raw[ph].items()} for ph in raw}}
        print(f"\nwrote {_machine.write_json(out, payload)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
