// SPDX-License-Identifier: MIT
// The decomposition of a distributed simulation: which rank works on which grains in a
// step, and why the result is the one-process result, bit for bit.
//
// One process's step is a function of the state in its storage order, and every order it
// uses comes from the grid (docs/determinism.md): the cells, the stable counting sort by
// cell (so the previous storage order breaks ties), the slabs cut from the layer counts,
// each slab's rows in canonical order, solved in two phases of slabs that share no grain.
// A rank of a distributed simulation computes exactly that, for the slabs it owns:
//
//   - Keys. A rank stores its grains in the one-process storage order, each with its
//     storage index there (`key`, what a one-process state's position would be). The
//     warm-start memory names partners by key. Keys are renumbered exactly as the one
//     process renumbers storage: by the commit (a slot of the new cell order), by
//     add_grains (appended) and remove_grains (closed up), so they stay the storage
//     indices of the one-process run at every step.
//   - The grid. Every rank's grains give their largest radius and reach, an allreduce
//     gives every rank the maxima, so every rank builds the same grid (grid.h); an
//     allreduce of per-layer grain counts gives every rank the one-process slab cut
//     (cut_slabs), which the ranks divide at equal shares of the grains, in slab order:
//     rank r owns slabs [first_slab[r], first_slab[r + 1]), and so a contiguous run of
//     the one-process slots, the layers of those slabs.
//   - Migration. Each grain goes to the owner of its cell's slab, with its memory entries.
//     A rank merges what it keeps and what it receives by key, so its grains are stored in
//     one-process order, and the stable sort files them exactly as one process does.
//   - Ghosts. The pair search looks at a grain's own layer and the next, so the rows of a
//     rank's last slab touch the first layer of the next rank's first slab, and nothing
//     else of other ranks. That layer, sent in slot order (the owner's first slots, by
//     cell and key), is appended to the rank's storage as ghosts: its broad phase files
//     them in the layer after its own (its window of the grid, where z does not wrap: on a
//     periodic z axis the last rank's ghosts are the first layer of slab 0), its pair
//     search finds from its own grains exactly the pairs one process finds, in the same
//     order, and the match finds their memory under either grain.
//   - Sweeps. A cut's layer is written in one phase by the rank below (its last slab) and
//     in the other by the rank above (its first slab), never by both, so after each phase
//     the rank that wrote it sends it to the other (halo.cpp); the phases then see the
//     velocities and positions one process's phases see.
//   - Reductions: maxima (margin, overlap) and integer sums are order-free; the wall loads
//     are summed per slab and the slabs' sums added in slab order on every rank
//     (agreement.cpp), which is also the one-process order (walls.cpp).
//
// A cut needs two ranks with slabs; a grid too thin to cut (one slab) goes to one rank,
// and a rank that owns every slab runs them as one process does, with no ghosts (`whole`).
// Ranks without slabs still take part in every collective call of the step.
//
// A refused step leaves every rank with its share of this step's grains (the same global
// state, stored by the same keys), its ghosts dropped.
#include <algorithm>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "../stages.h"
#include "records.h"

