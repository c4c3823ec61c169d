// SPDX-License-Identifier: MIT
// Mass properties of a CSG solid: a closed surface found on an adaptive octree, then
// volume, centre and inertia by the divergence theorem over it.
//
// Why a surface and not a voxel sum. Counting cells whose centre is inside converges like
// the cell edge h (the cut cells are all-or-nothing), so 1e-3 on an inertia would need
// hundreds of millions of cells. A polyhedron whose vertices lie on the surface is off by
// the chord's sagitta, O(h^2 / radius of curvature), and exact where the surface is flat.
// Its volume integrals are exact sums over its triangles: each triangle and the origin
// span a signed tetrahedron, whose volume, first and second moments have closed forms
// (the tetrahedra of a closed surface cancel outside the solid). So only the cells the
// surface crosses are needed, and an octree finds them: a cell whose centre value exceeds
// its half diagonal is entirely inside or outside, because every leaf of a tree is an exact
// distance or a bound that never over-estimates, and min and max keep that; such a cell
// is never split. The cells at the finest level are polygonised by marching tetrahedra:
// six tetrahedra per cube, all sharing its main diagonal (the Freudenthal triangulation,
// the same on both sides of every face), each cut into one triangle or two by the sign
// changes along its edges, at the zero of the linear interpolation. An edge's crossing is
// computed from its lower lattice corner in every cell that shares it, so neighbouring
// cells put the same vertex in the same place and the surface is closed.
//
// Sampled-grid leaves are only approximations of a distance, so their cells are culled at
// twice the half diagonal. Sums are serial and in traversal order: the same bits every time.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "peclet/dem/shape.h"

