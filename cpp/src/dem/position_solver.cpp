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
//
// Rows come in the velocity pass's grain-disjoint blocks, so four rows are tested at once
// on SIMD lanes and most blocks, with no overlap left, cost one test; in a periodic domain
// the lanes take the minimum image of each pair's separation (step.h).
#include <algorithm>
#include <cmath>

#include "peclet/core/simd.h"
#include "step.h"

namespace peclet::dem {

namespace {

// Lanes o..o+3 of a block: the (x, radius) records of the rows' grains a and b, as the
// transposes take them (Float is float, or const float to only read).
template <class Float, class Points>
inline void row_points(Points& pos, const PositionBlock& P, int o, Float* pa[4], Float* pb[4]) {
  for (int l = 0; l < 4; ++l) {
    pa[l] = &pos[P.a[o + l]].x.x;
    pb[l] = &pos[P.b[o + l]].x.x;
  }
}

// Four rows (lanes o..o+3) at once; rows whose constraint holds are left alone. Grain
// pairs in a periodic domain use the minimum image of their separation.
template <bool Periodic>
inline void project_lanes(Simulation::Scratch& s, const PositionBlock& P, int o, const Simulation& sim) {
  float *pa[4], *pb[4];
  row_points(s.pos, P, o, pa, pb);
  F4 ta[4], tb[4];
  transpose4(pa, ta), transpose4(pb, tb);
  const V4 xa{ta[0], ta[1], ta[2]}, xb{tb[0], tb[1], tb[2]};
  const V4 n{load4(P.nx + o), load4(P.ny + o), load4(P.nz + o)};
  const F4 plane = load4(P.plane + o), wa = load4(P.wa + o), wb = load4(P.wb + o), zero = splat4(0.0f);
  const M4 pair = load4(P.pair + o) > zero;
  const F4 wsum = wa + wb;
  const V4 d = Periodic ? minimum_image(sim, xa - xb) : xa - xb;
  const F4 d2 = dot(d, d);
  const M4 push = pair & (wsum > zero) & (d2 < plane * plane);
  const F4 C = dot(n, xa) - plane;
  const M4 lift = andnot4(pair, (wa > zero) & (C < zero));
  if (!any4(push | lift)) return;
  const F4 dist = sqrt4(d2);
  const V4 u = select4(dist > zero, (splat4(1.0f) / dist) * d, n);
  const F4 lambda = (plane - dist) / wsum;
  const V4 na = select4(push, xa + (wa * lambda) * u, select4(lift, xa - C * n, xa));
  const V4 nb = select4(push, xb - (wb * lambda) * u, xb);
  const F4 oa[4] = {na.x, na.y, na.z, ta[3]}, ob[4] = {nb.x, nb.y, nb.z, tb[3]};
  untranspose4(ob, pb);  // b first: a wall row's b is the slab's dummy, never a grain
  untranspose4(oa, pa);
}

// The overlap -C of four rows (lanes o..o+3) at the current positions: a pair's
// r_a + r_b - |x_a - x_b| (the minimum image in a periodic domain), a wall contact's depth
// below its plane, -infinity for padding.
template <bool Periodic>
inline F4 overlap_lanes(const Simulation::Scratch& s, const PositionBlock& P, int o, const Simulation& sim) {
  const float *pa[4], *pb[4];
  row_points(s.pos, P, o, pa, pb);
  F4 ta[4], tb[4];
  transpose4(pa, ta), transpose4(pb, tb);
  const V4 xa{ta[0], ta[1], ta[2]}, xb{tb[0], tb[1], tb[2]};
  const V4 d = Periodic ? minimum_image(sim, xa - xb) : xa - xb;
  const V4 n{load4(P.nx + o), load4(P.ny + o), load4(P.nz + o)};
  const F4 plane = load4(P.plane + o);
  return -select4(load4(P.pair + o) > splat4(0.0f), sqrt4(dot(d, d)) - plane, dot(n, xa) - plane);
}

template <bool Periodic>
void project_sweeps(Simulation& sim) {
  auto& s = sim.s;
  const auto& rows = s.slab_rows;
  sweep_slabs(sim, sim.position_iterations, [&](int k) {
    for (std::int64_t blk = rows[k] / kLanes; blk < rows[k + 1] / kLanes; ++blk) {
      project_lanes<Periodic>(s, s.pblocks[blk], 0, sim);
      project_lanes<Periodic>(s, s.pblocks[blk], 4, sim);
    }
  });
}

template <bool Periodic>
float largest_overlap(const Simulation& sim) {
  const auto& s = sim.s;
  const auto& rows = s.slab_rows;
  std::vector<float> worst(std::max<size_t>(rows.size(), 1), 0.0f);
  sweep_slabs(sim, 1, [&](int k) {
    F4 w = splat4(0.0f);
    for (std::int64_t blk = rows[k] / kLanes; blk < rows[k + 1] / kLanes; ++blk)
      for (int o = 0; o < kLanes; o += 4) w = max4(overlap_lanes<Periodic>(s, s.pblocks[blk], o, sim), w);
    alignas(16) float lanes[4];
    store4(lanes, w);
    worst[static_cast<size_t>(k)] = std::max(std::max(lanes[0], lanes[1]), std::max(lanes[2], lanes[3]));
  });
  return *std::max_element(worst.begin(), worst.end());
}

}  // namespace

void solve_positions(Simulation& sim, const StepContext& ctx) {
  if (any_periodic(sim)) project_sweeps<true>(sim);
  else project_sweeps<false>(sim);
  (void)ctx;
}

// Largest overlap among the contact rows at the positions in sim.s.pos, slab by slab on
// the threads that own the slabs, four rows at a time. A maximum is exact in any order, so
// the slabs need no fixed combination order.
float measure_overlap(const Simulation& sim) {
  return any_periodic(sim) ? largest_overlap<true>(sim) : largest_overlap<false>(sim);
}

}  // namespace peclet::dem