namespace peclet::dem {

namespace {

// Message tags: a cut's messages carry its slab in the tag, so two cuts between the same
// two ranks (two ranks on a periodic axis) never meet.
constexpr int kTagMigrate = 1;
constexpr int kTagGhostSize = 100;
constexpr int kTagGhosts = 300;

// The largest radius and reach of this rank's grains, as the broad phase will find them
// (predict_velocities, build_cell_grid).
struct Extremes {
  float r_max = 0.0f, m_max = 0.0f;
};

Extremes grain_extremes(const Simulation& sim, const StepContext& ctx) {
  const State& state = sim.state;
  const float travel = ctx.dynamics ? 1.5f * ctx.dt : 0.0f;
  const Vec3 dv = ctx.dynamics ? ctx.dt * sim.model.gravity : Vec3{};
  const float base = sim.model.base_radius * sim.model.global_scale;
  const std::int64_t n = state.size();
  constexpr std::int64_t kBlock = 4096;
  std::vector<Extremes> block(static_cast<size_t>((n + kBlock - 1) / kBlock));
  parallel_blocks(sim.threads, n, kBlock, [&](std::int64_t b, std::int64_t lo, std::int64_t hi) {
    Extremes e;
    for (std::int64_t i = lo; i < hi; ++i) {
      const float r = base * state.scale[i];
      e.r_max = std::max(e.r_max, r);
      const float speed = length(predicted_velocity(state.v[i], state.inv_mass[i], dv));  // spheres only
      e.m_max = std::max(e.m_max, grain_reach(travel, speed, r));
    }
    block[static_cast<size_t>(b)] = e;
  });
  Extremes all;
  for (const Extremes& e : block) all.r_max = std::max(all.r_max, e.r_max), all.m_max = std::max(all.m_max, e.m_max);
  return all;
}

// The ranks' slabs: cut in slab order where the grains below reach equal shares.
void divide_slabs(Decomposition& layout, int ranks, std::int64_t n) {
  const int n_slabs = static_cast<int>(layout.slab_layer.size()) - 1;
  const auto below = [&](int slab) { return layout.below[static_cast<size_t>(layout.slab_layer[slab])]; };
  layout.first_slab.assign(static_cast<size_t>(ranks) + 1, n_slabs);
  layout.first_slab[0] = 0;
  int s = 0;
  for (int r = 1; r < ranks; ++r) {
    const std::int64_t target = n * r / ranks;
    while (s < n_slabs && below(s + 1) <= target) ++s;
    if (s < n_slabs && below(s + 1) - target < target - below(s)) ++s;
    layout.first_slab[static_cast<size_t>(r)] = s;
  }
  int owners = 0;
  for (int r = 0; r < ranks; ++r) owners += layout.first_slab[r + 1] > layout.first_slab[r];
  layout.spread = owners > 1;
}

int owner_of_slab(const Decomposition& layout, int slab) {
  return static_cast<int>(std::upper_bound(layout.first_slab.begin(), layout.first_slab.end(), slab) -
                          layout.first_slab.begin()) - 1;
}

// This rank's slabs, its window of layers and its two cuts.
void place_rank(Decomposition& layout, const Model& model, int me) {
  const int n_slabs = static_cast<int>(layout.slab_layer.size()) - 1;
  const int layers = layout.geometry.dims[2];
  layout.slab_lo = layout.first_slab[me];
  layout.slab_hi = layout.first_slab[me + 1];
  layout.whole = layout.slab_lo == 0 && layout.slab_hi == n_slabs;
  layout.down = Boundary{};
  layout.up = Boundary{};
  layout.window_of_layer.assign(static_cast<size_t>(layers), -1);
  const int z0 = layout.slab_layer[layout.slab_lo], z1 = layout.slab_layer[layout.slab_hi];
  for (int z = z0; z < z1; ++z) layout.window_of_layer[z] = z - z0;
  layout.window_layers = std::max(1, z1 - z0);
  layout.first_key = layout.below[static_cast<size_t>(z0)];
  if (layout.whole || layout.slab_lo == layout.slab_hi) return;
  const bool ring = model.periodic[2];
  if (layout.slab_lo > 0 || ring) {  // the cut below: the first layer of my first slab
    layout.down.cut = layout.slab_lo;
    layout.down.peer = owner_of_slab(layout, layout.slab_lo > 0 ? layout.slab_lo - 1 : n_slabs - 1);
    layout.down.grains = layout.below[z0 + 1] - layout.below[z0];
  }
  if (layout.slab_hi < n_slabs || ring) {  // the cut above: its first layer are my ghosts
    const int cut = layout.slab_hi % n_slabs;
    const int ghost_layer = layout.slab_layer[cut];
    layout.up.cut = cut;
    layout.up.peer = owner_of_slab(layout, cut);
    layout.up.grains = layout.below[ghost_layer + 1] - layout.below[ghost_layer];
    layout.up_first_key = layout.below[static_cast<size_t>(ghost_layer)];
    layout.window_of_layer[ghost_layer] = z1 - z0;
    layout.window_layers = z1 - z0 + 1;
  }
}

// A merge of this rank's kept grains and those it received, by key.
struct Arrival {
  std::int32_t key;
  std::int32_t source;  // -1: kept, at old index `at`; else a received buffer, at byte `at`
  std::int64_t at;
};

void move_grains(Simulation& sim, const std::vector<std::int32_t>& cell, const std::vector<int>& dest,
                 std::vector<std::int32_t>& new_cell) {
  Distributed& d = *sim.dist;
  Transport& t = *d.transport;
  const int ranks = t.size(), me = t.rank();
  State& state = sim.state;
  const std::int64_t n = state.size();
  // a buffer per destination: a flag (whether its entries carry rolling impulses), then grains
  std::vector<std::vector<char>> out(static_cast<size_t>(ranks));
  std::vector<std::int64_t> bytes_out(static_cast<size_t>(ranks), 0), bytes_in(bytes_out.size(), 0);
  const std::uint8_t rolling = !state.warm.rolling.empty();
  for (std::int64_t i = 0; i < n; ++i) {
    const int r = dest[static_cast<size_t>(i)];
    if (r == me) continue;
    auto& buf = out[static_cast<size_t>(r)];
    ByteWriter w(buf);
    if (buf.empty()) w.put(rolling);
    write_grain(w, state, i, d.key[i], cell[i], d.user_inertia);
  }
  for (int r = 0; r < ranks; ++r) bytes_out[r] = static_cast<std::int64_t>(out[r].size());
  t.alltoall(bytes_out.data(), bytes_in.data());
  std::vector<std::vector<char>> in(static_cast<size_t>(ranks));
  std::vector<Transport::Message> sends, receives;
  for (int r = 0; r < ranks; ++r) {
    if (bytes_out[r] > 0) sends.push_back({r, kTagMigrate, out[r].data(), out[r].size()});
    if (bytes_in[r] > 0) {
      in[r].resize(static_cast<size_t>(bytes_in[r]));
      receives.push_back({r, kTagMigrate, in[r].data(), in[r].size()});
    }
  }
  const bool leaving = !sends.empty();
  if (!leaving && receives.empty()) {  // nothing moves: the storage stays as it is
    new_cell = cell;
    return;
  }
  t.exchange(sends.data(), static_cast<int>(sends.size()), receives.data(), static_cast<int>(receives.size()));
  for (const auto& m : sends) d.traffic.bytes += static_cast<std::int64_t>(m.bytes), ++d.traffic.messages;
  // the grains in key order: each source's in its own order (its keys ascend), merged
  std::vector<Arrival> order;
  order.reserve(static_cast<size_t>(n));
  for (std::int64_t i = 0; i < n; ++i)
    if (dest[static_cast<size_t>(i)] == me) order.push_back({d.key[i], -1, i});
  bool any_rolling = rolling != 0;
  for (int r = 0; r < ranks; ++r) {
    if (in[r].empty()) continue;
    const auto mid = static_cast<std::ptrdiff_t>(order.size());
    ByteReader rd(in[r].data(), in[r].data() + in[r].size());
    any_rolling |= rd.get<std::uint8_t>() != 0;
    while (!rd.done()) {
      const std::int64_t at = rd.at() - in[r].data();
      order.push_back({skip_grain(rd), r, at});
      ++d.traffic.migrated;
    }
    std::inplace_merge(order.begin(), order.begin() + mid, order.end(),
                       [](const Arrival& a, const Arrival& b) { return a.key < b.key; });
  }
  // the new storage
  State next;
  next.time = state.time;
  next.warm.dt = state.warm.dt;
  next.warm.start.assign(1, 0);
  std::vector<std::int32_t> keys;
  keys.reserve(order.size());
  new_cell.clear();
  const WarmStartMemory& memory = state.warm;
  const bool kept_memory = memory.start.size() == static_cast<size_t>(n) + 1;
  for (const Arrival& a : order) {
    std::int32_t c;
    if (a.source >= 0) {
      ByteReader rd(in[a.source].data() + a.at, in[a.source].data() + in[a.source].size());
      keys.push_back(read_grain(rd, next, d.user_inertia, any_rolling, c));
      new_cell.push_back(c);
      continue;
    }
    const std::int64_t i = a.at;
    next.x.push_back(state.x[i]), next.v.push_back(state.v[i]), next.w.push_back(state.w[i]);
    next.q.push_back(state.q[i]), next.inv_mass.push_back(state.inv_mass[i]), next.scale.push_back(state.scale[i]);
    if (d.user_inertia) next.inv_inertia.push_back(state.inv_inertia[i]);
    next.ids.push_back(state.ids[i]);
    keys.push_back(d.key[i]);
    new_cell.push_back(cell[i]);
    if (kept_memory)
      for (std::int32_t e = memory.start[i]; e < memory.start[i + 1]; ++e) {
        next.warm.partner.push_back(memory.partner[e]);
        next.warm.impulse.push_back(memory.impulse[e]);
        if (any_rolling) next.warm.rolling.push_back(memory.rolling_of(e));
      }
    next.warm.start.push_back(static_cast<std::int32_t>(next.warm.impulse.size()));
  }
  next.warm.size_entries(next.warm.impulse.size());
  state = std::move(next);
  d.key = std::move(keys);
}

// The first layer of my first slab to the rank below, in slot order (by cell, then key);
// the first layer of the next rank's first slab from the rank above, as ghosts after my
// own grains.
void exchange_ghosts(Simulation& sim, const std::vector<std::int32_t>& cell) {
  Distributed& d = *sim.dist;
  Decomposition& layout = d.layout;
  State& state = sim.state;
  const std::int64_t owned = state.size();
  const std::int64_t per_layer = static_cast<std::int64_t>(layout.geometry.dims[0]) * layout.geometry.dims[1];
  const int z0 = layout.slab_layer[layout.slab_lo];
  std::vector<char> out, in;
  std::int64_t out_bytes = 0, in_bytes = 0;
  if (layout.down.peer >= 0 && layout.down.grains > 0) {
    std::vector<std::pair<std::int32_t, std::int32_t>> first;  // (cell, storage index): storage is key order
    for (std::int64_t i = 0; i < owned; ++i)
      if (cell[i] / per_layer == z0) first.emplace_back(cell[i], static_cast<std::int32_t>(i));
    std::stable_sort(first.begin(), first.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    if (static_cast<std::int64_t>(first.size()) != layout.down.grains)
      abort_ranks(sim, "the first layer holds " + std::to_string(first.size()) + " grains, the layer counts say " +
                           std::to_string(layout.down.grains));
    ByteWriter w(out);
    w.put(static_cast<std::uint8_t>(!state.warm.rolling.empty()));
    for (const auto& [c, i] : first) write_grain(w, state, i, d.key[i], c, d.user_inertia);
    out_bytes = static_cast<std::int64_t>(out.size());
  }
  const bool sending = layout.down.peer >= 0 && layout.down.grains > 0;
  const bool receiving = layout.up.peer >= 0 && layout.up.grains > 0;
  Transport& t = *d.transport;
  {
    Transport::Message send{layout.down.peer, kTagGhostSize + layout.down.cut, &out_bytes, sizeof out_bytes};
    Transport::Message receive{layout.up.peer, kTagGhostSize + layout.up.cut, &in_bytes, sizeof in_bytes};
    t.exchange(&send, sending ? 1 : 0, &receive, receiving ? 1 : 0);
  }
  in.resize(static_cast<size_t>(in_bytes));
  {
    Transport::Message send{layout.down.peer, kTagGhosts + layout.down.cut, out.data(), out.size()};
    Transport::Message receive{layout.up.peer, kTagGhosts + layout.up.cut, in.data(), in.size()};
    t.exchange(&send, sending ? 1 : 0, &receive, receiving ? 1 : 0);
  }
  if (sending) d.traffic.bytes += out_bytes + 2 * static_cast<std::int64_t>(sizeof out_bytes), d.traffic.messages += 2;
  layout.owned = owned;
  if (!receiving) return;
  ByteReader rd(in.data(), in.data() + in.size());
  const bool rolling = rd.get<std::uint8_t>() != 0 || !state.warm.rolling.empty();
  WarmStartMemory& memory = state.warm;
  if (memory.start.size() != static_cast<size_t>(owned) + 1) memory.forget(static_cast<size_t>(owned));
  memory.partner.resize(memory.entries());  // the padding goes after the ghosts' entries
  if (rolling) memory.rolling.resize(memory.entries());
  while (!rd.done()) {
    std::int32_t c;
    d.key.push_back(read_grain(rd, state, d.user_inertia, rolling, c));
  }
  memory.size_entries(memory.impulse.size());
  const std::int64_t ghosts = state.size() - owned;
  if (ghosts != layout.up.grains)
    abort_ranks(sim, std::to_string(ghosts) + " ghosts arrived, the layer counts say " +
                         std::to_string(layout.up.grains));
  d.traffic.ghosts += ghosts;
}

}  // namespace

void distribute_grains(Simulation& sim, const StepContext& ctx) {
  Distributed& d = *sim.dist;
  Transport& t = *d.transport;
  Decomposition& layout = d.layout;
  const Model& model = sim.model;
  d.traffic = Distributed::Traffic{};
  d.wall_nan_grain = -1;
  d.wall_nan_wall = -1;
  // the grid of every rank's grains
  const Extremes mine = grain_extremes(sim, ctx);
  float extremes[2] = {mine.r_max, mine.m_max};
  {
    const TalkTimer timer(d.traffic.seconds);
    t.allreduce(extremes, 2, Transport::Op::kMax);
  }
  layout.margin = extremes[1] > 0.0f ? extremes[1] : 1e-6f;
  layout.geometry = grid_geometry(model, extremes[0], layout.margin, d.n_global);  // the same StepError everywhere
  const GridGeometry& g = layout.geometry;
  const std::int64_t per_layer = static_cast<std::int64_t>(g.dims[0]) * g.dims[1];
  // each grain's cell, and the grains of every layer over all ranks
  const std::int64_t n = sim.state.size();
  std::vector<std::int32_t> cell(static_cast<size_t>(n));
  parallel_for(sim.threads, n, [&](std::int64_t i) {
    int idx[3];
    cell_coordinates(model, g, sim.state.x[i], idx);
    cell[i] = static_cast<std::int32_t>(idx[0] + g.dims[0] * (idx[1] + static_cast<std::int64_t>(g.dims[1]) * idx[2]));
  });
  const int layers = g.dims[2];
  std::vector<std::int64_t> count(static_cast<size_t>(layers), 0);
  for (std::int64_t i = 0; i < n; ++i) ++count[static_cast<size_t>(cell[i] / per_layer)];
  {
    const TalkTimer timer(d.traffic.seconds);
    t.allreduce(count.data(), layers, Transport::Op::kSum);
  }
  layout.below.assign(static_cast<size_t>(layers) + 1, 0);
  for (int z = 0; z < layers; ++z) layout.below[z + 1] = layout.below[z] + count[z];
  // the one-process slabs, divided between the ranks
  cut_slabs(model, g.dims, d.n_global, layout.below.data(), layout.slab_layer);
  divide_slabs(layout, t.size(), d.n_global);
  place_rank(layout, model, t.rank());
  // every grain to the owner of its slab
  std::vector<std::int32_t> slab_of_layer(static_cast<size_t>(layers));
  for (int k = 0; k + 1 < static_cast<int>(layout.slab_layer.size()); ++k)
    for (int z = layout.slab_layer[k]; z < layout.slab_layer[k + 1]; ++z) slab_of_layer[z] = k;
  std::vector<int> owner(layout.slab_layer.size() - 1), dest(static_cast<size_t>(n));
  for (size_t k = 0; k < owner.size(); ++k) owner[k] = owner_of_slab(layout, static_cast<int>(k));
  for (std::int64_t i = 0; i < n; ++i) dest[i] = owner[slab_of_layer[cell[i] / per_layer]];
  std::vector<std::int32_t> own_cell;
  const TalkTimer timer(d.traffic.seconds);  // (with the packing of what is sent)
  move_grains(sim, cell, dest, own_cell);
  exchange_ghosts(sim, own_cell);
}

void abort_ranks(const Simulation& sim, const std::string& what) {
  const Transport& t = *sim.dist->transport;
  std::fprintf(stderr, "peclet: rank %d of %d: %s; ending every rank\n", t.rank(), t.size(), what.c_str());
  std::fflush(stderr);
  sim.dist->transport->abort(what.c_str());
}

void drop_ghosts(Simulation& sim) {
  Distributed& d = *sim.dist;
  State& state = sim.state;
  const auto owned = static_cast<size_t>(d.layout.owned);
  if (state.x.size() <= owned) return;
  for (auto* a : {&state.x, &state.v, &state.w}) a->resize(owned);
  state.q.resize(owned), state.inv_mass.resize(owned), state.scale.resize(owned), state.ids.resize(owned);
  if (d.user_inertia) state.inv_inertia.resize(owned);
  d.key.resize(owned);
  WarmStartMemory& memory = state.warm;
  if (memory.start.size() > owned + 1) {
    memory.start.resize(owned + 1);
    const auto entries = static_cast<size_t>(memory.start.back());
    if (!memory.rolling.empty()) memory.rolling.resize(entries);
    memory.size_entries(entries);
  }
}

void number_committed_grains(Simulation& sim) {
  Distributed& d = *sim.dist;
  const Decomposition& layout = d.layout;
  const auto& rank = sim.scratch().commit.rank;  // each grain's slot
  const std::int64_t n = sim.size();
  d.committed_key.resize(static_cast<size_t>(n));
  for (std::int64_t i = 0; i < n; ++i) {
    const std::int64_t slot = rank[i];
    d.committed_key[i] = static_cast<std::int32_t>(slot < layout.owned ? layout.first_key + slot
                                                                       : layout.up_first_key + (slot - layout.owned));
  }
}

void keep_own_grains(Simulation& sim) {
  Distributed& d = *sim.dist;
  const std::int64_t owned = d.layout.owned;
  const State& state = sim.state;
  d.ghost_ids.assign(state.ids.begin() + owned, state.ids.end());  // in slot order: the commit stored them so
  d.step_keys = d.key;
  drop_ghosts(sim);
  for (std::int64_t j = 0; j < owned; ++j) d.key[j] = static_cast<std::int32_t>(d.layout.first_key + j);
}

}  // namespace peclet::dem
