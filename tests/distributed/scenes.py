"""The scenes of the distributed tests: each takes ``comm`` (an mpi4py communicator, or
None for one process) and returns what the test compares, JSON-friendly. ranks.py runs
them on every rank under mpiexec; test_distributed.py runs them on one process for the
reference. Digests are dem_scenes.state_digest: sha256 of positions, velocities, spins,
orientations (float32) and every wall's force and torque (float64).
"""

from __future__ import annotations

import hashlib
import json

import numpy as np

import dem_scenes as ds
from peclet import dem
from peclet.core import geom
from peclet.dem._simulation import STEP_ERROR_FIELDS


def column(comm, threads: int, settle: int, stir: int) -> str:
    """The page's Step 7 column, reduced: settle, then stir with both wall controls."""
    return ds.column_digest_run(threads, settle, stir, comm=comm)


def box(comm, threads: int, steps: int) -> str:
    """The fully periodic box of random velocities (contacts across every face)."""
    sim = ds.periodic_box_scene(threads, comm=comm)
    sim.run(steps, 2e-3)
    return ds.state_digest(sim)


def _stir(sim, w_imp, theta: float, steps: int) -> float:
    for _ in range(steps):
        theta = ds.stir_step(sim, w_imp, theta)
    return theta


def checkpoint_save(comm, path: str, settle: int, stir: int) -> str:
    """Settle, save, stir: the digest after stirring (the saved file is continued by
    checkpoint_resume)."""
    sim, _, w_imp = ds.column_scene(1, comm=comm)
    for _ in range(settle):
        sim.step(ds.COLUMN.DT)
    sim.save_checkpoint(path)
    _stir(sim, w_imp, 0.0, stir)
    return ds.state_digest(sim)


def checkpoint_resume(comm, path: str, stir: int) -> str:
    """The column of a checkpoint (walls: 0 the column, 1 the impeller), stirred on."""
    sim = dem.Simulation.load_checkpoint(path, comm=comm)
    sim.set_num_threads(1)
    _stir(sim, 1, 0.0, stir)
    return ds.state_digest(sim)


def add_remove(comm, threads: int) -> list:
    """Grains leave and arrive between steps while the impeller turns."""
    sim, _, w_imp = ds.column_scene(threads, comm=comm)
    for _ in range(30):
        sim.step(ds.COLUMN.DT)
    digests = []
    theta = _stir(sim, w_imp, 0.0, 10)
    sim.remove_grains(np.arange(3, sim.num_particles, 37))
    theta = _stir(sim, w_imp, theta, 10)
    digests.append(ds.state_digest(sim))
    rng = np.random.default_rng(5)
    new = np.column_stack([rng.uniform(-6.0, 6.0, 40), np.full(40, 8.0), rng.uniform(-6.0, 6.0, 40)])
    first = sim.add_grains(np.ascontiguousarray(new, np.float32))
    theta = _stir(sim, w_imp, theta, 10)
    sim.remove_grains(np.concatenate([[0], first[::3]]))
    _stir(sim, w_imp, theta, 10)
    digests.append(ds.state_digest(sim))
    return digests + [sim.num_particles]


def contacts(comm) -> str:
    """get_contacts after a stirring step: every field, in the solver's order."""
    sim, _, w_imp = ds.column_scene(1, comm=comm)
    for _ in range(20):
        sim.step(ds.COLUMN.DT)
    _stir(sim, w_imp, 0.0, 5)
    h = hashlib.sha256()
    for field, value in sim.get_contacts()._asdict().items():
        h.update(field.encode())
        h.update(np.ascontiguousarray(value).tobytes())
    return h.hexdigest()


def conserved(comm, steps: int) -> dict:
    """The grains every rank holds add up to the simulation's after every step of a run
    whose grains start in shuffled storage (all of them change rank on the first step)."""
    sim, _, w_imp = ds.column_scene(1, comm=comm)
    order = np.random.default_rng(2).permutation(sim.num_particles)
    sim.set_positions(np.ascontiguousarray(sim.get_positions()[order]))
    sim.set_inv_mass(np.ones(sim.num_particles, np.float32))
    held, migrated = [], 0
    theta = 0.0
    for _ in range(steps):
        theta = ds.stir_step(sim, w_imp, theta)
        st = sim.stats()
        held.append(comm.allreduce(st["rank_grains"]) if comm is not None else sim.num_particles)
        migrated = max(migrated, st.get("migrated", 0))
        ids = sim.local_indices()
        all_ids = np.sort(np.concatenate(comm.allgather(ids))) if comm is not None else np.sort(ids)
        assert (all_ids == np.arange(sim.num_particles)).all(), "a grain is held twice or by no rank"
    return {"held": held, "n": sim.num_particles, "migrated": migrated, "digest": ds.state_digest(sim),
            "halo_bytes": sim.stats().get("halo_bytes", 0), "halo_messages": sim.stats().get("halo_messages", 0)}


