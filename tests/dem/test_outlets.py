"""Outlets, the escape policy, and walls switched off or removed.

A silo (a square bin whose floor has a round orifice) discharges into a box outlet below
it. Every grain carries a tag in its inverse mass (1 + 1e-3 k for the k-th grain made), so
the test can follow each grain through the removals without asking the solver which grain
is which. What is compared:

* conservation, every step: grains made = grains inside + grains removed (number, and mass
  from the tags);
* the grains removed are the ones whose centres the step left in the outlet's box (a numpy
  test on positions), the survivors' tags close up in order, and the counts' masses are
  the sums of the removed tags' masses;
* the discharge rate from the counts against the rate from positions (grains crossing the
  plane under the floor), which can differ only by the grains between the plane and the
  outlet;
* removal inside the step against removal between steps with remove_grains (the
  documented mechanism), bit for bit, and against itself at 1 and 2 threads;
* on_escape="remove" against "refuse"; walls disabled and removed against free fall and a
  resting bed's load; bad input;
* the outlet's rate from the validation's flat-bottomed silo against Beverloo's law with
  its published constants, and the counted mass against the fill's.
"""

from __future__ import annotations

import hashlib
import pickle

import numpy as np
import pytest

from dem_scenes import G, add_wall, new_sim
from peclet import dem
from peclet.core import geom

DT = 2e-3
R = 0.05
OUT_LO, OUT_HI = (-0.6, -0.9, -0.6), (0.6, -0.4, 0.6)  # the outlet box, below the floor
PLANE = -0.1  # the underside of the floor: a grain below it has left the bin


def tag_mass(k):
    return 1.0 / (1.0 + 1e-3 * np.asarray(k, np.float64))


def silo(threads=1, outlet=True, on_escape="refuse", lo=(-1.0, -1.0, -1.0)):
    """(sim, outlet id): 1134 grains in a 1 x 1 bin over a floor with an orifice of
    diameter 8 grain radii, grain k of inverse mass 1 + 1e-3 k."""
    sim = new_sim(4000, lo, (1.0, 4.0, 1.0), R, threads=threads)
    sim.set_domain(lo, (1.0, 4.0, 1.0), on_escape=on_escape)
    sim.set_material_params(0.2, 0.0, 0.3)
    b = geom.SceneBuilder()
    sides = b.add_leaf("box", [0.5, 5.0, 0.5], translation=[0.0, 3.0, 0.0])
    add_wall(sim, b, sides, True, 0.2, 0.3)
    b = geom.SceneBuilder()
    slab = b.add_leaf("box", [0.6, 0.05, 0.6], translation=[0.0, -0.05, 0.0])
    hole = b.add_leaf("cylinder", [0.2, 0.2], translation=[0.0, -0.05, 0.0])
    add_wall(sim, b, b.add_difference(slab, hole), False, 0.2, 0.3)
    g = np.arange(-0.44, 0.441, 0.11)
    X, Y, Z = np.meshgrid(g, 0.3 + 0.11 * np.arange(14), g, indexing="ij")
    P = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    P += np.random.default_rng(1).uniform(-0.005, 0.005, P.shape)
    sim.set_positions(P.astype(np.float32))
    sim.set_inv_mass((1.0 + 1e-3 * np.arange(len(P))).astype(np.float32))
    return sim, (sim.add_outlet(dem.Box(OUT_LO, OUT_HI)) if outlet else None)


def in_box(P, lo=OUT_LO, hi=OUT_HI):
    P = np.asarray(P, np.float64)
    return ((P > np.asarray(lo)) & (P < np.asarray(hi))).all(axis=1)


def digest(sim) -> str:
    h = hashlib.sha256()
    for a in (sim.get_positions(), sim.get_velocities(), sim.get_angular_velocities(), sim.get_inv_mass()):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


