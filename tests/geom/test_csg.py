"""CSG operators, the page's two trees, deep trees, culling and placement.

References are numpy: closed forms for the page's column, a min over the shaft capsule and
the rotated blade boxes for its impeller (rotations built as matrices, not quaternions),
and brute-force minima for long chains.
"""

from __future__ import annotations

import numpy as np
import pytest
from skimage import measure

import georef as ref
from peclet.core import geom

# the page's dimensions (examples/stirred-column/index.qmd, step 1)
R_COL, H_COL, R_IMP, Y_IMP = 20.0, 24.0, 16.0, 3.5
PITCH = np.deg2rad(45.0)
R_HUB, T_B, W_B = 1.2, 0.35, 1.8
L_B = 0.5 * (R_IMP - R_HUB)


# --- the page's builders, written the way the page writes them ------------------------------

def qmul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def qaxis(axis, angle):
    s = np.sin(0.5 * angle)
    n = np.asarray(axis, float)
    n /= np.linalg.norm(n)
    return (float(n[0] * s), float(n[1] * s), float(n[2] * s), float(np.cos(0.5 * angle)))


def qrot(q, v):
    x, y, z, w = q
    v = np.asarray(v, float)
    qv = np.array([x, y, z])
    t = 2 * np.cross(qv, v)
    return v + w * t + np.cross(qv, t)


def column_tree():
    b = geom.SceneBuilder()
    side = b.add_leaf("capsule", [R_COL, H_COL], translation=[0.0, 0.5 * H_COL, 0.0])
    slab = b.add_leaf("box", [R_COL * 1.5, 0.5 * H_COL, R_COL * 1.5], translation=[0.0, 0.5 * H_COL, 0.0])
    root = b.add_intersection(side, slab)
    ni, nr, _, _ = b.encode()
    return np.asarray(ni, np.int32), np.asarray(nr, np.float32), root


def stirrer_tree(n_blade=4):
    b = geom.SceneBuilder()
    root = b.add_leaf("capsule", [1.0, 0.5 * H_COL], translation=[0.0, 0.5 * H_COL, 0.0])
    for k in range(n_blade):
        theta = 2 * np.pi * k / n_blade
        q = qmul(qaxis([0, 1, 0], theta), qaxis([1, 0, 0], PITCH))
        c = qrot(qaxis([0, 1, 0], theta), [R_HUB + L_B, 0.0, 0.0])
        blade = b.add_leaf("box", [L_B, T_B, W_B], translation=[float(c[0]), Y_IMP + float(c[1]), float(c[2])],
                           rotation=list(q))
        root = b.add_union(root, blade)
    ni, nr, _, _ = b.encode()
    return np.asarray(ni, np.int32), np.asarray(nr, np.float32), root


# --- independent references ---------------------------------------------------------------

def rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def impeller_parts(p, n_blade=4):
    """Distances (n_blade + 1, N): the shaft and each blade, each exact."""
    shaft_axis = np.clip(p[:, 1], 0.0, H_COL)
    shaft = np.hypot(np.hypot(p[:, 0], p[:, 2]), p[:, 1] - shaft_axis) - 1.0
    out = [shaft]
    for k in range(n_blade):
        theta = 2 * np.pi * k / n_blade
        rot = rot_y(theta) @ rot_x(PITCH)
        centre = rot_y(theta) @ np.array([R_HUB + L_B, 0.0, 0.0]) + np.array([0.0, Y_IMP, 0.0])
        out.append(ref.sd_box((p - centre) @ rot, [L_B, T_B, W_B]))
    return np.array(out)


def impeller_ref(p, n_blade=4):
    return impeller_parts(p, n_blade).min(axis=0)


def column_inside_ref(p):
    """Inside the flat-bottomed column the wall is the nearest of side, floor and lid."""
    r = np.hypot(p[:, 0], p[:, 2])
    return -np.minimum(np.minimum(R_COL - r, p[:, 1]), H_COL - p[:, 1])


