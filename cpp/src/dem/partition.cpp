// SPDX-License-Identifier: MIT
// Partition of the contacts into spatial slabs, so Gauss-Seidel runs in parallel and
// deterministically with two barriers per sweep.
//
// Gauss-Seidel updates a grain's velocity from several contacts one after another, so
// two threads must never work on contacts that share a grain. The usual cure is a graph
// colouring of the contacts: inside a colour no grain appears twice. It works, but a
// granular bed needs 10-15 colours, every colour is a barrier, and a sweep then costs a
// dozen barriers: at 4 sweeps per pass that is over a hundred synchronisations per step,
// and one descheduled thread stalls them all on a busy machine.
//
// peclet colours blocks instead of contacts. The cell layers along z (the slowest axis of
// the grid, so a layer is a contiguous run of the cell-sorted grains) are cut into slabs
// of about equal grain counts, at least one layer each. The pair search looks at the own
// layer and the next one only (contacts.cpp), so the contacts of slab k touch grains of
// slab k and of the first layer of slab k + 1, never slab k + 2: even slabs are
// independent of each other, and so are odd slabs. A sweep solves all even slabs in
// parallel, each slab serially in its sweep order (below), then all odd slabs: two
// barriers.
// Which thread takes which slab does not matter (the slabs share no grain), so the answer
// is bit-identical for any thread count; how slabs are handed to threads for cache reuse
// and balance is in slab_schedule.h. The slab count depends on the grid only, never on
// the threads. A periodic z axis needs an even count (the last slab touches the first); a
// grid too thin to split runs as one slab.
//
// A slab's sweep order is its idle contacts, then the others, each in canonical order. A
// contact is idle when it is still apart and brings no impulse from the last step
// (warm_starts.cpp): it does nothing in a sweep unless its grains close the gap, and a
// block of eight such rows skips the rest of its update (velocity_solver.cpp, "Idle
// rows"). In the stirred column three in four contacts are idle; mixed with the others in
// canonical order they fill few blocks of their own, in this order they fill most of the
// relax and warm-start blocks, for little more padding. It is a different Gauss-Seidel
// order, as deterministic as the canonical one: it depends on the contacts and their warm
// starts.
//
// Inside a slab, rows are packed into blocks of kLanes rows that share no grain, which the
// velocity solver runs as one SIMD row per lane; the packing keeps each grain's rows in
// their sweep order, so a sweep computes exactly what the one-row-at-a-time sweep in that
// order computes (pack_blocks.h).
#include <algorithm>
#include <climits>
#include <cstdint>
#include <utility>

#include "distributed/rank.h"
#include "pack_blocks.h"
#include "periodic.h"
#include "slab_schedule.h"
#include "stages.h"

