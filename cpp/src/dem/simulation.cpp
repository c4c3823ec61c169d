// SPDX-License-Identifier: MIT
// Simulation lifetime, and the edits of the state between steps: grains replaced, added
// or removed, with the warm-start memory kept in step.
#include "peclet/dem/simulation.h"

#include <algorithm>
#include <cstdlib>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "distributed/rank.h"
#include "scratch.h"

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
                                           "wall_loads",     "check",            "outlets"};
  return stage >= 0 && stage < kStageCount ? names[stage] : "";
}

Simulation::Simulation(std::int64_t cap) : model(cap), scratch_(std::make_unique<Scratch>()) {
  if (cap <= 0) throw InputError("capacity must be a positive number of grains, got " + std::to_string(cap));
  threads.num_threads = default_threads();
  state.warm.size_entries(0);
}

Simulation::~Simulation() = default;

Crew* Simulation::own_crew() {
  if (!has_openmp() || threads.num_threads <= 1) return nullptr;  // a serial build stays serial
  // (the crew it replaces is joined, or in a fork's child left alone: Crew::Deleter)
  if (!crew || crew->size() != threads.num_threads || crew->forked()) crew.reset(new Crew(threads.num_threads));
  return crew.get();
}

void Simulation::forget_warm_starts() {
  contacts_committed = false;
  state.warm.forget(state.x.size());
}

std::int64_t Simulation::warm_started_contacts() const {
  const auto& entry = scratch_->contacts.warm_entry;
  return std::count_if(entry.begin(), entry.end(), [](std::int32_t e) { return e >= 0; });
}

float Simulation::contact_margin() const { return scratch_->grid.margin; }

float Simulation::cell_size() const { return scratch_->grid.cell; }

void Simulation::require_capacity(std::int64_t n) const {
  if (n > model.capacity)
    throw InputError(std::to_string(n) + " grains exceed the capacity of " + std::to_string(model.capacity) +
                     " given to Simulation(capacity)");
}

void Simulation::resize(std::int64_t n) {
  require_capacity(n);
  const auto un = static_cast<size_t>(n);
  state.x.assign(un, Vec3{});
  state.v.assign(un, Vec3{});
  state.w.assign(un, Vec3{});
  state.q.assign(un, Quat{});
  state.inv_mass.assign(un, 1.0f);
  state.scale.assign(un, 1.0f);
  state.inv_inertia.clear();
  state.material.clear();
  state.shape.clear();
  state.ids.resize(un);
  for (size_t i = 0; i < un; ++i) state.ids[i] = static_cast<std::int32_t>(i);
  forget_warm_starts();
  results.max_overlap = 0.0f;
}

void Simulation::append_grains(std::int64_t k, const float* x3, const float* v3, const float* w3,
                               const float* scales, const float* inv_masses, const std::uint8_t* materials,
                               const std::int32_t* shapes) {
  const std::int64_t n = size();
  if (k < 0) throw InputError("a negative number of grains to add: " + std::to_string(k));
  require_capacity(n + k);
  const auto m = static_cast<size_t>(n + k);
  state.x.resize(m), state.v.resize(m), state.w.resize(m), state.q.resize(m, Quat{});
  state.inv_mass.resize(m), state.scale.resize(m), state.ids.resize(m);
  for (std::int64_t a = 0; a < k; ++a) {
    const auto i = static_cast<size_t>(n + a);
    state.x[i] = {x3[3 * a], x3[3 * a + 1], x3[3 * a + 2]};
    state.v[i] = {v3[3 * a], v3[3 * a + 1], v3[3 * a + 2]};
    state.w[i] = {w3[3 * a], w3[3 * a + 1], w3[3 * a + 2]};
    state.scale[i] = scales[a];
    state.inv_mass[i] = inv_masses[a];
    state.ids[i] = static_cast<std::int32_t>(i);
  }
  const bool any_material = materials && std::any_of(materials, materials + k, [](std::uint8_t id) { return id != 0; });
  if (any_material || !state.material.empty()) {  // material 0 for the others if they kept none
    state.material.resize(m, 0);
    if (materials) std::copy(materials, materials + k, state.material.begin() + n);
  }
  if (!state.inv_inertia.empty()) {  // explicit values for the others: solid spheres for these
    state.inv_inertia.resize(m);
    for (size_t i = static_cast<size_t>(n); i < m; ++i) {
      const float r = radius_of(static_cast<std::int64_t>(i));
      state.inv_inertia[i] = 2.5f * state.inv_mass[i] / (r * r);
    }
  }
  bool shaped = !state.shape.empty();
  for (std::int64_t a = 0; shapes && !shaped && a < k; ++a) shaped = shapes[a] != 0;
  if (shaped) {
    state.shape.resize(m, 0);
    for (std::int64_t a = 0; shapes && a < k; ++a) set_shape(n + a, shapes[a]);
  }
  auto& start = state.warm.start;
  if (start.size() != static_cast<size_t>(n) + 1) start.assign(static_cast<size_t>(n) + 1, 0);  // none kept
  start.resize(m + 1, start.back());  // no entries of their own
}

