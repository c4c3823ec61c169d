// SPDX-License-Identifier: MIT
// The exact distance to a CSG solid where min / max only bound it.
//
// What min / max give. With exact leaves, min(a, b) is the exact distance outside a union
// (the distance to a union of sets is the smaller of the distances) and max(a, b) is exact
// inside an intersection (the ball that touches the nearer surface lies inside both solids).
// On the other side of each they are only lower bounds: outside an intersection (a
// difference is one) the nearest point of the winning operand's surface may lie outside
// the other operand's solid, where nothing is. That is the phantom surface of a hopper
// built as difference(outer cone, inner cone), whose inner cone's extended end reads as a
// lid across the orifice, or of a silo built by inverting a union of voids. compile()
// records which sides of a program have such max nodes (CsgProgram::has_max_node).
//
// The problem. Let S = {h <= 0} be the closed set the value h = side * f marks as solid,
// side = +1 for a point outside the tree's solid and -1 inside (so both sides are the
// same problem), and x a point with h(x) > 0. The exact value is dist(x, S). S is a
// Boolean combination of the leaves' sets S_i, and its boundary lies in the union of the
// leaves' surfaces. Each analytic leaf's surface is a few faces, each a bounded piece of a
// plane, sphere, or surface of revolution with a straight or circular meridian (a box has
// six rectangles; a cone a lateral face and two discs; a rounded box 6 rectangles, 12
// quarter cylinders and 8 sphere octants; see leaf_faces() in closest_point.cpp).
//
// The nearest point q of S lies where some set A of leaves is active (h_i(q) = 0); near q,
// S is the Boolean combination of those leaves alone. Generically |A| <= 3, and:
//   |A| = 1: S = S_i near q, so q is a local minimum of the distance over leaf i's surface,
//     hence over the face holding it. Every face is built so that the distance from x has a
//     single local minimum on it (a convex planar piece, a cylinder or cone band, a
//     hemisphere, a torus: the distance is unimodal in the azimuth about the axis and
//     convex or unimodal along the meridian), with two exceptions whose other minima lie
//     where an adjacent face holds them as its own single minimum (the rounded box's
//     curved pieces, tangent to their neighbours) or are listed explicitly (the cusps of a
//     spindle torus). So q is the nearest point of some face: candidate 1.
//   |A| = 2, the leaves crossing at q (S = S_i intersect S_j near q; for a union q would
//     be a local minimum over one of them, case 1): q lies on the intersection curve of a
//     face of i and a face of j and is a critical point of the distance along it. It is
//     found by Newton's method on the Lagrange conditions (x - p + l1 grad e1 + l2 grad e2
//     = 0, e1 = e2 = 0, with the faces' analytic second derivatives), started from the
//     nearest points of both faces: candidate 2.
//   |A| = 3, or q on a leaf's own edge where another leaf's face crosses it: q is an
//     isolated point where three face surfaces meet, found by Newton's method on the three
//     equations started from the faces' nearest points and the pairs' solutions:
//     candidate 3.
// Every candidate point is tested for membership in S by evaluating the whole program at
// it (h(q) <= a rounding tolerance), and the value is the smallest distance to a member.
// Members are points of S, so the value is never below the true distance; it equals it
// when the true nearest point is among the candidates, which the argument above shows for
// faces (case 1) exactly and for edges and corners (cases 2, 3) as far as Newton's method
// started beside them converges to them. Its limits: an intersection curve with two local
// minima within reach of each other (a curve curving faster than the grain is large) may
// give the wrong one, and coincident or tangent faces have no transversal intersection
// (their points are covered by case 1 when they lie on the faces' nearest points, which is
// where the distance is stationary). tests/geom/test_exact_distance.py checks the result on
// random trees against a brute-force ray-cast reference.
//
// Cost and pruning. First the bound's own nearest point, x minus the value times the
// winning leaf's unit gradient: if the solid holds it, the bound is exact there (the
// distance is at most |value| and at least it), which settles every contact on a face away
// from the edges with one evaluation and leaves it bit-identical to the bound's. Otherwise
// only faces nearer than `reach` matter (a candidate farther away is no contact); a curve
// or corner is searched only if it could beat the best member found so far (its point lies
// on all its faces, so it is at least as far as the farthest of them); candidates are
// tested nearest first and the first member ends each stage. A part without max nodes
// never gets here (its value is exact), so the page's column and impeller pay nothing.
//
// Determinism: a pure function of the point and the program, in double precision
// throughout (the membership test is the float program evaluation), independent of the
// thread that calls it.
#pragma once

#include <cstdint>
#include <memory>

#include "peclet/core/vec3.h"
#include "peclet/geom/csg.h"

namespace peclet::geom {

// Whether exact_distance() knows the faces of a leaf kind. An exact leaf kind without them
// (the mesh leaf: its faces would be its triangles within reach, which its hierarchy does
// not list yet) leaves programs containing it with their bound, which is never too far:
// a search that missed a face would be.
bool leaf_has_faces(std::int32_t kind);

struct ExactWork;  // candidate lists, private to closest_point.cpp

// Per-query scratch (grows, never shrinks); one per thread.
struct ExactScratch {
  ExactScratch();
  ~ExactScratch();
  ExactScratch(ExactScratch&&) noexcept;
  ExactScratch& operator=(ExactScratch&&) noexcept;
  EvalScratch eval;
  std::unique_ptr<ExactWork> work;
};

// Whether the program's value at a point on the side `outside` (f > 0) or inside (f < 0)
// is a bound that exact_distance() makes exact: the program has a max node in that
// side's orientation and every leaf is exact with known faces.
bool refines(const CsgProgram& program, bool outside);

// The exact signed distance at x from the boundary of the program's solid (negative
// inside) and its unit gradient, the direction from the nearest boundary point to x
// (negated inside). `value` and `*grad` are the program's value and gradient at x (any
// evaluation exact at x).
// Exact where its magnitude is below `reach`. Beyond it: outside, +infinity (no surface
// within reach); inside, a value at most -reach with `*grad` (the bound's) left as it was.
float exact_distance(const CsgProgram& program, Vec3 x, float value, float reach, Vec3* grad, ExactScratch& s);

// The program's value at x, made exact where refines() says it is a bound: what
// Scene.distance_exact and Simulation.wall_distance_at return.
float distance_at(const CsgProgram& program, Vec3 x, float reach, Vec3* grad, ExactScratch& s);

}  // namespace peclet::geom
