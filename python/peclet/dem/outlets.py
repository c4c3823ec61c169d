"""Outlets: regions that take the grains a step puts inside them, and what they took.

``sim.add_outlet(region)`` adds an outlet and returns its id. ``region`` is one of

* :class:`Box` ``(lo, hi)``: an axis-aligned box;
* :class:`HalfSpace` ``(point, normal)``: every point on the side of the plane through
  ``point`` that ``normal`` points to;
* a CSG tree ``(node_ints, node_reals, root)``, e.g. ``(*builder.encode()[:2], root)``
  for a :class:`~peclet.core.geom.SceneBuilder`: its solid (SDF < 0) is the region.

A grain whose centre a step leaves inside an outlet's region is removed at the end of that
step (the core's ``remove_leaving_grains`` stage, after the step is accepted): the other
grains keep their state, their storage order and their warm starts, and their indices
close up in order, as with ``remove_grains`` (grain 7 becomes 5 when grains 2 and 4
leave). A grain in two outlets is the lower id's. An outlet may reach past the domain (a
bin below it): a grain it holds is removed, not refused. ``set_domain(..., on_escape=
"remove")`` removes grains that leave the domain on a non-periodic axis too, counted
apart (``get_escape_counts``); a grain outside the domain inside an outlet is the
outlet's.

Counts (:class:`RemovalCounts`): the number and mass removed by the last step and since
the outlet was added, so the discharge rate of a silo is ``counts.mass / dt`` per step, or
the difference of two totals over the time between them. A kinematic grain (inverse mass
0) counts in the number only. ``sim.last_removed()`` (:class:`RemovedGrains`) lists the
grains the last step removed by their index in that step's numbering, with where the
step left them. Outlets and their counts are saved in checkpoints. ``remove_outlet(id)``
stops an outlet; its id stays taken and its totals stay readable.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from peclet._validate import float_vector, node_arrays, tree_root
from peclet.core.geom import SceneBuilder

__all__ = ["Box", "HalfSpace", "RemovalCounts", "RemovedGrains"]

_MESH = 13  # the mesh leaf's kind: ints (13, data header, 1 if an open surface)


class Box(NamedTuple):
    """The axis-aligned box ``lo <= p <= hi`` (each a 3-vector, ``lo < hi``)."""
    lo: tuple
    hi: tuple


class HalfSpace(NamedTuple):
    """The points on the side of the plane through ``point`` that ``normal`` points to."""
    point: tuple
    normal: tuple


class RemovalCounts(NamedTuple):
    """Grains removed by one outlet (or for leaving the domain).

    ``number`` and ``mass`` of the last committed step; ``total_number`` and
    ``total_mass`` since the outlet was added (for escapes: since the simulation was made).
    A kinematic grain (inverse mass 0) adds to the numbers only."""
    number: int
    mass: float
    total_number: int
    total_mass: float


class RemovedGrains(NamedTuple):
    """The grains the last committed step removed, ascending by ``index``: their indices in
    that step's numbering (before the others closed up), the ``outlet`` that took each (-1:
    it left the domain), and where the step left them: ``position`` and ``velocity``
    (K, 3), ``inv_mass`` (K,)."""
    index: np.ndarray
    outlet: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    inv_mass: np.ndarray


def region_tree(region):
    """(node_ints int32, node_reals float32, root) of an outlet region, or TypeError /
    ValueError saying what is wrong with it."""
    if isinstance(region, Box):
        lo = np.array(float_vector("Box lo", region.lo, 3), np.float64)
        hi = np.array(float_vector("Box hi", region.hi, 3), np.float64)
        lo32, hi32 = lo.astype(np.float32), hi.astype(np.float32)
        if not (lo32 < hi32).all():
            raise ValueError(f"Box lo {tuple(lo)} must be below hi {tuple(hi)} on every axis (in float32): "
                             "an empty box takes no grains")
        b = SceneBuilder()
        root = b.add_leaf("box", 0.5 * (hi - lo), translation=0.5 * (lo + hi))
        ni, nr, _, _ = b.encode()
        return node_arrays(ni, nr) + (root,)
    if isinstance(region, HalfSpace):
        p = np.array(float_vector("HalfSpace point", region.point, 3), np.float64)
        n = np.array(float_vector("HalfSpace normal", region.normal, 3), np.float64)
        length = float(np.linalg.norm(n))
        if not length > 0 or not np.isfinite(length):
            raise ValueError(f"HalfSpace normal {tuple(n)} must be a non-zero vector: it says which side is the outlet")
        n = n / length
        # the leaf's solid is m.x <= d |m|; the outlet's side is n.(x - p) >= 0, so m = -n
        b = SceneBuilder()
        root = b.add_leaf("half_space", [-n[0], -n[1], -n[2], -float(n @ p)])
        ni, nr, _, _ = b.encode()
        return node_arrays(ni, nr) + (root,)
    if isinstance(region, (tuple, list)) and len(region) == 3 and not isinstance(region[0], (int, np.integer)):
        ni, nr = node_arrays(region[0], region[1])
        root = tree_root(region[2], ni)
        _refuse_sheets(ni, nr, root)
        return ni, nr, root
    raise TypeError("an outlet region is a peclet.dem.Box(lo, hi), a peclet.dem.HalfSpace(point, normal) or a CSG "
                    f"tree (node_ints, node_reals, root) as SceneBuilder.encode() gives it, got {type(region).__name__}"
                    + (f" of length {len(region)}" if isinstance(region, (tuple, list)) else ""))


def _refuse_sheets(ni: np.ndarray, nr: np.ndarray, root: int) -> None:
    """An open mesh of no thickness is a sheet: its value is >= 0 everywhere, so it has no
    inside and no grain could ever be in it."""
    ints = ni.reshape(-1, 3)
    reals = nr.reshape(-1, 16)
    todo, seen = [root], set()
    while todo:
        k = todo.pop()
        if k in seen or not 0 <= k < len(ints):
            continue
        seen.add(k)
        kind, left, right = (int(v) for v in ints[k])
        if kind >= 32:
            todo += [left, right]
        elif kind == _MESH and right == 1 and reals[k, 3] == 0.0:
            raise ValueError(f"node {k} of the outlet's tree is an open surface of no thickness: a sheet has no "
                             "inside, so an outlet made of it could never take a grain; an outlet region must be "
                             "a solid (a closed mesh, a primitive, or an open surface with a thickness)")

