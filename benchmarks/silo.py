#!/usr/bin/env python3
"""Benchmark: a flat-bottomed silo discharging, cost per simulated second and flow rate.

    .venv/bin/python benchmarks/silo.py                      # the issue's silo, orifices 4-7 d
    .venv/bin/python benchmarks/silo.py --small              # a quick run (3 000 grains)
    .venv/bin/python benchmarks/silo.py --peer liggghts      # the same silo in LIGGGHTS beside it
    .venv/bin/python benchmarks/silo.py --orifices 5 --seeds 1,2,3 --discharge 2.0

What users pay for is simulated seconds per CPU hour on their own problem, so this
benchmark reports, per orifice, the CPU and wall seconds per simulated second of
discharge, the CPU microseconds per grain-step, the stage table (``stage_times()``,
per step, over the discharge) and the discharge rate with its scatter.

The scene (issue 35): 20 000 grains of diameter d = 2 mm, density 2500 kg/m^3, in a
cylindrical silo of diameter 24 d with a flat floor plate 0.5 d thick holding a central
circular orifice of 4-7 d (``peclet.builders.hopper``: a tube, the plate with its hole and
a collecting bin, all exact primitives), friction 0.5 and restitution 0.5 for grains and
walls, g = 9.81 m/s^2, SI units. A jittered cubic lattice (``builders.lattice_fill``,
the lowest N sites of a lattice 1.05 d apart) is settled once per seed on the closed
floor (a plug wall under the orifice), and that settled packing is the start of every
discharge, in peclet and in the peer code alike. Each discharge relaxes the packing for
``--relax`` with the plug in place (LIGGGHTS needs it to load its Hertz springs; peclet
does the same so both codes time the same thing), moves the plug away and discharges
for ``--discharge`` seconds. Grains that fall 4 d below the plate are removed
(``remove_grains``) and counted: the silo drains. The rate is the slope of the
discharged mass against time after ``--transient``; its scatter is that of the slopes
in ``--windows`` equal windows (and over seeds when several are given).

peclet runs at dt = 1.4e-4 s (the step issue 35 measured), LIGGGHTS at 2e-5 s, 16 % of
the Rayleigh time of E = 5e6 Pa, nu = 0.3 (printed). CPU seconds are the process's (all
threads); "others" is how many cores other processes kept busy meanwhile, beside the
load average: timings on a shared machine are not claims.

Results: benchmarks/results/silo-peclet[-small][-TAG].json and, with ``--peer liggghts``,
silo-liggghts[...].json and the ratio table silo-ratio[...].json
(``peers/silo_liggghts.py``). The settled packings are cached in benchmarks/.cache.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent / "tools" / "perf")]
import _machine  # noqa: E402

RESULTS = HERE / "results"
CACHE = HERE / ".cache"


@dataclass(frozen=True)
class Silo:
    grains: int = 20000
    d: float = 2e-3                     # grain diameter (m)
    diameter_d: float = 24.0            # silo diameter in d
    orifices_d: tuple = (4.0, 5.0, 6.0, 7.0)
    plate_d: float = 0.5                # floor plate thickness in d
    friction: float = 0.5
    restitution: float = 0.5
    rolling_friction: float = 0.0
    density: float = 2500.0             # kg/m^3
    gravity: float = 9.81
    dt: float = 1.4e-4                  # peclet's step (s)
    iterations: tuple = (4, 4)
    youngs: float = 5e6                 # the peer's contact model (Pa)
    poisson: float = 0.3
    peer_dt: float = 2e-5
    settle: float = 0.5                 # s, once per seed, closed floor
    relax: float = 0.05                 # s, before each discharge, closed floor
    discharge: float = 1.0              # s
    transient: float = 0.2              # s of the discharge not used for the rate
    windows: int = 4
    sample: float = 0.01                # s between counts of the discharged mass
    spacing_d: float = 1.05             # lattice spacing in d
    jitter_d: float = 0.01              # lattice jitter (uniform, +-) in d

    @property
    def radius(self):
        return 0.5 * self.d

    @property
    def silo_radius(self):
        return 0.5 * self.diameter_d * self.d

    @property
    def plate(self):
        return self.plate_d * self.d

    @property
    def grain_mass(self):
        return self.density * math.pi / 6.0 * self.d ** 3

    @property
    def remove_below(self):
        """Grains below this height (the plate's top is y = 0) have left the silo."""
        return -self.plate - 4.0 * self.d

    @property
    def fill_height(self):
        layer = math.pi * (self.silo_radius - 0.6 * self.d) ** 2 / (self.spacing_d * self.d) ** 2
        return (self.grains / layer + 3.0) * self.spacing_d * self.d

    @property
    def height(self):
        return self.fill_height + 4.0 * self.d


SMALL = Silo(grains=3000, diameter_d=12.0, orifices_d=(4.0, 6.0), settle=0.4, discharge=0.6, transient=0.15,
             windows=3)


# ----------------------------------------------------------------------------------------
# peclet
# ----------------------------------------------------------------------------------------

def build(s: Silo, orifice_d: float, threads: int | None):
    """(sim, silo wall, plug wall) with no grains."""
    from peclet import builders, dem
    from peclet.core import geom
    R, t, d = s.silo_radius, s.plate, s.d
    bin_h = 8.0 * d
    sim = dem.Simulation(2 * s.grains)    # room for the lattice before its lowest N sites are kept
    if threads:
        sim.set_num_threads(threads)
    pad = 3.0 * d
    sim.set_domain((-R - d - pad, -t - bin_h - d - pad, -R - d - pad), (R + d + pad, s.height + pad, R + d + pad))
    sim.enable_periodicity(False, False, False)
    sim.set_gravity(0.0, -s.gravity, 0.0)
    sim.set_sphere_shape(s.radius)
    sim.set_global_scale(1.0)
    sim.set_material_params(s.restitution, 0.0, s.friction)
    sim.set_rolling_friction(s.rolling_friction)
    sim.set_solver_iterations(*s.iterations)
    tree = builders.hopper(R, s.height, 0.5 * orifice_d * d, wall_thickness=d, floor_thickness=t,
                           bin_height=bin_h)
    w_silo = tree.add_to(sim, restitution=s.restitution, friction=s.friction)
    b = geom.SceneBuilder()
    root = b.add_leaf("cylinder", [0.5 * orifice_d * d + d, 0.5 * t], translation=[0.0, -0.5 * t, 0.0])
    ni, nr, _, _ = b.encode()
    w_plug = sim.add_analytic_wall(np.asarray(ni, np.int32), np.asarray(nr, np.float32), root, False,
                                   s.restitution, s.friction)
    return sim, w_silo, w_plug


def settled_packing(s: Silo, seed: int, threads: int | None, quiet=False) -> np.ndarray:
    """The lattice settled on the closed floor (float32 (N, 3)), cached per scene and seed."""
    from peclet import builders
    key = hashlib.sha256(json.dumps([asdict(s)[k] for k in ("grains", "d", "diameter_d", "plate_d", "friction",
                                                            "restitution", "rolling_friction", "density", "dt",
                                                            "iterations", "settle", "spacing_d", "jitter_d")]
                                    + [seed], default=list).encode()).hexdigest()[:12]
    path = CACHE / f"silo-{key}-seed{seed}.npy"
    if path.exists():
        return np.load(path)
    sim, w_silo, w_plug = build(s, min(s.orifices_d), threads)
    R, d = s.silo_radius, s.d
    lo = (-R + 0.6 * d, 0.6 * d, -R + 0.6 * d)
    hi = (R - 0.6 * d, s.fill_height, R - 0.6 * d)
    pts = builders.lattice_fill(sim, None, lo, hi, radius=s.radius, spacing=s.spacing_d * d,
                                jitter=s.jitter_d * d, seed=seed, set_positions=False,
                                region=lambda p: np.hypot(p[:, 0], p[:, 2]) < R - 0.6 * d)
    if len(pts) < s.grains:
        raise RuntimeError(f"the lattice holds {len(pts)} grains, fewer than {s.grains}")
    pts = pts[np.argsort(pts[:, 1], kind="stable")[:s.grains]]
    sim.set_positions(np.ascontiguousarray(pts))
    sim.set_density(s.density)
    n = int(round(s.settle / s.dt))
    t0 = time.time()
    sim.run(n, s.dt)
    v = np.asarray(sim.get_velocities(), float)
    if not quiet:
        print(f"  settled {s.grains} grains, seed {seed}: {n} steps in {time.time() - t0:.0f} s, fastest grain "
              f"{np.linalg.norm(v, axis=1).max():.2e} m/s, max overlap {sim.max_overlap() / s.radius:.1e} r",
              flush=True)
    out = np.ascontiguousarray(np.asarray(sim.get_positions(), np.float32))
    path.parent.mkdir(parents=True, exist_ok=True)
    np.save(path, out)
    return out


def discharge_peclet(s: Silo, orifice_d: float, packing: np.ndarray, threads: int | None) -> dict:
    """Relax, open, discharge: the discharged mass over time, and what it cost."""
    sim, w_silo, w_plug = build(s, orifice_d, threads)
    sim.set_positions(packing)
    sim.set_density(s.density)
    sim.run(int(round(s.relax / s.dt)), s.dt)
    sim.set_wall_transform(w_plug, (0.0, -1.0e3, 0.0), (0.0, 0.0, 0.0, 1.0))   # open
    every = max(1, int(round(s.sample / s.dt)))
    chunks = int(math.ceil(s.discharge / (every * s.dt) - 1e-9))
    times, out = [0.0], [0]
    grain_steps, gone = 0, 0
    sim.reset_stage_times()
    with _machine.OtherLoad() as other:
        load0 = _machine.load()
        cpu0, t0 = time.process_time(), time.perf_counter()
        for k in range(chunks):
            grain_steps += sim.num_particles * every
            sim.run(every, s.dt)
            y = np.asarray(sim.get_positions())[:, 1]
            idx = np.flatnonzero(y < s.remove_below)
            if len(idx):
                sim.remove_grains(idx)
                gone += len(idx)
            times.append((k + 1) * every * s.dt)
            out.append(gone)
        cpu, wall = time.process_time() - cpu0, time.perf_counter() - t0
    steps = chunks * every
    stages = sim.stage_times()
    sim_seconds = steps * s.dt
    return {"code": "peclet", "orifice_d": orifice_d, "dt": s.dt, "steps": steps, "simulated_seconds": sim_seconds,
            "threads": sim.num_threads, "cpu_seconds": cpu, "wall_seconds": wall,
            "cpu_per_simulated_second": cpu / sim_seconds, "wall_per_simulated_second": wall / sim_seconds,
            "grain_steps": grain_steps, "cpu_us_per_grain_step": 1e6 * cpu / grain_steps,
            "wall_us_per_grain_step": 1e6 * wall / grain_steps,
            "stages_ms_per_step": {k: 1e3 * v / steps for k, v in sorted(stages.items(), key=lambda kv: -kv[1])},
            "outside_solver_ms_per_step": 1e3 * (wall - sum(stages.values())) / steps,
            "times": times, "grains_out": out, "load": [load0, _machine.load()], "other_cores": other.cores}


# ----------------------------------------------------------------------------------------
# the rate
# ----------------------------------------------------------------------------------------

def rate(s: Silo, times, grains_out) -> dict:
    """Mass flow rate (kg/s) after the transient: one fit, and one per window."""
    t = np.asarray(times, float)
    m = np.asarray(grains_out, float) * s.grain_mass
    sel = t >= s.transient - 1e-12
    if sel.sum() < 3:
        return {"rate": math.nan, "windows": [], "window_std": math.nan, "window_sem": math.nan}
    slope = float(np.polyfit(t[sel], m[sel], 1)[0])
    edges = np.linspace(s.transient, t[-1], s.windows + 1)
    rates = []
    for a, b in zip(edges[:-1], edges[1:]):
        w = (t >= a - 1e-12) & (t <= b + 1e-12)
        if w.sum() >= 3:
            rates.append(float(np.polyfit(t[w], m[w], 1)[0]))
    std = float(np.std(rates, ddof=1)) if len(rates) > 1 else math.nan
    return {"rate": slope, "grains_per_second": slope / s.grain_mass, "windows": rates, "window_std": std,
            "window_sem": std / math.sqrt(len(rates)) if len(rates) > 1 else math.nan,
            "fit_from": s.transient, "fit_to": float(t[-1])}


def over_seeds(values) -> dict:
    a = np.asarray([v for v in values if np.isfinite(v)], float)
    std = float(a.std(ddof=1)) if len(a) > 1 else math.nan
    return {"mean": float(a.mean()) if len(a) else math.nan, "std": std,
            "sem": std / math.sqrt(len(a)) if len(a) > 1 else math.nan, "n": int(len(a))}


def table(runs: list) -> dict:
    """Per orifice: cost and rate over the runs (seeds) of one code."""
    out = {}
    for o in sorted({r["orifice_d"] for r in runs}):
        rs = [r for r in runs if r["orifice_d"] == o]
        out[f"{o:g}"] = {
            "seeds": [r["seed"] for r in rs],
            "cpu_per_simulated_second": over_seeds([r["cpu_per_simulated_second"] for r in rs]),
            "wall_per_simulated_second": over_seeds([r["wall_per_simulated_second"] for r in rs]),
            "cpu_us_per_grain_step": over_seeds([r["cpu_us_per_grain_step"] for r in rs]),
            "rate_kg_per_s": over_seeds([r["rate"]["rate"] for r in rs]),
            "rate_window_sem_kg_per_s": [r["rate"]["window_sem"] for r in rs],
            "other_cores": [r["other_cores"] for r in rs], "load": [r["load"] for r in rs]}
    return out


def print_runs(label: str, runs: list) -> None:
    print(f"\n{label}: orifice, CPU s / simulated s, wall s / simulated s, CPU us / grain-step, "
          "rate kg/s (± window s.e.), others")
    for r in runs:
        q = r["rate"]
        print(f"  {r['orifice_d']:4g} d  seed {r['seed']}: {r['cpu_per_simulated_second']:8.1f} "
              f"{r['wall_per_simulated_second']:8.1f} {r['cpu_us_per_grain_step']:7.3f}   "
              f"{q['rate']:.4e} ± {q['window_sem']:.1e}   load {r['load'][0][0]} -> {r['load'][1][0]}, "
              f"others {r['other_cores']:.2f} cores", flush=True)


def result_path(stem: str, small: bool, tag: str = "") -> Path:
    return RESULTS / f"silo-{stem}{'-small' if small else ''}{'-' + tag if tag else ''}.json"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--small", action="store_true", help="3 000 grains, a 12 d silo, orifices 4 and 6 d")
    ap.add_argument("--grains", type=int)
    ap.add_argument("--orifices", help="orifice diameters in d, e.g. 4,5,6,7")
    ap.add_argument("--seeds", default="1", help="lattice seeds (1); several give the scatter over packings")
    ap.add_argument("--discharge", type=float, help="seconds of discharge (1.0)")
    ap.add_argument("--transient", type=float, help="seconds not used for the rate (0.2)")
    ap.add_argument("--windows", type=int, help="windows for the rate's scatter (4)")
    ap.add_argument("--dt", type=float, help="peclet's step (1.4e-4 s)")
    ap.add_argument("--rolling-friction", type=float, help="peclet's rolling resistance (0)")
    ap.add_argument("--threads", type=int, default=1, help="peclet threads (1)")
    ap.add_argument("--peer", choices=["liggghts"], help="run the same silo in this code too")
    ap.add_argument("--peer-only", action="store_true", help="with --peer: reuse stored peclet results")
    ap.add_argument("--ranks", type=int, default=1, help="LIGGGHTS MPI ranks (1)")
    ap.add_argument("--tag", default="", help="suffix of the result files (silo-peclet-TAG.json, ...)")
    ap.add_argument("--note", default="")
    args = ap.parse_args(argv)
    s = SMALL if args.small else Silo()
    for name, attr in (("grains", "grains"), ("discharge", "discharge"), ("transient", "transient"),
                       ("windows", "windows"), ("dt", "dt"), ("rolling_friction", "rolling_friction")):
        if getattr(args, name) is not None:
            s = replace(s, **{attr: getattr(args, name)})
    if args.orifices:
        s = replace(s, orifices_d=tuple(float(x) for x in args.orifices.split(",")))
    seeds = [int(x) for x in args.seeds.split(",")]
    import peclet
    info = {"machine": _machine.machine(), "git": _machine.git_state(), "peclet": peclet.__version__,
            "silo": asdict(s), "seeds": seeds, "note": args.note, "grain_mass_kg": s.grain_mass}
    print(f"silo: {s.grains} grains of {1e3 * s.d:g} mm, silo {s.diameter_d:g} d, orifices {list(s.orifices_d)} d, "
          f"mu {s.friction}, e {s.restitution}; peclet dt {s.dt:g} s, {args.threads} thread(s); "
          f"load {_machine.load()}", flush=True)
    out_path = result_path("peclet", args.small, args.tag)
    if args.peer_only:
        runs = json.loads(out_path.read_text())["runs"]
    else:
        runs = []
        for seed in seeds:
            packing = settled_packing(s, seed, args.threads)
            for o in s.orifices_d:
                r = discharge_peclet(s, o, packing, args.threads)
                r["seed"] = seed
                r["rate"] = rate(s, r["times"], r["grains_out"])
                runs.append(r)
                print_runs("peclet", [r])
        _machine.write_json(out_path, {**info, "runs": runs, "table": table(runs)})
        print(f"wrote {out_path}")
        worst = max(runs, key=lambda r: r["wall_seconds"])
        print("\nstage table (ms per step), orifice %g d: " % worst["orifice_d"]
              + ", ".join(f"{k} {v:.3f}" for k, v in worst["stages_ms_per_step"].items())
              + f", outside the solver {worst['outside_solver_ms_per_step']:.3f}")
    if args.peer:
        sys.path.insert(0, str(HERE / "peers"))
        import silo_liggghts
        return silo_liggghts.run_and_compare(s, seeds, runs, info, args.small, args.ranks, args.threads, args.tag)
    return 0


if __name__ == "__main__":
    sys.exit(main())
