// SPDX-License-Identifier: MIT
// Grain shapes: rigid bodies whose surface is a CSG tree (the walls' encoding, geom/csg.h).
//
// A shape is registered once (Model::shapes) and named by its id in a per-grain State
// array; id 0 is the sphere of set_sphere_shape, so a simulation that registers none
// computes exactly what it always did. What the user gave (ShapeSpec: the tree as drawn,
// the sample spacing, optionally surface samples and principal inverse inertias) is what a
// checkpoint keeps; everything else here is derived from it by make_grain_shape, which is
// deterministic, so a loaded simulation rebuilds the same bits.
//
// Frames. The tree is drawn in its own frame (the *tree frame*). The library computes its
// mass properties at unit density and unit scale (shapes/mass_properties.cpp) and keeps
// the shape in its *principal frame*: origin at the centre of mass, axes along the
// principal axes of inertia, so that the inertia tensor is diagonal and the rotation
// integrator (shapes/rotation.cpp) works on three moments. A grain's position is its
// centre of mass; its stored orientation turns the principal frame into the world. Users
// see the tree frame: q_tree = q_stored * conj(principal), and the bindings convert.
//
// Scale. A grain of shape s and scale factor k is the tree scaled by global_scale * k
// (a sphere's radius is base_radius * global_scale * k): lengths by that factor, volume
// by its cube, the inertia per unit mass by its square.
//
// Surface samples (shapes/surface_samples.cpp) are points on the zero level set with
// outward normals, about `sample_spacing` apart, edges and corners included; the narrow
// phase tests one body's samples against the other body's exact SDF (shapes/shape_contacts.cpp).
// They are grouped in clusters with bounding spheres, so a query rejects most of a body at
// the cost of one test per cluster.
#pragma once

#include <array>
#include <cstdint>
#include <stdexcept>
#include <vector>

#include "peclet/core/vec3.h"
#include "peclet/geom/csg.h"

namespace peclet::dem {

// A tree that is not a usable grain (unbounded, no volume, samples off its surface):
// ValueError in Python.
struct ShapeError : std::invalid_argument {
  using std::invalid_argument::invalid_argument;
};

// What the user gave: the whole source of a shape.
struct ShapeSpec {
  std::vector<std::int32_t> node_ints;  // kNodeInts per node (geom/csg.h)
  std::vector<float> node_reals;        // kNodeReals per node
  std::int64_t root = 0;
  float sample_spacing = 0.0f;  // distance between surface samples (tree units); 0: bounding radius / 8
  std::vector<Vec3> shell;      // surface samples given in the tree frame, or empty: generated
  // principal inverse moments of inertia of unit mass at unit scale, along the tree's axes
  // (which are then taken as principal), or zeros: computed
  std::array<float, 3> unit_inv_inertia{{0.0f, 0.0f, 0.0f}};
};

// Consecutive samples [first, first + count) inside the ball (centre, radius).
struct SampleCluster {
  Vec3 centre;
  float radius = 0.0f;
  std::int32_t first = 0, count = 0;
};

// Volume, centre of mass and inertia of a solid of unit density (mass_properties.cpp).
struct MassProperties {
  double volume = 0.0;
  std::array<double, 3> centre{};   // in the frame of the tree evaluated
  std::array<double, 9> inertia{};  // about the centre, row-major
  double cell = 0.0;                // the quadrature's finest cell edge
  double reach = 0.0;               // a bound of |x - centre| over the solid
};

struct GrainShape {
  ShapeSpec spec;
  MassProperties mass;     // in the tree frame
  Quat principal;          // rotation from the principal frame to the tree frame
  Vec3 centre;             // the centre of mass in the tree frame
  Vec3 unit_moments;       // principal moments of inertia per unit mass at unit scale
  float bounding_radius = 0.0f;  // of the solid about its centre of mass, unit scale
  float spacing = 0.0f;          // the samples' spacing used (unit scale)
  geom::CsgProgram program;      // the tree in the principal frame
  std::vector<Vec3> samples, normals;  // principal frame, cluster by cluster
  std::vector<SampleCluster> clusters;
};

// The principal inverse moments of inertia of a grain of this shape, inverse mass and
// size (global scale times its scale factor): the inertia follows the mass and the size.
inline Vec3 principal_inv_inertia(const GrainShape& s, float inv_mass, float size) {
  const float k = inv_mass / (size * size);
  return {k / s.unit_moments.x, k / s.unit_moments.y, k / s.unit_moments.z};
}

// The shape a spec describes; throws ShapeError (or geom::GeomError for a malformed tree).
GrainShape make_grain_shape(ShapeSpec spec);

// Mass properties of the solid of a compiled, bounded tree, evaluated in its own frame;
// the finest quadrature cells have edge `cell` (mass_properties.cpp).
MassProperties mass_properties(const geom::CsgProgram& program, double cell);

// A closed triangulation of the tree's zero level set on cells of edge `cell` (marching
// tetrahedra); three points per triangle, wound outward.
std::vector<std::array<Vec3, 3>> surface_triangles(const geom::CsgProgram& program, double cell);

// Surface samples about `spacing` apart and their outward normals, in the program's frame.
void surface_samples(const geom::CsgProgram& program, float spacing, std::vector<Vec3>& points,
                     std::vector<Vec3>& normals);

// Samples grouped into clusters (samples and normals reordered cluster by cluster).
std::vector<SampleCluster> cluster_samples(std::vector<Vec3>& points, std::vector<Vec3>& normals, float size);

}  // namespace peclet::dem
