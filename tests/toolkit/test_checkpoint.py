"""Checkpoints: a resumed run is bit-identical to an uninterrupted one; bad files are refused."""

from __future__ import annotations

import os
import struct

import numpy as np
import pytest

from toolkit_scenes import DT, turn
from peclet import _peclet, dem
from peclet.core import geom

N_FIRST, N_SECOND = 40, 60
HEADER = 32  # magic 8, version 4, byte order 4, payload size 8, checksum 8


def _state(sim):
    return {"x": sim.get_positions(), "v": sim.get_velocities(), "w": sim.get_angular_velocities(),
            "q": sim.get_orientations()}


def _assert_bitwise(a, b):
    for key in a:
        assert a[key].tobytes() == b[key].tobytes(), f"{key} differs"


def _stir(sim, w_imp, first, count):
    dem.run(sim, count, DT, every=count, before_step=lambda s, i: turn(s, w_imp, first + i), progress=False)


@pytest.mark.parametrize("resume_threads", [1, 2])
def test_resumed_run_is_bitwise_identical(settled_column, tmp_path, resume_threads):
    # the thread count is not state: a run resumed on 2 threads must still match 1 thread
    sim_a, _, w_imp = settled_column
    sim_a.set_rolling_friction(0.05)
    sim_a.set_wall_material(w_imp, 0.3, 0.6)
    blob = _peclet.dem.checkpoint_dumps(sim_a._sim)
    sim_b = dem.Simulation.load_checkpoint(_write(tmp_path / "b0.ckpt", blob))
    sim_b.set_num_threads(1)

    _stir(sim_a, w_imp, 0, N_FIRST + N_SECOND)       # A: uninterrupted

    _stir(sim_b, w_imp, 0, N_FIRST)                  # B: stop, save, load into a new object, go on
    sim_b.save_checkpoint(tmp_path / "b.ckpt")
    del sim_b
    sim_c = dem.Simulation.load_checkpoint(tmp_path / "b.ckpt")
    sim_c.set_num_threads(resume_threads)
    _stir(sim_c, w_imp, N_FIRST, N_SECOND)

    _assert_bitwise(_state(sim_a), _state(sim_c))
    assert sim_a.time == sim_c.time
    assert sim_a.max_overlap() == sim_c.max_overlap()
    np.testing.assert_array_equal(sim_a.get_wall_force(w_imp), sim_c.get_wall_force(w_imp))


def test_warm_start_matters_so_the_test_above_is_sharp(settled_column, tmp_path):
    # the same resume, but with the warm-start memory dropped (set_positions resets it):
    # the trajectories part, so the checkpoint's warm-start section is doing real work
    sim_a, _, w_imp = settled_column
    _stir(sim_a, w_imp, 0, N_FIRST)
    sim_a.save_checkpoint(tmp_path / "a.ckpt")
    sim_b = dem.Simulation.load_checkpoint(tmp_path / "a.ckpt")
    sim_b.set_num_threads(1)
    sim_b.set_positions(sim_b.get_positions())      # same grains, no warm start
    _stir(sim_a, w_imp, N_FIRST, N_SECOND)
    _stir(sim_b, w_imp, N_FIRST, N_SECOND)
    assert sim_a.get_positions().tobytes() != sim_b.get_positions().tobytes()