def column_exact_ref(p):
    """Exact signed distance to the flat-ended cylinder r <= 20, 0 <= y <= 24 (2D box in r, y)."""
    q = np.column_stack([np.hypot(p[:, 0], p[:, 2]), p[:, 1] - 0.5 * H_COL])
    h = np.array([R_COL, 0.5 * H_COL])
    outside = np.linalg.norm(q - np.clip(q, -h, h), axis=1)
    return np.where(outside > 0, outside, -np.min(h - np.abs(q), axis=1))


def scene_of(tree):
    ni, nr, root = tree
    return geom.Scene(ni, nr, root)


@pytest.fixture(scope="module")
def rng():
    return np.random.default_rng(2024)


# --- operators -------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", range(6))
def test_operator_semantics(seed):
    rng = np.random.default_rng(seed)
    kinds = [("sphere", [rng.uniform(0.5, 2)]), ("box", list(rng.uniform(0.3, 2, 3))),
             ("capsule", [rng.uniform(0.3, 1), rng.uniform(0, 2)])]
    (ka, pa), (kb, pb) = [kinds[i] for i in rng.choice(3, 2)]
    ta, tb = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
    qa, qb = ref.random_quat(rng), ref.random_quat(rng)
    b = geom.SceneBuilder()
    a_ = b.add_leaf(ka, pa, translation=ta, rotation=qa)
    b_ = b.add_leaf(kb, pb, translation=tb, rotation=qb)
    roots = {"union": b.add_union(a_, b_), "intersection": b.add_intersection(a_, b_),
             "difference": b.add_difference(a_, b_)}
    p = rng.uniform(-3, 3, (3000, 3)).astype(np.float32)
    pd = p.astype(float)
    va = ref.primitive(ka, pa, ref.to_local(pd, ta, qa, 1.0))
    vb = ref.primitive(kb, pb, ref.to_local(pd, tb, qb, 1.0))
    expect = {"union": np.minimum(va, vb), "intersection": np.maximum(va, vb), "difference": np.maximum(va, -vb)}
    for op, root in roots.items():
        got = b.evaluate(p, root)
        np.testing.assert_allclose(got, expect[op], rtol=0, atol=2e-5, err_msg=op)
    # and bit-for-bit what the operator promises on the leaves' own values
    la, lb = b.evaluate(p, a_), b.evaluate(p, b_)
    assert np.array_equal(b.evaluate(p, roots["union"]), np.minimum(la, lb))
    assert np.array_equal(b.evaluate(p, roots["intersection"]), np.maximum(la, lb))
    assert np.array_equal(b.evaluate(p, roots["difference"]), np.maximum(la, -lb))


def test_union_interior_is_the_deeper_solid():
    """Regression: a point inside both solids of a union is as deep as the deeper one. The
    first version culled the right child by its box distance (0 inside the box) against the
    left value's negative cutoff, and returned the shallower depth."""
    b = geom.SceneBuilder()
    u = b.add_union(b.add_leaf("sphere", [1.0]), b.add_leaf("sphere", [3.0], translation=[1, 0, 0]))
    np.testing.assert_allclose(b.evaluate([[0.5, 0, 0]], u), [-2.5], atol=1e-6)
    # the same through a difference: a - b where b's interior is deep
    d = b.add_difference(b.add_leaf("box", [4, 4, 4]), b.add_leaf("sphere", [1.0], translation=[3.5, 0, 0]))
    np.testing.assert_allclose(b.evaluate([[0.0, 0, 0]], d), [-(4.0 - 2.5 * 0 - 0) + 1.5], atol=1e-6)


def test_operator_frames_and_shared_subtrees():
    """Operators carry frames too, and a node used twice is evaluated in each context."""
    b = geom.SceneBuilder()
    s = b.add_leaf("sphere", [1.0])
    u = b.add_union(s, s, translation=[2, 0, 0], scale=2.0)         # sphere radius 2 at x = 2
    q = ref.axis_angle_quat([0, 0, 1], np.pi / 2)
    top = b.add_intersection(u, b.add_leaf("half_space", [0, 1, 0, 0]), rotation=q)
    p = np.random.default_rng(3).uniform(-5, 5, (2000, 3))
    pl = ref.to_local(p, (0, 0, 0), q, 1.0)
    expect = np.maximum(np.linalg.norm(pl - [2, 0, 0], axis=1) - 2, pl[:, 1])
    np.testing.assert_allclose(b.evaluate(p, top), expect, atol=2e-5)


