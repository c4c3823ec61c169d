// SPDX-License-Identifier: MIT
// Surface samples of a grain shape: points on its zero level set, about `spacing` apart,
// with their edges and corners, and outward normals.
//
// The narrow phase tests one body's samples against the other's exact SDF, so a sample
// pattern is only as good as its sharp features: two cylinders meeting rim to rim touch
// at a point of the rims, and a pattern that holds no rim point lets one rim sink into the
// other by the spacing. An area-uniform pattern almost never lands on an edge. So the
// candidates are made where closest-point projection puts them: points spread evenly over
// a triangulation of the surface (marching tetrahedra on cells of half a spacing,
// mass_properties.cpp) are each moved outward along their triangle's normal by half a
// spacing and projected back onto the zero level set, x <- x - f(x) grad f(x) (one step
// for an exact SDF, a few for a bound). From outside a convex edge the closest surface
// point is on the edge, and the triangulation's chamfer of the edge points outward
// diagonally, so a strip of candidates folds onto the edge line, and the candidates
// around a corner fold onto the corner. Such a candidate is told from a face candidate by
// probing just outside it (`sharpness` below). The candidates are then thinned to a Poisson-disc pattern of radius
// `spacing`, greedily, sharpest feature first (corners, then edges, then faces), so the
// features stay and the faces fill in around them. A sample's normal is the direction it
// was projected along (between the faces' on an edge), or the gradient where it did not
// move.
//
// Everything is serial and seeded by index (a hash, no random state), so a shape's samples
// are the same bits every time it is built.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <unordered_map>
#include <vector>

#include "peclet/dem/shape.h"

namespace peclet::dem {

namespace {

// candidates per spacing^2 of surface
constexpr double kCandidateDensity = 32.0;

inline std::uint64_t mix64(std::uint64_t z) {
  z += 0x9e3779b97f4a7c15ull;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}
inline double unit_of(std::uint64_t h) { return static_cast<double>(h >> 11) * (1.0 / 9007199254740992.0); }

// A hash grid of points for radius queries.
class PointGrid {
 public:
  explicit PointGrid(float cell) : inv_(1.0f / cell) {}
  void insert(Vec3 p, std::int32_t id) { cells_[key(cell_of(p))].push_back(id); }
  // calls f(id) for every point within one cell of p's cell
  template <class F>
  void near(Vec3 p, F&& f) const {
    const auto c = cell_of(p);
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const auto it = cells_.find(key({c[0] + dx, c[1] + dy, c[2] + dz}));
          if (it == cells_.end()) continue;
          for (const std::int32_t id : it->second) f(id);
        }
  }

 private:
  float inv_;
  std::unordered_map<std::uint64_t, std::vector<std::int32_t>> cells_;
  std::array<std::int64_t, 3> cell_of(Vec3 p) const {
    return {static_cast<std::int64_t>(std::floor(p.x * inv_)), static_cast<std::int64_t>(std::floor(p.y * inv_)),
            static_cast<std::int64_t>(std::floor(p.z * inv_))};
  }
  static std::uint64_t key(std::array<std::int64_t, 3> c) {
    const auto u = [](std::int64_t v) { return static_cast<std::uint64_t>(v + (1 << 20)) & 0x1fffffull; };
    return u(c[0]) | u(c[1]) << 21 | u(c[2]) << 42;
  }
};

// x moved onto the zero level set by closest-point steps; false if it does not converge.
bool project(const geom::CsgProgram& program, Vec3& x, float tol, geom::EvalScratch& es) {
  for (int it = 0; it < 16; ++it) {
    Vec3 g;
    const float f = program.evaluate(x, &g, INFINITY, es);
    if (!std::isfinite(f)) return false;
    if (std::fabs(f) <= tol) return true;
    const float g2 = dot(g, g);
    if (!(g2 > 0.0f)) return false;
    x = x - (f / g2) * g;
  }
  return false;
}

}  // namespace