def test_everything_is_restored(tmp_path):
    sim = dem.Simulation(50)
    sim.set_domain((-1, -2, -3), (4, 5, 6))
    sim.enable_periodicity(True, False, True)
    sim.set_gravity(0.5, -9.0, 0.25)
    sim.set_sphere_shape(0.5)
    sim.set_global_scale(0.8)
    sim.set_material_params(0.3, 0.1, 0.7)
    sim.set_rolling_friction(0.02)
    sim.set_solver_iterations(6, 3)
    sim.set_dt(1.5e-3)
    from peclet import builders
    w = builders.column(2.0, 3.0).add_to(sim, 0.4, 0.45)
    sim.set_wall_transform(w, (0.1, 0.2, 0.3), builders.quat_about((0, 1, 0), 0.5))
    sim.set_wall_velocity(w, (1.0, 0.0, 0.0), (0.0, 2.0, 0.0), (0.5, 0.0, 0.0))
    sim.set_positions([[0.0, 1.0, 0.0], [0.5, 1.5, 0.2], [-0.5, 0.8, 0.1]])
    sim.set_velocities([[0.1, 0.2, 0.3], [0.0, -1.0, 0.0], [0.4, 0.0, 0.0]])
    sim.set_angular_velocities([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0]])
    sim.set_inv_mass([1.0, 0.5, 0.0])
    sim.set_scales([1.0, 1.2, 0.8])
    sim.set_inv_inertia([3.0, 4.0, 5.0])
    sim.run(5)
    sim.save_checkpoint(tmp_path / "s.ckpt")
    got = dem.Simulation.load_checkpoint(tmp_path / "s.ckpt")

    assert got.capacity == 50
    assert got.get_domain() == sim.get_domain()
    assert got._sim.get_periodic() == (True, False, True)
    assert got.get_gravity() == sim.get_gravity()
    assert got.get_radii().tobytes() == sim.get_radii().tobytes()
    assert got.get_material_params() == sim.get_material_params()
    assert got.get_rolling_friction() == sim.get_rolling_friction()
    assert got.get_solver_iterations() == (6, 3)
    assert got.get_dt() == sim.get_dt()
    assert got.time == sim.time and got.time > 0
    assert got.num_walls == 1
    assert got.get_wall_transform(w) == sim.get_wall_transform(w)
    assert got.get_wall_velocity(w) == sim.get_wall_velocity(w)
    assert got._sim.get_wall_material(w) == sim._sim.get_wall_material(w)
    for getter in ("get_positions", "get_velocities", "get_angular_velocities", "get_orientations",
                   "get_inv_mass", "get_scales", "get_inv_inertia"):
        assert getattr(got, getter)().tobytes() == getattr(sim, getter)().tobytes(), getter
    probe = np.array([[0.0, 1.0, 0.0], [1.9, 0.1, 0.3]], np.float32)
    assert got.wall_sdf_at(w, probe).tobytes() == sim.wall_sdf_at(w, probe).tobytes()
    # and the bytes themselves round-trip
    assert (_peclet.dem.checkpoint_dumps(got._sim) == (tmp_path / "s.ckpt").read_bytes())


def _write(path, data):
    path.write_bytes(data)
    return path