namespace peclet::dem {

namespace {

constexpr int kMaxSlabs = 64;

}  // namespace

void cut_slabs(const Model& model, const int (&dims)[3], std::int64_t n, const std::int64_t* below,
               std::vector<std::int32_t>& slab_layer) {
  const int layers = dims[2];
  const bool periodic_z = model.periodic[2];
  const bool half = uses_half_stencil(model, dims);
  int n_slabs = std::min(kMaxSlabs, layers);
  if (periodic_z) n_slabs -= n_slabs % 2;
  if (!half || n_slabs < 2 || (periodic_z && layers < 4)) n_slabs = 1;
  // cut layers at equal shares of the grains, each slab at least one layer
  slab_layer.assign(static_cast<size_t>(n_slabs) + 1, layers);
  slab_layer[0] = 0;
  int layer = 0;
  for (int k = 1; k < n_slabs; ++k) {
    const std::int64_t target = n * k / n_slabs;
    layer = std::max(layer + 1, static_cast<int>(slab_layer[k - 1]) + 1);
    while (layer < layers - (n_slabs - k) && below[layer] < target) ++layer;
    slab_layer[k] = layer;
  }
}

void partition_slabs(Simulation& sim) {
  auto& partition = sim.scratch().partition;
  if (sim.dist) {  // this rank's slabs of the decomposition's cut, in its window's layers
    const Decomposition& layout = sim.dist->layout;
    const int z0 = layout.slab_layer[layout.slab_lo];
    partition.slab_layer.clear();
    for (int k = layout.slab_lo; k <= layout.slab_hi; ++k) partition.slab_layer.push_back(layout.slab_layer[k] - z0);
    partition.parity_shift = layout.slab_lo % 2;
    sim.stats.slabs = static_cast<std::int32_t>(layout.slab_layer.size()) - 1;
    return;
  }
  const auto& grid = sim.scratch().grid;
  const int layers = grid.dims[2];
  const std::int64_t per_layer = static_cast<std::int64_t>(grid.dims[0]) * grid.dims[1];
  std::vector<std::int64_t> below(static_cast<size_t>(layers) + 1);
  for (int z = 0; z <= layers; ++z) below[z] = grid.cell_start[z * per_layer];
  cut_slabs(sim.model, grid.dims, sim.size(), below.data(), partition.slab_layer);
  partition.parity_shift = 0;
  sim.stats.slabs = static_cast<std::int32_t>(partition.slab_layer.size()) - 1;
}

void partition_contacts(Simulation& sim, const StepContext& ctx) {
  const auto& grid = sim.scratch().grid;
  const auto& contacts = sim.scratch().contacts;
  auto& partition = sim.scratch().partition;
  const int n_slabs = static_cast<int>(partition.slab_layer.size()) - 1;
  const auto n_contacts = static_cast<std::int64_t>(contacts.list.size());
  const std::int32_t per_layer = grid.dims[0] * grid.dims[1];  // cell indices are 32-bit: so is their division
  // slab of each layer
  std::vector<std::int32_t> slab_of_layer(static_cast<size_t>(grid.dims[2]), 0);
  for (int k = 0; k < n_slabs; ++k)
    for (int z = partition.slab_layer[k]; z < partition.slab_layer[k + 1]; ++z) slab_of_layer[z] = k;
  // The contacts of each slab: its grain pairs, then its wall contacts, in canonical
  // order. The pairs need no sorting: the pair search visits grains in cell order and
  // files the pairs by the slot of their first grain (pair_first, contacts.cpp), so a
  // slab's pairs are the run from the first pair of its first layer's first slot. Only
  // the wall contacts (found in storage order) are bucketed.
  const auto slab_of = [&](std::int64_t k) { return slab_of_layer[grid.cell_of[contacts.list[k].a] / per_layer]; };
  const std::int64_t n_pairs = contacts.n_pairs;
  std::vector<std::int64_t> pair_start(static_cast<size_t>(n_slabs) + 1), wall_start(pair_start.size(), 0);
  for (int k = 0; k <= n_slabs; ++k)
    pair_start[k] = contacts.pair_first[grid.cell_start[static_cast<std::int64_t>(partition.slab_layer[k]) * per_layer]];
  for (std::int64_t k = n_pairs; k < n_contacts; ++k) ++wall_start[slab_of(k) + 1];
  for (int k = 0; k < n_slabs; ++k) wall_start[k + 1] += wall_start[k];
  partition.slab_walls.assign(wall_start.begin(), wall_start.end());
  auto& walls = partition.walls_by_slab;
  walls.resize(static_cast<size_t>(n_contacts - n_pairs));
  {
    std::vector<std::int64_t> next(wall_start.begin(), wall_start.end() - 1);
    for (std::int64_t k = n_pairs; k < n_contacts; ++k) walls[next[slab_of(k)]++] = static_cast<std::int32_t>(k);
  }
  // a slab's idle contacts come first (see the essay)
  const bool warm = warm_starts_apply(sim, ctx);  // contacts.impulse holds this step's warm starts
  const auto idle = [&](std::int32_t k) -> bool {  // without branches: about one contact in four is not idle
    const bool apart = contacts.list[k].gap > 0.0f;
    if (!warm) return apart;
    const WarmStart& w = contacts.impulse[k];
    return apart & (w.lambda_n == 0.0f) & (w.lambda_t.x == 0.0f) & (w.lambda_t.y == 0.0f) & (w.lambda_t.z == 0.0f);
  };
  auto& by_slab = partition.by_slab;
  by_slab.resize(static_cast<size_t>(n_contacts));
  auto& slab_grains = partition.slab_grains;
  slab_grains.resize(static_cast<size_t>(n_contacts));
  // pack each slab into blocks, even slabs together, then odd slabs. Each step's packings
  // (these, then the velocity pass's impact rows) take stamps of their own, two per slab
  // (pack_blocks.h), so the marks of earlier steps never match and need no reset, until
  // the stamps run out.
  const std::int64_t n = sim.size();
  const std::int32_t stamps = 2 * n_slabs;
  if (partition.grain_marks.size() != static_cast<size_t>(n) + 2 || partition.next_stamp > INT32_MAX - stamps) {
    partition.grain_marks.assign(static_cast<size_t>(n) + 2, grain_mark(-1, 0));
    partition.next_stamp = 0;
  }
  partition.first_stamp = partition.next_stamp;
  partition.next_stamp += stamps;
  auto& packed = partition.packed;
  packed.resize(static_cast<size_t>(n_slabs));
  // (even and odd by the slab's number in the whole grid: a rank of a distributed
  // simulation whose first slab is odd has its even slabs at odd local numbers)
  const int shift = partition.parity_shift;
  partition.n_even_slabs = shift == 0 ? (n_slabs + 1) / 2 : n_slabs / 2;
  for (int parity = 0; parity < 2; ++parity) {
    const int count = parity == 0 ? partition.n_even_slabs : n_slabs - partition.n_even_slabs;
    parallel_tasks(sim.threads, count, [&](std::int64_t t) {
      const int k = (parity ^ shift) + 2 * static_cast<int>(t);
      // the slab's idle contacts forward from its start, the others backward from its end
      // (then reversed): one pass, in order. Each contact's grains are copied beside it as
      // it is placed, so the packer reads them in sweep order from one array instead of
      // through the contact list
      const std::int64_t offset = pair_start[k] + wall_start[k];
      std::int32_t* contact = by_slab.data() + offset;
      std::pair<std::int32_t, std::int32_t>* grains = slab_grains.data() + offset;
      const std::int64_t size = (pair_start[k + 1] - pair_start[k]) + (wall_start[k + 1] - wall_start[k]);
      std::int64_t front = 0, back = size;
      const auto place = [&](std::int32_t c) {
        const bool first = idle(c);
        const std::int64_t at = first ? front : back - 1;
        contact[at] = c;
        grains[at] = {contacts.list[c].a, contacts.list[c].b};
        front += first;
        back -= !first;
      };
      for (std::int64_t i = pair_start[k]; i < pair_start[k + 1]; ++i) place(static_cast<std::int32_t>(i));
      for (std::int64_t i = wall_start[k]; i < wall_start[k + 1]; ++i) place(walls[i]);
      std::reverse(contact + front, contact + size);
      std::reverse(grains + front, grains + size);
      pack_blocks<kLanes>(
          size, [&](std::int64_t i) { return grains[i]; },  // b < 0: a wall, no grain
          [&](std::int64_t i) { return contact[i]; }, partition.first_stamp + k, partition.grain_marks, packed[k]);
    });
  }
  // sweep order: even slabs, then odd (slab_at_position); the row build reads each
  // slab's rows from its packing
  partition.slab_rows.assign(static_cast<size_t>(n_slabs) + 1, 0);
  std::int64_t rows = 0;
  for (int pos = 0; pos < n_slabs; ++pos) {
    rows += static_cast<std::int64_t>(packed[slab_at_position(partition, pos)].size());
    partition.slab_rows[pos + 1] = static_cast<std::int32_t>(rows);
  }
  sim.stats.rows = rows;
}

}  // namespace peclet::dem