def _small_box(comm):
    sim = dem.Simulation(64, comm=comm)
    sim.set_domain((0.0, 0.0, 0.0), (8.0, 8.0, 8.0))
    sim.set_sphere_shape(0.5)
    g = np.arange(4) * 1.5 + 1.5
    p = np.array([(x, y, z) for x in g for y in g for z in g[:2]], np.float32)
    sim.set_positions(p)
    return sim


def refused(comm) -> dict:
    """A step that would move a grain out of the domain: every rank raises the same
    StepError, the state is what it was, and the simulation steps on once the cause is
    gone."""
    sim = _small_box(comm)
    sim.step(1e-2)
    v = np.zeros((sim.num_particles, 3), np.float32)
    v[7] = (0.0, 0.0, 900.0)  # out through the top in one step
    v[20] = (0.0, -700.0, 0.0)
    sim.set_velocities(v)
    before = ds.state_digest(sim)
    message = fields = None
    try:
        sim.step(1e-2)
    except dem.StepError as e:
        message = str(e)
        fields = json.loads(json.dumps({name: getattr(e, name) for name in STEP_ERROR_FIELDS}))
    v[7] = v[20] = 0.0
    unchanged_positions = ds.state_digest(sim) == before
    sim.set_velocities(v)
    sim.step(1e-2)
    return {"message": message, "fields": fields, "unchanged": unchanged_positions, "after": ds.state_digest(sim)}


def bad_input(comm) -> list:
    """Arguments that one process refuses: every rank raises the same error."""
    sim = _small_box(comm)
    out = []
    for call in (lambda: sim.set_velocities(np.full((sim.num_particles, 3), np.nan, np.float32)),
                 lambda: sim.set_positions(np.zeros((5, 2), np.float32)),
                 lambda: sim.step(-1.0),
                 lambda: sim.remove_grains([sim.num_particles + 3])):
        try:
            call()
            out.append(None)
        except Exception as e:  # noqa: BLE001 - the type and text are what is compared
            out.append(f"{type(e).__name__}: {e}")
    sim.step(1e-2)  # and it still steps
    out.append(ds.state_digest(sim))
    return out


def mismatched(comm) -> list:
    """Calls whose arguments differ between ranks, and calls that differ: every rank
    raises the same ValueError, and the simulation goes on."""
    rank = comm.Get_rank()
    sim = _small_box(comm)
    out = []
    p = sim.get_positions()
    p[3, 0] += 0.01 * rank  # a different position on every rank but 0
    calls = (lambda: sim.set_positions(p),
             lambda: sim.set_gravity(0.0, -9.81 - rank, 0.0),
             lambda: sim.set_dt(1e-3) if rank == 0 else sim.step(1e-3))
    for call in calls:
        try:
            call()
            out.append(None)
        except ValueError as e:
            out.append(str(e))
    sim.step(1e-2)
    out.append(ds.state_digest(sim))
    return out