@pytest.fixture
def good_bytes(tmp_path):
    sim = dem.Simulation(10)
    sim.set_positions([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    sim.run(2, 1e-3)
    sim.save_checkpoint(tmp_path / "good.ckpt")
    assert not [p for p in os.listdir(tmp_path) if ".tmp" in p]   # written atomically
    return (tmp_path / "good.ckpt").read_bytes()


def test_truncated_file_is_refused(good_bytes, tmp_path):
    for cut in (len(good_bytes) - 1, len(good_bytes) // 2, HEADER, 20, 5, 0):
        with pytest.raises(ValueError, match="peclet checkpoint"):
            dem.Simulation.load_checkpoint(_write(tmp_path / "t.ckpt", good_bytes[:cut]))


def test_corrupt_file_is_refused(good_bytes, tmp_path):
    for at in (HEADER, len(good_bytes) // 2, len(good_bytes) - 1):
        bad = bytearray(good_bytes)
        bad[at] ^= 0x10
        with pytest.raises(ValueError, match="checksum"):
            dem.Simulation.load_checkpoint(_write(tmp_path / "c.ckpt", bytes(bad)))


def test_foreign_and_future_files_are_refused(good_bytes, tmp_path):
    with pytest.raises(ValueError, match="signature"):
        dem.Simulation.load_checkpoint(_write(tmp_path / "f.ckpt", b"\x89PNG\r\n\x1a\n" + bytes(100)))
    with pytest.raises(ValueError, match="signature"):
        dem.Simulation.load_checkpoint(_write(tmp_path / "f.ckpt", b"x, y, z\n1, 2, 3\n" * 10))
    newer = good_bytes[:8] + struct.pack("<I", 99) + good_bytes[12:]
    with pytest.raises(ValueError, match="version 99"):
        dem.Simulation.load_checkpoint(_write(tmp_path / "v.ckpt", newer))
    with pytest.raises(ValueError, match="follow the end"):
        dem.Simulation.load_checkpoint(_write(tmp_path / "j.ckpt", good_bytes + b"junk"))
    with pytest.raises(FileNotFoundError):
        dem.Simulation.load_checkpoint(tmp_path / "missing.ckpt")


def test_consistent_checksum_but_inconsistent_content_is_refused(good_bytes, tmp_path):
    # a well-formed header around a payload whose grain count exceeds the capacity: the
    # semantic checks, not only the checksum, stand between a file and a Simulation
    from peclet._peclet import dem as core
    sim = dem.Simulation(10)
    sim.set_positions(np.zeros((3, 3)))
    payload = bytearray(core.checkpoint_dumps(sim._sim)[HEADER:])
    # MODL section: tag 4 + length 8, then capacity int64
    assert payload[:4] == b"MODL"
    payload[12:20] = struct.pack("<q", 2)
    blob = good_bytes[:16] + struct.pack("<Q", len(payload)) + struct.pack("<Q", _fnv1a64(bytes(payload))) + payload
    with pytest.raises(ValueError, match="exceed"):
        dem.Simulation.load_checkpoint(_write(tmp_path / "s.ckpt", bytes(blob)))


def _fnv1a64(data: bytes) -> int:
    h = 0xcbf29ce484222325
    for byte in data:
        h = ((h ^ byte) * 0x100000001b3) & 0xFFFFFFFFFFFFFFFF
    return h


def _sections(payload: bytes):
    """[(tag, body)] of a checkpoint payload: 4-byte tag, u64 length, body."""
    out, at = [], 0
    while at < len(payload):
        tag, (size,) = payload[at:at + 4], struct.unpack("<Q", payload[at + 4:at + 12])
        out.append((tag, payload[at + 12:at + 12 + size]))
        at += 12 + size
    return out


def _checkpoint(version: int, sections) -> bytes:
    payload = b"".join(tag + struct.pack("<Q", len(body)) + body for tag, body in sections)
    return (b"\x89PECLCK\n" + struct.pack("<II", version, 0x0A0B0C0D)
            + struct.pack("<QQ", len(payload), _fnv1a64(payload)) + payload)


# What version 5 added to the file of a simulation without materials, cohesion or
# thermostat (checkpoint.cpp): MODL's material table (one material, no pair given) and
# thermostat (off) before its wall count, escape policy and outlet count; each WALL's
# material id (-1) after its restitution and friction; GRNS's empty array of material
# ids; a bond byte (0) after each WARM entry; DIAG's per-material loads (none). Version 4
# is the same file without them.
_V5_MODL = struct.pack("<IBI", 1, 1, 0) + struct.pack("<Bff", 0, 0.0, 0.0)


def _as_version_4(sections):
    out = []
    for tag, body in _as_version_5(sections):
        if tag == b"MODL":   # ... materials, u64 walls, u8 escape policy, u64 outlets
            assert body[-17 - len(_V5_MODL):-17] == _V5_MODL
            body = body[:-17 - len(_V5_MODL)] + body[-17:]
        elif tag == b"WALL":  # node ints, node reals, root, invert, e, mu, then the material id
            (n_ints,) = struct.unpack_from("<Q", body, 0)
            (n_reals,) = struct.unpack_from("<Q", body, 8 + 4 * n_ints)
            at = 8 + 4 * n_ints + 8 + 4 * n_reals + 8 + 1 + 8
            assert struct.unpack_from("<i", body, at) == (-1,)
            body = body[:at] + body[at + 4:]
        elif tag == b"GRNS":
            assert body[-8:] == struct.pack("<Q", 0)
            body = body[:-8]
        elif tag == b"WARM":
            (rows,) = struct.unpack_from("<Q", body, 4)
            head = 12 + 4 * rows + 8
            (count,) = struct.unpack_from("<Q", body, head - 8)
            entries = [body[head + 33 * k:head + 33 * k + 33] for k in range(count)]
            assert all(e[32] == 0 for e in entries) and len(body) == head + 33 * count
            body = body[:head] + b"".join(e[:32] for e in entries)
        elif tag == b"DIAG":
            assert body[-12:] == struct.pack("<iQ", 0, 0)
            body = body[:-12]
        out.append((tag, body))
    return out


def _fresh_three():
    sim = dem.Simulation(10)
    sim.set_positions([[0.0, 5.0, 0.0], [3.0, 1.0, 0.0], [-3.0, 3.0, 2.0]])
    sim.set_velocities([[0.1, 0.0, 0.0], [0.0, 0.2, 0.0], [0.0, 0.0, 0.3]])
    sim.set_scales([1.0, 1.1, 0.9])
    return sim


def _as_version_5(sections):
    """The sections of a current (version 6) file of a simulation without grain shapes, in
    version 5's layout: without the shape count that ends MODL and the shape ids that end
    GRNS (empty: a u64 count of 0)."""
    out = []
    for tag, body in sections:
        if tag == b"MODL":
            assert body[-8:] == struct.pack("<Q", 0), "the simulation has grain shapes"
            body = body[:-8]
        elif tag == b"GRNS":
            assert body[-8:] == struct.pack("<Q", 0), "the grains have shape ids"
            body = body[:-8]
        out.append((tag, body))
    return out


def _as_version_3(sections):
    """The sections of a version 4 checkpoint without outlets as version 3 wrote them:
    without the escape policy and outlet count of MODL, the switches of WALL, and the
    escape counts and removed grains of DIAG."""
    cut = {b"MODL": lambda body: body[:-9], b"WALL": lambda body: body[:-2], b"DIAG": lambda body: body[:12]}
    assert b"OUTL" not in [tag for tag, _ in sections]
    return [(tag, cut.get(tag, lambda body: body)(body)) for tag, body in sections]


def test_version_5_files_load_without_shapes_and_continue_bit_for_bit(tmp_path):
    # version 5 had no grain shapes: the same state written in its layout resumes as the
    # current file does
    sim = _periodic_box()
    sim.run(10, 2e-3)
    blob = _peclet.dem.checkpoint_dumps(sim._sim)
    assert struct.unpack("<I", blob[8:12]) == (6,)
    old = dem.Simulation.load_checkpoint(_write(tmp_path / "v5.ckpt",
                                                _checkpoint(5, _as_version_5(_sections(blob[HEADER:])))))
    new = dem.Simulation.load_checkpoint(_write(tmp_path / "v6.ckpt", blob))
    for resumed in (old, new):
        resumed.run(10, 2e-3)
    _assert_bitwise(_state(old), _state(new))
    assert old.num_shapes == 0 and (old.get_grain_shapes() == 0).all()


def test_version_5_files_of_materials_and_cohesion_load_and_continue_bit_for_bit(tmp_path):
    # what version 5 wrote of materials (ids, a pair table with a liquid bridge, bonds)
    # is version 6's less the shapes: it loads with them and continues as the current file
    sim = _periodic_box()
    bridge = dem.LiquidBridge(0.07, 10.0, 0.002)
    sim.set_pair_material(0, 1, 0.2, 0.6, cohesion=bridge)
    sim.set_material_ids(np.arange(sim.num_particles) % 2)
    sim.run(10, 2e-3)
    blob = _peclet.dem.checkpoint_dumps(sim._sim)
    old = dem.Simulation.load_checkpoint(_write(tmp_path / "v5.ckpt",
                                                _checkpoint(5, _as_version_5(_sections(blob[HEADER:])))))
    new = dem.Simulation.load_checkpoint(_write(tmp_path / "v6.ckpt", blob))
    assert (old.get_material_ids() == sim.get_material_ids()).all()
    assert old.get_pair_material(0, 1) == sim.get_pair_material(0, 1) and sim.get_pair_material(0, 1).cohesion is not None
    for resumed in (old, new):
        resumed.run(10, 2e-3)
    _assert_bitwise(_state(old), _state(new))


def test_version_4_files_load_as_material_zero_and_continue_bit_for_bit(tmp_path):
    # version 4 had no materials, bonds or thermostat: the same simulation (with a wall and
    # an outlet) written in its layout loads with every grain of material 0 and continues
    # as the version 5 file does
    sim = _periodic_box()
    b = geom.SceneBuilder()
    ball = b.add_leaf("sphere", [0.3], translation=[4.2, 4.2, 4.2])
    sim.add_analytic_wall(*b.encode()[:2], ball, False, 0.0, 0.0)
    sim.add_outlet(dem.Box((0.0, 0.0, 0.0), (0.2, 0.2, 0.2)))
    sim.run(10, 2e-3)
    blob = _peclet.dem.checkpoint_dumps(sim._sim)
    assert struct.unpack("<I", blob[8:12]) == (6,)
    v4 = _checkpoint(4, _as_version_4(_sections(blob[HEADER:])))
    old = dem.Simulation.load_checkpoint(_write(tmp_path / "v4.ckpt", v4))
    new = dem.Simulation.load_checkpoint(_write(tmp_path / "v6.ckpt", blob))
    assert (old.get_material_ids() == 0).all() and old.get_thermostat() is None
    assert not old.get_pair_material(0, 0).given and old.get_wall_material_id(0) is None
    assert old.num_outlets == 1
    for resumed in (old, new):
        resumed.run(10, 2e-3)
    _assert_bitwise(_state(old), _state(new))


def test_version_3_files_load_without_outlets_or_switches(tmp_path):
    sim = _periodic_box()
    sim.run(5, 2e-3)
    b = geom.SceneBuilder()
    ball = b.add_leaf("sphere", [0.3], translation=[4.2, 4.2, 4.2])
    sim.add_analytic_wall(*b.encode()[:2], ball, False, 0.0, 0.0)
    sim.run(5, 2e-3)
    blob = _peclet.dem.checkpoint_dumps(sim._sim)
    assert struct.unpack("<I", blob[8:12]) == (6,)
    old = dem.Simulation.load_checkpoint(_write(tmp_path / "v3.ckpt",
                                                _checkpoint(3, _as_version_3(_as_version_4(_sections(blob[HEADER:]))))))
    new = dem.Simulation.load_checkpoint(_write(tmp_path / "v6.ckpt", blob))
    assert old.get_escape_policy() == "refuse" and old.num_outlets == 0 and old.get_wall_enabled(0)
    assert old.num_shapes == 0
    for resumed in (old, new):
        resumed.run(10, 2e-3)
    _assert_bitwise(_state(old), _state(new))


def test_version_1_files_load_with_grains_in_user_order(tmp_path):
    # version 1 had no storage order (grains were stored in user order): written by hand
    # from a current file (version 6, which less its shape, material and outlet fields is
    # version 3's, whose grain section is version 2's) of a simulation that has not stepped,
    # whose storage order is the user's, by dropping the trailing user-index array of the
    # grain section
    sim = _fresh_three()
    blob = _peclet.dem.checkpoint_dumps(sim._sim)
    assert struct.unpack("<I", blob[8:12]) == (6,)
    sections = _as_version_3(_as_version_4(_sections(blob[HEADER:])))
    tags = [tag for tag, _ in sections]
    grains = sections[tags.index(b"GRNS")][1]
    n = 3
    assert grains[-(8 + 4 * n):] == struct.pack("<Q", n) + struct.pack("<3i", 0, 1, 2)
    sections[tags.index(b"GRNS")] = (b"GRNS", grains[:-(8 + 4 * n)])
    got = dem.Simulation.load_checkpoint(_write(tmp_path / "v1.ckpt", _checkpoint(1, sections)))
    for getter in ("get_positions", "get_velocities", "get_scales"):
        assert getattr(got, getter)().tobytes() == getattr(sim, getter)().tobytes(), getter


# A file the version-3 peclet wrote (tests/toolkit/data/make_version_3_checkpoint.py, run
# with the core of b4cf53b): a column with walls, friction, rolling friction and warm
# starts, and the digest of the state 60 steps on as that peclet computed it.
VERSION_3_DIGEST = "dea494b4b380e024fc655c0433fc1fd5f1e8a1847b63210962521f88c365a39d"


def test_a_file_the_version_3_peclet_wrote_continues_as_it_did():
    import importlib.util
    from pathlib import Path
    spec = importlib.util.spec_from_file_location(
        "make_version_3_checkpoint", Path(__file__).parent / "data" / "make_version_3_checkpoint.py")
    v3 = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(v3)
    blob = v3.FILE.read_bytes()
    assert blob[8:12] == struct.pack("<I", 3)
    assert _warm_memory(_sections(blob[HEADER:]))[2], "the file holds warm starts"
    sim = dem.Simulation.load_checkpoint(v3.FILE)
    assert sim.num_walls == 1
    assert (sim.get_material_ids() == 0).all() and sim.get_thermostat() is None
    assert sim.get_wall_material_id(0) is None
    sim.run(v3.CONTINUE_STEPS, v3.DT)
    assert v3.digest(sim) == VERSION_3_DIGEST


def test_user_indices_that_are_not_a_permutation_are_refused(tmp_path):
    sim = _fresh_three()
    sections = _as_version_3(_as_version_4(_sections(_peclet.dem.checkpoint_dumps(sim._sim)[HEADER:])))
    tags = [tag for tag, _ in sections]
    grains = sections[tags.index(b"GRNS")][1]
    sections[tags.index(b"GRNS")] = (b"GRNS", grains[:-12] + struct.pack("<3i", 0, 2, 2))
    with pytest.raises(ValueError, match="not a permutation"):
        dem.Simulation.load_checkpoint(_write(tmp_path / "p.ckpt", _checkpoint(2, sections)))


def _warm_memory(sections):
    """(cache_dt, start, entries) of the WARM section: CSR by stored grain (n + 1 starts),
    each entry (key, lambda_n, lambda_t xyz, lambda_r xyz); a key >= 0 is a stored grain."""
    warm = dict(sections)[b"WARM"]
    (cache_dt,), (rows,) = struct.unpack_from("<f", warm, 0), struct.unpack_from("<Q", warm, 4)
    start = struct.unpack_from(f"<{rows}i", warm, 12)
    (count,) = struct.unpack_from("<Q", warm, 12 + 4 * rows)
    entries = [struct.unpack_from("<i7f", warm, 20 + 4 * rows + 32 * k) for k in range(count)]
    assert len(warm) == 20 + 4 * rows + 32 * count
    return cache_dt, start, entries


def _periodic_box(n_side=9, spacing=1.05, seed=5):
    """A fully periodic box of colliding grains: pairs cross the z faces every step."""
    ext = n_side * spacing
    sim = dem.Simulation(n_side ** 3)
    sim.set_domain((0.0, 0.0, 0.0), (ext, ext, ext))
    sim.enable_periodicity(True, True, True)
    sim.set_gravity(0.0, 0.0, 0.0)
    sim.set_sphere_shape(0.5)
    sim.set_global_scale(1.0)
    sim.set_material_params(0.5, 0.0, 0.3)
    sim.set_rolling_friction(0.05)
    g = (np.arange(n_side) + 0.5) * spacing
    p = np.column_stack([a.ravel() for a in np.meshgrid(g, g, g, indexing="ij")])
    rng = np.random.default_rng(seed)
    sim.set_positions(np.ascontiguousarray((p + rng.uniform(-0.02, 0.02, p.shape)) % ext, np.float32))
    sim.set_velocities(np.ascontiguousarray(rng.normal(0.0, 3.0, p.shape), np.float32))
    return sim


def test_version_2_warm_start_memory_continues_bit_for_bit(tmp_path):
    # Version 2 kept each pair's warm start under its smaller grain; version 3 keeps it
    # under the grain the pair search met first, which a periodic wrap makes the larger
    # one. The same memory rewritten in version 2's layout (entries moved under the other
    # grain, impulses reversed to be oriented for it) must continue bit for bit.
    sim = _periodic_box()
    sim.run(20, 2e-3)
    blob = _peclet.dem.checkpoint_dumps(sim._sim)
    sections = _as_version_3(_as_version_4(_sections(blob[HEADER:])))
    tags = [tag for tag, _ in sections]
    cache_dt, start, entries = _warm_memory(sections)
    rows = len(start)
    groups = [[] for _ in range(rows - 1)]
    moved = 0
    for grain in range(rows - 1):
        for key, *impulses in entries[start[grain]:start[grain + 1]]:
            if 0 <= key < grain:
                groups[key].append((grain, impulses[0], *(-x for x in impulses[1:])))
                moved += 1
            else:
                groups[grain].append((key, *impulses))
    assert moved > 0, "no pair kept under its larger grain: the scene does not test the layout"
    body = [e for group in groups for e in group]
    starts = np.cumsum([0] + [len(group) for group in groups]).tolist()
    sections[tags.index(b"WARM")] = (b"WARM", struct.pack("<fQ", cache_dt, rows) + struct.pack(f"<{rows}i", *starts)
                                     + struct.pack("<Q", len(body)) + b"".join(struct.pack("<i7f", *e) for e in body))
    old = dem.Simulation.load_checkpoint(_write(tmp_path / "v2.ckpt", _checkpoint(2, sections)))
    new = dem.Simulation.load_checkpoint(_write(tmp_path / "v4.ckpt", blob))
    for resumed in (old, new):
        resumed.run(10, 2e-3)
    _assert_bitwise(_state(old), _state(new))
    assert old.stats()["warm_starts"] == new.stats()["warm_starts"] > 0


# an entry's fields: key 0, lambda_n 1, lambda_t 2-4, lambda_r 5-7
@pytest.mark.parametrize("field, value, match", [
    (1, float("nan"), "non-finite impulse"), (1, -1.0, "negative normal impulse"),
    (3, float("inf"), "non-finite impulse"), (7, float("nan"), "non-finite impulse"),
    ("dt", float("nan"), "time step"), ("dt", -2e-3, "time step")])
def test_warm_start_values_no_step_leaves_are_refused(tmp_path, field, value, match):
    # A step leaves every impulse finite and each normal impulse >= 0 (without a bond); a
    # file that says otherwise would be refused by every following step (non-finite
    # velocities), so it is refused at loading, naming the entry. The unmodified memory
    # loads. (Written in version 3's layout, whose entries carry no bond.)
    sim = _periodic_box()
    sim.run(3, 2e-3)
    version = 3
    sections = _as_version_3(_as_version_4(_sections(_peclet.dem.checkpoint_dumps(sim._sim)[HEADER:])))
    tags = [tag for tag, _ in sections]
    cache_dt, start, entries = _warm_memory(sections)
    assert entries, "no warm-start entry to corrupt"

    def with_memory(dt, body):
        out = list(sections)
        out[tags.index(b"WARM")] = (b"WARM", struct.pack("<fQ", dt, len(start)) + struct.pack(f"<{len(start)}i", *start)
                                    + struct.pack("<Q", len(body)) + b"".join(struct.pack("<i7f", *e) for e in body))
        return _write(tmp_path / "w.ckpt", _checkpoint(version, out))

    dem.Simulation.load_checkpoint(with_memory(cache_dt, entries))
    body = [list(e) for e in entries]
    if field == "dt":
        path = with_memory(value, body)
    else:
        body[len(body) // 2][field] = value
        path = with_memory(cache_dt, body)
    with pytest.raises(ValueError, match=match):
        dem.Simulation.load_checkpoint(path)


def test_warm_start_memory_holds_each_contact_of_the_step_once():
    # After a step the memory holds one entry per contact of that step, under one of its
    # two grains, with the impulses that contact applied. Checked against the step's start:
    # (1) every pair whose gap is below the sum of the two grains' reaches (broad_phase.cpp:
    # min(1.5 |v| dt + 0.025 r, r) each; no gravity here) is there once and no pair beyond
    # it is (a 1e-4 band for float32 rounding); (2) momentum: without gravity or walls, a
    # grain's velocity change is its inverse mass times the sum of its contacts' impulses,
    # lambda_n along the start-of-step normal plus lambda_t, which adds up only with the
    # right impulses in the right entries. A commit that wrote an entry twice, or a row's
    # impulses into another contact's entry, fails it.
    dt = 2e-3
    sim = _periodic_box()
    sim.run(19, dt)
    x0, v0 = sim.get_positions().astype(np.float64), sim.get_velocities().astype(np.float64)
    r, inv_m = sim.get_radii().astype(np.float64), sim.get_inv_mass().astype(np.float64)
    lo, hi = (np.asarray(corner, np.float64) for corner in sim.get_domain())
    sim.run(1, dt)
    dv_solver = sim.get_velocities().astype(np.float64) - v0
    stats = sim.stats()
    sections = _as_version_3(_as_version_4(_sections(_peclet.dem.checkpoint_dumps(sim._sim)[HEADER:])))
    _, start, entries = _warm_memory(sections)
    n = sim.num_particles
    ids = np.frombuffer(dict(sections)[b"GRNS"][-4 * n:], "<i4")  # stored grain -> user index
    assert len(start) == n + 1 and start[0] == 0 and start[-1] == len(entries)
    assert len(entries) == stats["particle_contacts"] + stats["wall_contacts"] > 0

    d = x0[:, None, :] - x0[None, :, :]
    d -= (hi - lo) * np.round(d / (hi - lo))
    dist = np.linalg.norm(d, axis=2)
    gap = dist - (r[:, None] + r[None, :])
    reach = np.minimum(1.5 * dt * np.linalg.norm(v0, axis=1) + 0.025 * r, r)
    cut = reach[:, None] + reach[None, :]
    pairs, dv = set(), np.zeros_like(v0)
    for grain in range(n):
        a = int(ids[grain])
        for key, lambda_n, *lambda_t in entries[start[grain]:start[grain + 1]]:
            assert 0 <= key < n and key != grain  # a box without walls
            b = int(ids[key])
            assert frozenset((a, b)) not in pairs, f"the pair ({a}, {b}) twice"
            assert gap[a, b] < cut[a, b] + 1e-4, f"the pair ({a}, {b}) was out of reach"
            pairs.add(frozenset((a, b)))
            impulse = lambda_n * d[a, b] / dist[a, b] + np.asarray(lambda_t[:3])  # on a; the normal is from b to a
            dv[a] += inv_m[a] * impulse
            dv[b] -= inv_m[b] * impulse
    must = np.triu(gap < cut - 1e-4, 1)
    assert {frozenset((int(a), int(b))) for a, b in zip(*np.nonzero(must))} <= pairs
    assert len(pairs) > 100
    assert np.abs(dv - dv_solver).max() < 1e-5 * np.abs(dv_solver).max()


def test_a_save_that_cannot_be_written_names_the_path_asked_for(tmp_path):
    sim = dem.Simulation(4)
    sim.set_positions([[0.0, 0.0, 0.0]])
    path = tmp_path / "missing" / "state.ckpt"
    with pytest.raises(FileNotFoundError) as err:
        sim.save_checkpoint(path)
    assert err.value.filename == str(path) and ".tmp" not in str(err.value)
    assert not (tmp_path / "missing").exists() and os.listdir(tmp_path) == []