std::int32_t Simulation::add_shape(ShapeSpec spec) {
  model.shapes.push_back(make_grain_shape(std::move(spec)));
  return static_cast<std::int32_t>(model.shapes.size());
}

void Simulation::set_shape(std::int64_t i, std::int32_t id) {
  const std::int32_t old = shape_of(i);
  if (old == id) return;
  if (state.shape.empty()) state.shape.assign(state.x.size(), 0);
  // the stored orientation is the principal frame's: q_tree = q * conj(principal)
  const auto principal = [&](std::int32_t s) { return s == 0 ? Quat{} : model.shape(s).principal; };
  const Quat p_old = principal(old), p_new = principal(id);
  Quat& q = state.q[static_cast<size_t>(i)];
  q = qmul(qmul(q, Quat{-p_old.x, -p_old.y, -p_old.z, p_old.w}), p_new);
  state.shape[static_cast<size_t>(i)] = id;
}

std::vector<std::int32_t> Simulation::remove_grains(const std::uint8_t* gone) {
  WarmStartMemory& warm = state.warm;
  const size_t n = state.x.size();
  if (warm.start.size() != n + 1) warm.start.assign(n + 1, 0);  // a memory with no entries
  std::vector<std::int32_t> user(n), slot(n);  // new user index, new storage index (-1: removed)
  std::int32_t kept = 0;
  for (size_t u = 0; u < n; ++u) user[u] = gone[u] ? -1 : kept++;
  kept = 0;
  for (size_t i = 0; i < n; ++i) slot[i] = gone[state.ids[i]] ? -1 : kept++;
  // the warm-start memory without the removed grains' entries, partners renumbered
  std::vector<std::int32_t> start(static_cast<size_t>(kept) + 1, 0), partner;
  std::vector<WarmStart> impulse;
  std::vector<Vec3> rolling;
  std::vector<std::uint8_t> bonded;
  for (size_t i = 0; i < n; ++i) {
    if (slot[i] < 0) continue;
    start[static_cast<size_t>(slot[i])] = static_cast<std::int32_t>(partner.size());
    for (std::int32_t e = warm.start[i]; e < warm.start[i + 1]; ++e) {
      std::int32_t p = warm.partner[e];
      if (p >= 0 && (p = slot[static_cast<size_t>(p)]) < 0) continue;  // a wall's (p < 0) stays as it is
      partner.push_back(p);
      impulse.push_back(warm.impulse[e]);
      if (!warm.rolling.empty()) rolling.push_back(warm.rolling[e]);
      if (!warm.bonded.empty()) bonded.push_back(warm.bonded[e]);
    }
  }
  start.back() = static_cast<std::int32_t>(partner.size());
  warm.start = std::move(start);
  warm.size_entries(partner.size());
  std::copy(partner.begin(), partner.end(), warm.partner.begin());
  warm.impulse = std::move(impulse);
  warm.rolling = std::move(rolling);
  warm.bonded = std::move(bonded);
  const auto compact = [&](auto& a) {
    if (a.empty()) return;
    for (size_t i = 0; i < n; ++i)
      if (slot[i] >= 0) a[static_cast<size_t>(slot[i])] = a[i];
    a.resize(static_cast<size_t>(kept));
  };
  compact(state.x), compact(state.v), compact(state.w), compact(state.q);
  compact(state.inv_mass), compact(state.scale), compact(state.inv_inertia), compact(state.material);
  compact(state.shape);
  for (size_t i = 0; i < n; ++i)
    if (slot[i] >= 0) state.ids[static_cast<size_t>(slot[i])] = user[static_cast<size_t>(state.ids[i])];
  state.ids.resize(static_cast<size_t>(kept));
  contacts_committed = false;
  return slot;
}

void Simulation::set_materials(const std::uint8_t* user_ids) {
  const size_t n = state.x.size();
  if (std::all_of(user_ids, user_ids + n, [](std::uint8_t id) { return id == 0; })) {
    state.material.clear();  // every grain material 0: the uniform arithmetic (materials.cpp)
    return;
  }
  state.material.resize(n);
  for (size_t i = 0; i < n; ++i) state.material[i] = user_ids[state.ids[i]];
}

std::int32_t Simulation::add_wall(const std::int32_t* ints, const float* reals, std::int64_t n_nodes,
                                  std::int64_t root, bool invert, float restitution, float friction) {
  const std::int32_t id = model.add_wall(ints, reals, n_nodes, root, invert, restitution, friction);
  results.wall_loads.emplace_back();
  forget_warm_starts();  // wall part keys are renumbered
  return id;
}

void Simulation::remove_wall(std::int32_t wall) {
  Wall& w = model.walls[static_cast<size_t>(wall)];
  w.enabled = false;
  w.removed = true;
  results.wall_loads[static_cast<size_t>(wall)] = WallLoad{};
}

}  // namespace peclet::dem
