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
// Rows come in the velocity pass's grain-disjoint blocks, so a whole block (AVX2) or half
// of one (SSE2) is tested at once on SIMD lanes, and most blocks, with no overlap left,
// cost one test; in a periodic domain the lanes take the minimum image of each pair's
// separation (periodic.h).
#include <algorithm>
#include <cmath>
#include <vector>

#include "peclet/core/simd.h"
#include "periodic.h"
#include "slab_schedule.h"
#include "stages.h"

namespace peclet::dem {

namespace {

// The lanes of a kernel call: a whole block with AVX2, half a block with SSE2 (where eight
// lanes cost twice four and fewer blocks exit early).
#if defined(__AVX2__)
using CallLanes = F8;
#else
using CallLanes = F4;
#endif

// Lanes o..o+W-1 of a block: the (x, radius) records of the rows' grains a and b, as the
// transposes take them (Float is float, or const float to only read).
template <int W, class Float, class Points>
inline void row_points(Points& pos, const PositionBlock& P, int o, Float* pa[W], Float* pb[W]) {
  for (int l = 0; l < W; ++l) {
    pa[l] = &pos[P.a[o + l]].x.x;
    pb[l] = &pos[P.b[o + l]].x.x;
  }
}

// W rows (lanes o..o+W-1) at once; rows whose constraint holds are left alone. Grain
// pairs in a periodic domain use the minimum image of their separation.
template <class F, bool Periodic>
inline void project_lanes(std::vector<PointRadius>& pos, const PositionBlock& P, int o, const Model& model) {
  using L = Lanes<F>;
  using M = typename L::M;
  using V = Lanes3<F>;
  constexpr int W = L::kWidth;
  float *pa[W], *pb[W];
  row_points<W>(pos, P, o, pa, pb);
  F ta[kPointFields], tb[kPointFields];
  L::gather(pa, ta), L::gather(pb, tb);
  const V xa{ta[kPointX], ta[kPointY], ta[kPointZ]}, xb{tb[kPointX], tb[kPointY], tb[kPointZ]};
  const V n{L::load(P.nx + o), L::load(P.ny + o), L::load(P.nz + o)};
  const F plane = L::load(P.plane + o), wa = L::load(P.wa + o), wb = L::load(P.wb + o), zero = L::splat(0.0f);
  const M pair = L::load(P.pair + o) > zero;
  const F wsum = wa + wb;
  V d = xa - xb;
  if constexpr (Periodic) d = minimum_image(model, d);
  const F d2 = dot(d, d);
  const M push = pair & (wsum > zero) & (d2 < plane * plane);
  const F C = dot(n, xa) - plane;
  const M lift = L::andnot(pair, (wa > zero) & (C < zero));
  if (!L::any(push | lift)) return;
  const F dist = L::root(d2);
  const V u = L::select(dist > zero, (L::splat(1.0f) / dist) * d, n);
  const F lambda = (plane - dist) / wsum;
  const V na = L::select(push, xa + (wa * lambda) * u, L::select(lift, xa - C * n, xa));
  const V nb = L::select(push, xb - (wb * lambda) * u, xb);
  const F oa[kPointFields] = {na.x, na.y, na.z, ta[kPointRadius]};
  const F ob[kPointFields] = {nb.x, nb.y, nb.z, tb[kPointRadius]};
  L::scatter(ob, pb);  // b first: a wall row's b is the slab's dummy, never a grain
  L::scatter(oa, pa);
}

// The overlap -C of W rows (lanes o..o+W-1) at the current positions: a pair's
// r_a + r_b - |x_a - x_b| (the minimum image in a periodic domain), a wall contact's depth
// below its plane, -infinity for padding.
template <class F, bool Periodic>
inline F overlap_lanes(const std::vector<PointRadius>& pos, const PositionBlock& P, int o, const Model& model) {
  using L = Lanes<F>;
  using V = Lanes3<F>;
  constexpr int W = L::kWidth;
  const float *pa[W], *pb[W];
  row_points<W>(pos, P, o, pa, pb);
  F ta[kPointFields], tb[kPointFields];
  L::gather(pa, ta), L::gather(pb, tb);
  const V xa{ta[kPointX], ta[kPointY], ta[kPointZ]}, xb{tb[kPointX], tb[kPointY], tb[kPointZ]};
  V d = xa - xb;
  if constexpr (Periodic) d = minimum_image(model, d);
  const V n{L::load(P.nx + o), L::load(P.ny + o), L::load(P.nz + o)};
  const F plane = L::load(P.plane + o);
  return -L::select(L::load(P.pair + o) > L::splat(0.0f), L::root(dot(d, d)) - plane, dot(n, xa) - plane);
}

template <bool Periodic>
void project_sweeps(Simulation& sim) {
  Scratch& s = sim.scratch();
  const auto& rows = s.partition.slab_rows;
  const auto& blocks = s.rows.positions;
  auto& pos = s.grains.pos;
  constexpr int W = Lanes<CallLanes>::kWidth;
  sweep_slabs(sim, sim.model.position_iterations, [&](int k) {
    for (std::int64_t blk = rows[k] / kLanes; blk < rows[k + 1] / kLanes; ++blk)
      for (int o = 0; o < kLanes; o += W) project_lanes<CallLanes, Periodic>(pos, blocks[blk], o, sim.model);
  }, Halo::kPositions);
}

template <bool Periodic>
float largest_overlap(const Simulation& sim) {
  const Scratch& s = sim.scratch();
  const auto& rows = s.partition.slab_rows;
  const auto& blocks = s.rows.positions;
  const auto& pos = s.grains.pos;
  std::vector<float> worst(std::max<size_t>(rows.size(), 1), 0.0f);
  using L = Lanes<CallLanes>;
  constexpr int W = L::kWidth;
  for_each_slab(sim, [&](int k) {
    CallLanes w = L::splat(0.0f);
    for (std::int64_t blk = rows[k] / kLanes; blk < rows[k + 1] / kLanes; ++blk)
      for (int o = 0; o < kLanes; o += W)
        w = L::max(overlap_lanes<CallLanes, Periodic>(pos, blocks[blk], o, sim.model), w);
    alignas(32) float lanes[W];
    L::store(lanes, w);
    worst[static_cast<size_t>(k)] = *std::max_element(lanes, lanes + W);
  });
  return *std::max_element(worst.begin(), worst.end());
}

}  // namespace

void solve_positions(Simulation& sim, const StepContext& ctx) {
  if (any_periodic(sim.model)) project_sweeps<true>(sim);
  else project_sweeps<false>(sim);
  (void)ctx;
}

// Largest overlap among the contact rows at the solver's positions, slab by slab on the
// threads that own the slabs, a kernel call's rows at a time. A maximum is exact in
// any order, so the slabs need no fixed combination order.
float measure_overlap(const Simulation& sim) {
  return any_periodic(sim.model) ? largest_overlap<true>(sim) : largest_overlap<false>(sim);
}

}  // namespace peclet::dem
