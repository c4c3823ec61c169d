"""Bounded fuzzing of the Simulation API (issue 8, part 3).

Two hypothesis searches, both with a fixed example budget so the suite stays fast:

* add_analytic_wall's raw arrays: node_ints / node_reals / root built from a grammar
  that is mostly valid (so the compiler is reached) with malformed kinds, children,
  parameters, quaternions, scales and special floats mixed in. A call either returns a
  wall (whose SDF is then finite wherever it is evaluated, and which a few grains can be
  stepped against) or raises TypeError / ValueError / IndexError, adding nothing.
* random sequences of Simulation calls (a stateful machine): set_positions of random
  sizes and values, velocities, radii, steps and runs of random dt, wall transforms and
  velocities with random indices and quaternions, new walls, domains, periodicity. Every
  call either succeeds, with the state afterwards finite and inside the domain, or raises
  a clean Python exception and leaves the checkpoint bytes unchanged.

Run under AddressSanitizer + UBSan as described in docs/robustness.md, these searches are
what exercises the C++ core with hostile input; here they prove no crash, no hang and
no exception other than the documented ones.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

from peclet import _peclet, dem
from peclet.core import geom
from robust_scenes import encode

# Random calls make unit masses and steps past the reach cap on purpose; the advice a
# user would get for them is not what this file tests (tests/dem/test_advice.py is).
pytestmark = [pytest.mark.filterwarnings("ignore::peclet.dem.UnitMassWarning"),
              pytest.mark.filterwarnings("ignore::peclet.dem.StepSizeWarning")]

CLEAN = (TypeError, ValueError, IndexError)
EXAMPLES = int(os.environ.get("PECLET_FUZZ_EXAMPLES", "300"))
STATEFUL_EXAMPLES = int(os.environ.get("PECLET_FUZZ_RUNS", "80"))

LEAF_PARAMS = {1: 1, 2: 3, 3: 3, 4: 3, 5: 2, 6: 2, 7: 3, 8: 3, 10: 2, 11: 4, 12: 4}
BAD_KINDS = [0, 9, 13, 31, 35, -1, 2**31 - 1, -(2**31)]
SPECIAL = [0.0, -0.0, 1e-30, -1e-30, 1e30, -1e30, 3.4e38, -3.4e38, 1e-45, float("nan"), float("inf"),
           float("-inf")]

reasonable = st.floats(-20.0, 20.0, allow_nan=False, width=32)
any_real = st.one_of(reasonable, reasonable, reasonable, st.sampled_from(SPECIAL))


@st.composite
def node_arrays(draw):
    """(node_ints, node_reals, root) in the 3-int / 16-real layout, mostly well formed."""
    n = draw(st.integers(1, 7))
    ints, reals = [], []
    for i in range(n):
        r = [0.0] * 16
        if i > 0 and draw(st.booleans()):  # an operator over earlier nodes (or anything)
            op = draw(st.sampled_from([32, 33, 34, 32, 33, 34] + BAD_KINDS))
            pick = st.one_of(st.integers(0, i - 1), st.integers(0, i - 1), st.integers(-3, n + 3))
            ints += [op, draw(pick), draw(pick)]
        else:
            kind = draw(st.sampled_from(list(LEAF_PARAMS) * 3 + BAD_KINDS))
            ints += [kind, draw(st.sampled_from([-1, -1, -1, 0, 5])), -1]
            for k in range(LEAF_PARAMS.get(kind, 3)):
                r[k] = draw(st.one_of(st.floats(0.125, 5.0, width=32), any_real))
        r[8:11] = [draw(any_real) for _ in range(3)]
        q = draw(st.one_of(st.just([0.0, 0.0, 0.0, 1.0]),
                           st.lists(st.floats(-1, 1, width=32), min_size=4, max_size=4),
                           st.lists(any_real, min_size=4, max_size=4)))
        r[11:15] = q
        r[15] = draw(st.one_of(st.just(1.0), st.floats(0.25, 3.0, width=32), any_real))
        reals += r
    root = draw(st.one_of(st.just(n - 1), st.integers(-2, n + 2)))
    ni = np.array(ints, np.int64)
    nr = np.array(reals, np.float64)
    # occasionally break the layout itself
    cut = draw(st.sampled_from([None] * 8 + ["ints", "reals", "ints2d"]))
    if cut == "ints":
        ni = ni[:-1]
    elif cut == "reals":
        nr = nr[:-draw(st.integers(1, 16))]
    elif cut == "ints2d":
        ni = ni.reshape(n, 3)
    return ni, nr, root


def _moderate(nr) -> bool:
    """Every real is 0 or between 1e-6 and 1e6 in magnitude."""
    a = np.abs(np.asarray(nr, np.float64))
    return bool(np.all((a == 0) | ((a >= 1e-6) & (a <= 1e6))))


def _small_sim():
    sim = dem.Simulation(16)
    sim.set_num_threads(1)
    sim.set_domain((-30.0,) * 3, (30.0,) * 3)
    sim.set_gravity(0.0, -9.81, 0.0)
    sim.set_sphere_shape(0.4)
    return sim


PROBES = np.random.default_rng(11).uniform(-25.0, 25.0, (64, 3)).astype(np.float32)


@pytest.mark.slow   # EXAMPLES random trees, each compiled into a wall; the bit flips below stay fast
@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(arrays=node_arrays(), invert=st.booleans(), e=st.floats(0, 1), mu=st.floats(0, 2))
def test_add_analytic_wall_raw_arrays(arrays, invert, e, mu):
    ni, nr, root = arrays
    sim = _small_sim()
    sim.set_positions(PROBES[:8] * 0.5)
    before = _peclet.dem.checkpoint_dumps(sim._sim)
    try:
        wall = sim.add_analytic_wall(ni, nr, root, invert, e, mu)
    except CLEAN:
        assert sim.num_walls == 0
        assert _peclet.dem.checkpoint_dumps(sim._sim) == before
        return
    assert wall == 0 and sim.num_walls == 1
    sdf = sim.wall_sdf_at(wall, PROBES)
    assert sdf.shape == (64,)
    sim.set_wall_transform(wall, (0.5, -0.25, 0.0), (0.0, math.sin(0.3), 0.0, math.cos(0.3)))
    moved = sim.wall_sdf_at(wall, PROBES)
    if _moderate(nr):  # extreme parameters can still give NaN: test_extreme_parameters_*
        assert not np.isnan(sdf).any() and not np.isnan(moved).any(), "an accepted wall evaluates to NaN"
    for _ in range(3):  # grains against it: only a refused step may stop them
        try:
            sim.step(1e-2)
        except dem.StepError:
            break
    assert np.isfinite(sim.get_positions()).all()


def test_add_analytic_wall_bit_flips_of_a_real_tree():
    """Every single-entry corruption of a real tree (the impeller) is accepted or refused
    cleanly, never a crash."""
    from robust_scenes import impeller_tree
    ni0, nr0, root = impeller_tree()
    rng = np.random.default_rng(2)
    bad_ints = [-5, -1, 0, 9, 31, 35, 99, 2**31 - 1]
    bad_reals = [0.0, -1.0, 1e30, -1e30, float("nan"), float("inf"), 1e-30]
    outcomes = {"accepted": 0, "refused": 0}
    for k in range(ni0.size):
        for v in bad_ints:
            ni = ni0.copy()
            ni[k] = v
            sim = _small_sim()
            try:
                sim.add_analytic_wall(ni, nr0, root, False, 0.2, 0.5)
                outcomes["accepted"] += 1
                assert not np.isnan(sim.wall_sdf_at(0, PROBES)).any()
            except CLEAN:
                outcomes["refused"] += 1
    for k in rng.choice(nr0.size, 80, replace=False):
        for v in bad_reals:
            nr = nr0.copy()
            nr[k] = v
            sim = _small_sim()
            try:
                sim.add_analytic_wall(ni0, nr, root, False, 0.2, 0.5)
                outcomes["accepted"] += 1
                assert not np.isnan(sim.wall_sdf_at(0, PROBES)).any()
            except CLEAN:
                outcomes["refused"] += 1
    assert outcomes["refused"] > 0 and outcomes["accepted"] > 0


# -- random call sequences ---------------------------------------------------------------------

def _tree(kind: str):
    b = geom.SceneBuilder()
    if kind == "box":
        root = b.add_leaf("box", [3.0, 3.0, 3.0])
    elif kind == "floor":
        root = b.add_leaf("half_space", [0.0, 1.0, 0.0, -2.0])
    else:  # a small stirrer: shaft and two blades
        root = b.add_leaf("capsule", [0.3, 2.5])
        for a in (0.0, math.pi / 2):
            blade = b.add_leaf("box", [1.5, 0.2, 0.4], translation=[1.5 * math.cos(a), -1.0, 1.5 * math.sin(a)],
                               rotation=[0.0, math.sin(a / 2), 0.0, math.cos(a / 2)])
            root = b.add_union(root, blade)
    return (*encode(b), root)


TREES = {k: _tree(k) for k in ("box", "floor", "stirrer")}
CAPACITY = 24

coord = st.one_of(st.floats(-4.5, 4.5, width=32), st.floats(-4.5, 4.5, width=32), st.sampled_from(SPECIAL + [6.0]))
speed = st.one_of(st.floats(-20, 20, width=32), st.sampled_from(SPECIAL))
small_dt = st.one_of(st.floats(0.0, 0.05), st.sampled_from([0.0, -1e-3, 1e-50, 1.0, 10.0, float("nan"), 1e39]))
quat = st.one_of(st.lists(st.floats(-1, 1, width=32), min_size=4, max_size=4),
                 st.lists(st.sampled_from(SPECIAL + [1.0]), min_size=4, max_size=4),
                 st.lists(st.floats(-1, 1), min_size=3, max_size=5))
vec3 = st.one_of(st.lists(st.floats(-2, 2, width=32), min_size=3, max_size=3),
                 st.lists(st.sampled_from(SPECIAL), min_size=2, max_size=4))


class SimulationCalls(RuleBasedStateMachine):
    """A Simulation driven by random calls; refusals must be clean and change nothing."""

    def __init__(self):
        super().__init__()
        self.sim = dem.Simulation(CAPACITY)
        self.sim.set_num_threads(1)
        self.sim.set_domain((-5.0,) * 3, (5.0,) * 3)
        self.sim.set_gravity(0.0, -9.81, 0.0)
        self.sim.set_sphere_shape(0.3)
        self.sim.add_analytic_wall(*TREES["box"], True, 0.3, 0.5)
        self.calls = 0

    def _try(self, call, *clean):
        """Run one call; a refusal must be one of the clean kinds and leave the bytes alone."""
        before = _peclet.dem.checkpoint_dumps(self.sim._sim)
        try:
            call()
        except clean or CLEAN:
            assert _peclet.dem.checkpoint_dumps(self.sim._sim) == before, "a refused call changed the state"
        self.calls += 1

    @rule(data=st.data(), n=st.integers(0, CAPACITY + 3), spread=st.sampled_from([0.5, 1.0, 4.0]))
    def set_positions(self, data, n, spread):
        if data.draw(st.booleans()):  # a typical lattice-ish fill
            rng = np.random.default_rng(data.draw(st.integers(0, 2**16)))
            p = rng.uniform(-spread, spread, (n, 3))
        else:
            p = np.array([[data.draw(coord) for _ in range(3)] for _ in range(n)]).reshape(n, 3)
        shape = data.draw(st.sampled_from(["ok"] * 6 + ["2col", "flat", "f64", "int"]))
        if shape == "2col":
            p = p[:, :2]
        elif shape == "flat":
            p = p.ravel()
        elif shape == "int":
            p = np.clip(np.nan_to_num(p, posinf=0, neginf=0), -9, 9).astype(np.int32)
        elif shape == "ok":
            with np.errstate(over="ignore"):
                p = p.astype(np.float32)  # values float32 cannot hold become inf: refused as such
        self._try(lambda: self.sim.set_positions(p))

    @rule(data=st.data(), extra=st.sampled_from([0, 0, 0, 1, -1]))
    def set_velocities(self, data, extra):
        n = max(self.sim.num_particles + extra, 0)
        v = np.array([[data.draw(speed) for _ in range(3)] for _ in range(n)]).reshape(n, 3)
        self._try(lambda: self.sim.set_velocities(v))

    @rule(data=st.data())
    def set_radii(self, data):
        n = self.sim.num_particles
        r = np.array([data.draw(st.one_of(st.floats(0.1, 0.6), st.sampled_from(SPECIAL))) for _ in range(n)])
        self._try(lambda: self.sim.set_radii(r))

    @rule(data=st.data())
    def set_inv_mass(self, data):
        n = self.sim.num_particles
        m = np.array([data.draw(st.one_of(st.floats(0.0, 2.0), st.sampled_from(SPECIAL))) for _ in range(n)])
        self._try(lambda: self.sim.set_inv_mass(m))

    @rule(dt=small_dt)
    def step(self, dt):
        self._try(lambda: self.sim.step(dt), *CLEAN, dem.StepError)

    @rule(n=st.integers(0, 20), dt=small_dt)
    def run(self, n, dt):
        before = self.sim.time
        try:
            self.sim.run(n, dt)
        except dem.StepError:
            pass  # earlier steps of the run are committed; the refused one is not
        except CLEAN:
            assert self.sim.time == before

    @rule(wall=st.integers(-1, 4), t=vec3, q=quat)
    def set_wall_transform(self, wall, t, q):
        self._try(lambda: self.sim.set_wall_transform(wall, t, q))

    @rule(wall=st.integers(-1, 4), lin=vec3, ang=vec3, c=vec3)
    def set_wall_velocity(self, wall, lin, ang, c):
        self._try(lambda: self.sim.set_wall_velocity(wall, lin, ang, c))

    @precondition(lambda self: self.sim.num_walls < 4)
    @rule(kind=st.sampled_from(sorted(TREES)), invert=st.booleans(), e=st.floats(-0.5, 1.5), mu=st.floats(-1, 2))
    def add_wall(self, kind, invert, e, mu):
        self._try(lambda: self.sim.add_analytic_wall(*TREES[kind], invert, e, mu))

    @rule(lo=st.lists(st.floats(-8, 0, width=32), min_size=3, max_size=3),
          hi=st.lists(st.floats(0, 8, width=32), min_size=3, max_size=3))
    def set_domain(self, lo, hi):
        self._try(lambda: self.sim.set_domain(lo, hi))

    @rule(flags=st.lists(st.sampled_from([False, False, True, 2, "x"]), min_size=3, max_size=3))
    def periodicity(self, flags):
        self._try(lambda: self.sim.enable_periodicity(*flags))

    @rule(e=st.floats(-0.5, 1.5), beta=st.floats(-0.5, 1.5), mu=st.floats(-1.0, 3.0))
    def material(self, e, beta, mu):
        self._try(lambda: self.sim.set_material_params(e, beta, mu))

    @rule(p=st.integers(-1, 8), v=st.integers(-1, 8))
    def iterations(self, p, v):
        self._try(lambda: self.sim.set_solver_iterations(p, v))

    @rule(wall=st.integers(-1, 4), n=st.integers(0, 40), scale=st.sampled_from([1.0, 10.0, 1e30]))
    def sdf(self, wall, n, scale):
        pts = np.random.default_rng(n).uniform(-scale, scale, (n, 3))
        try:
            d = self.sim.wall_sdf_at(wall, pts)
        except CLEAN:
            return
        assert d.shape == (n,) and not np.isnan(d).any()

    @invariant()
    def state_is_finite_and_inside(self):
        x = self.sim.get_positions()
        assert len(x) <= CAPACITY
        assert np.isfinite(x).all() and np.isfinite(self.sim.get_velocities()).all()
        lo, hi = self.sim.get_domain()
        assert ((x >= np.float32(lo)) & (x <= np.float32(hi))).all(), "a grain is outside the domain"


SimulationCalls.TestCase.settings = settings(max_examples=STATEFUL_EXAMPLES, stateful_step_count=40, deadline=None,
                                             suppress_health_check=[HealthCheck.too_slow])
# STATEFUL_EXAMPLES sequences of 40 calls: the slow tier
test_random_call_sequences = pytest.mark.slow(SimulationCalls.TestCase)


@pytest.mark.parametrize("seed", range(4))
def test_randomised_stirring_sequences(seed):
    """Plain random driving (no shrinking): set_positions of random sizes, steps of random
    dt and random absolute wall poses, interleaved, on a stirred box."""
    rng = np.random.default_rng(seed)
    sim = dem.Simulation(CAPACITY)
    sim.set_num_threads(1)
    sim.set_domain((-5.0,) * 3, (5.0,) * 3)
    sim.set_gravity(0.0, -9.81, 0.0)
    sim.set_sphere_shape(0.3)
    sim.set_material_params(0.3, 0.0, 0.4)
    box = sim.add_analytic_wall(*TREES["box"], True, 0.3, 0.5)
    stirrer = sim.add_analytic_wall(*TREES["stirrer"], False, 0.3, 0.5)
    refused = 0
    for _ in range(300):
        r = rng.random()
        try:
            if r < 0.1:
                n = int(rng.integers(0, CAPACITY + 1))
                sim.set_positions(rng.uniform(-2.7, 2.7, (n, 3)))
            elif r < 0.4:
                a = rng.uniform(0, 4 * math.pi)
                sim.set_wall_transform(stirrer, rng.uniform(-0.5, 0.5, 3), (0.0, math.sin(a / 2), 0.0, math.cos(a / 2)))
                sim.set_wall_velocity(stirrer, (0, 0, 0), (0, rng.uniform(-5, 5), 0), (0, 0, 0))
            else:
                sim.step(float(rng.choice([0.0, 1e-3, 5e-3, 2e-2, 0.2])))
        except dem.StepError:
            refused += 1
        x = sim.get_positions()
        assert np.isfinite(x).all()
        assert (np.abs(x) <= 5.0).all()
    assert sim.num_walls == 2 and box == 0


# -- known gaps found by the fuzzing (geometry layer; see docs/robustness.md) -----------------

def _leaf(kind, params, translation=(0.0, 0.0, 0.0), scale=1.0):
    r = np.zeros(16)
    r[:len(params)] = params
    r[8:11] = translation
    r[14] = 1.0
    r[15] = scale
    return np.array([kind, -1, -1], np.int32), r


@pytest.mark.parametrize("kind, params, translation, scale", [
    (8, [1.0, 2.0, 0.5], (1e30, 0.0, 0.0), 1.0),       # ellipsoid seen from far away
    (8, [1e-30, 2e-30, 5e-31], (0.0, 0.0, 0.0), 1.0),  # ellipsoid with tiny semi-axes
    (11, [0.0, 3.4e38, 0.0, 0.0], (0.0, 0.0, 0.0), 1.0),  # half_space, |n|^2 overflows
    (11, [0.0, 1e-45, 0.0, 0.0], (0.0, 0.0, 0.0), 1.0),   # half_space, |n|^2 underflows
    (11, [0.0, 1.0, 0.0, 0.0], (0.0, 0.0, 0.0), 1e-45),   # a denormal scale
], ids=["ellipsoid-far", "ellipsoid-tiny", "half-space-huge-normal", "half-space-tiny-normal", "denormal-scale"])
def test_extreme_parameters_are_refused_or_evaluate_finite(kind, params, translation, scale):
    ni, nr = _leaf(kind, params, translation, scale)
    sim = _small_sim()
    try:
        wall = sim.add_analytic_wall(ni, nr, 0, False, 0.2, 0.5)
    except ValueError:
        return  # refusing them is one way to fix it
    assert not np.isnan(sim.wall_sdf_at(wall, PROBES)).any()