@pytest.mark.slow
def test_silo_counts_are_the_grains_that_left_and_conserve_every_step():
    sim, outlet = silo()
    n0 = sim.num_particles
    tags = np.arange(n0)                     # the tag of each grain, in user order
    made = n0
    crossed = np.zeros(4000, bool)           # by tag: has been below the floor
    per_step_mass = 0.0
    removed_seen = 0
    for step in range(1, 1601):
        if step == 400:                      # grains in: a batch poured on top
            g = np.arange(-0.33, 0.331, 0.11)
            X, Z = np.meshgrid(g, g, indexing="ij")
            new = np.column_stack([X.ravel(), np.full(X.size, 3.5), Z.ravel()])
            sim.add_grains(new, inv_mass=1.0 + 1e-3 * np.arange(made, made + len(new)))
            tags = np.append(tags, np.arange(made, made + len(new)))
            made += len(new)
        before_n = sim.num_particles
        sim.step(DT)
        gone = sim.last_removed()
        counts = sim.get_outlet_counts(outlet)
        # the removed grains: where the step left them is inside the box, in ascending
        # index, in this step's numbering, and they are the tags the others close up over
        assert np.all(np.diff(gone.index) > 0) and np.all(gone.outlet == outlet)
        assert in_box(gone.position).all()
        assert np.array_equal(gone.inv_mass, (1.0 + 1e-3 * tags[gone.index]).astype(np.float32))
        assert counts.number == len(gone.index) == before_n - sim.num_particles
        assert counts.mass == pytest.approx(float(np.sum(1.0 / gone.inv_mass.astype(np.float64))), rel=1e-12)
        crossed[tags[gone.index]] = True
        tags = np.delete(tags, gone.index)
        assert np.array_equal(sim.get_inv_mass(), (1.0 + 1e-3 * tags).astype(np.float32))
        # no survivor is in the outlet
        P = sim.get_positions()
        assert not in_box(P).any()
        # conservation: in + initial = inside + removed
        assert made == sim.num_particles + counts.total_number
        inside_mass = float(np.sum(1.0 / sim.get_inv_mass().astype(np.float64)))
        assert float(np.sum(tag_mass(np.arange(made)))) == pytest.approx(inside_mass + counts.total_mass, rel=1e-6)
        crossed[tags[P[:, 1] < PLANE]] = True
        per_step_mass += counts.mass
        removed_seen += counts.number
    assert counts.total_number == removed_seen > 60, "the silo must discharge for the test to mean anything"
    assert counts.total_mass == pytest.approx(per_step_mass, rel=1e-12)
    # every removed grain had left the bin; what has left and is not removed is in flight
    in_flight = crossed[tags]
    assert crossed.sum() == counts.total_number + in_flight.sum()


def test_discharge_rate_from_counts_equals_rate_from_positions():
    sim, outlet = silo()
    tags = np.arange(sim.num_particles)
    crossed_at = np.full(sim.num_particles, -1)   # by tag: the step it was first below the plane
    removed_mass = []                              # per step, from the counts
    for step in range(1, 2001):
        sim.step(DT)
        gone = sim.last_removed()
        tags = np.delete(tags, gone.index)
        below = tags[(sim.get_positions()[:, 1] < PLANE) & (crossed_at[tags] < 0)]
        crossed_at[below] = step
        removed_mass.append(sim.get_outlet_counts(outlet).mass)
    t0, t1 = 600, 2000                                  # steady discharge
    T = (t1 - t0) * DT
    rate_counts = float(np.sum(removed_mass[t0:t1])) / T
    crossed = (crossed_at > t0) & (crossed_at <= t1)
    rate_positions = float(np.sum(tag_mass(np.flatnonzero(crossed)))) / T
    # the two can differ only by the grains between the plane and the outlet at the ends
    # of the window: a fall of 0.3, 0.25 time units, at most the discharge of that time
    assert rate_counts > 20.0
    assert rate_counts == pytest.approx(rate_positions, rel=0.25 / (T - 0.25))


