// SPDX-License-Identifier: MIT
// A grain shape from its spec: mass properties, principal frame, program and samples.
//
// The quadrature's cells are 1/160 of the shape's smallest extent (and at least 1/640 of
// its largest), which puts the polyhedron's error on volume and inertia near 2e-4 for the
// test shapes (tests/dem/test_shapes.py holds them to 1e-3 against closed forms). The
// inertia tensor is then diagonalised (cyclic Jacobi, double precision). A shape drawn
// symmetric has a diagonal tensor and its centre at the origin, up to the quadrature's
// error: the tetrahedra of the triangulation all share the cube diagonal (1, 1, 1), so the
// chamfers it cuts at sharp edges are not mirror symmetric, and a cylinder's tensor comes
// out with off-diagonal terms of 1e-5 of its trace. Diagonalised as they are, they would
// turn the principal frame by an arbitrary angle where two moments are equal (a cylinder
// about its axis, a cube anywhere). Off-diagonal terms below 1e-4 of the trace, well
// inside the quadrature's error on the moments themselves, and centre coordinates below
// 1e-5 of the extent are therefore taken as zero, which keeps such a shape in the frame it
// was drawn in.
#include <algorithm>
#include <cmath>
#include <string>
#include <utility>

#include "peclet/dem/shape.h"

namespace peclet::dem {

namespace {

// Eigenvalues d and eigenvectors (columns of v) of the symmetric 3x3 a, by cyclic Jacobi.
void symmetric_eigen(double a[3][3], double d[3], double v[3][3]) {
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) v[i][j] = i == j ? 1.0 : 0.0;
  for (int sweep = 0; sweep < 50; ++sweep) {
    const double off = std::fabs(a[0][1]) + std::fabs(a[0][2]) + std::fabs(a[1][2]);
    const double diag = std::fabs(a[0][0]) + std::fabs(a[1][1]) + std::fabs(a[2][2]);
    if (!(off > 1e-17 * diag)) break;
    for (int p = 0; p < 2; ++p)
      for (int q = p + 1; q < 3; ++q) {
        if (a[p][q] == 0.0) continue;
        const double theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
        const double t = (theta >= 0 ? 1.0 : -1.0) / (std::fabs(theta) + std::sqrt(theta * theta + 1.0));
        const double c = 1.0 / std::sqrt(t * t + 1.0), s = t * c;
        for (int k = 0; k < 3; ++k) {  // a <- J^T a J on columns p, q, then rows
          const double akp = a[k][p], akq = a[k][q];
          a[k][p] = c * akp - s * akq;
          a[k][q] = s * akp + c * akq;
        }
        for (int k = 0; k < 3; ++k) {
          const double apk = a[p][k], aqk = a[q][k];
          a[p][k] = c * apk - s * aqk;
          a[q][k] = s * apk + c * aqk;
        }
        for (int k = 0; k < 3; ++k) {
          const double vkp = v[k][p], vkq = v[k][q];
          v[k][p] = c * vkp - s * vkq;
          v[k][q] = s * vkp + c * vkq;
        }
      }
  }
  for (int i = 0; i < 3; ++i) d[i] = a[i][i];
}

// The unit quaternion of a rotation matrix (columns: the rotated axes).
Quat quat_of(const double r[3][3]) {
  const double tr = r[0][0] + r[1][1] + r[2][2];
  double x, y, z, w;
  if (tr > 0.0) {
    const double s = 2.0 * std::sqrt(1.0 + tr);
    w = 0.25 * s, x = (r[2][1] - r[1][2]) / s, y = (r[0][2] - r[2][0]) / s, z = (r[1][0] - r[0][1]) / s;
  } else if (r[0][0] > r[1][1] && r[0][0] > r[2][2]) {
    const double s = 2.0 * std::sqrt(1.0 + r[0][0] - r[1][1] - r[2][2]);
    w = (r[2][1] - r[1][2]) / s, x = 0.25 * s, y = (r[0][1] + r[1][0]) / s, z = (r[0][2] + r[2][0]) / s;
  } else if (r[1][1] > r[2][2]) {
    const double s = 2.0 * std::sqrt(1.0 + r[1][1] - r[0][0] - r[2][2]);
    w = (r[0][2] - r[2][0]) / s, x = (r[0][1] + r[1][0]) / s, y = 0.25 * s, z = (r[1][2] + r[2][1]) / s;
  } else {
    const double s = 2.0 * std::sqrt(1.0 + r[2][2] - r[0][0] - r[1][1]);
    w = (r[1][0] - r[0][1]) / s, x = (r[0][2] + r[2][0]) / s, y = (r[1][2] + r[2][1]) / s, z = 0.25 * s;
  }
  const double n = std::sqrt(x * x + y * y + z * z + w * w);
  return {static_cast<float>(x / n), static_cast<float>(y / n), static_cast<float>(z / n), static_cast<float>(w / n)};
}

// The quadrature's finest cell for a box of these extents (see the essay).
double quadrature_cell(Vec3 ext) {
  const double lo = std::min(ext.x, std::min(ext.y, ext.z)), hi = std::max(ext.x, std::max(ext.y, ext.z));
  return std::max(lo / 160.0, hi / 640.0);
}

}  // namespace

