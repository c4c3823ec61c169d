"""A settled bed presses on its container with exactly its weight.

Static equilibrium of the bed as a whole: the grains are at rest, so the forces the walls
put on them (floor normal forces plus side-wall friction, whatever the Janssen split)
balance gravity, and by Newton's third law the grains push on the container with
sum_i m_i g, downwards. get_wall_force reports what the grains exert on each wall.
"""

from __future__ import annotations

import numpy as np
import pytest

from dem_scenes import G, add_wall, flat_cylinder_tree, largest_pair_overlap, new_sim
from peclet import dem
from peclet.dem.analysis import kinetic_energy

RP = 0.4
R_CYL, H_CYL = 6.0, 12.0
N_GRAINS = 2000
SETTLE, AVERAGE = 600, 50


def fcc_fill(n, spacing):
    """Close-packed (ABC) layers of grain centres inside the cylinder, from the floor up:
    a stable start, so the bed settles in a few hundred steps instead of collapsing."""
    pts, layer, y = [], 0, 1.02 * RP
    shifts = [(0.0, 0.0), (0.5 * spacing, spacing / (2 * np.sqrt(3))), (0.0, spacing / np.sqrt(3))]
    k = np.arange(-40, 41)
    i, j = np.meshgrid(k, k)
    while len(pts) < n:
        sx, sz = shifts[layer % 3]
        x = (i + 0.5 * j) * spacing + sx
        z = j * spacing * np.sqrt(3) / 2 + sz
        inside = np.hypot(x, z) < R_CYL - 1.02 * RP
        pts.extend(zip(x[inside], np.full(inside.sum(), y), z[inside]))
        layer += 1
        y += spacing * np.sqrt(2.0 / 3.0)
    return np.array(pts[:n])


@pytest.fixture(scope="module")
def settled_bed():
    sim = dem.Simulation(N_GRAINS)
    sim.set_num_threads(1)
    sim.set_domain((-R_CYL - 2, -2.0, -R_CYL - 2), (R_CYL + 2, H_CYL + 2, R_CYL + 2))
    sim.set_gravity(0.0, -G, 0.0)
    sim.set_sphere_shape(1.0)
    sim.set_global_scale(RP)
    b, root = flat_cylinder_tree(R_CYL, H_CYL)
    wall = add_wall(sim, b, root, True, 0.2, 0.5)
    sim.set_material_params(0.2, 0.0, 0.5)
    sim.set_solver_iterations(4, 4)
    sim.set_positions(np.ascontiguousarray(fcc_fill(N_GRAINS, 2.02 * RP), np.float32))
    # masses between 1 and 3, so the expected load is not just a grain count
    masses = np.random.default_rng(11).uniform(1.0, 3.0, N_GRAINS)
    sim.set_inv_mass((1.0 / masses).astype(np.float32))
    masses = 1.0 / sim.get_inv_mass().astype(np.float64)  # what the solver holds
    sim.run(SETTLE, 2e-3)
    loads = []
    for _ in range(AVERAGE):
        sim.step(2e-3)
        loads.append(sum(sim.get_wall_force(w)[1] for w in range(sim.num_walls)))
    return sim, wall, masses, np.array(loads)


def test_settled_bed_is_at_rest(settled_bed):
    sim, _, masses, _ = settled_bed
    per_grain = kinetic_energy(sim).total / len(masses)
    scale = masses.mean() * G * RP  # the energy of lifting a grain by one radius
    assert per_grain < 1e-3 * scale, f"KE per grain {per_grain:.3e} vs m g r {scale:.3f}: not settled"


def test_bed_presses_on_container_with_its_weight(settled_bed):
    _, _, masses, loads = settled_bed
    weight = masses.sum() * G
    mean = -loads.mean()
    assert abs(mean / weight - 1) < 0.03, (f"walls carry {mean:.1f} downward, averaged over the last "
                                           f"{AVERAGE} steps; the bed weighs {weight:.1f} "
                                           f"(ratio {mean / weight:.4f})")


def test_settled_bed_overlap_and_containment(settled_bed):
    sim, wall, _, _ = settled_bed
    x = sim.get_positions()
    r = sim.get_radii()
    assert sim.max_overlap() < 0.01 * RP, f"max_overlap {sim.max_overlap():.3e} = {sim.max_overlap() / RP:.2%} of r"
    pair = largest_pair_overlap(x, r)
    assert pair < 0.01 * RP, f"largest grain-grain overlap {pair:.3e} = {pair / RP:.2%} of r"
    sdf = np.asarray(sim.wall_sdf_at(wall, x), np.float64)
    assert sdf.min() >= 0.0, f"{int((sdf < 0).sum())} grain centres outside the container"
    wall_overlap = float(np.max(r - sdf))
    assert wall_overlap < 0.01 * RP, f"a grain is {wall_overlap:.3e} = {wall_overlap / RP:.2%} of r into the wall"


def test_density_gives_solid_sphere_masses_and_the_bed_weighs_them():
    """set_density: m = rho 4/3 pi r^3 for each grain, and a settled polydisperse bed of
    them presses on its floor with sum m g."""
    sim = new_sim(400, (-4, -1, -4), (4, 12, 4), 0.2)
    b, root = flat_cylinder_tree(3.0, 10.0)
    wall = add_wall(sim, b, root, True, 0.2, 0.5)
    sim.set_material_params(0.2, 0.0, 0.5)
    g = np.arange(-2.0, 2.01, 0.5)
    X, Y, Z = np.meshgrid(g, 0.3 + 0.5 * np.arange(4), g, indexing="ij")
    p = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    sim.set_positions(p[np.hypot(p[:, 0], p[:, 2]) < 2.6])
    r = np.random.default_rng(4).uniform(0.15, 0.24, sim.num_particles)
    sim.set_radii(r)
    sim.set_density(2500.0)
    m = 2500.0 * 4.0 / 3.0 * np.pi * r.astype(np.float32).astype(float) ** 3
    assert np.allclose(1.0 / sim.get_inv_mass().astype(float), m, rtol=1e-6)
    for _ in range(2000):
        sim.step(2e-3)
    assert -sim.get_wall_force(wall)[1] == pytest.approx(G * m.sum(), rel=1e-3)
    with pytest.raises(ValueError, match="density must be > 0"):
        sim.set_density(0.0)
    with pytest.raises(ValueError, match="float32 cannot hold"):
        sim.set_density(1e-40)                # masses so small their inverses overflow float32
