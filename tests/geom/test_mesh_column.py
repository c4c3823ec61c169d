"""The stirred column with an STL impeller reproduces the CSG impeller's run.

The page's reduced column (tests/dem/dem_scenes.py) is settled once and stirred half a
revolution with the analytic impeller from several slightly perturbed starts: their spread
is the run-to-run scatter of the Lacey curve and of the mean shaft torque. The same settled
bed stirred by the impeller exported to STL (marching cubes of the analytic tree) must land
inside that scatter. The mesh is an approximation (its deviation from the analytic surface is
measured and bounded here), so the comparison is statistical, not bit for bit.
"""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest

import meshref
from peclet.core import geom
from peclet.dem import analysis

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "dem"))
import dem_scenes as ds  # noqa: E402

trimesh = pytest.importorskip("trimesh")
pytestmark = pytest.mark.slow

C = ds.COLUMN
STIR = int(0.5 * 2 * np.pi / C.OMEGA / C.DT)      # half a revolution
SAMPLE = 100
N_CSG = 4


def stir(sim, w_imp, binning):
    theta, curve, torque = 0.0, [], []
    for i in range(STIR):
        theta = ds.stir_step(sim, w_imp, theta)
        torque.append(sim.get_wall_torque(w_imp, (0.0, 0.0, 0.0))[1])
        if (i + 1) % SAMPLE == 0:
            curve.append(binning.index(sim.get_positions()).M)
    return np.array(curve), float(np.mean(torque))


def test_stl_impeller_reproduces_the_csg_run(tmp_path):
    sim, _, w_imp = ds.column_scene(threads=1)
    for _ in range(C.SETTLE_STEPS):
        sim.step(C.DT)
    q0, v0, w0 = sim.get_positions().copy(), sim.get_velocities().copy(), sim.get_angular_velocities().copy()
    tracer = q0[:, 1] < np.median(q0[:, 1])
    binning = analysis.LaceyBinning.equal_area(q0, tracer, C.R_COL, 4, 4, min_per_bin=30)

    # the impeller as an STL file, and its deviation from the analytic impeller
    b, root = ds.impeller_tree()
    analytic = b.compile(root)
    spacing = 0.1
    lo = (-C.R_IMP - 1, -2.0, -C.R_IMP - 1)
    hi = (C.R_IMP + 1, C.H_COL + 2.0, C.R_IMP + 1)
    v, f = meshref.marching_cubes_mesh(analytic.distance, lo, hi, spacing)
    trimesh.Trimesh(v, f, process=False).export(tmp_path / "impeller.stl")
    deviation = meshref.mesh_deviation(analytic.distance, v, f)
    assert deviation < 0.6 * spacing      # marching cubes cuts the blades' edges by about half a cell

    def restart(perturb):
        """The settled bed in a fresh column, its grains moved by 1e-4 radii (0: not moved)."""
        s, _, w = ds.column_scene(threads=1)
        rng = np.random.default_rng(perturb)
        s.set_positions((q0 + (rng.normal(0, 1e-4 * C.RP, q0.shape) if perturb else 0)).astype(np.float32))
        s.set_velocities(v0)
        s.set_angular_velocities(w0)
        return s, w

    curves, torques = [], []
    for k in range(N_CSG):
        s, w = restart(k)
        c, t = stir(s, w, binning)
        curves.append(c)
        torques.append(t)
    curves, torques = np.array(curves), np.array(torques)

    # the mesh run: the column as before, the impeller from the file
    s = ds.dem.Simulation(20000)
    s.set_num_threads(1)
    s.set_domain(*sim.get_domain())
    s.enable_periodicity(False, False, False)
    s.set_gravity(0.0, -ds.G, 0.0)
    s.set_sphere_shape(1.0)
    s.set_global_scale(C.RP)
    bc, rc = ds.flat_cylinder_tree(C.R_COL, C.H_COL)
    ds.add_wall(s, bc, rc, True, C.RESTITUTION, C.FRICTION)
    bm = geom.SceneBuilder()
    leaf = bm.add_mesh_file(tmp_path / "impeller.stl")
    ni, nr, _, _ = bm.encode()
    w_mesh = s.add_analytic_wall(ni, nr, leaf, False, C.RESTITUTION, C.FRICTION)
    s.set_material_params(C.RESTITUTION, 0.0, C.FRICTION)
    s.set_solver_iterations(4, 4)
    s.set_positions(q0)
    s.set_inv_mass(np.ones(len(q0), np.float32))
    s.set_velocities(v0)
    s.set_angular_velocities(w0)
    c_mesh, t_mesh = stir(s, w_mesh, binning)

    mean, sd = curves.mean(axis=0), curves.std(axis=0, ddof=1)
    t_mean, t_sd = torques.mean(), torques.std(ddof=1)
    print(f"Lacey, CSG runs: mean {np.round(mean, 4)}, sd {np.round(sd, 4)}; STL run {np.round(c_mesh, 4)}")
    print(f"mean torque, CSG runs: {t_mean:.4g} +- {t_sd:.3g}; STL run {t_mesh:.4g}; mesh deviation {deviation:.4f}")
    assert (curves[:, -1] > curves[:, 0] + 0.05).all()          # the impeller mixes in this window
    assert (np.abs(c_mesh - mean) <= 3 * sd + 0.01).all(), (c_mesh, mean, sd)
    assert t_mean < 0
    assert abs(t_mesh - t_mean) <= 3 * t_sd + 0.02 * abs(t_mean), (t_mesh, t_mean, t_sd)