def test_removal_in_the_step_is_remove_grains_after_it_bit_for_bit():
    # The outlet removes at the end of the step what remove_grains would remove after it:
    # the same survivors, storage order and warm starts, so the two runs stay bit-identical.
    a, outlet = silo()
    b, _ = silo(outlet=False)
    total = 0
    for _ in range(900):
        a.step(DT)
        b.step(DT)
        inside = np.flatnonzero(in_box(b.get_positions()))
        b.remove_grains(inside)
        total += len(inside)
        assert np.array_equal(a.last_removed().index, inside)
    assert total > 40 and total == a.get_outlet_counts(outlet).total_number
    assert digest(a) == digest(b)
    assert a.stats()["warm_starts"] == b.stats()["warm_starts"] > 0


@pytest.mark.slow
def test_removal_is_bit_identical_across_threads():
    runs = {}
    for threads in (1, 2, 4):
        sim, outlet = silo(threads=threads)
        sim.run(900, DT)
        runs[threads] = (digest(sim), sim.get_outlet_counts(outlet), sim.last_removed().index.tolist())
    assert runs[1] == runs[2] == runs[4]
    assert runs[1][1].total_number > 40


@pytest.mark.slow
def test_outlet_discharge_rate_of_a_flat_silo_is_beverloos():
    # The validation's flat-bottomed silo (peclet.validation.hopper: radius 6 d, orifice
    # 6 d, the case its fill-height check uses), filled 18 d deep and drained, with the
    # discharge counted by an outlet box 4-11 d below the floor instead of by positions.
    # Beverloo's W = C rho_b sqrt(g) (D0 - k d)^(5/2) with the published constants
    # (C 0.5-0.7, k 1-2, hopper.C_BAND and K_BAND) bounds the outlet's rate; the counted
    # mass and the mass left inside add up to the fill's.
    from peclet.validation import _common as V
    from peclet.validation import hopper as H
    silo_radius, orifice, fill = 6.0, 6.0, 18.0
    rng = np.random.default_rng(2)
    b, root, invert = H.silo_tree(silo_radius, orifice, 2.0 * fill + 8.0, "solid")
    spacing = 1.12 * V.D
    p = V.cylinder_lattice(silo_radius, 0.0, fill * 0.6 / ((np.pi / 6.0) * V.D ** 3 / spacing ** 3), spacing, rng)
    lo = (-silo_radius - 3.0, -H.PLATE - 12.0, -silo_radius - 3.0)
    hi = (silo_radius + 3.0, 2.0 * fill + 12.0, silo_radius + 3.0)
    sim = V.new_simulation(len(p), lo, hi, threads=1)
    V.add_wall(sim, b, root, invert=invert, restitution=V.BULK_RESTITUTION, friction=V.BULK_FRICTION)
    bp = geom.SceneBuilder()
    plug = V.add_wall(sim, bp, bp.add_leaf("cylinder", [0.5 * orifice + 1.0, 0.5 * H.PLATE],
                                           translation=[0.0, -0.5 * H.PLATE, 0.0]),
                      invert=False, restitution=V.BULK_RESTITUTION, friction=V.BULK_FRICTION)
    V.set_grains(sim, p, V.polydisperse_radii(len(p), H.RADIUS_SPREAD, rng))
    V.settle(sim, V.DT, max_time=30.0, min_time=6.0, speed=0.05)
    q = np.asarray(sim.get_positions(), np.float64)
    mass = 1.0 / np.asarray(sim.get_inv_mass(), np.float64)
    top = float(np.percentile(q[:, 1], 99.0))
    core = (np.hypot(q[:, 0], q[:, 2]) < silo_radius - 2.0) & (q[:, 1] > 2.0) & (q[:, 1] < top - 2.0)
    rho_b = float(mass[core].sum()) / (np.pi * (silo_radius - 2.0) ** 2 * (top - 4.0))
    outlet = sim.add_outlet(dem.Box((lo[0], -H.PLATE - 11.0, lo[2]), (hi[0], -H.PLATE - 4.0, hi[2])))
    sim.set_wall_transform(plug, (0.0, -1.0e3, 0.0), (0.0, 0.0, 0.0, 1.0))   # open
    times, out = [], []
    every = 25
    for k in range(1, 53):                                       # 13 time units
        sim.run(every, V.DT)
        times.append(k * every * V.DT)
        out.append(sim.get_outlet_counts(outlet).total_mass)
    t, m = np.asarray(times), np.asarray(out)
    steady = t > 3.0
    rate = float(np.polyfit(t[steady], m[steady], 1)[0])
    inside = float(np.sum(1.0 / np.asarray(sim.get_inv_mass(), np.float64)))
    assert inside + m[-1] == pytest.approx(float(mass.sum()), rel=1e-9)
    assert sim.get_outlet_counts(outlet).total_number == len(p) - sim.num_particles > 200
    low = H.beverloo_rate(orifice, rho_b, C=H.C_BAND[0], k=H.K_BAND[1], g=V.G)
    high = H.beverloo_rate(orifice, rho_b, C=H.C_BAND[1], k=H.K_BAND[0], g=V.G)
    assert low <= rate <= high, (rate, low, high, rho_b)