void surface_samples(const geom::CsgProgram& program, float spacing, std::vector<Vec3>& points,
                     std::vector<Vec3>& normals) {
  points.clear();
  normals.clear();
  const auto tris = surface_triangles(program, 0.5 * spacing);
  std::vector<double> area(tris.size());
  double total = 0.0;
  for (size_t t = 0; t < tris.size(); ++t) {
    const Vec3 n = cross(tris[t][1] - tris[t][0], tris[t][2] - tris[t][0]);
    area[t] = 0.5 * std::sqrt(static_cast<double>(dot(n, n)));
    total += area[t];
  }
  if (!(total > 0.0)) throw ShapeError("a grain shape has no surface to sample");
  const geom::Aabb box = program.bounds();
  const float magnitude = length(box.hi - box.lo) + length(box.hi + box.lo);
  const float tol = std::max(1e-5f * spacing, 4e-7f * magnitude);
  geom::EvalScratch es;
  program.make_scratch(es);
  // candidates at even steps of the running area (so each triangle gets its share),
  // placed in the triangle by a hash of their index
  const double step = 1.0 / (kCandidateDensity / (static_cast<double>(spacing) * spacing));
  std::vector<Vec3> cand, cand_normal, cand_along;
  std::vector<std::int32_t> sharp;
  // How sharp a feature x (normal nrm) sits on: of four directions tilted 25 degrees off
  // the normal, toward +-t1 and +-t2, how many come back from a point just outside along
  // another direction than the normal. From outside a face every point comes back along
  // the face's normal; from the wedge outside an edge, along its own direction with the
  // edge's component taken out, so at least one of each opposite pair that leans across
  // the edge does. None on a face, one or two on an edge, more at a corner. `along` gets
  // the edge's direction (across both directions), or zero on a face.
  const float tilt_c = std::cos(0.436f), tilt_s = std::sin(0.436f), probe = 0.05f * spacing;
  const auto sharpness = [&](Vec3 x, Vec3 nrm, Vec3& along) {
    const Vec3 t1 = std::fabs(nrm.x) < 0.6f ? cross(nrm, Vec3{1.0f, 0.0f, 0.0f}) : cross(nrm, Vec3{0.0f, 1.0f, 0.0f});
    const Vec3 u1 = (1.0f / length(t1)) * t1, u2 = cross(nrm, u1);
    std::int32_t count = 0;
    along = Vec3{};
    for (const Vec3 t : {u1, -1.0f * u1, u2, -1.0f * u2}) {
      const Vec3 out = x + probe * (tilt_c * nrm + tilt_s * t);
      Vec3 y = out;
      if (!project(program, y, tol, es)) continue;
      const Vec3 back = out - y;
      const float bl = length(back);
      if (!(bl > 0.0f) || dot(back, nrm) > 0.99f * bl) continue;
      ++count;
      const Vec3 c = cross(nrm, (1.0f / bl) * back);
      if (dot(along, along) == 0.0f) along = (1.0f / length(c)) * c;
    }
    return count;
  };
  // a candidate from a point `out` outside the surface: its projection, the direction it
  // was projected along (or the gradient where it hardly moved), and its sharpness
  const auto add = [&](Vec3 out) {
    Vec3 x = out;
    if (!project(program, x, tol, es)) return;
    const Vec3 moved = out - x;
    const float ml = length(moved);
    Vec3 nrm;
    if (ml > 0.05f * spacing) {
      nrm = (1.0f / ml) * moved;
    } else {
      Vec3 g;
      program.evaluate(x, &g, INFINITY, es);
      const float gl = length(g);
      if (!(gl > 0.0f)) return;
      nrm = (1.0f / gl) * g;
    }
    Vec3 along;
    sharp.push_back(sharpness(x, nrm, along));
    cand.push_back(x);
    cand_normal.push_back(nrm);
    cand_along.push_back(along);
  };
  double next = 0.5 * step, run = 0.0;
  std::uint64_t index = 0;
  for (size_t t = 0; t < tris.size(); ++t) {
    const Vec3 e1 = tris[t][1] - tris[t][0], e2 = tris[t][2] - tris[t][0];
    const Vec3 nt = cross(e1, e2);
    const float nl = length(nt);
    run += area[t];
    for (; next < run; next += step, ++index) {
      double u = unit_of(mix64(2 * index)), v = unit_of(mix64(2 * index + 1));
      if (u + v > 1.0) u = 1.0 - u, v = 1.0 - v;
      const Vec3 p = tris[t][0] + static_cast<float>(u) * e1 + static_cast<float>(v) * e2;
      if (nl > 0.0f) add(p + (0.5f * spacing / nl) * nt);
    }
  }
  if (cand.empty()) throw ShapeError("no surface samples could be placed on a grain shape");
  // The strip of candidates an edge collects is as wide as the triangulation's chamfer,
  // which varies along the edge with the lattice, and leaves gaps. So from each candidate
  // on an edge more are made along it, a quarter spacing apart, out to a spacing.
  const size_t made = cand.size();
  for (size_t i = 0; i < made; ++i) {
    if (sharp[i] == 0) continue;
    const Vec3 along = cand_along[i], from = cand[i] + (0.5f * spacing) * cand_normal[i];
    for (int k = -4; k <= 4; ++k)
      if (k != 0) add(from + (0.25f * spacing * static_cast<float>(k)) * along);
  }
  // features first, sharpest first, then the faces in the order they were made
  std::vector<std::int32_t> order(cand.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](std::int32_t a, std::int32_t b) { return sharp[a] > sharp[b]; });
  PointGrid taken(spacing);
  for (const std::int32_t i : order) {
    bool free = true;
    taken.near(cand[i], [&](std::int32_t j) {
      const Vec3 d = points[static_cast<size_t>(j)] - cand[i];
      free = free && dot(d, d) >= spacing * spacing;
    });
    if (!free) continue;
    taken.insert(cand[i], static_cast<std::int32_t>(points.size()));
    points.push_back(cand[i]);
    normals.push_back(cand_normal[i]);
  }
}