GrainShape make_grain_shape(ShapeSpec spec) {
  const auto n_nodes = static_cast<std::int64_t>(spec.node_ints.size() / geom::kNodeInts);
  const geom::CsgProgram drawn = geom::CsgProgram::compile(spec.node_ints.data(), spec.node_reals.data(), n_nodes, spec.root);
  const geom::Aabb box = drawn.bounds();
  if (!box.bounded) throw ShapeError("a grain shape must be bounded (its tree holds a half-space)");
  const Vec3 ext = box.hi - box.lo;
  if (!(ext.x > 0.0f && ext.y > 0.0f && ext.z > 0.0f)) throw ShapeError("a grain shape's tree has an empty box");
  GrainShape shape;
  shape.mass = mass_properties(drawn, quadrature_cell(ext));
  const MassProperties& mp = shape.mass;
  const double extent = std::max(ext.x, std::max(ext.y, ext.z));
  double c[3];
  for (int i = 0; i < 3; ++i) c[i] = std::fabs(mp.centre[i]) < 1e-5 * extent ? 0.0 : mp.centre[i];
  // the principal frame: axes and moments per unit mass
  double axes[3][3], moments[3];
  const bool given = spec.unit_inv_inertia[0] > 0.0f || spec.unit_inv_inertia[1] > 0.0f || spec.unit_inv_inertia[2] > 0.0f;
  if (given) {
    for (int i = 0; i < 3; ++i) {
      if (!(spec.unit_inv_inertia[i] > 0.0f) || !std::isfinite(spec.unit_inv_inertia[i]))
        throw ShapeError("a grain shape's principal inverse inertias must all be finite and > 0");
      moments[i] = 1.0 / spec.unit_inv_inertia[i];
      for (int j = 0; j < 3; ++j) axes[i][j] = i == j ? 1.0 : 0.0;
    }
  } else {
    double a[3][3];
    const double tr = mp.inertia[0] + mp.inertia[4] + mp.inertia[8];
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        const double e = mp.inertia[3 * i + j];
        a[i][j] = (i != j && std::fabs(e) < 1e-4 * tr) ? 0.0 : e / mp.volume;
      }
    symmetric_eigen(a, moments, axes);
    const double det = axes[0][0] * (axes[1][1] * axes[2][2] - axes[1][2] * axes[2][1]) -
                       axes[0][1] * (axes[1][0] * axes[2][2] - axes[1][2] * axes[2][0]) +
                       axes[0][2] * (axes[1][0] * axes[2][1] - axes[1][1] * axes[2][0]);
    if (det < 0.0)
      for (int i = 0; i < 3; ++i) axes[i][2] = -axes[i][2];
    for (const double m : moments)
      if (!(m > 0.0)) throw ShapeError("a grain shape's computed moments of inertia are not all positive");
  }
  shape.principal = quat_of(axes);
  shape.centre = {static_cast<float>(c[0]), static_cast<float>(c[1]), static_cast<float>(c[2])};
  shape.unit_moments = {static_cast<float>(moments[0]), static_cast<float>(moments[1]), static_cast<float>(moments[2])};
  // the tree in the principal frame: x_principal = R^T (x_tree - centre)
  Transform to_principal;
  to_principal.rot = to_matrix({-shape.principal.x, -shape.principal.y, -shape.principal.z, shape.principal.w});
  to_principal.t = -mul(to_principal.rot, shape.centre);
  shape.program = geom::CsgProgram::compile(spec.node_ints.data(), spec.node_reals.data(), n_nodes, spec.root, to_principal);
  shape.bounding_radius = static_cast<float>(mp.reach);
  const float spacing = spec.sample_spacing > 0.0f ? spec.sample_spacing : shape.bounding_radius / 8.0f;
  if (!(spacing >= shape.bounding_radius / 200.0f && spacing <= shape.bounding_radius))
    throw ShapeError("a grain shape's sample spacing " + std::to_string(spacing) + " must lie between 1/200 of its bounding radius and the radius (" +
                     std::to_string(shape.bounding_radius) + ")");
  shape.spacing = spacing;
  if (spec.shell.empty()) {
    surface_samples(shape.program, spacing, shape.samples, shape.normals);
  } else {
    geom::EvalScratch es;
    shape.program.make_scratch(es);
    for (size_t k = 0; k < spec.shell.size(); ++k) {
      const Vec3 p = to_principal.apply(spec.shell[k]);
      Vec3 g;
      const float f = shape.program.evaluate(p, &g, INFINITY, es);
      const float gl = length(g);
      if (!(std::fabs(f) <= 0.25f * spacing) || !(gl > 0.0f))
        throw ShapeError("shell point " + std::to_string(k) + " lies " + std::to_string(f) +
                         " from the shape's surface (more than a quarter of the sample spacing)");
      shape.samples.push_back(p);
      shape.normals.push_back((1.0f / gl) * g);
    }
  }
  for (const Vec3& p : shape.samples) shape.bounding_radius = std::max(shape.bounding_radius, length(p));
  shape.clusters = cluster_samples(shape.samples, shape.normals, 4.0f * spacing);
  shape.spec = std::move(spec);
  return shape;
}

}  // namespace peclet::dem