# --- the page's trees -------------------------------------------------------------------------

def test_page_column(rng):
    scene = scene_of(column_tree())
    p = np.column_stack([rng.uniform(-30, 30, 20000), rng.uniform(-8, 32, 20000), rng.uniform(-30, 30, 20000)])
    p = p.astype(np.float32)
    pd = p.astype(float)
    got = scene.distance(p)
    exact = column_exact_ref(pd)
    inside = exact < 0
    assert inside.sum() > 3000
    # inside (where the grains live) the tree is exact: side, floor or lid, whichever is nearer
    np.testing.assert_allclose(got[inside], column_inside_ref(pd[inside]), rtol=0, atol=2e-5)
    np.testing.assert_allclose(got[inside], exact[inside], rtol=0, atol=2e-5)
    # outside it is max(capsule, box): a bound, with the right sign
    capsule = np.hypot(np.hypot(pd[:, 0], pd[:, 2]), pd[:, 1] - np.clip(pd[:, 1], -12, 36)) - R_COL
    box = ref.sd_box(pd - [0, 12, 0], [30, 12, 30])
    np.testing.assert_allclose(got, np.maximum(capsule, box), rtol=0, atol=2e-5)
    out = exact > 1e-4
    assert (got[out] > 0).all() and (got[out] <= exact[out] + 2e-5).all()


def test_page_impeller(rng):
    scene = scene_of(stirrer_tree())
    assert scene.num_leaves == 5 and scene.exact
    p = np.column_stack([rng.uniform(-18, 18, 30000), rng.uniform(-2, 9, 30000), rng.uniform(-18, 18, 30000)])
    p = p.astype(np.float32)
    got, grad = scene.evaluate(p)
    parts = impeller_parts(p.astype(float))
    expect = parts.min(axis=0)
    np.testing.assert_allclose(got, expect, rtol=0, atol=3e-5)
    assert (expect < 0).sum() > 100, "the samples must hit the blades"
    # the gradient is the winning part's: check against the reference's finite differences
    second = np.sort(parts, axis=0)[1]
    clear = (second - expect) > 1e-2
    fd, ok = ref.smooth_mask(impeller_ref, p.astype(float), 1e-4)
    ok &= clear
    np.testing.assert_allclose(grad[ok], fd[ok], rtol=0, atol=2e-3)


def test_blade_stations_are_solid():
    """Each blade's centre is inside the metal, half a thickness deep."""
    scene = scene_of(stirrer_tree())
    centres = [qrot(qaxis([0, 1, 0], 2 * np.pi * k / 4), [R_HUB + L_B, 0, 0]) + [0, Y_IMP, 0] for k in range(4)]
    np.testing.assert_allclose(scene.distance(np.array(centres)), -T_B, atol=1e-5)


# --- no depth limit ---------------------------------------------------------------------------

@pytest.mark.parametrize("shape", ["left", "right", "balanced"])
def test_200_leaf_union(shape):
    rng = np.random.default_rng(7)
    centres = rng.uniform(-20, 20, (200, 3))
    radii = rng.uniform(0.2, 1.5, 200)
    b = geom.SceneBuilder()
    leaves = [b.add_leaf("sphere", [float(r)], translation=c) for c, r in zip(centres, radii)]
    if shape == "left":
        root = leaves[0]
        for leaf in leaves[1:]:
            root = b.add_union(root, leaf)
    elif shape == "right":
        root = leaves[-1]
        for leaf in reversed(leaves[:-1]):
            root = b.add_union(leaf, root)
    else:
        level = leaves
        while len(level) > 1:
            level = [b.add_union(level[i], level[i + 1]) if i + 1 < len(level) else level[i]
                     for i in range(0, len(level), 2)]
        root = level[0]
    scene = b.compile(root)
    assert scene.num_leaves == 200
    if shape == "left":
        assert scene.stack_depth == 2
    p = np.vstack([rng.uniform(-22, 22, (4000, 3)), centres + rng.normal(0, 0.3, (200, 3))]).astype(np.float32)
    d = np.linalg.norm(p.astype(float)[:, None, :] - centres[None], axis=2) - radii[None]
    np.testing.assert_allclose(scene.distance(p), d.min(axis=1), rtol=0, atol=2e-5)
    # every leaf is reachable: each centre is inside, by its own radius at least
    assert (scene.distance(centres) <= -radii + 1e-5).all()


