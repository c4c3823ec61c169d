// SPDX-License-Identifier: MIT
// The position pass: Gauss-Seidel projection of the non-penetration constraints.
//
// After the grains have moved with their solved velocities, some pairs still overlap:
// the velocity pass stops approach, it does not undo overlap, and four sweeps do not
// fully converge in a deep bed. This pass moves positions only (translation, weighted by
// inverse mass) until |x_a - x_b| >= r_a + r_b and n . x >= plane for each wall contact,
// slab by slab as in the velocity pass. Velocities are left alone on purpose: a
// correction that also set v = dx / dt would turn every overlap into a kick, which is the
// "free energy" that makes beds boil. Grain pairs use their current separation vector,
// so the pass follows the grains as they move; wall contacts use the plane through the
// wall point found by the narrow phase, exact for flat walls and within a curvature term
// of (step displacement)^2 / radius of curvature for curved ones.
#include <algorithm>
#include <cmath>

#include "step.h"

namespace peclet::dem {

namespace {

inline void project_row(Simulation::Scratch& s, const PositionRow& r, const Simulation& sim, bool periodic) {
  auto& pos = s.pos;
  const float ia = r.wa;
  if (r.b < 0) {
    if (ia <= 0.0f) return;
    const float C = dot(r.n, pos[r.a].x) - r.plane;
    if (C < 0.0f) pos[r.a].x -= C * r.n;
    return;
  }
  const float ib = r.wb;
  const float wsum = ia + ib;
  if (wsum <= 0.0f) return;
  Vec3 d = pos[r.a].x - pos[r.b].x;
  if (periodic) d = minimum_image(sim, d);
  const float d2 = dot(d, d);
  if (d2 >= r.plane * r.plane) return;
  const float dist = std::sqrt(d2);
  const Vec3 n = dist > 0.0f ? (1.0f / dist) * d : r.n;
  const float lambda = (r.plane - dist) / wsum;
  pos[r.a].x += (ia * lambda) * n;
  pos[r.b].x -= (ib * lambda) * n;
}

constexpr std::int64_t kOverlapBlock = 4096;

}  // namespace

void solve_positions(Simulation& sim, const StepContext& ctx) {
  const bool periodic = sim.periodic[0] || sim.periodic[1] || sim.periodic[2];
  auto& s = sim.s;
  sweep_slabs(sim, sim.position_iterations, [&](std::int64_t lo, std::int64_t hi) {
    for (std::int64_t k = lo; k < hi; ++k) project_row(s, s.prows[k], sim, periodic);
  });
  (void)ctx;
}

// Largest overlap among the contact rows at the positions in sim.s.pos. A maximum is
// exact in any order, so the blocks need no fixed combination order.
float measure_overlap(const Simulation& sim) {
  const auto& s = sim.s;
  const bool periodic = sim.periodic[0] || sim.periodic[1] || sim.periodic[2];
  const auto n = static_cast<std::int64_t>(s.prows.size());
  std::vector<float> worst(static_cast<size_t>((n + kOverlapBlock - 1) / kOverlapBlock + 1), 0.0f);
  parallel_blocks(sim.threads, n, kOverlapBlock, [&](std::int64_t blk, std::int64_t lo, std::int64_t hi) {
    float w = 0.0f;
    for (std::int64_t k = lo; k < hi; ++k) {
      const PositionRow& r = s.prows[k];
      float C;
      if (r.b < 0) {
        C = dot(r.n, s.pos[r.a].x) - r.plane;
      } else {
        Vec3 d = s.pos[r.a].x - s.pos[r.b].x;
        if (periodic) d = minimum_image(sim, d);
        C = length(d) - r.plane;
      }
      w = std::max(w, -C);
    }
    worst[static_cast<size_t>(blk)] = w;
  });
  return *std::max_element(worst.begin(), worst.end());
}

}  // namespace peclet::dem
