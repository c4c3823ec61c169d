// SPDX-License-Identifier: MIT
// Broad phase: a uniform cell grid filled by a counting sort.
//
// Cells are at least one interaction range wide (the largest grain diameter plus twice
// the largest reach), so every pair that can touch this step lies in neighbouring cells.
// A counting sort by cell index is stable, so the order of grains inside a cell is their
// user order and the whole grid is a pure function of the positions: no hashing, no
// atomics, the same result for any thread count. The grid spans the domain; a grain
// outside it on a non-periodic axis is filed in the nearest boundary cell (it still finds
// its neighbours, only less efficiently) until check_state() reports it.
//
// The sorted copies of (x, radius, reach) are what the pair search reads: the grains of
// one row of cells are contiguous in them, so the search streams through memory instead
// of jumping.
#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <string>

#include "distributed/rank.h"
#include "grid.h"
#include "periodic.h"
#include "stages.h"

namespace peclet::dem {

namespace {

// Never build more cells than this many per grain (plus a floor for tiny systems): a huge
// sparse domain gets coarser cells instead of an enormous, empty grid.
constexpr double kMaxCellsPerGrain = 8.0;
constexpr double kMinCellBudget = 65536.0;

}  // namespace

GridGeometry grid_geometry(const Model& model, float r_max, float margin, std::int64_t n) {
  const float range_pad = 2.0f * margin;
  const Vec3 ext = model.domain_hi - model.domain_lo;
  const float range = 2.0f * r_max + range_pad;
  const float extents[3] = {ext.x, ext.y, ext.z};
  for (int d = 0; d < 3; ++d)
    if (model.periodic[d] && extents[d] < 2.0f * range)
      throw StepError("a periodic axis of the domain is shorter than two interaction ranges (" +
                          std::to_string(2.0f * range) + "): grains would meet their own images",
                      "periodic_axis_too_short");
  float cell = range;
  const double budget = std::max(kMaxCellsPerGrain * static_cast<double>(n), kMinCellBudget);
  for (;;) {
    double cells = 1.0;
    for (int d = 0; d < 3; ++d) cells *= std::max(1.0, std::ceil(static_cast<double>(extents[d]) / cell));
    if (cells <= budget) break;
    cell *= 1.25f;
  }
  GridGeometry g;
  g.cell = cell;
  for (int d = 0; d < 3; ++d) {
    const int cells = static_cast<int>(model.periodic[d] ? std::floor(extents[d] / cell) : std::ceil(extents[d] / cell));
    g.dims[d] = std::max(1, cells);
  }
  // periodic axes: cells tile the period exactly (slightly wider than `cell`)
  for (int d = 0; d < 3; ++d) g.cs[d] = model.periodic[d] ? extents[d] / g.dims[d] : cell;
  return g;
}

void build_cell_grid(Simulation& sim, const StepContext& ctx) {
  const Model& model = sim.model;
  const auto& grains = sim.scratch().grains;
  auto& grid = sim.scratch().grid;
  const std::int64_t n = sim.size();
  // each grain's reach: how far its surface may travel this step (1.5 |v*| dt, plus a
  // sliver of its radius for what the solve adds), capped at its radius, and with
  // cohesion at least what its bonds may span (materials.cpp). A pair is a contact
  // candidate when its gap is below the sum of the two reaches. A shaped grain's surface
  // also turns: |w| times its bounding radius is added to |v*|.
  grid.reach.resize(static_cast<size_t>(n));
  const bool shaped = !sim.state.shape.empty();
  const float travel = ctx.dynamics ? 1.5f * ctx.dt : 0.0f;
  const std::vector<float>& bond_reach = sim.scratch().materials.reach;
  // per fixed block of grains the largest radius and reach (a maximum is the same in any order)
  constexpr std::int64_t kBlock = 4096;
  std::vector<float> block_r(static_cast<size_t>((n + kBlock - 1) / kBlock)), block_m(block_r.size());
  parallel_blocks(sim.threads, n, kBlock, [&](std::int64_t b, std::int64_t lo, std::int64_t hi) {
    float r_max = 0.0f, m_max = 0.0f;
    for (std::int64_t i = lo; i < hi; ++i) {
      const float r = grains.radius[i];
      const float speed = shaped && sim.state.shape[i] != 0 ? length(grains.body[i].v) + r * length(grains.body[i].w)
                                                            : length(grains.body[i].v);
      float m = grain_reach(travel, speed, r);
      if (!bond_reach.empty()) m = std::max(m, bond_reach[static_cast<size_t>(sim.state.material_of(i))]);
      grid.reach[i] = m;
      r_max = std::max(r_max, r);
      m_max = std::max(m_max, m);
    }
    block_r[b] = r_max;
    block_m[b] = m_max;
  });
  float r_max = 0.0f, m_max = 0.0f;
  for (size_t b = 0; b < block_r.size(); ++b) {
    r_max = std::max(r_max, block_r[b]);
    m_max = std::max(m_max, block_m[b]);
  }
  // A rank of a distributed simulation takes the grid its decomposition agreed on with the
  // others (distributed/decompose.cpp: from every rank's grains) and sorts only its window
  // of it: its own layers and the layer of ghosts above them, where z does not wrap.
  const Decomposition* layout = sim.dist ? &sim.dist->layout : nullptr;
  grid.margin = layout ? layout->margin : m_max > 0.0f ? m_max : 1e-6f;
  const GridGeometry geometry = layout ? layout->geometry : grid_geometry(model, r_max, grid.margin, n);
  grid.cell = geometry.cell;
  grid.lo = model.domain_lo;
  grid.half = uses_half_stencil(model, geometry.dims);
  for (int d = 0; d < 3; ++d) {
    grid.dims[d] = geometry.dims[d];
    grid.periodic[d] = model.periodic[d];
  }
  const std::int32_t* window = layout && !layout->whole ? layout->window_of_layer.data() : nullptr;
  if (window) {
    grid.dims[2] = layout->window_layers;
    grid.periodic[2] = false;
  }

  const std::int64_t n_cells = static_cast<std::int64_t>(grid.dims[0]) * grid.dims[1] * grid.dims[2];
  grid.cell_of.resize(static_cast<size_t>(n));
  parallel_for(sim.threads, n, [&](std::int64_t i) {
    int idx[3];
    cell_coordinates(model, geometry, grains.pos[i].x, idx);
    if (window) idx[2] = window[idx[2]];
    const std::int64_t cell = idx[0] + grid.dims[0] * (idx[1] + static_cast<std::int64_t>(grid.dims[1]) * idx[2]);
    grid.cell_of[i] = static_cast<std::int32_t>(cell);
  });
  // The counting sort without a copy of the offsets: counted two places up and summed,
  // cell_start[c + 1] is cell c's first slot, the cursor that the fill advances to its
  // end, which is cell c + 1's first slot; so the fill leaves cell_start[c] = first slot
  // of cell c. (One extra entry for the counts of the last cell.) It is serial, so the
  // wall search's binning of grains into blocks, which needs only the positions, reaches
  // and cell size, runs beside it on another thread (walls.cpp).
  const auto counting_sort = [&] {
    auto& start = grid.cell_start;
    start.assign(static_cast<size_t>(n_cells) + 2, 0);
    for (std::int64_t i = 0; i < n; ++i) ++start[grid.cell_of[i] + 2];
    for (std::int64_t c = 2; c <= n_cells; ++c) start[c] += start[c - 1];
    grid.sorted.resize(static_cast<size_t>(n));
    for (std::int64_t i = 0; i < n; ++i) grid.sorted[start[grid.cell_of[i] + 1]++] = static_cast<std::int32_t>(i);
    start.pop_back();
  };
  parallel_tasks(sim.threads, 2, [&](std::int64_t task) {
    if (task == 0) counting_sort();
    else bin_wall_blocks(sim);
  });
  for (auto* v : {&grid.sorted_x, &grid.sorted_y, &grid.sorted_z, &grid.sorted_radius, &grid.sorted_reach})
    v->resize(static_cast<size_t>(n));
  // the copies are gathered in parallel: the serial pass above writes one index a grain
  parallel_for(sim.threads, n, [&](std::int64_t slot) {
    const std::int32_t i = grid.sorted[slot];
    grid.sorted_x[slot] = grains.pos[i].x.x;
    grid.sorted_y[slot] = grains.pos[i].x.y;
    grid.sorted_z[slot] = grains.pos[i].x.z;
    grid.sorted_radius[slot] = grains.pos[i].radius;
    grid.sorted_reach[slot] = grid.reach[i];
  });
  partition_slabs(sim);
}

}  // namespace peclet::dem
