#!/usr/bin/env python3
"""The silo of benchmarks/silo.py in LIGGGHTS 3.8, and the ratio table against peclet.

    .venv/bin/python benchmarks/peers/silo_liggghts.py [silo.py's options]
    .venv/bin/python benchmarks/silo.py --peer liggghts [options]          # the same thing

Both run peclet's silo first (or, with ``--peer-only``, reuse its stored results), then
LIGGGHTS on the very packings peclet started from (``silo.settled_packing``: the lattice
settled once per seed), with ``liggghts/silo.in``: the side as a primitive cylinder, the
floor plate with its orifice (a 0.5 d thick annulus with its rim) and the plug as STL
meshes written here, Hertz-Mindlin with tangential history at E = 5e6 Pa, nu = 0.3,
restitution and friction 0.5, dt = 2e-5 s. Discharged grains leave the box 4 d below the
plate, as in peclet, and the thermo output's atom count gives the discharged mass.

Written: benchmarks/results/silo-liggghts[-small].json (per run: rate, cost, load) and
silo-ratio[-small].json, per orifice: LIGGGHTS's CPU seconds per simulated second and
per grain-step over peclet's, and the discharge rates of both with their scatter.
LIGGGHTS missing: the message says so and peclet's results stand alone.
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE.parents[1] / "tools" / "perf"))   # _machine
import _liggghts  # noqa: E402

SEGMENTS = 192          # polygon sides of the circles: the orifice's area is 0.99982 of the circle's


def ring_mesh(r0: float, r1: float, z: float, step: float, segments: int = SEGMENTS):
    """A flat annulus r0 <= r <= r1 at height z (a disc when r0 = 0), in rings about ``step`` apart."""
    radii = np.linspace(r0, r1, max(1, int(math.ceil((r1 - r0) / step))) + 1)
    phi = 2.0 * np.pi * np.arange(segments) / segments
    verts, faces = [], []
    for i, r in enumerate(radii):
        verts += [(r * math.cos(p), r * math.sin(p), z) for p in phi]
    for i in range(len(radii) - 1):
        for k in range(segments):
            a, b = i * segments + k, i * segments + (k + 1) % segments
            c, d = a + segments, b + segments
            if radii[i] == 0.0:
                if k == 0:
                    continue
                faces.append((0, c, d))       # the fan at the centre: all of ring 0 is the point 0
            else:
                faces += [(a, c, d), (a, d, b)]
    return np.asarray(verts, float), np.asarray(faces, np.int64)


def rim_mesh(r: float, z0: float, z1: float, segments: int = SEGMENTS):
    """The orifice's wall: a polygonal tube of radius r from z0 to z1."""
    phi = 2.0 * np.pi * np.arange(segments) / segments
    v = np.asarray([(r * math.cos(p), r * math.sin(p), z) for z in (z0, z1) for p in phi], float)
    f = []
    for k in range(segments):
        a, b = k, (k + 1) % segments
        f += [(a, b, b + segments), (a, b + segments, a + segments)]
    return v, np.asarray(f, np.int64)


def merge(*meshes):
    vs, fs, off = [], [], 0
    for v, f in meshes:
        vs.append(v)
        fs.append(f + off)
        off += len(v)
    return np.vstack(vs), np.vstack(fs)


def write_geometry(s, orifice_d: float, where: Path):
    """The plate (top annulus, rim, bottom annulus) and the plug (a disc filling the hole)."""
    r_o, R, t, d = 0.5 * orifice_d * s.d, s.silo_radius, s.plate, s.d
    plate = merge(ring_mesh(r_o, R + d, 0.0, d), rim_mesh(r_o, -t, 0.0), ring_mesh(r_o, R + d, -t, d))
    plug = ring_mesh(0.0, r_o, 0.0, d)
    return (_liggghts.write_stl(where / "plate.stl", *plate, name="plate"),
            _liggghts.write_stl(where / "plug.stl", *plug, name="plug"))