# What a distributed simulation refuses of materials (peclet.dem._distributed._one_material),
# each a call on a simulation of the default material; the checkpoints are one process's,
# written by one_material_checkpoints.
ONE_MATERIAL_REFUSED = (
    ("set_material_ids", lambda sim: sim.set_material_ids(np.ones(sim.num_particles, np.int64))),
    ("add_grains", lambda sim: sim.add_grains([(6.5, 6.5, 6.5)], material=1)),
    ("set_pair_material", lambda sim: sim.set_pair_material(0, 1, 0.5, 0.3)),
    ("liquid bridge", lambda sim: sim.set_pair_material(0, 0, 0.1, 0.3,
                                                       cohesion=dem.LiquidBridge(0.07, 20.0, 1e-3))),
    ("adhesion", lambda sim: sim.set_pair_material(0, 0, 0.1, 0.3, cohesion=dem.Adhesion(pull_off_force=0.01))),
    ("set_wall_material_id", lambda sim: sim.set_wall_material_id(0, 0)),
    ("set_thermostat", lambda sim: sim.set_thermostat(0.5, 0.1)),
)
# ... and of grain shapes (peclet.dem._distributed._spheres_only)
SHAPES_REFUSED = (
    ("add_grain_shape", lambda sim: sim.add_grain_shape(*_box_shape())),
    ("set_grain_shapes", lambda sim: sim.set_grain_shapes(np.ones(sim.num_particles, np.int32))),
    ("add_grains shapes", lambda sim: sim.add_grains([(6.5, 6.5, 6.5)], shapes=[1])),
    ("initialize_shape", lambda sim: sim.initialize_shape("cylinder", 0.4, 0.6)),
    ("set_sdf_shape", lambda sim: sim.set_sdf_shape(_ball_sdf(), 6, 6, 6, (-0.5, -0.5, -0.5), 0.2)),
)
ONE_MATERIAL_CHECKPOINTS = ("material_ids", "pair_material", "cohesion", "wall_material", "thermostat", "shapes")


def _box_shape():
    """A cube of half-side 0.3 as add_grain_shape's (node ints, node reals, root)."""
    b = geom.SceneBuilder()
    root = b.add_leaf("box", [0.3, 0.3, 0.3])
    return (*b.encode()[:2], root)


def _ball_sdf() -> np.ndarray:
    """A ball of radius 0.4 sampled on 6^3 points 0.2 apart from (-0.5, -0.5, -0.5), x fastest."""
    g = np.linspace(-0.5, 0.5, 6)
    x, y, z = np.meshgrid(g, g, g, indexing="ij")
    return (np.sqrt(x * x + y * y + z * z) - 0.4).ravel(order="F")


def _with_floor(sim) -> int:
    """The small box with a floor at y = 0, below every grain."""
    return ds.add_wall(sim, *ds.floor_tree("half_space"), False, 0.2, 0.5)


def one_material_checkpoints(directory: str) -> list:
    """One process's checkpoints of the small box, each with one of what a distributed
    simulation refuses (materials, cohesion, the thermostat, shapes)."""
    paths = []
    for what in ONE_MATERIAL_CHECKPOINTS:
        sim = _small_box(None)
        wall = _with_floor(sim)
        if what == "material_ids":
            sim.set_pair_material(1, 1, 0.5, 0.3)
            ids = np.zeros(sim.num_particles, np.int64)
            ids[5] = 1
            sim.set_material_ids(ids)
        elif what == "pair_material":
            sim.set_pair_material(0, 0, 0.5, 0.3)
        elif what == "cohesion":
            sim.set_pair_material(0, 0, 0.1, 0.3, cohesion=dem.Adhesion(pull_off_force=0.01))
        elif what == "wall_material":
            sim.set_pair_material(1, 1, 0.5, 0.3)
            sim.set_wall_material_id(wall, 1)
        elif what == "thermostat":
            sim.set_thermostat(0.5, 0.1)
        else:
            sim.initialize_shape("cylinder", 0.4, 0.6)
        sim.step(1e-2)
        paths.append(f"{directory}/{what}.ckpt")
        sim.save_checkpoint(paths[-1])
    return paths


def one_material(comm, directory: str) -> dict:
    """Every call and checkpoint that a distributed simulation refuses (of materials,
    cohesion, the thermostat and grain shapes): the error each raises, or None; then the
    accepted calls of the default material and of spheres, and the digest of a step after
    all of them."""
    sim = _small_box(comm)
    _with_floor(sim)
    errors = {}

    def attempt(name, call):
        try:
            call()
            errors[name] = None
        except Exception as e:  # noqa: BLE001 - its type and message are compared
            errors[name] = f"{type(e).__name__}: {e}"

    for name, call in ONE_MATERIAL_REFUSED + SHAPES_REFUSED:
        attempt(name, lambda: call(sim))
    for what in ONE_MATERIAL_CHECKPOINTS:
        attempt(f"checkpoint {what}", lambda: dem.Simulation.load_checkpoint(f"{directory}/{what}.ckpt", comm=comm))
    sim.set_material_ids(np.zeros(sim.num_particles, np.int64))
    sim.set_wall_material_id(0, None)
    sim.set_thermostat(None)
    sim.set_grain_shapes(np.zeros(sim.num_particles, np.int32))
    sim.initialize_shape("sphere", 0.5)
    sim.add_grains([(6.5, 6.5, 6.5)], material=0, shapes=[0])
    ids = sim.get_material_ids().tolist() + sim.get_grain_shapes().tolist()
    sim.step(1e-2)
    return {"errors": errors, "ids": ids, "digest": ds.state_digest(sim)}