def test_run_log_holds_the_outlet_totals_and_a_removed_wall_at_zero_load(tmp_path):
    # every row: grains made = grains inside + grains the outlet took; at the end the mass
    # column is the fill's mass (from the tags) less the mass still inside
    pytest.importorskip("pandas")
    sim, outlet = silo()
    n0 = sim.num_particles
    total_mass = float(np.sum(tag_mass(np.arange(n0))))
    b = geom.SceneBuilder()
    lid = add_wall(sim, b, b.add_leaf("half_space", [0.0, -1.0, 0.0, -3.9]), False, 0.0, 0.0)
    sim.remove_wall(lid)
    path = tmp_path / "silo.csv"
    dem.run(sim, 1200, DT, log=path, log_every=100, progress=False)
    log = dem.read_log(path)
    assert list(log["step"]) == list(range(100, 1201, 100))
    assert ((log["num_particles"] + log[f"outlet{outlet}_number"]) == n0).all()
    assert log[f"outlet{outlet}_number"].iloc[-1] == sim.get_outlet_counts(outlet).total_number > 20
    assert (np.diff(log[f"outlet{outlet}_mass"]) >= 0).all()
    assert (log["escaped_number"] == 0).all() and (log["escaped_mass"] == 0).all()
    inside = float(np.sum(1.0 / sim.get_inv_mass().astype(np.float64)))
    assert log[f"outlet{outlet}_mass"].iloc[-1] == pytest.approx(total_mass - inside, rel=1e-6)
    assert (log[[f"wall{lid}_f{a}" for a in "xyz"]] == 0).all().all()


def test_contacts_stay_reported_after_an_outlet_step():
    # The last step's contacts, in the numbering after the removal, without the removed
    # grains': those of the same step taken without the outlet, renumbered.
    a, _ = silo()
    b, _ = silo(outlet=False)
    for _ in range(900):
        a.step(DT)
        b.step(DT)
        gone = a.last_removed().index
        if len(gone):
            break
        b.remove_grains(np.flatnonzero(in_box(b.get_positions())))
    assert len(gone), "no grain reached the outlet"
    ca, cb = a.get_contacts(), b.get_contacts()
    new_index = np.cumsum(~np.isin(np.arange(b.num_particles), gone)) - 1
    keep = ~np.isin(cb.i, gone) & ~np.isin(cb.j, gone)
    j = np.where(cb.j[keep] >= 0, new_index[cb.j[keep]], -1)
    assert np.array_equal(ca.i, new_index[cb.i[keep]]) and np.array_equal(ca.j, j)
    assert np.array_equal(ca.force_normal, cb.force_normal[keep])


@pytest.mark.slow
def test_escapes_are_refused_by_default_and_removed_on_request():
    # the domain's floor cuts through the outlet: a grain below it is outside the domain
    for policy in ("refuse", "remove"):
        sim, _ = silo(outlet=False, on_escape=policy, lo=(-1.0, -0.5, -1.0))
        assert sim.get_escape_policy() == policy
        n = sim.num_particles
        if policy == "refuse":
            with pytest.raises(dem.StepError, match="outside the domain") as err:
                sim.run(2000, DT)
            e = err.value
            assert e.reason == "outside_domain" and e.position_after[1] < -0.5 <= e.position_before[1]
            assert np.allclose(sim.get_positions()[e.grain], e.position_before)   # the state is unchanged
            assert sim.get_escape_counts().total_number == 0 and sim.num_particles == n
        else:
            for _ in range(2000):
                sim.step(DT)
                gone = sim.last_removed()
                assert np.all(gone.outlet == -1) and np.all(gone.position[:, 1] < -0.5)
                assert (sim.get_positions()[:, 1] >= -0.5).all()
            c = sim.get_escape_counts()
            assert c.total_number > 50 and sim.num_particles + c.total_number == n