namespace peclet::dem {

namespace {

struct D3 {
  double x = 0.0, y = 0.0, z = 0.0;
};
inline D3 operator+(D3 a, D3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
inline D3 operator-(D3 a, D3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
inline D3 operator*(double s, D3 a) { return {s * a.x, s * a.y, s * a.z}; }
inline double dot(D3 a, D3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline D3 cross(D3 a, D3 b) { return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x}; }

// The lattice of the finest cells: corner (i, j, k) at lo + h (i, j, k).
struct Lattice {
  D3 lo;
  double h;
  std::int64_t dims[3];  // cells per axis
  int levels;            // a root cube is 2^levels cells on a side
};

// The finest cells' lattice over the program's padded bounds.
Lattice make_lattice(const geom::CsgProgram& program, double cell) {
  const geom::Aabb box = program.bounds();
  if (!box.bounded) throw ShapeError("a grain shape must be bounded (its tree holds a half-space)");
  const double pad = 2.0 * cell;
  Lattice L;
  L.h = cell;
  L.lo = {box.lo.x - pad, box.lo.y - pad, box.lo.z - pad};
  const double ext[3] = {box.hi.x - box.lo.x + 2 * pad, box.hi.y - box.lo.y + 2 * pad, box.hi.z - box.lo.z + 2 * pad};
  const double longest = std::max(ext[0], std::max(ext[1], ext[2]));
  L.levels = std::max(0, static_cast<int>(std::floor(std::log2(longest / cell))) - 1);
  for (int d = 0; d < 3; ++d) {
    const auto roots = static_cast<std::int64_t>(std::ceil(ext[d] / (cell * std::ldexp(1.0, L.levels))));
    L.dims[d] = std::max<std::int64_t>(1, roots) << L.levels;
  }
  return L;
}

inline D3 corner(const Lattice& L, std::int64_t i, std::int64_t j, std::int64_t k) {
  return {L.lo.x + L.h * static_cast<double>(i), L.lo.y + L.h * static_cast<double>(j),
          L.lo.z + L.h * static_cast<double>(k)};
}

inline float value_at(const geom::CsgProgram& program, D3 p, float cutoff, geom::EvalScratch& es) {
  Vec3 g;
  return program.evaluate({static_cast<float>(p.x), static_cast<float>(p.y), static_cast<float>(p.z)}, &g, cutoff, es);
}

using TriangleSink = std::function<void(const D3&, const D3&, const D3&)>;

// The tetrahedra of a cube, as corner indices (bit 0: +x, bit 1: +y, bit 2: +z): corner 0
// to corner 7 through one corner and one edge of each axis order.
constexpr int kTets[6][4] = {{0, 1, 3, 7}, {0, 1, 5, 7}, {0, 2, 3, 7}, {0, 2, 6, 7}, {0, 4, 5, 7}, {0, 4, 6, 7}};

struct CellCorners {
  D3 p[8];
  float f[8];
};

// The zero crossing on the edge between corners a and b, interpolated from the corner with
// the lower bits (the lower lattice point: the same in every cell that shares the edge).
inline D3 crossing(const CellCorners& c, int a, int b) {
  if (a > b) std::swap(a, b);
  const double fa = c.f[a], fb = c.f[b];
  return c.p[a] + (fa / (fa - fb)) * (c.p[b] - c.p[a]);
}

// The triangle (p, q, r) wound so that its normal points from `in` toward `out`.
inline void emit(const TriangleSink& sink, D3 p, D3 q, D3 r, D3 in, D3 out) {
  if (dot(cross(q - p, r - p), out - in) < 0.0) std::swap(q, r);
  sink(p, q, r);
}

void polygonise_tet(const CellCorners& c, const int v[4], const TriangleSink& sink) {
  int in[4], out[4], n_in = 0, n_out = 0;
  for (int k = 0; k < 4; ++k) {
    if (c.f[v[k]] < 0.0f) in[n_in++] = v[k];
    else out[n_out++] = v[k];
  }
  if (n_in == 0 || n_out == 0) return;
  D3 ci, co;
  for (int k = 0; k < n_in; ++k) ci = ci + (1.0 / n_in) * c.p[in[k]];
  for (int k = 0; k < n_out; ++k) co = co + (1.0 / n_out) * c.p[out[k]];
  if (n_in == 1) {
    emit(sink, crossing(c, in[0], out[0]), crossing(c, in[0], out[1]), crossing(c, in[0], out[2]), ci, co);
  } else if (n_out == 1) {
    emit(sink, crossing(c, out[0], in[0]), crossing(c, out[0], in[1]), crossing(c, out[0], in[2]), ci, co);
  } else {
    // a quad: in0-out0, in0-out1, in1-out1, in1-out0 in order around it
    const D3 a = crossing(c, in[0], out[0]), b = crossing(c, in[0], out[1]);
    const D3 d = crossing(c, in[1], out[1]), e = crossing(c, in[1], out[0]);
    emit(sink, a, b, d, ci, co);
    emit(sink, a, d, e, ci, co);
  }
}

// Every finest cell the surface may cross, polygonised into `sink`; `solid` is given the
// centre and half diagonal of every cell that may hold a point of the solid (cells
// entirely inside, and the cut cells).
using CellSink = std::function<void(const D3&, double)>;
void polygonise(const geom::CsgProgram& program, double cell, const TriangleSink& sink, const CellSink& solid) {
  const Lattice L = make_lattice(program, cell);
  const bool exact = program.all_leaves_exact();
  const double safety = exact ? 1.0 : 2.0;
  geom::EvalScratch es;
  program.make_scratch(es);
  const double half_diag_fine = 0.5 * std::sqrt(3.0) * L.h;
  // explicit stack of (level, i, j, k): children pushed in reverse so they pop in order
  struct Node {
    int level;
    std::int64_t i, j, k;
  };
  std::vector<Node> stack;
  const std::int64_t root = std::int64_t{1} << L.levels;
  for (std::int64_t k = L.dims[2] - root; k >= 0; k -= root)
    for (std::int64_t j = L.dims[1] - root; j >= 0; j -= root)
      for (std::int64_t i = L.dims[0] - root; i >= 0; i -= root) stack.push_back({L.levels, i, j, k});
  while (!stack.empty()) {
    const Node nd = stack.back();
    stack.pop_back();
    const std::int64_t size = std::int64_t{1} << nd.level;
    const double half = 0.5 * L.h * static_cast<double>(size);
    const D3 centre = corner(L, nd.i, nd.j, nd.k) + D3{half, half, half};
    const double half_diag = std::sqrt(3.0) * half;
    const double limit = safety * half_diag * (1.0 + 1e-6) + 1e-7 * std::sqrt(dot(centre, centre));
    const float f = value_at(program, centre, static_cast<float>(limit * 1.001), es);
    if (std::fabs(static_cast<double>(f)) > limit) {
      if (f < 0.0f) solid(centre, half_diag);
      continue;  // entirely inside or outside
    }
    if (nd.level > 0) {
      const std::int64_t s = size / 2;
      for (int c = 7; c >= 0; --c)
        stack.push_back({nd.level - 1, nd.i + ((c & 1) ? s : 0), nd.j + ((c & 2) ? s : 0), nd.k + ((c & 4) ? s : 0)});
      continue;
    }
    if (nd.i == 0 || nd.j == 0 || nd.k == 0 || nd.i + 1 >= L.dims[0] || nd.j + 1 >= L.dims[1] ||
        nd.k + 1 >= L.dims[2])
      throw ShapeError("the surface of a grain shape reaches past its bounds (a malformed leaf?)");
    solid(centre, half_diag_fine);
    CellCorners cc;
    for (int c = 0; c < 8; ++c) {
      cc.p[c] = corner(L, nd.i + (c & 1), nd.j + ((c >> 1) & 1), nd.k + ((c >> 2) & 1));
      cc.f[c] = value_at(program, cc.p[c], INFINITY, es);
      if (!std::isfinite(cc.f[c])) throw ShapeError("the tree of a grain shape evaluates to a non-finite value");
    }
    for (const auto& t : kTets) polygonise_tet(cc, t, sink);
  }
}

}  // namespace

MassProperties mass_properties(const geom::CsgProgram& program, double cell) {
  const geom::Aabb box = program.bounds();
  // moments about the box centre, where the triangles' coordinates are small
  const D3 o{0.5 * (static_cast<double>(box.lo.x) + box.hi.x), 0.5 * (static_cast<double>(box.lo.y) + box.hi.y),
             0.5 * (static_cast<double>(box.lo.z) + box.hi.z)};
  double v6 = 0.0;                 // six times the volume
  double m1[3] = {0.0, 0.0, 0.0};  // 24 times the first moments
  double m2[3][3] = {};            // 120 times the second moments
  // a tetrahedron (0, a, b, c) of signed volume V: integral of x = V (a + b + c) / 4, of
  // x_i x_j = V / 20 (sum_v v_i v_j + s_i s_j) with s = a + b + c
  const auto sink = [&](const D3& pa, const D3& pb, const D3& pc) {
    const D3 a = pa - o, b = pb - o, c = pc - o;
    const double d = dot(a, cross(b, c));  // 6 V
    v6 += d;
    const D3 s = a + b + c;
    const double sv[3] = {s.x, s.y, s.z};
    const double av[3] = {a.x, a.y, a.z}, bv[3] = {b.x, b.y, b.z}, cv[3] = {c.x, c.y, c.z};
    for (int i = 0; i < 3; ++i) {
      m1[i] += d * sv[i];
      for (int j = 0; j < 3; ++j) m2[i][j] += d * (av[i] * av[j] + bv[i] * bv[j] + cv[i] * cv[j] + sv[i] * sv[j]);
    }
  };
  MassProperties mp;
  mp.cell = cell;
  std::vector<std::array<float, 4>> cells;  // the solid's cells: centre and half diagonal
  polygonise(program, cell, sink, [&](const D3& p, double hd) {
    cells.push_back({static_cast<float>(p.x), static_cast<float>(p.y), static_cast<float>(p.z), static_cast<float>(hd)});
  });
  const double volume = v6 / 6.0;
  const double bv = (static_cast<double>(box.hi.x) - box.lo.x) * (static_cast<double>(box.hi.y) - box.lo.y) *
                    (static_cast<double>(box.hi.z) - box.lo.z);
  if (!(volume > 1e-9 * bv))
    throw ShapeError("the tree of a grain shape encloses no volume (volume " + std::to_string(volume) +
                     " at quadrature cells of " + std::to_string(cell) + "; is it inverted, or thinner than that?)");
  mp.volume = volume;
  const double c[3] = {m1[0] / (24.0 * volume), m1[1] / (24.0 * volume), m1[2] / (24.0 * volume)};
  for (int i = 0; i < 3; ++i) mp.centre[i] = (i == 0 ? o.x : i == 1 ? o.y : o.z) + c[i];
  // covariance about the centre of mass, then the inertia tr(C) 1 - C
  double cov[3][3];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) cov[i][j] = m2[i][j] / 120.0 - volume * c[i] * c[j];
  const double tr = cov[0][0] + cov[1][1] + cov[2][2];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) mp.inertia[3 * i + j] = (i == j ? tr : 0.0) - cov[i][j];
  double reach = 0.0;
  for (const auto& q : cells) {
    const D3 d{q[0] - mp.centre[0], q[1] - mp.centre[1], q[2] - mp.centre[2]};
    reach = std::max(reach, std::sqrt(dot(d, d)) + q[3] * (1.0 + 1e-6));
  }
  mp.reach = reach;
  return mp;
}

std::vector<std::array<Vec3, 3>> surface_triangles(const geom::CsgProgram& program, double cell) {
  std::vector<std::array<Vec3, 3>> out;
  const auto f = [](const D3& p) { return Vec3{static_cast<float>(p.x), static_cast<float>(p.y), static_cast<float>(p.z)}; };
  polygonise(program, cell, [&](const D3& a, const D3& b, const D3& c) { out.push_back({f(a), f(b), f(c)}); },
             [](const D3&, double) {});
  return out;
}

}  // namespace peclet::dem
