#!/usr/bin/env python3
"""How the impeller's momentum reaches the grains: through the velocity pass or the position pass.

    .venv/bin/python benchmarks/impeller_momentum.py                  # page column, fill top 6, 2 revolutions
    .venv/bin/python benchmarks/impeller_momentum.py --fill-top 11    # the page's full bed
    PYTHONPATH=build/dev-base/stage .venv/bin/python benchmarks/impeller_momentum.py --label base

Measured (results/impeller-momentum.json, one revolution of the small bed, 11 571 grains):
the velocity pass carries the impeller's angular momentum (+6.134e6 with the grain's own
reach against walls, +6.135e6 with the reach relative to the blade; the impeller's torque
times dt is the same to 0.02 %), the position pass -2.0 % of it (its grain-grain
corrections included); the downward momentum is -4.33e5 / -4.31e5 through the velocity
pass and +1.2e4 / +1.3e4 through the position pass. The position pass never carried much
of the drive at the page's 0.12 r per step: the relative reach changes the split by 0.01 %.

A position-based step gives a grain momentum in one place only: the velocity pass, whose
impulses on a wall contact are the blade pushing and dragging the grain. The position pass
then moves grains out of the overlaps that remain, without touching their velocities; a
blade that a grain meets only once they overlap pushes it aside in position, and the
momentum that push implies is never given to the grain. Issue 36 asks how much of the
impeller's drive goes each way. Per step of stirring, on the page's column (its
``make_sim`` and ``fill``, ``peers/legs.py``), with the impeller's transform and surface
velocity set before every step as the page does:

* **velocity pass**: the impulses of the impeller's contacts (``get_contacts``: the force
  on the grain times dt), summed as the angular momentum about the shaft (y) they give
  the grains, ``sum ((p - c) x J)_y``, and as the vertical momentum ``sum J_y``;
* **position pass**: for the grains within reach of the impeller at the start of the step
  (the impeller's SDF at the centre below twice the radius: a grain's largest reach is its
  radius; read with ``wall_sdf_at``), the displacement the position pass gave them, ``dx = x' - x -
  v' dt`` (symplectic Euler moves a grain by ``v' dt``, and only the position pass moves
  it further), converted to the momentum it implies, ``m dx / dt``, summed the same two
  ways. It holds their grain-grain corrections too, so it bounds the impeller's share from
  above.

Both are summed per revolution and written to results/impeller-momentum.json under
``--label`` (one entry per build and setting), with the position pass's share of the
total angular momentum.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "peers"))
import legs  # noqa: E402

OUT = HERE / "results" / "impeller-momentum.json"


def measure(fill_top: float, seed: int, revolutions: int, settle: float, divisor: int, page=legs.PAGE) -> dict:
    ns = legs.page_namespace(page)
    dt = ns["DT"] / divisor
    omega = ns["OMEGA"]
    sim, w_col, w_stir = ns["make_sim"]()
    sim.set_num_threads(1)
    ns["fill"](sim, w_stir, fill_top=fill_top, seed=seed)
    for _ in range(int(round(settle / dt))):
        sim.step(dt)
    steps_per_rev = int(round(2.0 * math.pi / omega / dt))
    mass = 1.0 / np.asarray(sim.get_inv_mass(), np.float64)
    radius = np.asarray(sim.get_radii(), np.float64)
    qaxis = ns["qaxis"]
    totals = [{"velocity_pass_Ly": 0.0, "position_pass_Ly": 0.0, "velocity_pass_Py": 0.0, "position_pass_Py": 0.0,
               "impeller_torque_y_dt": 0.0, "position_pass_grain_steps": 0, "impeller_contact_steps": 0}
              for _ in range(revolutions)]
    theta = 0.0
    t0 = time.perf_counter()
    for i in range(revolutions * steps_per_rev):
        theta += omega * dt
        sim.set_wall_transform(w_stir, (0.0, 0.0, 0.0), qaxis([0, 1, 0], theta))
        sim.set_wall_velocity(w_stir, (0.0, 0.0, 0.0), (0.0, omega, 0.0), (0.0, 0.0, 0.0))
        x0 = np.asarray(sim.get_positions(), np.float64)
        near = np.asarray(sim.wall_sdf_at(w_stir, x0), np.float64) < 2.0 * radius
        sim.step(dt)
        x1 = np.asarray(sim.get_positions(), np.float64)
        v1 = np.asarray(sim.get_velocities(), np.float64)
        dx = (x1 - x0 - v1 * dt)[near]
        p_pos = mass[near, None] * dx / dt
        rev = totals[i // steps_per_rev]
        rev["position_pass_Ly"] += float(np.sum(x0[near, 2] * p_pos[:, 0] - x0[near, 0] * p_pos[:, 2]))
        rev["position_pass_Py"] += float(np.sum(p_pos[:, 1]))
        rev["position_pass_grain_steps"] += int(near.sum())
        c = sim.get_contacts()
        mine = c.wall == w_stir
        J = (c.force_normal[mine, None] * c.normal[mine] + c.force_tangential[mine]).astype(np.float64) * dt
        p = c.point[mine].astype(np.float64)
        rev["velocity_pass_Ly"] += float(np.sum(p[:, 2] * J[:, 0] - p[:, 0] * J[:, 2]))
        rev["velocity_pass_Py"] += float(np.sum(J[:, 1]))
        rev["impeller_contact_steps"] += int(mine.sum())
        rev["impeller_torque_y_dt"] += float(sim.get_wall_torque(w_stir)[1]) * dt
    for rev in totals:
        total = rev["velocity_pass_Ly"] + rev["position_pass_Ly"]
        rev["position_pass_share_Ly"] = rev["position_pass_Ly"] / total if total else math.nan
    import peclet
    return {"fill_top": fill_top, "seed": seed, "grains": sim.num_particles, "dt": dt, "settle_time": settle,
            "steps_per_revolution": steps_per_rev, "revolutions": totals, "peclet": peclet.__file__,
            "seconds": time.perf_counter() - t0, "load": [round(x, 2) for x in os.getloadavg()]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--label", default="current", help="the build's name in the results (current)")
    ap.add_argument("--fill-top", type=float, default=6.0, help="top of the fill lattice (6: the page's small bed)")
    ap.add_argument("--seed", type=int, default=4)
    ap.add_argument("--revolutions", type=int, default=2)
    ap.add_argument("--settle", type=float, default=1.4, help="settling time before stirring (1.4: the page's 700 steps)")
    ap.add_argument("--divisor", type=int, default=1, help="dt = 2e-3 / divisor")
    ap.add_argument("--page", default=str(legs.PAGE), help="the page whose make_sim and fill run")
    args = ap.parse_args(argv)
    rec = measure(args.fill_top, args.seed, args.revolutions, args.settle, args.divisor, Path(args.page))
    book = json.loads(OUT.read_text()) if OUT.exists() else {}
    book[f"{args.label}/fill{args.fill_top:g}_seed{args.seed}_dt{rec['dt']:g}"] = rec
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(book, indent=1) + "\n")
    for k, rev in enumerate(rec["revolutions"]):
        print(f"[{args.label}] revolution {k + 1}: angular momentum about the shaft, velocity pass "
              f"{rev['velocity_pass_Ly']:+.4g}, position pass {rev['position_pass_Ly']:+.4g} "
              f"(share {rev['position_pass_share_Ly']:.3f}); vertical momentum {rev['velocity_pass_Py']:+.4g} / "
              f"{rev['position_pass_Py']:+.4g}; -torque dt {-rev['impeller_torque_y_dt']:+.4g}")
    print(f"{rec['grains']} grains, {rec['seconds']:.0f} s, load {rec['load']}; wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