def test_an_outlet_past_the_domain_takes_grains_the_domain_would_refuse():
    sim, outlet = silo(lo=(-1.0, -0.5, -1.0))      # refuse; the outlet reaches below -0.5
    n = sim.num_particles
    sim.run(2000, DT)
    c = sim.get_outlet_counts(outlet)
    assert c.total_number > 50 and sim.num_particles + c.total_number == n
    assert sim.get_escape_counts().total_number == 0


def test_regions_box_half_space_and_tree_take_the_grains_inside():
    pts = np.array([[0.0, 0.5, 0.0], [0.0, 1.5, 0.0], [0.3, 1.2, 0.0], [0.0, 2.5, 0.0]], np.float32)
    b = geom.SceneBuilder()
    ball = b.add_leaf("sphere", [0.5], translation=[0.0, 1.5, 0.0])
    tree = (*b.encode()[:2], ball)
    regions = {"box": (dem.Box((-1, 1, -1), (1, 2, 1)), [False, True, True, False]),
               "half_space": (dem.HalfSpace((0.0, 2.0, 0.0), (0.0, 1.0, 0.0)), [False, False, False, True]),
               "tree": (tree, [False, True, True, False])}
    for name, (region, inside) in regions.items():
        sim = new_sim(10, (-3, -3, -3), (3, 3, 3), 0.05, gravity=(0, 0, 0))
        k = sim.add_outlet(region)
        sim.set_positions(pts)
        assert (np.asarray(sim.outlet_sdf_at(k, pts)) < 0).tolist() == inside, name
        sim.step(DT)
        assert sim.last_removed().index.tolist() == np.flatnonzero(inside).tolist(), name
        assert sim.get_outlet_counts(k).number == sum(inside)


def test_removed_outlet_stops_taking_grains_and_keeps_its_totals():
    sim, outlet = silo()
    sim.run(900, DT)
    total = sim.get_outlet_counts(outlet)
    assert total.total_number > 0
    sim.remove_outlet(outlet)
    sim.set_domain((-1.0, -5.0, -1.0), (1.0, 4.0, 1.0))
    sim.run(300, DT)
    assert sim.get_outlet_counts(outlet).total_number == total.total_number
    assert sim.get_outlet_counts(outlet).number == 0
    assert in_box(sim.get_positions()).any()            # grains fall through it now
    assert sim.add_outlet(dem.Box(OUT_LO, OUT_HI)) == 1 and sim.num_outlets == 2


def test_disabled_wall_makes_no_contacts_and_carries_no_load():
    # one grain resting on a floor; the floor off, it falls freely: symplectic Euler gives
    # y_n = y_0 - g dt^2 n (n + 1) / 2 exactly (in float64; float32 to rounding)
    sim = new_sim(4, (-5, -5, -5), (5, 5, 5), 0.1)
    b = geom.SceneBuilder()
    add_wall(sim, b, b.add_leaf("half_space", [0.0, 1.0, 0.0, 0.0]), False, 0.0, 0.0)
    sim.set_positions([[0.0, 0.1, 0.0]])
    sim.set_inv_mass([1.0])
    sim.run(50, DT)
    assert -sim.get_wall_force(0)[1] == pytest.approx(G, rel=1e-4)
    y0 = float(sim.get_positions()[0, 1])
    sim.set_wall_enabled(0, False)
    assert not sim.get_wall_enabled(0)
    for n in range(1, 21):
        sim.step(DT)
        assert tuple(sim.get_wall_force(0)) == (0.0, 0.0, 0.0)
        assert float(sim.get_positions()[0, 1]) == pytest.approx(y0 - G * DT * DT * n * (n + 1) / 2, abs=1e-6)
    sim.set_wall_enabled(0, True)                 # on again: the grain is pushed back out and rests
    sim.run(200, DT)
    assert float(sim.get_positions()[0, 1]) == pytest.approx(0.1, abs=1e-4)
    assert -sim.get_wall_force(0)[1] == pytest.approx(G, rel=1e-3)


