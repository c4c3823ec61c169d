// SPDX-License-Identifier: MIT
// The cell grid's geometry and a grain's cell: what the broad phase (broad_phase.cpp)
// and the decomposition of a distributed simulation (distributed/decompose.cpp) must
// compute bit for bit alike, since the ranks cut the grid between them by these cells
// before the broad phase sorts them.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "peclet/core/vec3.h"
#include "peclet/dem/model.h"

namespace peclet::dem {

// The grid spans the domain; on periodic axes its cells tile the period exactly (cs,
// slightly wider than `cell`), on the others they are `cell` wide.
struct GridGeometry {
  float cell = 1.0f;
  int dims[3] = {1, 1, 1};
  float cs[3] = {1.0f, 1.0f, 1.0f};
};

// The grid for grains of largest radius r_max and largest reach margin, n of them:
// cells at least one interaction range wide, coarser where a huge sparse domain would
// need more than a few cells a grain. StepError if a periodic axis is shorter than two
// ranges (broad_phase.cpp).
GridGeometry grid_geometry(const Model& model, float r_max, float margin, std::int64_t n);

// How far a grain's surface may travel this step: 1.5 speed dt plus a sliver of its
// radius for what the solve adds, capped at the radius (travel = 1.5 dt; speed: |v*|,
// for a shaped grain |v*| + r |w|, shapes/).
inline float grain_reach(float travel, float speed, float radius) {
  return std::min(travel * speed + 0.025f * radius, radius);
}

// The velocity a grain starts the solve with: gravity added to a grain with mass.
inline Vec3 predicted_velocity(Vec3 v, float inv_mass, Vec3 dv) { return inv_mass > 0.0f ? v + dv : v; }

// The cell coordinates of x: wrapped on periodic axes, on a bounded one the nearest cell
// (a grain outside the domain is filed at its boundary until check_state reports it).
inline void cell_coordinates(const Model& model, const GridGeometry& g, Vec3 x, int idx[3]) {
  const Vec3 p = x - model.domain_lo;
  const float c[3] = {p.x / g.cs[0], p.y / g.cs[1], p.z / g.cs[2]};
  for (int d = 0; d < 3; ++d) {
    int k = static_cast<int>(std::floor(c[d]));
    if (model.periodic[d]) {
      k %= g.dims[d];
      if (k < 0) k += g.dims[d];
    } else {
      k = std::min(std::max(k, 0), g.dims[d] - 1);
    }
    idx[d] = k;
  }
}

}  // namespace peclet::dem