def test_twenty_blade_impeller_does_not_vanish():
    """Upstream gives up past depth 16; a 20-blade impeller is a 21-deep left chain."""
    tree = stirrer_tree(20)
    scene = scene_of(tree)
    assert scene.num_leaves == 21
    rng = np.random.default_rng(11)
    p = np.column_stack([rng.uniform(-17, 17, 20000), rng.uniform(0, 7, 20000), rng.uniform(-17, 17, 20000)])
    p = p.astype(np.float32)
    np.testing.assert_allclose(scene.distance(p), impeller_ref(p.astype(float), 20), rtol=0, atol=3e-5)
    # every blade, including the last, is solid at its centre
    for k in range(20):
        c = qrot(qaxis([0, 1, 0], 2 * np.pi * k / 20), [R_HUB + L_B, 0, 0]) + [0, Y_IMP, 0]
        assert scene.distance(c[None]) < 0, f"blade {k} vanished"


def test_deep_nested_frames():
    """A 300-deep chain of nested frames (each union rotated and shifted) still evaluates."""
    b = geom.SceneBuilder()
    root = b.add_leaf("sphere", [0.5])
    q = ref.axis_angle_quat([0, 1, 0], 0.02)
    for _ in range(300):
        root = b.add_union(root, b.add_leaf("box", [0.1, 0.1, 0.1]), translation=[0.01, 0, 0], rotation=q)
    scene = b.compile(root)
    # the sphere sits at the composition of 300 frames: rotate by 0.02 and shift, 300 times
    m = ref.quat_matrix(q)
    t = np.zeros(3)
    rot = np.eye(3)
    for _ in range(300):
        t = t + rot @ [0.01, 0, 0]
        rot = rot @ m
    d = scene.distance((t + [0.0, 0.0, 0.0])[None])
    assert d[0] == pytest.approx(-0.5, abs=1e-4)


# --- culling ----------------------------------------------------------------------------------

def mixed_tree(rng):
    b = geom.SceneBuilder()
    nodes = []
    for kind in ["sphere", "box", "capsule", "torus", "cone", "cylinder", "rounded_box", "hollow_cylinder",
                 "hollow_cylinder_shell", "ellipsoid"]:
        params = {"sphere": [1.0], "box": [1, 0.5, 0.8], "capsule": [0.5, 1.0], "torus": [1.2, 0.3],
                  "cone": [1.0, 0.3, 0.8], "cylinder": [0.7, 1.0], "rounded_box": [1, 1, 0.6, 0.2],
                  "hollow_cylinder": [1.0, 2.0, 0.3], "hollow_cylinder_shell": [1.0, 0.6, 1.5],
                  "ellipsoid": [1.2, 0.5, 0.8]}[kind]
        nodes.append(b.add_leaf(kind, params, translation=rng.uniform(-4, 4, 3), rotation=ref.random_quat(rng)))
    ops = [b.add_union, b.add_intersection, b.add_difference]
    while len(nodes) > 1:
        i, j = rng.choice(len(nodes), 2, replace=False)
        op = ops[rng.integers(3)] if rng.random() < 0.5 else b.add_union
        n = op(nodes[i], nodes[j])
        nodes = [x for k, x in enumerate(nodes) if k not in (i, j)] + [n]
    return b.compile(nodes[0])