def discharge_liggghts(s, orifice_d: float, packing: np.ndarray, ranks: int = 1) -> dict:
    """Relax, open, discharge in LIGGGHTS: the discharged mass over time and the cost."""
    import _machine
    relax_steps = int(round(s.relax / s.peer_dt))
    discharge_steps = int(round(s.discharge / s.peer_dt))
    every = max(1, int(round(s.sample / s.peer_dt)))
    R, d = s.silo_radius, s.d
    p = np.asarray(packing, float)
    pos = np.column_stack([p[:, 0], -p[:, 2], p[:, 1]])      # y up -> z up, a rotation
    with tempfile.TemporaryDirectory(prefix=f"silo-liggghts-{orifice_d:g}d-") as tmp:
        tmp = Path(tmp)
        plate, plug = write_geometry(s, orifice_d, tmp)
        _liggghts.write_data(tmp / "packing.data", pos, s.d, s.density, (-R - 3 * d, -R - 3 * d, s.remove_below),
                             (R + 3 * d, R + 3 * d, s.height + 2 * d))
        variables = {"data": tmp / "packing.data", "plate": plate, "plug": plug, "R": R, "E": s.youngs,
                     "nu": s.poisson, "e": s.restitution, "mu": s.friction, "dt": s.peer_dt, "skin": 0.5 * s.radius,
                     "relax_steps": relax_steps, "discharge_steps": discharge_steps, "thermo_every": every}
        with _machine.OtherLoad() as other:
            res = _liggghts.run(HERE / "liggghts" / "silo.in", tmp, variables, ranks=ranks)
    lp = res.loops[-1]
    steps, atoms = lp.col("Step"), lp.col("Atoms")
    times = ((steps - steps[0]) * s.peer_dt).tolist()
    out = (len(p) - atoms).astype(int).tolist()
    sim_seconds = lp.steps * s.peer_dt
    grain_steps = res.loop_grain_steps(len(res.loops) - 1)
    return {"code": "liggghts", "version": _liggghts.version(), "ranks": ranks, "orifice_d": orifice_d,
            "dt": s.peer_dt, "steps": lp.steps, "simulated_seconds": sim_seconds,
            "cpu_seconds": lp.cpu_seconds, "wall_seconds": lp.seconds,
            "cpu_per_simulated_second": lp.cpu_seconds / sim_seconds,
            "wall_per_simulated_second": lp.seconds / sim_seconds, "grain_steps": grain_steps,
            "cpu_us_per_grain_step": 1e6 * lp.cpu_seconds / grain_steps,
            "wall_us_per_grain_step": 1e6 * lp.seconds / grain_steps, "times": times, "grains_out": out,
            "grains_lost_while_closed": int(len(p) - res.loops[0].atoms), "load": res.load,
            "other_cores": other.cores, "process_cpu_seconds": res.cpu_seconds}


def ratio_table(peclet_table: dict, peer_table: dict) -> dict:
    out = {}
    for o, pc in peclet_table.items():
        lg = peer_table.get(o)
        if lg is None:
            continue
        rp, rl = pc["rate_kg_per_s"]["mean"], lg["rate_kg_per_s"]["mean"]
        ep = _scatter(pc, rp)
        el = _scatter(lg, rl)
        ratio = rp / rl if rl else math.nan
        out[o] = {"liggghts_over_peclet_cpu_per_simulated_second":
                  lg["cpu_per_simulated_second"]["mean"] / pc["cpu_per_simulated_second"]["mean"],
                  "liggghts_over_peclet_wall_per_simulated_second":
                  lg["wall_per_simulated_second"]["mean"] / pc["wall_per_simulated_second"]["mean"],
                  "liggghts_over_peclet_cpu_per_grain_step":
                  lg["cpu_us_per_grain_step"]["mean"] / pc["cpu_us_per_grain_step"]["mean"],
                  "peclet_cpu_per_simulated_second": pc["cpu_per_simulated_second"]["mean"],
                  "liggghts_cpu_per_simulated_second": lg["cpu_per_simulated_second"]["mean"],
                  "peclet_cpu_us_per_grain_step": pc["cpu_us_per_grain_step"]["mean"],
                  "liggghts_cpu_us_per_grain_step": lg["cpu_us_per_grain_step"]["mean"],
                  "peclet_rate_kg_per_s": rp, "peclet_rate_scatter": ep,
                  "liggghts_rate_kg_per_s": rl, "liggghts_rate_scatter": el,
                  "rate_ratio_peclet_over_liggghts": ratio,
                  "rate_ratio_scatter": abs(ratio) * math.hypot(ep / rp, el / rl) if rp and rl else math.nan}
    return out


