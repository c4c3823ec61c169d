"""Every public Simulation call validates its arguments (issue 8, part 1).

Each bad call must raise TypeError (wrong kind of value: bool, complex, object, str,
None where a number is expected), ValueError (right kind, wrong shape, non-finite, out
of range, not representable in float32) or IndexError (a wall that does not exist), with
a message naming the argument and saying what was expected. A refused call must leave
the simulation exactly as it was: the checkpoint bytes before and after are compared.

Malformed CSG trees (unknown kinds, cycles, bad parameters) are tests/geom's; here only
the arguments add_analytic_wall itself adds are covered.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from peclet import _peclet, dem
from peclet.core import geom
from robust_scenes import box_sim, encode

NAN, INF = float("nan"), float("inf")
OK_POS = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], np.float32)


def _sim():
    sim, wall = box_sim()
    sim.set_positions(OK_POS)
    sim.set_dt(1e-3)
    return sim, wall


def _box_arrays():
    b = geom.SceneBuilder()
    root = b.add_leaf("box", [1.0, 1.0, 1.0])
    return (*encode(b), root)


def _wall_args(**over):
    ni, nr, root = _box_arrays()
    args = dict(node_ints=ni, node_reals=nr, root=root, invert=True, restitution=0.2, friction=0.5)
    args.update(over)
    return args


def _snapshot(sim) -> bytes:
    return _peclet.dem.checkpoint_dumps(sim._sim)


# (id, call(sim, wall), exception, regex the message must match)
CASES = [
    # -- set_domain ---------------------------------------------------------------------------
    ("domain-lo-equals-hi", lambda s, w: s.set_domain((0, 0, 0), (1, 0, 1)), ValueError, r"lo .* below hi"),
    ("domain-lo-above-hi", lambda s, w: s.set_domain((5, -5, -5), (-5, 5, 5)), ValueError, r"below hi"),
    ("domain-equal-in-float32", lambda s, w: s.set_domain((-5, -5, 1.0), (5, 5, 1.00000001)), ValueError,
     r"below hi .*float32"),
    ("domain-nan", lambda s, w: s.set_domain((NAN, -5, -5), (5, 5, 5)), ValueError, r"lo .*non-finite"),
    ("domain-inf", lambda s, w: s.set_domain((-5, -5, -5), (5, INF, 5)), ValueError, r"hi .*non-finite"),
    ("domain-beyond-float32", lambda s, w: s.set_domain((-1e39, -5, -5), (5, 5, 5)), ValueError,
     r"lo .*does not fit in float32"),
    ("domain-extent-overflows", lambda s, w: s.set_domain((-3e38,) * 3, (3e38,) * 3), ValueError,
     r"extent .*overflows float32"),
    ("domain-two-values", lambda s, w: s.set_domain((0, 0), (1, 1)), ValueError, r"lo must be 3 real numbers"),
    ("domain-four-values", lambda s, w: s.set_domain((-5,) * 3, (5,) * 4), ValueError, r"hi must be 3 real numbers"),
    ("domain-scalar", lambda s, w: s.set_domain(-5.0, 5.0), ValueError, r"lo must be 3 real numbers"),
    ("domain-bool", lambda s, w: s.set_domain((True, False, True), (5, 5, 5)), TypeError, r"lo .*bool"),
    ("domain-complex", lambda s, w: s.set_domain((-5, -5, -5j), (5, 5, 5)), TypeError, r"lo .*complex"),
    ("domain-str", lambda s, w: s.set_domain("abc", (5, 5, 5)), TypeError, r"lo .*string"),
    ("domain-none", lambda s, w: s.set_domain(None, (5, 5, 5)), TypeError, r"lo .*object"),
    ("domain-excludes-grains", lambda s, w: s.set_domain((0.5, -5, -5), (5, 5, 5)), ValueError,
     r"set_domain would leave 1 grain\(s\) outside the domain.*grain 0"),
    # -- enable_periodicity --------------------------------------------------------------------
    ("periodic-two", lambda s, w: s.enable_periodicity(2, False, False), TypeError, r"px must be True or False"),
    ("periodic-str", lambda s, w: s.enable_periodicity(False, "yes", False), TypeError, r"py must be True or False"),
    ("periodic-float", lambda s, w: s.enable_periodicity(False, False, 1.0), TypeError, r"pz must be True or False"),
    ("periodic-none", lambda s, w: s.enable_periodicity(None, False, False), TypeError, r"px"),
    # -- set_gravity ---------------------------------------------------------------------------
    ("gravity-nan", lambda s, w: s.set_gravity(0.0, NAN, 0.0), ValueError, r"gy must be finite"),
    ("gravity-inf", lambda s, w: s.set_gravity(-INF, 0.0, 0.0), ValueError, r"gx must be finite"),
    ("gravity-beyond-float32", lambda s, w: s.set_gravity(0.0, 0.0, 1e39), ValueError, r"gz .*float32"),
    ("gravity-str", lambda s, w: s.set_gravity("0", -9.81, 0.0), TypeError, r"gx must be a real number"),
    ("gravity-bool", lambda s, w: s.set_gravity(0.0, True, 0.0), TypeError, r"gy must be a real number"),
    ("gravity-complex", lambda s, w: s.set_gravity(0.0, -9.81j, 0.0), TypeError, r"gy must be a real number"),
    ("gravity-none", lambda s, w: s.set_gravity(0.0, None, 0.0), TypeError, r"gy must be a real number"),
    # -- radius and scale ----------------------------------------------------------------------
    ("radius-zero", lambda s, w: s.set_sphere_shape(0.0), ValueError, r"radius must be > 0"),
    ("radius-negative", lambda s, w: s.set_sphere_shape(-0.4), ValueError, r"radius must be > 0"),
    ("radius-nan", lambda s, w: s.set_sphere_shape(NAN), ValueError, r"radius must be finite"),
    ("radius-inf", lambda s, w: s.set_sphere_shape(INF), ValueError, r"radius must be finite"),
    ("radius-rounds-to-zero", lambda s, w: s.set_sphere_shape(1e-50), ValueError, r"radius .*rounds to 0"),
    ("radius-square-underflows", lambda s, w: s.set_sphere_shape(1e-25), ValueError, r"grain radius .*range"),
    ("radius-square-overflows", lambda s, w: s.set_sphere_shape(1e25), ValueError, r"grain radius .*range"),
    ("radius-str", lambda s, w: s.set_sphere_shape("0.4"), TypeError, r"radius must be a real number"),
    ("radius-bool", lambda s, w: s.set_sphere_shape(True), TypeError, r"radius must be a real number"),
    ("scale-zero", lambda s, w: s.set_global_scale(0.0), ValueError, r"scale must be > 0"),
    ("scale-negative", lambda s, w: s.set_global_scale(-1.0), ValueError, r"scale must be > 0"),
    ("scale-nan", lambda s, w: s.set_global_scale(NAN), ValueError, r"scale must be finite"),
    ("scale-radius-overflows", lambda s, w: s.set_global_scale(1e30), ValueError, r"grain radius .*range"),
    ("scale-list", lambda s, w: s.set_global_scale([0.4]), TypeError, r"scale must be a real number"),
    # -- materials -----------------------------------------------------------------------------
    ("restitution-negative", lambda s, w: s.set_material_params(-0.1, 0.0, 0.5), ValueError,
     r"restitution must be >= 0"),
    ("restitution-above-one", lambda s, w: s.set_material_params(1.1, 0.0, 0.5), ValueError,
     r"restitution must be <= 1"),
    ("restitution-nan", lambda s, w: s.set_material_params(NAN, 0.0, 0.5), ValueError, r"restitution must be finite"),
    ("tangential-above-one", lambda s, w: s.set_material_params(0.2, 1.5, 0.5), ValueError,
     r"tangential_restitution must be <= 1"),
    ("tangential-negative", lambda s, w: s.set_material_params(0.2, -0.5, 0.5), ValueError,
     r"tangential_restitution must be >= 0"),
    ("friction-negative", lambda s, w: s.set_material_params(0.2, 0.0, -0.5), ValueError, r"friction must be >= 0"),
    ("friction-inf", lambda s, w: s.set_material_params(0.2, 0.0, INF), ValueError, r"friction must be finite"),
    ("friction-str", lambda s, w: s.set_material_params(0.2, 0.0, "0.5"), TypeError, r"friction must be a real"),
    ("material-bool", lambda s, w: s.set_material_params(False, 0.0, 0.5), TypeError, r"restitution must be a real"),
    ("rolling-negative", lambda s, w: s.set_rolling_friction(-0.1), ValueError, r"mu_r must be >= 0"),
    ("rolling-nan", lambda s, w: s.set_rolling_friction(NAN), ValueError, r"mu_r must be finite"),
    # -- solver settings -----------------------------------------------------------------------
    ("iterations-negative", lambda s, w: s.set_solver_iterations(-1, 4), ValueError, r"position_iters must be >= 0"),
    ("iterations-both-zero", lambda s, w: s.set_solver_iterations(0, 0), ValueError, r"both 0.*at least one"),
    ("iterations-huge", lambda s, w: s.set_solver_iterations(4, 2**40), ValueError, r"velocity_iters must be <= "),
    ("iterations-float", lambda s, w: s.set_solver_iterations(4.0, 4), TypeError, r"position_iters must be an integer"),
    ("iterations-bool", lambda s, w: s.set_solver_iterations(4, True), TypeError, r"velocity_iters must be an integer"),
    ("iterations-str", lambda s, w: s.set_solver_iterations("4", 4), TypeError, r"position_iters must be an integer"),
    ("threads-zero", lambda s, w: s.set_num_threads(0), ValueError, r"n must be >= 1"),
    ("threads-huge", lambda s, w: s.set_num_threads(10**6), ValueError, r"n must be <= "),
    ("threads-float", lambda s, w: s.set_num_threads(2.0), TypeError, r"n must be an integer"),
    # -- time step -----------------------------------------------------------------------------
    ("set-dt-zero", lambda s, w: s.set_dt(0.0), ValueError, r"dt must be > 0"),
    ("set-dt-negative", lambda s, w: s.set_dt(-1e-3), ValueError, r"dt must be > 0"),
    ("set-dt-nan", lambda s, w: s.set_dt(NAN), ValueError, r"dt must be finite"),
    ("set-dt-rounds-to-zero", lambda s, w: s.set_dt(1e-50), ValueError, r"dt .*rounds to 0"),
    ("set-dt-str", lambda s, w: s.set_dt("1e-3"), TypeError, r"dt must be a real number"),
    ("step-negative", lambda s, w: s.step(-1e-3), ValueError, r"dt must be >= 0"),
    ("step-nan", lambda s, w: s.step(NAN), ValueError, r"dt must be finite"),
    ("step-inf", lambda s, w: s.step(INF), ValueError, r"dt must be finite"),
    ("step-beyond-float32", lambda s, w: s.step(1e39), ValueError, r"dt .*float32"),
    ("step-rounds-to-zero", lambda s, w: s.step(1e-50), ValueError, r"dt .*rounds to 0"),
    ("step-str", lambda s, w: s.step("1e-3"), TypeError, r"dt must be a real number"),
    ("step-none", lambda s, w: s.step(None), TypeError, r"dt must be a real number"),
    ("step-bool", lambda s, w: s.step(True), TypeError, r"dt must be a real number"),
    ("step-complex", lambda s, w: s.step(1e-3 + 0j), TypeError, r"dt must be a real number"),
    ("run-negative-count", lambda s, w: s.run(-1), ValueError, r"n_steps must be >= 0"),
    ("run-float-count", lambda s, w: s.run(10.0), TypeError, r"n_steps must be an integer"),
    ("run-negative-dt", lambda s, w: s.run(10, -1e-3), ValueError, r"dt must be > 0"),
    ("run-zero-dt", lambda s, w: s.run(10, 0.0), ValueError, r"dt must be > 0"),
    # -- per-grain state -----------------------------------------------------------------------
    ("positions-bool", lambda s, w: s.set_positions(np.ones((2, 3), bool)), TypeError, r"positions .*dtype bool"),
    ("positions-complex", lambda s, w: s.set_positions(OK_POS.astype(complex)), TypeError,
     r"positions .*dtype complex"),
    ("positions-object", lambda s, w: s.set_positions(np.array([[0, 0, None]], object)), TypeError,
     r"positions .*dtype object"),
    ("positions-str", lambda s, w: s.set_positions("0 0 0"), TypeError, r"positions .*string"),
    ("positions-str-array", lambda s, w: s.set_positions(np.array([["0", "0", "0"]])), TypeError,
     r"positions .*dtype <U1"),
    ("positions-none", lambda s, w: s.set_positions(None), TypeError, r"positions must hold real numbers"),
    ("positions-ragged", lambda s, w: s.set_positions([[0, 0, 0], [1, 0]]), TypeError, r"positions must be an array"),
    ("positions-two-columns", lambda s, w: s.set_positions(np.zeros((2, 2))), ValueError,
     r"positions must have shape \(N, 3\), got \(2, 2\)"),
    ("positions-flat", lambda s, w: s.set_positions(np.zeros(3)), ValueError, r"positions must have shape \(N, 3\)"),
    ("positions-3d", lambda s, w: s.set_positions(np.zeros((2, 3, 1))), ValueError,
     r"positions must have shape \(N, 3\)"),
    ("positions-nan", lambda s, w: s.set_positions(np.array([[0, 0, 0], [0, NAN, 0]])), ValueError,
     r"positions holds a non-finite value nan at index \(1, 1\)"),
    ("positions-inf", lambda s, w: s.set_positions(np.array([[INF, 0, 0]], np.float32)), ValueError,
     r"positions holds a non-finite value"),
    ("positions-beyond-float32", lambda s, w: s.set_positions(np.array([[1e39, 0, 0]])), ValueError,
     r"positions value 1e\+39 .*does not fit in float32"),
    ("positions-over-capacity", lambda s, w: s.set_positions(np.zeros((65, 3))), ValueError,
     r"65 grains exceed the capacity of 64"),
    ("positions-outside-domain", lambda s, w: s.set_positions(np.array([[0, 0, 0], [0, 0, 5.5]])), ValueError,
     r"positions put 1 grain\(s\) outside the domain.*grain 1"),
    ("add-grains-over-capacity", lambda s, w: s.add_grains(np.zeros((63, 3))), ValueError,
     r"65 grains exceed the capacity of 64"),
    ("add-grains-outside-domain", lambda s, w: s.add_grains([[0, 0, 0], [0, 9, 0]]), ValueError,
     r"add_grains would put 1 grain\(s\) outside the domain.*grain 1"),
    ("add-grains-velocities-short", lambda s, w: s.add_grains([[0, 0, 0]], velocities=[[0, 0]]), ValueError,
     r"velocities must have shape \(1, 3\)"),
    ("add-grains-radius-zero", lambda s, w: s.add_grains([[0, 0, 0]], radii=[0.0]), ValueError,
     r"radii must be > 0"),
    ("add-grains-inv-mass-negative", lambda s, w: s.add_grains([[0, 0, 0]], inv_mass=[-1.0]), ValueError,
     r"inv_mass must be >= 0"),
    ("remove-grains-out-of-range", lambda s, w: s.remove_grains([1, 2]), IndexError, r"grain 2 does not exist \(2"),
    ("remove-grains-negative", lambda s, w: s.remove_grains([-1]), IndexError, r"grain -1 does not exist"),
    ("remove-grains-repeated", lambda s, w: s.remove_grains([0, 0]), ValueError, r"must not repeat"),
    ("remove-grains-float", lambda s, w: s.remove_grains([0.0]), TypeError, r"indices must be an integer array"),
    ("velocities-wrong-count", lambda s, w: s.set_velocities(np.zeros((3, 3))), ValueError,
     r"velocities must have shape \(2, 3\), got \(3, 3\).*2 grains"),
    ("velocities-two-columns", lambda s, w: s.set_velocities(np.zeros((2, 2))), ValueError,
     r"velocities must have shape \(2, 3\)"),
    ("velocities-nan", lambda s, w: s.set_velocities(np.full((2, 3), NAN)), ValueError, r"velocities .*non-finite"),
    ("velocities-beyond-float32", lambda s, w: s.set_velocities(np.full((2, 3), -1e40)), ValueError,
     r"velocities .*float32"),
    ("velocities-bool", lambda s, w: s.set_velocities(np.zeros((2, 3), bool)), TypeError, r"velocities .*bool"),
    ("spin-wrong-count", lambda s, w: s.set_angular_velocities(np.zeros((1, 3))), ValueError,
     r"angular velocities must have shape \(2, 3\)"),
    ("spin-inf", lambda s, w: s.set_angular_velocities(np.full((2, 3), INF)), ValueError,
     r"angular velocities .*non-finite"),
    ("inv-mass-negative", lambda s, w: s.set_inv_mass(np.array([1.0, -1.0])), ValueError,
     r"inv_mass must be >= 0.*grain 1"),
    ("inv-mass-nan", lambda s, w: s.set_inv_mass(np.array([1.0, NAN])), ValueError, r"inv_mass .*non-finite"),
    ("inv-mass-wrong-count", lambda s, w: s.set_inv_mass(np.ones(3)), ValueError, r"inv_mass must have shape \(2,\)"),
    ("inv-mass-column", lambda s, w: s.set_inv_mass(np.ones((2, 1))), ValueError, r"inv_mass must have shape \(2,\)"),
    ("inv-mass-scalar", lambda s, w: s.set_inv_mass(1.0), ValueError, r"inv_mass must have shape \(2,\)"),
    ("inv-mass-bool", lambda s, w: s.set_inv_mass(np.ones(2, bool)), TypeError, r"inv_mass .*bool"),
    ("inv-inertia-negative", lambda s, w: s.set_inv_inertia(np.array([-1.0, 1.0])), ValueError,
     r"inv_inertia must be >= 0.*grain 0"),
    ("inv-inertia-wrong-count", lambda s, w: s.set_inv_inertia(np.ones(1)), ValueError,
     r"inv_inertia must have shape \(2,\)"),
    ("scales-zero", lambda s, w: s.set_scales(np.array([1.0, 0.0])), ValueError, r"scales must be > 0.*grain 1"),
    ("scales-negative", lambda s, w: s.set_scales(np.array([-1.0, 1.0])), ValueError, r"scales must be > 0"),
    ("scales-nan", lambda s, w: s.set_scales(np.array([NAN, 1.0])), ValueError, r"scales .*non-finite"),
    ("scales-radius-overflows", lambda s, w: s.set_scales(np.array([1.0, 1e25])), ValueError,
     r"grain radius .*range"),
    ("scales-complex", lambda s, w: s.set_scales(np.ones(2, complex)), TypeError, r"scales .*complex"),
    ("radii-zero", lambda s, w: s.set_radii(np.array([0.3, 0.0])), ValueError, r"radii must be > 0.*grain 1"),
    ("radii-negative", lambda s, w: s.set_radii(np.array([-0.3, 0.3])), ValueError, r"radii must be > 0"),
    ("radii-inf", lambda s, w: s.set_radii(np.array([INF, 0.3])), ValueError, r"radii .*non-finite"),
    ("radii-huge", lambda s, w: s.set_radii(np.array([1e30, 0.3])), ValueError, r"grain radius .*range"),
    ("radii-float32-max", lambda s, w: s.set_radii(np.array([0.5, 3.4e38])), ValueError, r"radi.*range"),
    ("radii-wrong-count", lambda s, w: s.set_radii(np.full(4, 0.3)), ValueError, r"radii must have shape \(2,\)"),
    # -- add_analytic_wall ---------------------------------------------------------------------
    ("wall-ints-float", lambda s, w: s.add_analytic_wall(**_wall_args(node_ints=np.array([3.0, -1, -1]))),
     TypeError, r"node_ints must be an integer array, got dtype float64"),
    ("wall-ints-bool", lambda s, w: s.add_analytic_wall(**_wall_args(node_ints=np.array([True, False, False]))),
     TypeError, r"node_ints must be an integer array, got dtype bool"),
    ("wall-ints-str", lambda s, w: s.add_analytic_wall(**_wall_args(node_ints="3 -1 -1")), TypeError, r"node_ints"),
    ("wall-ints-2d", lambda s, w: s.add_analytic_wall(**_wall_args(node_ints=np.array([[3, -1, -1]]))), ValueError,
     r"node_ints must be a 1-D array"),
    ("wall-ints-not-triples", lambda s, w: s.add_analytic_wall(**_wall_args(node_ints=np.array([3, -1]))),
     ValueError, r"node_ints must hold 3 values per node"),
    ("wall-ints-empty", lambda s, w: s.add_analytic_wall(**_wall_args(node_ints=np.zeros(0, np.int32),
                                                                      node_reals=np.zeros(0, np.float32))),
     ValueError, r"node_ints is empty"),
    ("wall-ints-beyond-int32", lambda s, w: s.add_analytic_wall(**_wall_args(node_ints=np.array([2**40, -1, -1]))),
     ValueError, r"node_ints .*int32"),
    ("wall-reals-short", lambda s, w: s.add_analytic_wall(**_wall_args(node_reals=np.zeros(15, np.float32))),
     ValueError, r"node_reals must hold 16 values per node: 1 nodes need 16, got 15"),
    ("wall-reals-complex", lambda s, w: s.add_analytic_wall(**_wall_args(node_reals=np.zeros(16, complex))),
     TypeError, r"node_reals must hold real numbers"),
    ("wall-reals-beyond-float32",
     lambda s, w: s.add_analytic_wall(**_wall_args(node_reals=np.r_[1e39, np.zeros(15)])), ValueError,
     r"node_reals .*overflows float32"),
    ("wall-root-negative", lambda s, w: s.add_analytic_wall(**_wall_args(root=-1)), IndexError,
     r"root -1 does not exist \(the tree has 1 nodes\)"),
    ("wall-root-past-end", lambda s, w: s.add_analytic_wall(**_wall_args(root=1)), IndexError,
     r"root 1 does not exist"),
    ("wall-root-huge", lambda s, w: s.add_analytic_wall(**_wall_args(root=2**70)), IndexError, r"root .*does not"),
    ("wall-root-float", lambda s, w: s.add_analytic_wall(**_wall_args(root=0.0)), TypeError,
     r"root must be an integer"),
    ("wall-root-bool", lambda s, w: s.add_analytic_wall(**_wall_args(root=False)), TypeError,
     r"root must be an integer"),
    ("wall-invert-two", lambda s, w: s.add_analytic_wall(**_wall_args(invert=2)), TypeError,
     r"invert must be True or False"),
    ("wall-invert-str", lambda s, w: s.add_analytic_wall(**_wall_args(invert="True")), TypeError,
     r"invert must be True or False"),
    ("wall-restitution-above-one", lambda s, w: s.add_analytic_wall(**_wall_args(restitution=1.5)), ValueError,
     r"restitution must be <= 1"),
    ("wall-restitution-nan", lambda s, w: s.add_analytic_wall(**_wall_args(restitution=NAN)), ValueError,
     r"restitution must be finite"),
    ("wall-friction-negative", lambda s, w: s.add_analytic_wall(**_wall_args(friction=-0.1)), ValueError,
     r"friction must be >= 0"),
    ("wall-friction-str", lambda s, w: s.add_analytic_wall(**_wall_args(friction="0.5")), TypeError,
     r"friction must be a real number"),
    # -- wall indices --------------------------------------------------------------------------
    ("transform-wall-negative", lambda s, w: s.set_wall_transform(-1, (0, 0, 0), (0, 0, 0, 1)), IndexError,
     r"wall -1 does not exist \(1 walls\)"),
    ("transform-wall-past-end", lambda s, w: s.set_wall_transform(1, (0, 0, 0), (0, 0, 0, 1)), IndexError,
     r"wall 1 does not exist"),
    ("transform-wall-huge", lambda s, w: s.set_wall_transform(2**70, (0, 0, 0), (0, 0, 0, 1)), IndexError,
     r"does not exist"),
    ("transform-wall-float", lambda s, w: s.set_wall_transform(0.0, (0, 0, 0), (0, 0, 0, 1)), TypeError,
     r"wall must be an integer"),
    ("transform-wall-bool", lambda s, w: s.set_wall_transform(False, (0, 0, 0), (0, 0, 0, 1)), TypeError,
     r"wall must be an integer"),
    ("transform-wall-str", lambda s, w: s.set_wall_transform("0", (0, 0, 0), (0, 0, 0, 1)), TypeError,
     r"wall must be an integer"),
    ("velocity-wall-past-end", lambda s, w: s.set_wall_velocity(3, (0, 0, 0), (0, 0, 0), (0, 0, 0)), IndexError,
     r"wall 3 does not exist"),
    ("material-wall-negative", lambda s, w: s.set_wall_material(-2, 0.2, 0.5), IndexError, r"wall -2 does not"),
    ("sdf-wall-past-end", lambda s, w: s.wall_sdf_at(1, OK_POS), IndexError, r"wall 1 does not exist"),
    ("force-wall-past-end", lambda s, w: s.get_wall_force(1), IndexError, r"wall 1 does not exist"),
    ("torque-wall-negative", lambda s, w: s.get_wall_torque(-1), IndexError, r"wall -1 does not exist"),
    ("get-transform-wall-past-end", lambda s, w: s.get_wall_transform(1), IndexError, r"wall 1 does not exist"),
    ("get-velocity-wall-past-end", lambda s, w: s.get_wall_velocity(7), IndexError, r"wall 7 does not exist"),
    # -- wall placement and motion -------------------------------------------------------------
    ("translation-two-values", lambda s, w: s.set_wall_transform(w, (0, 0), (0, 0, 0, 1)), ValueError,
     r"translation must be 3 real numbers"),
    ("translation-nan", lambda s, w: s.set_wall_transform(w, (0, NAN, 0), (0, 0, 0, 1)), ValueError,
     r"translation .*non-finite"),
    ("translation-beyond-float32", lambda s, w: s.set_wall_transform(w, (1e39, 0, 0), (0, 0, 0, 1)), ValueError,
     r"translation .*float32"),
    ("translation-str", lambda s, w: s.set_wall_transform(w, "000", (0, 0, 0, 1)), TypeError, r"translation"),
    ("quat-zero", lambda s, w: s.set_wall_transform(w, (0, 0, 0), (0, 0, 0, 0)), ValueError,
     r"quat .*non-zero quaternion"),
    ("quat-near-zero", lambda s, w: s.set_wall_transform(w, (0, 0, 0), (0, 0, 0, 1e-13)), ValueError,
     r"quat .*non-zero quaternion"),
    ("quat-three-values", lambda s, w: s.set_wall_transform(w, (0, 0, 0), (0, 0, 1)), ValueError,
     r"quat must be 4 real numbers"),
    ("quat-nan", lambda s, w: s.set_wall_transform(w, (0, 0, 0), (0, 0, NAN, 1)), ValueError, r"quat .*non-finite"),
    ("quat-overflows-norm", lambda s, w: s.set_wall_transform(w, (0, 0, 0), (1e200, 0, 0, 0)), ValueError,
     r"quat .*float32"),
    ("quat-bool", lambda s, w: s.set_wall_transform(w, (0, 0, 0), (False, False, False, True)), TypeError,
     r"quat .*bool"),
    ("lin-vel-nan", lambda s, w: s.set_wall_velocity(w, (NAN, 0, 0), (0, 0, 0), (0, 0, 0)), ValueError,
     r"lin_vel .*non-finite"),
    ("ang-vel-two-values", lambda s, w: s.set_wall_velocity(w, (0, 0, 0), (0, 1), (0, 0, 0)), ValueError,
     r"ang_vel must be 3 real numbers"),
    ("center-str", lambda s, w: s.set_wall_velocity(w, (0, 0, 0), (0, 1, 0), "origin"), TypeError, r"center"),
    ("center-beyond-float32", lambda s, w: s.set_wall_velocity(w, (0, 0, 0), (0, 1, 0), (0, 0, -1e39)),
     ValueError, r"center .*float32"),
    ("wall-material-restitution", lambda s, w: s.set_wall_material(w, 1.01, 0.5), ValueError,
     r"restitution must be <= 1"),
    ("wall-material-friction", lambda s, w: s.set_wall_material(w, 0.5, NAN), ValueError, r"friction must be finite"),
    # -- queries -------------------------------------------------------------------------------
    ("sdf-one-point-flat", lambda s, w: s.wall_sdf_at(w, np.zeros(3)), ValueError,
     r"points must have shape \(N, 3\), got \(3,\)"),
    ("sdf-two-columns", lambda s, w: s.wall_sdf_at(w, np.zeros((4, 2))), ValueError, r"points must have shape"),
    ("sdf-nan", lambda s, w: s.wall_sdf_at(w, np.array([[0, NAN, 0]])), ValueError, r"points .*non-finite"),
    ("sdf-complex", lambda s, w: s.wall_sdf_at(w, np.zeros((1, 3), complex)), TypeError, r"points .*complex"),
    ("sdf-object", lambda s, w: s.wall_sdf_at(w, [[0, 0, "x"]]), TypeError, r"points .*dtype <U"),
    ("torque-center-two", lambda s, w: s.get_wall_torque(w, (0, 0)), ValueError, r"center must be 3 real numbers"),
    ("torque-center-inf", lambda s, w: s.get_wall_torque(w, (0, INF, 0)), ValueError, r"center .*non-finite"),
]


@pytest.mark.parametrize("call, exc, match", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_argument_is_refused_and_changes_nothing(call, exc, match):
    sim, wall = _sim()
    sim.step(1e-3)  # some warm-start memory and wall loads to keep
    before = _snapshot(sim)
    with pytest.raises(exc, match=match):
        call(sim, wall)
    assert _snapshot(sim) == before, "a refused call changed the simulation"


def test_case_ids_are_unique():
    ids = [c[0] for c in CASES]
    assert len(ids) == len(set(ids))


@pytest.mark.parametrize("capacity, exc, match", [
    (0, ValueError, r"capacity must be >= 1, got 0"),
    (-5, ValueError, r"capacity must be >= 1"),
    (2**31, ValueError, r"capacity must be <= 2147483647"),
    (10.0, TypeError, r"capacity must be an integer, got float"),
    ("10", TypeError, r"capacity must be an integer, got str"),
    (True, TypeError, r"capacity must be an integer, got bool"),
    (None, TypeError, r"capacity must be an integer, got NoneType"),
], ids=["zero", "negative", "beyond-int32", "float", "str", "bool", "none"])
def test_bad_capacity(capacity, exc, match):
    with pytest.raises(exc, match=match):
        dem.Simulation(capacity)


def test_run_without_a_time_step():
    sim, _ = box_sim(2)
    with pytest.raises(ValueError, match=r"run\(\) needs a time step"):
        sim.run(10)


def test_per_grain_arrays_before_any_grain_say_so():
    sim, _ = box_sim()
    with pytest.raises(ValueError, match=r"velocities must have shape \(0, 3\).*set_positions gave 0 grains"):
        sim.set_velocities(np.zeros((3, 3)))


# -- what is accepted is converted, never reinterpreted ---------------------------------------

@pytest.mark.parametrize("make", [
    lambda p: p.astype(np.float64),
    lambda p: p.astype(np.float16),
    lambda p: p.astype(np.int64),
    lambda p: p.astype(np.uint8),
    lambda p: p.tolist(),
    lambda p: np.asfortranarray(p.astype(np.float64)),
    lambda p: np.repeat(p, 2, axis=1)[:, ::2],  # a strided view
], ids=["float64", "float16", "int64", "uint8", "list", "fortran", "strided"])
def test_real_arrays_are_converted(make):
    sim, _ = box_sim()
    p = np.array([[0, 1, 2], [3, 4, 0]], np.float32)
    sim.set_positions(make(p))
    assert np.array_equal(sim.get_positions(), p)
    assert sim.get_positions().dtype == np.float32


def test_numpy_scalars_and_flags_are_accepted():
    sim = dem.Simulation(np.int64(8))
    sim.set_num_threads(np.int32(1))
    sim.set_domain(np.array([-2, -2, -2], np.int16), (np.float32(2), 2, 2.0))
    sim.enable_periodicity(np.bool_(True), 0, False)
    sim.set_gravity(np.float32(0.0), np.float64(-9.81), 0)
    sim.set_sphere_shape(np.float16(0.25))
    sim.set_solver_iterations(np.uint8(3), np.int64(2))
    assert sim.get_solver_iterations() == (3, 2)
    assert sim.get_domain() == ((-2.0, -2.0, -2.0), (2.0, 2.0, 2.0))
    sim.set_positions([[0, 0, 0]])
    sim.step(np.float32(1e-3))
    assert sim.time == pytest.approx(1e-3)


def test_quaternion_is_normalised_and_any_non_zero_scale_is_the_same_rotation():
    sim, wall = box_sim()
    pts = np.random.default_rng(1).uniform(-5, 5, (200, 3)).astype(np.float32)
    q = np.array([0.1, 0.7, -0.2, 0.6])
    sim.set_wall_transform(wall, (0.5, 0, 0), tuple(q / np.linalg.norm(q)))
    unit = sim.wall_sdf_at(wall, pts)
    for k in (1e-6, 3.0, 1e30):  # the norm is taken without overflow or underflow
        sim.set_wall_transform(wall, (0.5, 0, 0), tuple(k * q))
        assert np.allclose(sim.wall_sdf_at(wall, pts), unit, atol=1e-5)
        assert np.linalg.norm(sim.get_wall_transform(wall)[1]) == pytest.approx(1.0, abs=1e-6)


def test_grains_on_the_domain_faces_are_inside():
    sim, _ = box_sim()
    lo, hi = sim.get_domain()
    sim.set_positions(np.array([lo, hi], np.float32))  # the faces belong to the domain
    assert sim.num_particles == 2


class _Tuple(tuple):
    """A tuple that float_vector does not take for one: it goes the numpy way."""


class _List(list):
    """The same for lists."""


def _outcome(value):
    from peclet._validate import float_vector
    try:
        return "ok", tuple(repr(x) for x in float_vector("v", value, 3))  # repr keeps -0.0 apart
    except (TypeError, ValueError) as exc:
        return type(exc).__name__, str(exc)


_NUMBER = st.one_of(st.floats(-1e6, 1e6), st.floats(allow_nan=True, allow_infinity=True), st.floats(-4e38, 4e38),
                    st.integers(-10, 10), st.integers(-2**70, 2**70), st.booleans())


@settings(max_examples=400, deadline=None)
@given(st.one_of(st.lists(_NUMBER, min_size=3, max_size=3), st.lists(_NUMBER, min_size=2, max_size=4)))
@example([-0.0, 0.0, 1])
@example([2**63 - 1, -2**63, 0])
@example([2**63, -1, 0])
@example([2**63, 1, 0])
@example([3.4028234663852886e38, -3.4028234663852886e38, 0.0])
@example([3.4028236e38, 0, 0])
@example([5e-324, 1e-45, 0])
def test_plain_number_vectors_take_a_shortcut_with_the_same_results(values):
    # float_vector reads a tuple or list of plain floats and ints without numpy (it runs
    # every step); whatever it accepts or refuses must match the numpy path, message and all
    assert _outcome(tuple(values)) == _outcome(_Tuple(values))
    assert _outcome(list(values)) == _outcome(_List(values))
