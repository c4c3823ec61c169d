"""The page's stirred column over MPI ranks: ``mpiexec -n 2 python -m mpi4py stirred_column.py``.

Every rank runs this whole script. The one change from a one-process script is
``comm=MPI.COMM_WORLD``; every set-up and stepping call is made on every rank with the
same arguments, and the result is the one-process result bit for bit
(docs/distributed.md). Run it with ``--check`` to compare with one process: rank 0 then
repeats the run on its own and says whether the two states are the same bits.

    mpiexec -n 2 .venv/bin/python -m mpi4py examples/distributed/stirred_column.py --settle 200 --stir 200
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from mpi4py import MPI

from peclet import builders, dem

RP, R_COL, H_COL, R_IMP, Y_IMP, OMEGA, DT = 0.4, 20.0, 24.0, 16.0, 3.5, 1.5, 2e-3


def make(comm, fill_top: float):
    sim = dem.Simulation(40000, comm=comm)
    sim.set_domain((-R_COL - 4, -4.0, -R_COL - 4), (R_COL + 4, H_COL + 4, R_COL + 4))
    sim.set_gravity(0.0, -9.81, 0.0)
    sim.set_sphere_shape(1.0)
    sim.set_global_scale(RP)
    builders.column(R_COL, H_COL).add_to(sim, 0.2, 0.5)
    impeller = builders.pitched_blade_impeller(4, R_IMP, 1.2, 0.35, 1.8, 45.0, Y_IMP, 1.0, 0.5 * H_COL)
    w_imp = impeller.add_to(sim, 0.2, 0.5)
    sim.set_material_params(0.2, 0.0, 0.5)
    sim.set_solver_iterations(4, 4)
    builders.lattice_fill(sim, lo=(-R_COL, 1.2 * RP, -R_COL), hi=(R_COL, fill_top, R_COL), jitter=0.02 * RP, seed=4,
                          region=lambda p: np.hypot(p[:, 0], p[:, 2]) < R_COL - 1.3 * RP)
    sim.set_inv_mass(np.ones(sim.num_particles, np.float32))
    return sim, w_imp


def run(comm, settle: int, stir: int, fill_top: float):
    sim, w_imp = make(comm, fill_top)
    for _ in range(settle):
        sim.step(DT)
    theta = 0.0
    for _ in range(stir):
        theta += OMEGA * DT
        sim.set_wall_transform(w_imp, (0.0, 0.0, 0.0), builders.quat_about((0.0, 1.0, 0.0), theta))
        sim.set_wall_velocity(w_imp, (0.0, 0.0, 0.0), (0.0, OMEGA, 0.0), (0.0, 0.0, 0.0))
        sim.step(DT)
    return sim, w_imp


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--settle", type=int, default=300)
    ap.add_argument("--stir", type=int, default=300)
    ap.add_argument("--fill-top", type=float, default=6.0, help="top of the initial lattice (the page: 11)")
    ap.add_argument("--check", action="store_true", help="rank 0 repeats the run alone and compares")
    args = ap.parse_args()
    comm = MPI.COMM_WORLD
    t0 = time.perf_counter()
    sim, w_imp = run(comm, args.settle, args.stir, args.fill_top)
    seconds = time.perf_counter() - t0
    # a rank's own grains, read without communication, reduced with mpi4py (this sum's
    # last bits depend on how the grains are shared between the ranks; peclet's do not)
    height = comm.allreduce(float(sim.local_positions()[:, 1].sum())) / sim.num_particles
    held = comm.gather(len(sim.local_indices()))
    st = sim.stats()
    state = dem.state_digest(sim)  # collective: it gathers the grains
    if comm.Get_rank() == 0:
        torque = sim.get_wall_torque(w_imp, (0.0, 0.0, 0.0))[1]
        revs = args.stir * OMEGA * DT / (2 * math.pi)
        print(f"{sim.num_particles} grains on {comm.Get_size()} ranks ({held} each), {args.settle} + {args.stir} "
              f"steps ({revs:.2f} revolutions) in {seconds:.1f} s")
        print(f"mean height {height:.3f}, shaft torque {torque:.4g}; last step: {st['halo_bytes']} bytes in "
              f"{st['halo_messages']} messages between ranks, {st['migrated']} grains changed rank")
        print(f"state {state[:16]}")
        if args.check:
            one, _ = run(None, args.settle, args.stir, args.fill_top)
            same = dem.state_digest(one) == state
            print("one process: " + ("the same bits" if same else "DIFFERENT bits"))


if __name__ == "__main__":
    main()