def _scatter(entry: dict, mean: float) -> float:
    """Standard error of a code's rate: over seeds if there are several, else over windows."""
    over = entry["rate_kg_per_s"]
    if over["n"] > 1:
        return over["sem"]
    sems = [x for x in entry["rate_window_sem_kg_per_s"] if x is not None and np.isfinite(x)]
    return float(sems[0]) if sems else math.nan


def run_and_compare(s, seeds, peclet_runs, info, small: bool, ranks: int, threads, tag: str = "") -> int:
    import silo
    import _machine
    try:
        _liggghts.require()
    except _liggghts.LiggghtsMissing as exc:
        print(f"\nskipped the LIGGGHTS silo: {exc}")
        return 0
    t_r = _liggghts.rayleigh_time(s.radius, s.density, s.youngs, s.poisson)
    print(f"\nLIGGGHTS silo: {_liggghts.version()}; Hertz-Mindlin, E {s.youngs:g} Pa, nu {s.poisson}, "
          f"e {s.restitution}, mu {s.friction}; Rayleigh time {t_r:.4g} s, dt {s.peer_dt:g} s = "
          f"{100 * s.peer_dt / t_r:.1f} % of it; {ranks} rank(s)", flush=True)
    runs = []
    for seed in seeds:
        packing = silo.settled_packing(s, seed, threads)
        for o in s.orifices_d:
            r = discharge_liggghts(s, o, packing, ranks)
            r["seed"] = seed
            r["rate"] = silo.rate(s, r["times"], r["grains_out"])
            runs.append(r)
            silo.print_runs("LIGGGHTS", [r])
    peer_table = silo.table(runs)
    path = silo.result_path("liggghts", small, tag)
    _machine.write_json(path, {**info, "rayleigh_time": t_r, "dt_over_rayleigh": s.peer_dt / t_r,
                               "runs": runs, "table": peer_table})
    ratios = ratio_table(silo.table(peclet_runs), peer_table)
    rpath = silo.result_path("ratio", small, tag)
    _machine.write_json(rpath, {**info, "rayleigh_time": t_r, "ratios": ratios})
    print("\norifice   CPU s / sim s (peclet, LIGGGHTS, ratio)   us / grain-step (peclet, LIGGGHTS, ratio)   "
          "rate kg/s peclet / LIGGGHTS")
    for o, q in ratios.items():
        print(f"  {o:>4s} d  {q['peclet_cpu_per_simulated_second']:8.1f} {q['liggghts_cpu_per_simulated_second']:8.1f} "
              f"{q['liggghts_over_peclet_cpu_per_simulated_second']:6.2f}x   "
              f"{q['peclet_cpu_us_per_grain_step']:7.3f} {q['liggghts_cpu_us_per_grain_step']:7.3f} "
              f"{q['liggghts_over_peclet_cpu_per_grain_step']:6.2f}x   "
              f"{q['peclet_rate_kg_per_s']:.4e} / {q['liggghts_rate_kg_per_s']:.4e} = "
              f"{q['rate_ratio_peclet_over_liggghts']:.3f} ± {q['rate_ratio_scatter']:.3f}")
    print(f"wrote {path} and {rpath}")
    return 0


def main(argv=None):
    import silo
    return silo.main(["--peer", "liggghts", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