@pytest.mark.parametrize("which", ["impeller", "chain", "mixed", "column"])
def test_culling_never_changes_values_below_cutoff(which):
    rng = np.random.default_rng(99)
    if which == "impeller":
        scene = scene_of(stirrer_tree())
        p = rng.uniform([-18, -2, -18], [18, 9, 18], (20000, 3))
    elif which == "column":
        scene = scene_of(column_tree())
        p = rng.uniform([-25, -4, -25], [25, 28, 25], (20000, 3))
    elif which == "chain":
        b = geom.SceneBuilder()
        root = b.add_leaf("sphere", [0.5])
        for k in range(60):
            root = b.add_union(root, b.add_leaf("box", list(rng.uniform(0.2, 1, 3)), translation=rng.uniform(-8, 8, 3),
                                                rotation=ref.random_quat(rng)))
        scene = b.compile(root)
        p = rng.uniform(-10, 10, (20000, 3))
    else:
        scene = mixed_tree(rng)
        p = rng.uniform(-6, 6, (20000, 3))
    p = p.astype(np.float32)
    full, gfull = scene.evaluate(p)
    for cutoff in [-1.0, -0.1, 0.0, 0.05, 0.4, 1.0, 3.0]:
        v, g = scene.evaluate(p, cutoff=cutoff)
        below = full < cutoff
        assert np.array_equal(v[below], full[below]), cutoff
        assert np.array_equal(g[below], gfull[below]), cutoff
        assert (v[~below] >= cutoff).all(), cutoff


def test_full_evaluation_is_brute_force_min():
    """Scene.evaluate (infinite cutoff) against a brute-force numpy min over 120 boxes."""
    rng = np.random.default_rng(5)
    b = geom.SceneBuilder()
    boxes = []
    root = None
    for _ in range(120):
        h, t, q = rng.uniform(0.2, 1.5, 3), rng.uniform(-6, 6, 3), ref.random_quat(rng)
        leaf = b.add_leaf("box", list(h), translation=t, rotation=q)
        boxes.append((h, t, q))
        root = leaf if root is None else b.add_union(root, leaf)
    p = rng.uniform(-8, 8, (6000, 3)).astype(np.float32)
    brute = np.min([ref.sd_box(ref.to_local(p.astype(float), t, q, 1.0), h) for h, t, q in boxes], axis=0)
    np.testing.assert_allclose(b.evaluate(p, root), brute, rtol=0, atol=2e-5)


def test_bounds_contain_the_solid():
    scene = scene_of(stirrer_tree())
    lo, hi = np.array(scene.bounds)
    assert (lo <= [-R_IMP, -1.0, -R_IMP]).all() and (hi >= [R_IMP, H_COL + 1.0, R_IMP]).all()
    assert (lo > [-R_IMP - 1, -1.1, -R_IMP - 1]).all() and (hi < [R_IMP + 1, H_COL + 1.1, R_IMP + 1]).all()
    b = geom.SceneBuilder()
    assert b.compile(b.add_union(b.add_leaf("sphere", [1]), b.add_leaf("half_space", [0, 1, 0, 0]))).bounds is None


# --- placement ---------------------------------------------------------------------------------

def test_place_is_absolute_and_does_not_drift():
    scene = scene_of(stirrer_tree())
    rng = np.random.default_rng(8)
    p = rng.uniform([-18, -2, -18], [18, 9, 18], (5000, 3)).astype(np.float32)
    home_v, home_g = scene.evaluate(p)
    for k in range(1000):                       # a thousand small steps of a spinning impeller
        scene.place((0.0, 0.0, 0.0), qaxis([0, 1, 0], 0.013 * k))
    last = scene.evaluate(p)[0]
    fresh = scene_of(stirrer_tree())
    fresh.place((0.0, 0.0, 0.0), qaxis([0, 1, 0], 0.013 * 999))
    assert np.array_equal(last, fresh.evaluate(p)[0]), "the 1000th placement depends on the ones before it"
    scene.place()
    v, g = scene.evaluate(p)
    assert np.array_equal(v, home_v) and np.array_equal(g, home_g), "return to home is not bit-identical"


def test_place_moves_the_geometry():
    scene = scene_of(stirrer_tree())
    rng = np.random.default_rng(9)
    t = np.array([0.5, -1.0, 2.0])
    q = qaxis([0, 1, 0], np.deg2rad(45))
    scene.place(t, q)
    p = rng.uniform([-18, -2, -18], [18, 9, 18], (8000, 3)).astype(np.float32)
    expect = impeller_ref(ref.to_local(p.astype(float), t, q, 1.0))
    np.testing.assert_allclose(scene.distance(p), expect, rtol=0, atol=3e-5)
    # non-unit quaternions are normalised
    scene.place(t, tuple(3.0 * c for c in q))
    np.testing.assert_allclose(scene.distance(p), expect, rtol=0, atol=3e-5)


