"""Property tests: random CSG trees of every primitive and operator, with random frames.

* the compiled program agrees with a plain recursive numpy evaluator (georef.Node);
* encode() round-trips: the arrays give the same program as building the tree again;
* malformed arrays (each a targeted mutation of a valid encoding, or plain garbage) are
  always refused with a Python exception, never a crash.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import georef as ref
from leafgen import leaf_params
from peclet.core import geom

SETTINGS = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
NODE_REALS = 16
OPS = ["union", "intersection", "difference"]

@st.composite
def frames(draw):
    t = tuple(draw(st.floats(-2, 2)) for _ in range(3))
    q = draw(st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.2))
    s = draw(st.one_of(st.just(1.0), st.floats(0.5, 2.0)))
    return t, tuple(q), s


@st.composite
def leaves(draw):
    kind = draw(st.sampled_from(sorted(geom.KINDS)))
    params = [float(np.float32(v)) for v in draw(leaf_params(kind))]
    t, q, s = draw(frames())
    return ref.Node(kind, params, t=t, q=tuple(np.asarray(q) / np.linalg.norm(q)), s=s)


def combine(children):
    @st.composite
    def op(draw):
        t, q, s = draw(frames())
        return ref.Node(draw(st.sampled_from(OPS)), left=draw(children), right=draw(children),
                        t=t, q=tuple(np.asarray(q) / np.linalg.norm(q)), s=s)
    return op()


trees = st.recursive(leaves(), combine, max_leaves=12)


def build(tree):
    b = geom.SceneBuilder()
    root = tree.build(b)
    return b, root


def points(seed, n=300):
    rng = np.random.default_rng(seed)
    return rng.uniform(-5, 5, (n, 3)).astype(np.float32)


def depth(tree) -> int:
    return 1 if tree.left is None else 1 + max(depth(tree.left), depth(tree.right))


def magnitude(tree) -> float:
    """A generous bound on coordinate and value magnitudes along any path (for tolerances)."""
    if tree.left is None:
        m = ref.half_extent(tree.kind, tree.params) + 6.0
    else:
        m = max(magnitude(tree.left), magnitude(tree.right))
    return tree.s * (m + 6.0) + np.abs(tree.t).max()


@SETTINGS
@given(trees, st.integers(0, 2**32 - 1))
def test_compiled_program_matches_reference(tree, seed):
    b, root = build(tree)
    scene = b.compile(root)
    p = points(seed)
    value, grad = scene.evaluate(p)
    expect = tree.value(p.astype(np.float64))
    atol = 3e-6 * magnitude(tree) * depth(tree)
    assert np.isfinite(value).all() and np.isfinite(grad).all()
    np.testing.assert_allclose(value, expect, rtol=0, atol=atol)
    # culling with the solver's kind of cutoff changes nothing below it
    for cutoff in (0.0, 0.5):
        v, g = scene.evaluate(p, cutoff=cutoff)
        below = value < cutoff
        assert np.array_equal(v[below], value[below]) and np.array_equal(g[below], grad[below])
        assert (v[~below] >= cutoff).all()


@pytest.mark.slow
@SETTINGS
@given(trees, st.integers(0, 2**32 - 1))
def test_gradient_matches_reference_differences(tree, seed):
    b, root = build(tree)
    scene = b.compile(root)
    p = points(seed, 200)
    _, grad = scene.evaluate(p)
    pd = p.astype(np.float64)
    length = magnitude(tree)
    fd, ok = ref.smooth_mask(tree.value, pd, 1e-6 * length, unit=False)
    v = np.abs(tree.value(pd))
    ok &= v > 1e-3 * length                     # near the surface a bound may switch formulas
    tol = 2e-3 + 1e-6 * length / np.maximum(v, 1e-3 * length)
    err = np.linalg.norm(grad - fd, axis=1)
    assert (err[ok] <= tol[ok]).all(), f"gradient off by {err[ok].max():.3g}"


@pytest.mark.slow   # each example compiles and evaluates the tree four times
@SETTINGS
@given(trees, trees, st.integers(0, 2**32 - 1))
def test_encode_round_trip(tree, other, seed):
    b = geom.SceneBuilder()
    other.build(b)                              # an unrelated tree in the same builder
    root = tree.build(b)
    p = points(seed, 100)
    direct = b.compile(root).evaluate(p)
    ni, nr, inst_i, inst_r = b.encode()
    assert ni.dtype == np.int32 and ni.shape == (3 * len(b),) and nr.shape == (NODE_REALS * len(b),)
    assert inst_i.size == 0 and inst_r.size == 0
    for arrays in ((ni, nr), (ni.astype(np.int64), nr.astype(np.float32)), (ni.tolist(), nr.tolist())):
        again = geom.Scene(*arrays, root).evaluate(p)
        assert np.array_equal(again[0], direct[0]) and np.array_equal(again[1], direct[1])
    b2, root2 = build(tree)                     # building the tree again gives the same program
    assert np.array_equal(b2.compile(root2).distance(p), direct[0])


def reachable(ni, root):
    """(node, ancestors) for every node reachable from root, preorder."""
    out, stack = [], [(root, ())]
    while stack:
        i, anc = stack.pop()
        out.append((i, anc))
        if ni[3 * i] >= 32:
            stack.extend((int(ni[3 * i + side]), anc + (i,)) for side in (2, 1))
    return out


MUTATIONS = ["kind", "child_range", "cycle", "nonfinite", "zero_quat", "scale", "leaf_child", "params",
             "ints_length", "reals_length", "root"]


@SETTINGS
@given(trees, st.sampled_from(MUTATIONS), st.data())
def test_malformed_arrays_are_refused(tree, mutation, data):
    b, root = build(tree)
    ni, nr, _, _ = b.encode()
    ni, nr = ni.copy(), nr.astype(np.float32)
    n = len(ni) // 3
    nodes = reachable(ni, root)
    ops = [(i, anc) for i, anc in nodes if ni[3 * i] >= 32]
    leaves_ = [i for i, _ in nodes if ni[3 * i] < 32]
    pick = data.draw(st.sampled_from(nodes))[0]
    if mutation == "kind":
        ni[3 * pick] = data.draw(st.sampled_from([0, 9, 13, 20, 31, 35, 64, -1, -32, 2**31 - 1]))
    elif mutation == "child_range":
        if not ops:
            return
        i = data.draw(st.sampled_from(ops))[0]
        ni[3 * i + data.draw(st.sampled_from([1, 2]))] = data.draw(
            st.one_of(st.integers(n, 2**31 - 1), st.integers(-(2**31), -1)))
    elif mutation == "cycle":
        if not ops:
            return
        i, anc = data.draw(st.sampled_from(ops))
        ni[3 * i + data.draw(st.sampled_from([1, 2]))] = data.draw(st.sampled_from(anc + (i,)))
    elif mutation == "nonfinite":
        slot = data.draw(st.integers(0, NODE_REALS - 1))
        nr[NODE_REALS * pick + slot] = data.draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    elif mutation == "zero_quat":
        nr[NODE_REALS * pick + 11:NODE_REALS * pick + 15] = 0.0
    elif mutation == "scale":
        nr[NODE_REALS * pick + 15] = data.draw(st.sampled_from([0.0, -1.0, -0.5]))
    elif mutation == "leaf_child":
        i = data.draw(st.sampled_from(leaves_))
        ni[3 * i + data.draw(st.sampled_from([1, 2]))] = data.draw(st.integers(0, n - 1))
    elif mutation == "params":
        i = data.draw(st.sampled_from(leaves_))
        if ni[3 * i] == geom.KINDS["half_space"]:
            nr[NODE_REALS * i:NODE_REALS * i + 3] = 0.0
        elif ni[3 * i] == geom.KINDS["cone"]:           # r_bottom = 0 is a legal apex
            nr[NODE_REALS * i] = data.draw(st.sampled_from([-1.0, -1e-3]))
        else:
            nr[NODE_REALS * i] = data.draw(st.sampled_from([0.0, -1.0, -1e-3]))
    elif mutation == "ints_length":
        k = data.draw(st.sampled_from([-2, -1, 1, 2]))
        ni = ni[:k] if k < 0 else np.append(ni, [1] * k).astype(np.int32)
    elif mutation == "reals_length":
        k = data.draw(st.integers(-15, 15).filter(lambda v: v != 0))
        nr = nr[:k] if k < 0 else np.append(nr, [1.0] * k).astype(np.float32)
    elif mutation == "root":
        root = data.draw(st.one_of(st.integers(n, 2**40), st.integers(-(2**40), -1)))
    try:
        geom.Scene(ni, nr, root)
    except (ValueError, TypeError, IndexError) as exc:
        assert str(exc), "the message must say what is wrong"
    else:
        raise AssertionError(f"mutation {mutation!r} was accepted")


@SETTINGS
@given(st.integers(1, 12), st.data())
def test_garbage_arrays_never_crash(n, data):
    """Arbitrary small arrays either compile into a working program or raise."""
    ints = data.draw(st.lists(st.one_of(st.sampled_from([1, 3, 5, 10, 11, 32, 33, 34, -1]),
                                        st.integers(-3, 40)), min_size=3 * n, max_size=3 * n))
    reals = data.draw(st.lists(st.one_of(st.floats(-3, 3), st.sampled_from([0.0, 1.0, np.nan, np.inf])),
                               min_size=NODE_REALS * n, max_size=NODE_REALS * n))
    root = data.draw(st.integers(-1, n))
    try:
        scene = geom.Scene(np.array(ints, np.int32), np.array(reals, np.float32), root)
    except (ValueError, TypeError, IndexError):
        return
    v, g = scene.evaluate(points(n, 50))
    assert v.shape == (50,) and not np.isnan(v).any()
