// SPDX-License-Identifier: MIT
// Simulation lifetime, state resizing and wall bookkeeping.
#include "peclet/dem/simulation.h"

#include <algorithm>
#include <cstdlib>
#include <string>

namespace peclet::dem {

namespace {

// OMP_NUM_THREADS (its first entry) capped at the cores available, so a page written for
// 8 threads does not oversubscribe a 2-core machine.
int default_threads() {
  const int cores = max_hardware_threads();
  int n = cores;
  if (const char* env = std::getenv("OMP_NUM_THREADS")) {
    const int asked = std::atoi(env);
    if (asked > 0) n = asked;
  }
  return n < 1 ? 1 : (n > cores ? cores : n);
}

}  // namespace

const char* stage_name(int stage) {
  static const char* names[kStageCount] = {"predict",        "broad_phase",      "particle_contacts",
                                           "wall_contacts",  "warm_start_match", "partition",
                                           "velocity_solve", "integrate",        "position_solve",
                                           "wall_loads",     "check"};
  return stage >= 0 && stage < kStageCount ? names[stage] : "";
}

Simulation::Simulation(std::int64_t cap) : capacity(cap) {
  if (cap <= 0) throw InputError("capacity must be a positive number of grains, got " + std::to_string(cap));
  threads.num_threads = default_threads();
  size_warm_memory(0);
}

void Simulation::forget_warm_starts() {
  contacts_committed = false;
  cache_start.assign(x.size() + 1, 0);
  size_warm_memory(0);
  cache_rolling.clear();
}

std::int64_t Simulation::warm_started_contacts() const {
  return std::count_if(s.warm_entry.begin(), s.warm_entry.end(), [](std::int32_t e) { return e >= 0; });
}

void Simulation::require_capacity(std::int64_t n) const {
  if (n > capacity)
    throw InputError(std::to_string(n) + " grains exceed the capacity of " + std::to_string(capacity) +
                     " given to Simulation(capacity)");
}

void Simulation::resize(std::int64_t n) {
  require_capacity(n);
  const auto un = static_cast<size_t>(n);
  x.assign(un, Vec3{});
  v.assign(un, Vec3{});
  w.assign(un, Vec3{});
  q.assign(un, Quat{});
  inv_mass.assign(un, 1.0f);
  scale.assign(un, 1.0f);
  inv_inertia.clear();
  ids.resize(un);
  for (size_t i = 0; i < un; ++i) ids[i] = static_cast<std::int32_t>(i);
  forget_warm_starts();
  max_overlap = 0.0f;
}

void Simulation::append_grains(std::int64_t k, const float* x3, const float* v3, const float* w3,
                               const float* scales, const float* inv_masses) {
  const std::int64_t n = size();
  if (k < 0) throw InputError("a negative number of grains to add: " + std::to_string(k));
  require_capacity(n + k);
  const auto m = static_cast<size_t>(n + k);
  x.resize(m), v.resize(m), w.resize(m), q.resize(m, Quat{}), inv_mass.resize(m), scale.resize(m), ids.resize(m);
  for (std::int64_t a = 0; a < k; ++a) {
    const auto i = static_cast<size_t>(n + a);
    x[i] = {x3[3 * a], x3[3 * a + 1], x3[3 * a + 2]};
    v[i] = {v3[3 * a], v3[3 * a + 1], v3[3 * a + 2]};
    w[i] = {w3[3 * a], w3[3 * a + 1], w3[3 * a + 2]};
    scale[i] = scales[a];
    inv_mass[i] = inv_masses[a];
    ids[i] = static_cast<std::int32_t>(i);
  }
  if (!inv_inertia.empty()) {  // explicit values for the others: solid spheres for these
    inv_inertia.resize(m);
    for (size_t i = static_cast<size_t>(n); i < m; ++i) {
      const float r = radius_of(static_cast<std::int64_t>(i));
      inv_inertia[i] = 2.5f * inv_mass[i] / (r * r);
    }
  }
  if (cache_start.size() != static_cast<size_t>(n) + 1) cache_start.assign(static_cast<size_t>(n) + 1, 0);  // none kept
  cache_start.resize(m + 1, cache_start.back());  // no entries of their own
}

void Simulation::remove_grains(const std::uint8_t* gone) {
  const size_t n = x.size();
  if (cache_start.size() != n + 1) cache_start.assign(n + 1, 0);  // a memory with no entries
  std::vector<std::int32_t> user(n), slot(n);  // new user index, new storage index (-1: removed)
  std::int32_t kept = 0;
  for (size_t u = 0; u < n; ++u) user[u] = gone[u] ? -1 : kept++;
  kept = 0;
  for (size_t i = 0; i < n; ++i) slot[i] = gone[ids[i]] ? -1 : kept++;
  // the warm-start memory without the removed grains' entries, partners renumbered
  std::vector<std::int32_t> start(static_cast<size_t>(kept) + 1, 0), partner;
  std::vector<WarmStart> impulse;
  std::vector<Vec3> rolling;
  for (size_t i = 0; i < n; ++i) {
    if (slot[i] < 0) continue;
    start[static_cast<size_t>(slot[i])] = static_cast<std::int32_t>(partner.size());
    for (std::int32_t e = cache_start[i]; e < cache_start[i + 1]; ++e) {
      std::int32_t p = cache_partner[e];
      if (p >= 0 && (p = slot[static_cast<size_t>(p)]) < 0) continue;  // a wall's (p < 0) stays as it is
      partner.push_back(p);
      impulse.push_back(cache_impulse[e]);
      if (!cache_rolling.empty()) rolling.push_back(cache_rolling[e]);
    }
  }
  start.back() = static_cast<std::int32_t>(partner.size());
  cache_start = std::move(start);
  size_warm_memory(partner.size());
  std::copy(partner.begin(), partner.end(), cache_partner.begin());
  cache_impulse = std::move(impulse);
  cache_rolling = std::move(rolling);
  const auto compact = [&](auto& a) {
    if (a.empty()) return;
    for (size_t i = 0; i < n; ++i)
      if (slot[i] >= 0) a[static_cast<size_t>(slot[i])] = a[i];
    a.resize(static_cast<size_t>(kept));
  };
  compact(x), compact(v), compact(w), compact(q), compact(inv_mass), compact(scale), compact(inv_inertia);
  for (size_t i = 0; i < n; ++i)
    if (slot[i] >= 0) ids[static_cast<size_t>(slot[i])] = user[static_cast<size_t>(ids[i])];
  ids.resize(static_cast<size_t>(kept));
  contacts_committed = false;
}

std::int32_t Simulation::add_wall(const std::int32_t* ints, const float* reals, std::int64_t n_nodes,
                                  std::int64_t root, bool invert, float restitution, float friction) {
  Wall wall;
  wall.full = geom::CsgProgram::compile(ints, reals, n_nodes, root);  // validates the tree
  wall.node_ints.assign(ints, ints + 3 * n_nodes);
  wall.node_reals.assign(reals, reals + 16 * n_nodes);
  wall.root = root;
  wall.invert = invert;
  wall.restitution = restitution;
  wall.friction = friction;
  const auto id = static_cast<std::int32_t>(walls.size());
  wall.first_part = static_cast<std::int32_t>(parts.size());
  for (auto& part : split_wall(wall, id)) {
    part.placement = ++placements;
    parts.push_back(std::move(part));
  }
  wall.num_parts = static_cast<std::int32_t>(parts.size()) - wall.first_part;
  walls.push_back(std::move(wall));
  forget_warm_starts();  // wall part keys are renumbered
  return id;
}

void Simulation::set_wall_transform(std::int32_t id, Vec3 t, Quat rot) {
  Wall& wall = walls[static_cast<size_t>(id)];
  wall.translation = t;
  wall.rotation = rot;
  Transform placement;
  placement.rot = to_matrix(rot);
  placement.t = t;
  wall.full.place(placement);
  for (std::int32_t k = 0; k < wall.num_parts; ++k) {
    WallPart& part = parts[wall.first_part + k];
    part.program.place(placement);
    part.placement = ++placements;
  }
}

float Simulation::wall_sdf(std::int32_t id, Vec3 p, geom::EvalScratch& es) const {
  const Wall& wall = walls[static_cast<size_t>(id)];
  Vec3 g;
  const float d = wall.full.evaluate(p, &g, INFINITY, es);
  return wall.invert ? -d : d;
}

}  // namespace peclet::dem