def test_removed_wall_keeps_the_other_ids_and_their_warm_starts():
    # A bed resting on the floor (wall 1) under a lid it does not touch (wall 0). Its weight
    # reaches the floor through warm-started impulses (four sweeps from cold carry a
    # fraction of it), so the floor load after the lid is removed says whether the floor
    # contacts kept theirs.
    sim = new_sim(400, (-2, -1, -2), (2, 8, 2), 0.1)
    sim.set_material_params(0.2, 0.0, 0.5)
    b = geom.SceneBuilder()
    add_wall(sim, b, b.add_leaf("half_space", [0.0, -1.0, 0.0, -6.0]), False, 0.0, 0.5)
    b = geom.SceneBuilder()
    add_wall(sim, b, b.add_leaf("box", [0.6, 4.0, 0.6], translation=[0, 4.0, 0]), True, 0.0, 0.5)
    g = np.arange(-0.48, 0.49, 0.21)
    X, Y, Z = np.meshgrid(g, 0.11 + 0.21 * np.arange(8), g, indexing="ij")
    sim.set_positions(np.column_stack([X.ravel(), Y.ravel(), Z.ravel()]).astype(np.float32))
    sim.set_inv_mass(np.ones(sim.num_particles, np.float32))
    sim.run(2500, DT)
    weight = G * sim.num_particles
    assert -sim.get_wall_force(1)[1] == pytest.approx(weight, rel=1e-3)
    sim.remove_wall(0)
    assert sim.num_walls == 2 and sim.wall_removed(0) and not sim.wall_removed(1)
    sim.step(DT)
    assert -sim.get_wall_force(1)[1] == pytest.approx(weight, rel=1e-3)
    for call in (lambda: sim.get_wall_force(0), lambda: sim.get_wall_torque(0), lambda: sim.wall_sdf_at(0, [[0, 0, 0]]),
                 lambda: sim.set_wall_enabled(0, True), lambda: sim.set_wall_velocity(0, (0, 0, 0), (0, 0, 0), (0, 0, 0)),
                 lambda: sim.remove_wall(0)):
        with pytest.raises(IndexError, match="wall 0 was removed"):
            call()
    assert add_wall(sim, b, 0, True, 0.0, 0.5) == 2   # a new wall takes a new id


def test_step_error_carries_its_fields_through_run_and_pickle():
    sim = new_sim(4, (-1, -1, -1), (1, 1, 1), 0.1, gravity=(0, 0, 0))
    sim.set_positions([[0.0, 0.0, 0.0], [0.5, 0.5, 0.5]])
    sim.set_velocities([[0.0, 0.0, 0.0], [0.0, 0.0, 300.0]])
    with pytest.raises(dem.StepError) as err:
        sim.run(5, DT)
    e = err.value
    assert "step 0 of 5" in str(e) and "outside the domain" in str(e)
    assert (e.reason, e.grain, e.count, e.wall) == ("outside_domain", 1, 1, None)
    assert e.position_before == pytest.approx((0.5, 0.5, 0.5))
    assert e.position_after == pytest.approx((0.5, 0.5, 0.5 + 300.0 * DT))
    back = pickle.loads(pickle.dumps(e))
    assert type(back) is dem.StepError and str(back) == str(e)
    assert (back.reason, back.grain, back.position_after) == (e.reason, e.grain, e.position_after)
    sim.set_velocities([[0.0, 0.0, 0.0], [0.0, 0.0, 3e38]])    # x + v dt overflows float32
    with pytest.raises(dem.StepError) as err:
        sim.step(10.0)
    assert err.value.reason == "non_finite" and err.value.grain == 1
    assert dem.StepError("plain").reason is None      # raised from Python: the fields are None


