// SPDX-License-Identifier: MIT
// A distributed simulation's grains between steps: set up, added, removed and gathered,
// with the same result as one process.
//
// Between steps a rank holds some of the grains, stored in one-process storage order with
// their one-process storage indices (keys), and the warm-start memory names partners by
// key (rank.h). The edits here keep both exactly as one process keeps its storage:
// set_positions with a new count stores the grains in user order (each rank a run of
// them), add_grains appends (each rank a run of the new ones), remove_grains closes the
// keys up and drops the memory entries of the grains that left. Which rank holds a grain
// does not matter: the next step sends it where its cell is.
//
// Getters gather: every rank sends its grains' user indices and rows, and every rank
// writes them into one array in user order. A checkpoint is the one-process simulation
// these gathers make (gather_simulation), so it loads in one process, and a rank that
// loads a one-process checkpoint keeps a run of its storage (attach_transport).
#include "peclet/dem/distributed.h"

#include <algorithm>
#include <cstring>
#include <stdexcept>
#include <string>
#include <utility>

#include "../stages.h"
#include "records.h"

namespace peclet::dem {

namespace {

Distributed& dist_of(Simulation& sim) { return *sim.dist; }

// [lo, hi) of n items for this rank.
std::pair<std::int64_t, std::int64_t> share(std::int64_t n, const Transport& t) {
  return {n * t.rank() / t.size(), n * (t.rank() + 1) / t.size()};
}

// Keeps only the stored grains i with keep[i] (in order), and their memory entries, whose
// partners become renumber(partner) (grains) or are dropped when that is negative.
template <class Renumber>
void compact(Simulation& sim, const std::vector<char>& keep, Renumber&& renumber) {
  State& state = sim.state;
  Distributed& d = dist_of(sim);
  const size_t n = state.x.size();
  WarmStartMemory& warm = state.warm;
  if (warm.start.size() != n + 1) warm.forget(n);
  std::vector<std::int32_t> start(1, 0), partner;
  std::vector<WarmStart> impulse;
  std::vector<Vec3> rolling;
  size_t kept = 0;
  for (size_t i = 0; i < n; ++i) {
    if (!keep[i]) continue;
    for (std::int32_t e = warm.start[i]; e < warm.start[i + 1]; ++e) {
      std::int32_t p = warm.partner[e];
      if (p >= 0 && (p = renumber(p)) < 0) continue;  // a wall's (p < 0) stays as it is
      partner.push_back(p);
      impulse.push_back(warm.impulse[e]);
      if (!warm.rolling.empty()) rolling.push_back(warm.rolling[e]);
    }
    start.push_back(static_cast<std::int32_t>(partner.size()));
    const auto move = [&](auto& a) {
      if (!a.empty()) a[kept] = a[i];
    };
    move(state.x), move(state.v), move(state.w), move(state.q), move(state.inv_mass), move(state.scale);
    move(state.inv_inertia), move(state.ids), move(d.key);
    ++kept;
  }
  for (auto* a : {&state.x, &state.v, &state.w}) a->resize(kept);
  state.q.resize(kept), state.inv_mass.resize(kept), state.scale.resize(kept), state.ids.resize(kept);
  if (!state.inv_inertia.empty()) state.inv_inertia.resize(kept);
  d.key.resize(kept);
  warm.start = std::move(start);
  warm.size_entries(partner.size());
  std::copy(partner.begin(), partner.end(), warm.partner.begin());
  warm.impulse = std::move(impulse);
  warm.rolling = std::move(rolling);
}

}  // namespace

void attach_transport(Simulation& sim, Transport* transport) {
  auto d = std::make_unique<Distributed>(transport);
  const std::int64_t n = sim.size();
  d->n_global = n;
  d->user_inertia = !sim.state.inv_inertia.empty();
  d->key.resize(static_cast<size_t>(n));
  for (std::int64_t i = 0; i < n; ++i) d->key[i] = static_cast<std::int32_t>(i);
  sim.dist = std::move(d);
  const auto [lo, hi] = share(n, *transport);
  std::vector<char> keep(static_cast<size_t>(n), 0);
  std::fill(keep.begin() + lo, keep.begin() + hi, 1);
  compact(sim, keep, [](std::int32_t p) { return p; });  // partners: storage indices, which are the keys
  sim.dist->layout.owned = sim.size();
  sim.contacts_committed = false;
}

Transport* transport_of(const Simulation& sim) { return sim.dist ? sim.dist->transport : nullptr; }

std::int64_t global_grains(const Simulation& sim) { return sim.dist ? sim.dist->n_global : sim.size(); }

const std::vector<std::int32_t>& storage_keys(const Simulation& sim) { return sim.dist->key; }

void resize_across_ranks(Simulation& sim, std::int64_t n) {
  sim.require_capacity(n);
  Distributed& d = dist_of(sim);
  const auto [lo, hi] = share(n, *d.transport);
  sim.resize(hi - lo);  // ids, keys: the user indices lo .. hi - 1, stored in user order
  for (std::int64_t i = 0; i < hi - lo; ++i) sim.state.ids[i] = static_cast<std::int32_t>(lo + i);
  d.key.assign(sim.state.ids.begin(), sim.state.ids.end());
  d.n_global = n;
  d.user_inertia = false;
  d.layout.owned = sim.size();
}

void append_across_ranks(Simulation& sim, std::int64_t k, const float* x3, const float* v3, const float* w3,
                         const float* scales, const float* inv_masses) {
  Distributed& d = dist_of(sim);
  sim.require_capacity(d.n_global + k);
  const auto [lo, hi] = share(k, *d.transport);
  const std::int64_t n = sim.size();
  const bool explicit_inertia = d.user_inertia;
  if (explicit_inertia) sim.state.inv_inertia.resize(static_cast<size_t>(n));  // a rank that held none
  sim.append_grains(hi - lo, x3 + 3 * lo, v3 + 3 * lo, w3 + 3 * lo, scales + lo, inv_masses + lo,
                    nullptr);  // material 0: a distributed simulation keeps no material ids
  if (explicit_inertia && n == 0) {  // append_grains gave solid spheres only to a non-empty array
    sim.state.inv_inertia.resize(static_cast<size_t>(hi - lo));
    for (std::int64_t i = 0; i < hi - lo; ++i) {
      const float r = sim.radius_of(i);
      sim.state.inv_inertia[i] = 2.5f * sim.state.inv_mass[i] / (r * r);
    }
  }
  for (std::int64_t a = 0; a < hi - lo; ++a) {
    sim.state.ids[n + a] = static_cast<std::int32_t>(d.n_global + lo + a);
    d.key.push_back(static_cast<std::int32_t>(d.n_global + lo + a));
  }
  d.n_global += k;
  d.layout.owned = sim.size();
}

void remove_across_ranks(Simulation& sim, const std::uint8_t* gone) {
  Distributed& d = dist_of(sim);
  State& state = sim.state;
  const std::int64_t n = state.size();
  // the keys that leave, of every rank, in order
  std::vector<std::int32_t> mine;
  std::vector<char> keep(static_cast<size_t>(n));
  for (std::int64_t i = 0; i < n; ++i) {
    keep[i] = !gone[state.ids[i]];
    if (!keep[i]) mine.push_back(d.key[i]);
  }
  std::vector<char> all;
  std::vector<size_t> at;
  d.transport->allgatherv(mine.data(), mine.size() * sizeof(std::int32_t), all, at);
  std::vector<std::int32_t> left(all.size() / sizeof(std::int32_t));
  if (!left.empty()) std::memcpy(left.data(), all.data(), all.size());
  std::sort(left.begin(), left.end());
  // a key closes up over the keys below it that left; a partner that left takes its entry along
  const auto renumber = [&](std::int32_t key) {
    const auto below = std::lower_bound(left.begin(), left.end(), key);
    if (below != left.end() && *below == key) return std::int32_t{-1};
    return static_cast<std::int32_t>(key - (below - left.begin()));
  };
  compact(sim, keep, renumber);
  for (auto& key : d.key) key = renumber(key);
  // user indices close up in order
  std::vector<std::int32_t> user(static_cast<size_t>(d.n_global));
  std::int32_t kept = 0;
  for (std::int64_t u = 0; u < d.n_global; ++u) user[u] = gone[u] ? -1 : kept++;
  for (auto& id : state.ids) id = user[static_cast<size_t>(id)];
  d.n_global = kept;
  d.layout.owned = sim.size();
  sim.contacts_committed = false;
}

void set_user_inertia(Simulation& sim, bool explicit_values) {
  if (sim.dist) sim.dist->user_inertia = explicit_values;
}

std::vector<char> gather_by_user(const Simulation& sim, const void* rows, std::size_t width) {
  const Distributed& d = *sim.dist;
  const State& state = sim.state;
  std::vector<char> mine(state.ids.size() * (sizeof(std::int32_t) + width));
  if (!state.ids.empty()) {
    std::memcpy(mine.data(), state.ids.data(), state.ids.size() * sizeof(std::int32_t));
    std::memcpy(mine.data() + state.ids.size() * sizeof(std::int32_t), rows, state.ids.size() * width);
  }
  std::vector<char> all;
  std::vector<size_t> at;
  d.transport->allgatherv(mine.data(), mine.size(), all, at);
  std::vector<char> out(static_cast<size_t>(d.n_global) * width);
  for (size_t r = 0; r + 1 < at.size(); ++r) {
    const size_t count = (at[r + 1] - at[r]) / (sizeof(std::int32_t) + width);
    const char* ids = all.data() + at[r];
    const char* values = ids + count * sizeof(std::int32_t);
    for (size_t i = 0; i < count; ++i) {
      std::int32_t u;
      std::memcpy(&u, ids + i * sizeof(std::int32_t), sizeof u);
      std::memcpy(out.data() + static_cast<size_t>(u) * width, values + i * width, width);
    }
  }
  return out;
}

std::unique_ptr<Simulation> gather_simulation(const Simulation& sim) {
  const Distributed& d = *sim.dist;
  std::vector<char> mine;
  ByteWriter w(mine);
  w.put(static_cast<std::uint8_t>(!sim.state.warm.rolling.empty()));
  for (std::int64_t i = 0; i < sim.size(); ++i) write_grain(w, sim.state, i, d.key[i], 0, d.user_inertia);
  std::vector<char> all;
  std::vector<size_t> at;
  d.transport->allgatherv(mine.data(), mine.size(), all, at);
  // every grain's record by key (keys are the storage indices 0 .. n - 1 between steps)
  std::vector<const char*> record(static_cast<size_t>(d.n_global), nullptr);
  bool rolling = false;
  for (size_t r = 0; r + 1 < at.size(); ++r) {
    ByteReader rd(all.data() + at[r], all.data() + at[r + 1]);
    rolling |= rd.get<std::uint8_t>() != 0;
    while (!rd.done()) {
      const char* p = rd.at();
      const std::int32_t key = skip_grain(rd);
      if (key < 0 || key >= d.n_global || record[key] != nullptr)
        throw std::logic_error("distributed simulation: storage key " + std::to_string(key) + " held twice or out of range");
      record[key] = p;
    }
  }
  auto one = std::make_unique<Simulation>(sim.model.capacity);
  one->model = sim.model;
  one->results = sim.results;
  one->stats.steps = sim.stats.steps;
  State& state = one->state;
  state.time = sim.state.time;
  state.warm.dt = sim.state.warm.dt;
  state.warm.start.assign(1, 0);
  state.warm.partner.clear();
  for (const char* p : record) {
    if (p == nullptr) throw std::logic_error("distributed simulation: a storage key is held by no rank");
    ByteReader rd(p, all.data() + all.size());
    std::int32_t cell;
    read_grain(rd, state, d.user_inertia, rolling, cell);
  }
  state.warm.size_entries(state.warm.impulse.size());
  return one;
}

ContactReport gather_contacts(const Simulation& sim) {
  const Distributed& d = *sim.dist;
  const ContactReport mine = sim.last_contacts();
  // each row as bytes: its fields in ContactReport's order
  std::vector<char> out;
  ByteWriter w(out);
  for (size_t k = 0; k < mine.i.size(); ++k) {
    w.put(mine.order[k]), w.put(mine.i[k]), w.put(mine.j[k]), w.put(mine.wall[k]), w.put(mine.node[k]);
    w.put(mine.normal[k]), w.put(mine.point[k]), w.put(mine.force_t[k]), w.put(mine.torque_r[k]), w.put(mine.force_n[k]);
  }
  std::vector<char> all;
  std::vector<size_t> at;
  d.transport->allgatherv(out.data(), out.size(), all, at);
  // pairs in rank order (the ranks' slots ascend with their rank), then the wall rows by
  // the storage index of their grain at the step's start, in the order each rank found them
  struct Row {
    std::int32_t order;
    std::size_t at;
  };
  std::vector<Row> pairs, walls;
  ByteReader rd(all.data(), all.data() + all.size());
  constexpr size_t kRow = 2 * sizeof(std::int32_t) + 2 * sizeof(std::int32_t) + sizeof(std::int64_t) +
                          4 * sizeof(Vec3) + sizeof(float);
  while (!rd.done()) {
    const auto row = static_cast<size_t>(rd.at() - all.data());
    const auto order = rd.get<std::int32_t>();
    (order < 0 ? pairs : walls).push_back({order, row});
    rd.skip(kRow - sizeof(std::int32_t));
  }
  std::stable_sort(walls.begin(), walls.end(), [](const Row& a, const Row& b) { return a.order < b.order; });
  ContactReport r;
  for (const auto* rows : {&pairs, &walls})
    for (const Row& row : *rows) {
      ByteReader f(all.data() + row.at, all.data() + all.size());
      r.order.push_back(f.get<std::int32_t>());
      r.i.push_back(f.get<std::int32_t>()), r.j.push_back(f.get<std::int32_t>());
      r.wall.push_back(f.get<std::int32_t>()), r.node.push_back(f.get<std::int64_t>());
      r.normal.push_back(f.get<Vec3>()), r.point.push_back(f.get<Vec3>());
      r.force_t.push_back(f.get<Vec3>()), r.torque_r.push_back(f.get<Vec3>());
      r.force_n.push_back(f.get<float>());
    }
  return r;
}

std::vector<char> allgather_bytes(const Simulation& sim, const void* data, std::size_t bytes) {
  std::vector<char> all(bytes * static_cast<size_t>(sim.dist->transport->size()));
  sim.dist->transport->allgather(data, bytes, all.data());
  return all;
}

DistributedStats distributed_stats(const Simulation& sim) {
  const Distributed& d = *sim.dist;
  DistributedStats s;
  s.halo_bytes = d.step_traffic.bytes;
  s.halo_messages = d.step_traffic.messages;
  s.migrated = d.step_traffic.migrated;
  s.ghosts = d.step_traffic.ghosts;
  s.talk_seconds = d.step_traffic.seconds;
  s.warm_starts = d.warm_starts;
  s.own_grains = sim.size();
  s.first_slab = d.layout.slab_lo;
  s.end_slab = d.layout.slab_hi;
  return s;
}

}  // namespace peclet::dem