def test_place_composes_onto_the_authored_root_frame():
    b = geom.SceneBuilder()
    root = b.add_union(b.add_leaf("box", [1, 2, 3]), b.add_leaf("sphere", [0.5], translation=[3, 0, 0]),
                       translation=[0, 5, 0], rotation=qaxis([0, 0, 1], 0.3))
    scene = b.compile(root)
    t, q = (1.0, 0.0, 0.0), qaxis([1, 0, 0], 0.7)
    scene.place(t, q)
    p = np.random.default_rng(1).uniform(-8, 8, (3000, 3))
    local = ref.to_local(ref.to_local(p, t, q, 1.0), [0, 5, 0], qaxis([0, 0, 1], 0.3), 1.0)
    expect = np.minimum(ref.sd_box(local, [1, 2, 3]), ref.sd_sphere(local - [3, 0, 0], 0.5))
    np.testing.assert_allclose(scene.distance(p), expect, rtol=0, atol=2e-5)


# --- meshing ------------------------------------------------------------------------------------

def test_marching_cubes_mesh_of_the_impeller():
    """Mesh the impeller from Scene.distance as the page's stirrer_mesh does; the vertices
    lie on the zero level of the independent reference, and the enclosed volume and area
    match the analytic ones (the shaft capsule and four disjoint blades)."""
    scene = scene_of(stirrer_tree())
    xs = np.linspace(-R_IMP - 1, R_IMP + 1, 110)
    ys = np.linspace(-2.0, H_COL + 2.0, 94)           # the whole shaft: a closed surface
    X, Y, Z = np.meshgrid(xs, ys, xs, indexing="ij")
    pts = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()]).astype(np.float32)
    fld = scene.distance(pts).reshape(X.shape)
    spacing = (xs[1] - xs[0], ys[1] - ys[0], xs[1] - xs[0])
    v, f, _, _ = measure.marching_cubes(fld, level=0.0, spacing=spacing)
    v = v + np.array([xs[0], ys[0], xs[0]])
    assert np.abs(impeller_ref(v)).max() < 0.3 * max(spacing)
    a, b_, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    volume = abs(np.einsum("ij,ij->i", a, np.cross(b_, c)).sum() / 6.0)
    area = 0.5 * np.linalg.norm(np.cross(b_ - a, c - a), axis=1).sum()
    blade = (2 * L_B, 2 * T_B, 2 * W_B)
    analytic_volume = 4 * np.prod(blade) + np.pi * H_COL + 4 / 3 * np.pi
    analytic_area = 4 * 2 * (blade[0] * blade[1] + blade[1] * blade[2] + blade[0] * blade[2]) \
        + 2 * np.pi * H_COL + 4 * np.pi
    # marching cubes bevels the blades' edges (thin plates at 45 degrees): a few percent low
    assert volume == pytest.approx(analytic_volume, rel=0.05)
    assert area == pytest.approx(analytic_area, rel=0.06)


def test_bounds_of_intersections_and_differences():
    b = geom.SceneBuilder()
    ell = b.add_leaf("ellipsoid", [1, 2, 3], translation=[5, 0, 0])
    half = b.add_leaf("half_space", [0, 1, 0, 0])
    small = b.add_leaf("sphere", [0.5], translation=[5, 0, 0])
    for root in (b.add_intersection(half, ell), b.add_intersection(ell, half)):
        lo, hi = b.compile(root).bounds
        np.testing.assert_allclose(lo, [4, -2, -3], atol=1e-3)
        np.testing.assert_allclose(hi, [6, 2, 3], atol=1e-3)
    lo, hi = b.compile(b.add_intersection(ell, small)).bounds       # the smaller box
    np.testing.assert_allclose(hi, [5.5, 0.5, 0.5], atol=1e-3)
    assert b.compile(b.add_difference(half, small)).bounds is None
    lo, hi = b.compile(b.add_difference(small, half)).bounds
    np.testing.assert_allclose(hi, [5.5, 0.5, 0.5], atol=1e-3)
