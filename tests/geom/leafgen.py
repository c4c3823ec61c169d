"""Hypothesis strategies for the geometry property tests: a leaf's parameters by kind."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

size = st.floats(0.2, 2.0)


@st.composite
def leaf_params(draw, kind):
    if kind == "sphere":
        return [draw(size)]
    if kind in ("box", "ellipsoid"):
        return [draw(size) for _ in range(3)]
    if kind == "capsule":
        return [draw(size), draw(st.one_of(st.just(0.0), size))]
    if kind == "torus":
        big = draw(size)
        return [big, big * draw(st.floats(0.1, 1.8))]
    if kind == "cone":
        rb, rt = draw(st.one_of(st.just(0.0), size)), draw(size)
        if draw(st.booleans()):
            rb, rt = rt, rb
        return [rb, rt, draw(size)]
    if kind == "hollow_cylinder":
        ro = draw(size)
        return [ro, draw(size), ro * draw(st.one_of(st.just(1.0), st.floats(0.05, 0.95)))]
    if kind == "hollow_cylinder_shell":
        ro = draw(size)
        return [ro, ro * draw(st.one_of(st.just(0.0), st.floats(0.05, 0.95))), draw(size)]
    if kind == "cylinder":
        return [draw(size), draw(size)]
    if kind == "half_space":
        n = draw(st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 0.1))
        return n + [draw(st.floats(-2, 2))]
    if kind == "rounded_box":
        h = [draw(size) for _ in range(3)]
        return h + [min(h) * draw(st.one_of(st.just(1.0), st.floats(0.0, 1.0)))]
    raise AssertionError(kind)