def run_log(comm, path: str) -> dict:
    """dem.run with a CSV run log: every rank computes the rows (the getters gather), one
    writes the file; then a log that cannot be written (its directory is a file)."""
    sim, _, w_imp = ds.column_scene(1, comm=comm)
    dem.run(sim, 20, ds.COLUMN.DT, every=5, progress=False, log=path)
    with open(path, "rb") as fh:
        written = hashlib.sha256(fh.read()).hexdigest()
    failure = None
    try:
        dem.run(sim, 5, ds.COLUMN.DT, every=5, progress=False, log=path + "/under_a_file.csv")
    except OSError as e:
        failure = type(e).__name__
    return {"log": written, "unwritable": failure, "digest": ds.state_digest(sim)}


def mesh_blade(comm, threads: int, steps: int) -> str:
    """A triangle-mesh blade (an STL-like box of 12 triangles) turning through a bed in a
    box cup: a mesh wall moved with both wall controls before every step."""
    import trimesh
    from peclet.core import geom
    sim = dem.Simulation(600, comm=comm)
    sim.set_num_threads(threads)
    sim.set_domain((-4, -1, -4), (4, 6, 4))
    sim.set_gravity(0.0, -ds.G, 0.0)
    sim.set_sphere_shape(0.18)
    cup = geom.SceneBuilder()
    ds.add_wall(sim, cup, cup.add_leaf("box", [3.5, 3.0, 3.5], translation=(0.0, 3.0, 0.0)), True, 0.2, 0.5)
    blade_mesh = trimesh.creation.box(extents=(3.0, 0.4, 0.6))
    blade_mesh.apply_translation((1.5, 0.0, 0.0))
    blade = geom.SceneBuilder()
    root = blade.add_mesh(np.asarray(blade_mesh.vertices), np.asarray(blade_mesh.faces), translation=(0.0, 0.6, 0.0))
    w = ds.add_wall(sim, blade, root, False, 0.2, 0.5)
    g = np.arange(-3.0, 3.01, 0.4)
    X, Y, Z = np.meshgrid(g, 1.2 + 0.4 * np.arange(4), g, indexing="ij")
    sim.set_positions(np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])[:600].astype(np.float32))
    sim.set_inv_mass(np.ones(sim.num_particles, np.float32))
    theta = 0.0
    for _ in range(steps):
        theta += 2.0 * 2e-3
        sim.set_wall_transform(w, (0, 0, 0), ds.quat_axis_angle((0, 1, 0), theta))
        sim.set_wall_velocity(w, (0, 0, 0), (0, 2.0, 0), (0, 0, 0))
        sim.step(2e-3)
    assert sim.stats()["wall_contacts"] > 0
    return ds.state_digest(sim)


def walls_switched(comm) -> dict:
    """The impeller switched off and on while it turns, then removed; and the calls that
    would remove grains inside a step, which a distributed simulation refuses."""
    sim, w_col, w_imp = ds.column_scene(1, comm=comm)
    for _ in range(30):
        sim.step(ds.COLUMN.DT)
    theta = _stir(sim, w_imp, 0.0, 10)
    sim.set_wall_enabled(w_imp, False)
    theta = _stir(sim, w_imp, theta, 10)
    sim.set_wall_enabled(w_imp, True)
    _stir(sim, w_imp, theta, 10)
    sim.remove_wall(w_imp)
    for _ in range(10):
        sim.step(ds.COLUMN.DT)
    h = hashlib.sha256(ds.state_digest(sim, walls=False).encode())
    h.update(np.asarray(sim.get_wall_force(w_col), np.float64).tobytes())
    refused = []
    for call in (lambda: sim.add_outlet(dem.HalfSpace((0.0, 0.0, 0.0), (0.0, -1.0, 0.0))),
                 lambda: sim.set_domain(*sim.get_domain(), on_escape="remove")):
        try:
            call()
            refused.append(None)
        except NotImplementedError as e:
            refused.append(str(e))
    return {"digest": h.hexdigest(), "refused": refused if comm is not None else None}