std::vector<SampleCluster> cluster_samples(std::vector<Vec3>& points, std::vector<Vec3>& normals, float size) {
  // samples binned on a grid of cells of `size` from the lowest corner, cell by cell
  Vec3 lo{INFINITY, INFINITY, INFINITY};
  for (const Vec3& p : points) lo = vmin(lo, p);
  const auto cell_of = [&](Vec3 p) {
    const Vec3 c = (1.0f / size) * (p - lo);
    return std::array<std::int64_t, 3>{static_cast<std::int64_t>(c.x), static_cast<std::int64_t>(c.y),
                                       static_cast<std::int64_t>(c.z)};
  };
  std::vector<std::array<std::int64_t, 4>> keyed(points.size());  // cell z, y, x, index
  for (size_t i = 0; i < points.size(); ++i) {
    const auto c = cell_of(points[i]);
    keyed[i] = {c[2], c[1], c[0], static_cast<std::int64_t>(i)};
  }
  std::sort(keyed.begin(), keyed.end());
  std::vector<Vec3> p2(points.size()), n2(points.size());
  std::vector<SampleCluster> clusters;
  for (size_t k = 0; k < keyed.size(); ++k) {
    const auto i = static_cast<size_t>(keyed[k][3]);
    p2[k] = points[i];
    n2[k] = normals[i];
    if (k == 0 || keyed[k][0] != keyed[k - 1][0] || keyed[k][1] != keyed[k - 1][1] || keyed[k][2] != keyed[k - 1][2])
      clusters.push_back({Vec3{}, 0.0f, static_cast<std::int32_t>(k), 0});
    ++clusters.back().count;
  }
  points.swap(p2);
  normals.swap(n2);
  for (SampleCluster& c : clusters) {
    Vec3 m;
    for (std::int32_t k = c.first; k < c.first + c.count; ++k) m += points[static_cast<size_t>(k)];
    c.centre = (1.0f / static_cast<float>(c.count)) * m;
    float r = 0.0f;
    for (std::int32_t k = c.first; k < c.first + c.count; ++k) r = std::max(r, length(points[static_cast<size_t>(k)] - c.centre));
    c.radius = r * (1.0f + 1e-5f) + 1e-7f * length(c.centre);
  }
  return clusters;
}

}  // namespace peclet::dem