def test_bad_outlet_regions_and_wall_ids_are_refused_clearly():
    sim = new_sim(10, (-1, -1, -1), (1, 1, 1), 0.1)
    with pytest.raises(TypeError, match="an outlet region is"):
        sim.add_outlet(3)
    with pytest.raises(TypeError, match="an outlet region is"):
        sim.add_outlet(((0, 0, 0), (1, 1, 1)))          # a bare pair: Box((0, 0, 0), (1, 1, 1)) was meant
    with pytest.raises(ValueError, match="below hi"):
        sim.add_outlet(dem.Box((0, 0, 0), (1, 0, 1)))
    with pytest.raises(ValueError, match="non-zero"):
        sim.add_outlet(dem.HalfSpace((0, 0, 0), (0, 0, 0)))
    b = geom.SceneBuilder()
    sheet = b.add_mesh([[0, 0, 0], [1, 0, 0], [0, 0, 1]], [[0, 1, 2]], open_surface=True)
    thick = b.add_mesh([[0, 0, 0], [1, 0, 0], [0, 0, 1]], [[0, 1, 2]], open_surface=True, thickness=0.1)
    ints, reals = b.encode()[:2]
    with pytest.raises(ValueError, match="no inside"):
        sim.add_outlet((ints, reals, sheet))
    with pytest.raises(IndexError):
        sim.add_outlet((ints, reals, 7))
    assert sim.add_outlet((ints, reals, thick)) == 0  # a sheet with a thickness has an inside
    with pytest.raises(ValueError, match="on_escape"):
        sim.set_domain((-1, -1, -1), (1, 1, 1), on_escape="delete")
    for call in (lambda: sim.remove_wall(0), lambda: sim.set_wall_enabled(3, False), lambda: sim.get_wall_enabled(-1),
                 lambda: sim.get_outlet_counts(1), lambda: sim.remove_outlet(5)):
        with pytest.raises(IndexError, match="does not exist"):
            call()
    b = geom.SceneBuilder()
    add_wall(sim, b, b.add_leaf("sphere", [0.2]), False, 0.0, 0.0)
    with pytest.raises(TypeError, match="enabled must be True or False"):
        sim.set_wall_enabled(0, "yes")


@pytest.mark.slow
def test_checkpoint_keeps_outlets_policy_and_wall_switches(tmp_path):
    # grains leave the domain below y = -0.3, an outlet takes those at x > 0 above it
    sim, outlet = silo(on_escape="remove", lo=(-1.0, -0.3, -1.0))
    sim.add_outlet(dem.HalfSpace((0.0, 3.9, 0.0), (0.0, 1.0, 0.0)))
    sim.remove_outlet(1)
    half = sim.add_outlet(dem.Box((0.0, -0.35, -0.6), (0.6, -0.2, 0.6)))
    b = geom.SceneBuilder()
    spare = add_wall(sim, b, b.add_leaf("sphere", [0.05], translation=[0.9, 3.0, 0.9]), False, 0, 0)
    sim.set_wall_enabled(spare, False)
    lid = add_wall(sim, b, 0, False, 0, 0)
    sim.remove_wall(lid)
    sim.run(700, DT)
    path = tmp_path / "silo.ckpt"
    sim.save_checkpoint(path)
    back = dem.Simulation.load_checkpoint(path)
    assert back.get_escape_policy() == "remove" and back.num_outlets == 3 and back.num_walls == 4
    for k in range(3):
        assert back.get_outlet_counts(k) == sim.get_outlet_counts(k)
    assert back.get_escape_counts() == sim.get_escape_counts()
    assert not back.get_wall_enabled(spare) and back.wall_removed(lid)
    for a, c in zip(back.last_removed(), sim.last_removed()):
        assert np.array_equal(a, c)
    for s in (sim, back):
        s.run(500, DT)
    assert digest(sim) == digest(back)
    assert back.get_outlet_counts(half) == sim.get_outlet_counts(half) and sim.get_outlet_counts(half).total_number > 10
    assert back.get_escape_counts() == sim.get_escape_counts() and sim.get_escape_counts().total_number > 10
