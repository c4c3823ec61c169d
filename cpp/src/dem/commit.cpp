// SPDX-License-Identifier: MIT
// The commit: the step's result becomes the state, in the step's spatial order.
//
// commit_step is the only stage that writes the state and the step's results, and it
// runs only once check_state has accepted the result, so a step is all or nothing. It
// writes, in one pass over the grains, the new state stored in this step's cell order
// (Grid::sorted[new] = old): x, v and w from the solvers' copies, the rest through spare
// arrays swapped in (Scratch::Commit), with the orientations turned by the step's spin.
// Then the warm-start memory in the new numbering, so that the next step's match reads
// it in order (warm_starts.cpp), and the results: the wall loads accumulated this step
// and the largest overlap left. A relaxation step (dt == 0) keeps the storage order and
// the memory, and commits the positions only.
#include <cmath>
#include <cstdint>
#include <type_traits>
#include <vector>

#include "cohesion.h"
#include "shapes/shapes.h"
#include "stages.h"

namespace peclet::dem {

namespace {

constexpr std::int64_t kCommitChunk = 1024;  // grains per task of the warm-start write

// Orientation: q' = normalise(q + dt/2 (w, 0) q), w in the world frame. Spheres do not
// need it for their physics; it is kept so that output and user fields can show the
// spin. It runs on the commit's pass over the state, with one division, not four. A
// shaped grain's rotation is integrated with its inertia instead (shapes/rotation.cpp).
inline Quat integrate_orientation(Quat q, Vec3 w, float dt) {
  const Quat dq = qmul(Quat{w.x, w.y, w.z, 0.0f}, q);
  const float h = 0.5f * dt;
  const Quat r{q.x + h * dq.x, q.y + h * dq.y, q.z + h * dq.z, q.w + h * dq.w};
  const float inv = 1.0f / std::sqrt(r.x * r.x + r.y * r.y + r.z * r.z + r.w * r.w);
  return {inv * r.x, inv * r.y, inv * r.z, inv * r.w};
}

// The grains in their new storage order: x, v, w in place from the solvers' copies, the
// rest into the commit's spare arrays; each grain's new index into commit.rank, and its
// wall-contact count (by new index) zeroed for write_warm_memory.
void write_grains(Simulation& sim, const StepContext& ctx) {
  Scratch& s = sim.scratch();
  State& state = sim.state;
  auto& g = s.commit;
  const std::int64_t n = sim.size();
  const bool user_inertia = !state.inv_inertia.empty(), shaped = !state.shape.empty();
  const bool materials = !state.material.empty();
  g.q.resize(static_cast<size_t>(n));
  g.inv_mass.resize(static_cast<size_t>(n));
  g.scale.resize(static_cast<size_t>(n));
  g.inv_inertia.resize(user_inertia ? static_cast<size_t>(n) : 0);
  g.shape.resize(shaped ? static_cast<size_t>(n) : 0);
  g.ids.resize(static_cast<size_t>(n));
  g.material.resize(materials ? static_cast<size_t>(n) : 0);
  auto& rank = g.rank;  // rank[old] = new
  rank.resize(static_cast<size_t>(n));
  auto& wall_count = g.wall_count;  // per new index, counted by write_warm_memory
  wall_count.resize(static_cast<size_t>(n));
  const Model& model = sim.model;
  const auto& sorted = s.grid.sorted;
  const auto& body = s.grains.body;
  const auto& pos = s.grains.pos;
  // one kernel per case, so that a simulation of spheres runs the loop it always ran
  const auto write = [&](auto has_shapes) {
    constexpr bool kShaped = decltype(has_shapes)::value;
    parallel_for(sim.threads, n, [&](std::int64_t j) {
      const std::int32_t i = sorted[j];
      rank[i] = static_cast<std::int32_t>(j);
      wall_count[j] = 0;
      state.x[j] = pos[i].x;
      state.v[j] = body[i].v;
      if (kShaped && state.shape[i] != 0) {  // a full inertia: the gyroscopic term (shapes/rotation.cpp)
        Quat q = state.q[i];
        Vec3 w = body[i].w;
        rotate_rigid_body(q, w,
                          principal_inv_inertia(model.shape(state.shape[i]), state.inv_mass[i],
                                                model.global_scale * state.scale[i]),
                          ctx.dt);
        g.q[j] = q;
        state.w[j] = w;
      } else {
        state.w[j] = body[i].w;
        g.q[j] = integrate_orientation(state.q[i], body[i].w, ctx.dt);
      }
      g.inv_mass[j] = state.inv_mass[i];
      g.scale[j] = state.scale[i];
      if (user_inertia) g.inv_inertia[j] = state.inv_inertia[i];
      if (kShaped) g.shape[j] = state.shape[i];
      g.ids[j] = state.ids[i];
      if (materials) g.material[j] = state.material[i];
    });
  };
  if (shaped) write(std::true_type{});
  else write(std::false_type{});
}

// Warm-start memory in the new numbering, CSR by grain: every contact is an entry of its
// grain a, with its partner renumbered, its impulses as its row holds them, oriented for
// a, and with cohesion its bond (cohesion.h). The pair list is CSR by the slot of a (contacts.cpp), which is the new
// numbering; a grain's entries are its pairs in list order, then its wall contacts. So
// the pairs are written in list order, grain by grain, each entry after the one before,
// reading each contact's impulses, and each grain's first entry is its first pair plus
// the wall contacts of the grains before it: counted serially over the wall contacts (a
// few thousand) per grain and per task of kCommitChunk grains, and summed by each task
// over its own grains, so no serial pass runs over the grains. (A thread's run of grains
// lies mostly in the slabs whose rows it swept, which helps its cache; the result does
// not depend on it.)
void write_warm_memory(Simulation& sim) {
  Scratch& s = sim.scratch();
  WarmStartMemory& warm = sim.state.warm;
  const std::int64_t n = sim.size();
  const auto& rank = s.commit.rank;
  // partners by their new storage index; a rank of a distributed simulation keeps its
  // grains' partners by their new key (distributed/rank.h)
  const auto& partner_number = sim.dist ? sim.dist->committed_key : rank;
  auto& wall_count = s.commit.wall_count;
  const auto& contacts = s.contacts.list;
  const std::int64_t n_pairs = s.contacts.n_pairs;
  const auto n_walls = static_cast<std::int64_t>(contacts.size()) - n_pairs;
  const auto& pair_first = s.contacts.pair_first;  // by slot, which is the new index
  const std::int64_t n_tasks = (n + kCommitChunk - 1) / kCommitChunk;
  std::vector<std::int32_t> walls_before(static_cast<size_t>(n_tasks) + 1, 0);  // of each task's grains
  for (std::int64_t j = n_pairs; j < n_pairs + n_walls; ++j) {
    const std::int32_t grain = rank[contacts[j].a];
    ++wall_count[grain];
    ++walls_before[grain / kCommitChunk + 1];
  }
  for (std::int64_t b = 0; b < n_tasks; ++b) walls_before[b + 1] += walls_before[b];
  warm.size_entries(contacts.size());
  const bool rolling = !s.rows.rolling.empty();
  warm.rolling.resize(rolling ? contacts.size() : 0);
  const bool cohesive = !s.contacts.bond.empty();
  warm.bonded.resize(cohesive ? contacts.size() : 0);
  const auto write_entry = [&](std::int64_t k, std::int32_t entry, std::int32_t partner) {
    warm.partner[entry] = partner;
    warm.impulse[entry] = s.contacts.impulse[k];
    if (rolling) warm.rolling[entry] = rolling_impulse(s, k);
    if (cohesive) warm.bonded[entry] = bonded_after(s, k);
  };
  warm.start.resize(static_cast<size_t>(n) + 1);
  parallel_blocks(sim.threads, n, kCommitChunk, [&](std::int64_t task, std::int64_t lo, std::int64_t hi) {
    std::int32_t walls = walls_before[task];
    for (std::int64_t j = lo; j < hi; ++j) {
      std::int32_t entry = pair_first[j] + walls;
      warm.start[j] = entry;
      for (std::int32_t k = pair_first[j]; k < pair_first[j + 1]; ++k)
        write_entry(k, entry++, partner_number[contacts[k].b]);
      walls += wall_count[j];
    }
  });
  warm.start[n] = pair_first[n] + walls_before[n_tasks];
  // each wall contact after its grain's pairs and the grain's wall contacts before it (a
  // grain's wall contacts are neighbours in the list: the wall search finds them together)
  auto& wall_entry = s.commit.wall_entry;
  wall_entry.resize(static_cast<size_t>(n_walls));
  for (std::int64_t j = 0; j < n_walls; ++j) {
    const ContactPoint& c = contacts[n_pairs + j];
    const std::int32_t grain = rank[c.a];
    const bool next_of_grain = j > 0 && contacts[n_pairs + j - 1].a == c.a;
    const std::int32_t first_wall_entry = warm.start[grain] + (pair_first[grain + 1] - pair_first[grain]);
    wall_entry[j] = next_of_grain ? wall_entry[j - 1] + 1 : first_wall_entry;
  }
  parallel_for(sim.threads, n_walls, [&](std::int64_t j) {
    write_entry(n_pairs + j, wall_entry[j], contacts[n_pairs + j].b);
  });
}

}  // namespace

void commit_step(Simulation& sim, const StepContext& ctx) {
  Scratch& s = sim.scratch();
  State& state = sim.state;
  // (a distributed simulation's ranks agreed on the overlap of all their rows)
  sim.results.max_overlap = sim.dist ? sim.dist->max_overlap : measure_overlap(sim);
  sim.results.wall_loads.swap(s.wall_loads);
  sim.results.wall_material_loads.swap(s.wall_material_loads);
  sim.results.load_materials = s.materials.table ? s.materials.count : 0;
  if (!ctx.dynamics) {
    parallel_for(sim.threads, sim.size(), [&](std::int64_t i) { state.x[i] = s.grains.pos[i].x; });
    if (sim.dist) drop_ghosts(sim);
    return;
  }
  write_grains(sim, ctx);
  if (sim.dist) number_committed_grains(sim);
  write_warm_memory(sim);
  auto& g = s.commit;
  state.q.swap(g.q);
  state.inv_mass.swap(g.inv_mass), state.scale.swap(g.scale), state.inv_inertia.swap(g.inv_inertia);
  state.shape.swap(g.shape);
  state.ids.swap(g.ids);
  state.material.swap(g.material);
  if (sim.dist) keep_own_grains(sim);
  state.warm.dt = ctx.dt;
  state.time += ctx.dt;
  sim.stats.steps += 1;
  sim.contacts_committed = true;
}

ContactReport Simulation::last_contacts() const {
  ContactReport r;
  if (!contacts_committed) return r;
  const Scratch& s = scratch();
  const float inv_dt = 1.0f / state.warm.dt;
  const auto& contacts = s.contacts.list;
  const auto& rank = s.commit.rank;  // contacts hold last step's storage indices (-1: removed)
  const auto n_pairs = s.contacts.n_pairs;
  const bool cohesive = !s.contacts.bond.empty();
  // a new index past the grains is a ghost of a distributed simulation's rank (the
  // partner of a pair across the cut above it)
  const auto user_index = [&](std::int32_t j) {
    return j < size() ? state.ids[j] : dist->ghost_ids[static_cast<size_t>(j - size())];
  };
  for (std::int64_t k = 0; k < static_cast<std::int64_t>(contacts.size()); ++k) {
    const ContactPoint& c = contacts[k];
    const WarmStart& impulse = s.contacts.impulse[k];
    const Vec3 rolling = rolling_impulse(s, k);
    const Vec3& t = impulse.lambda_t;
    const bool bonded = cohesive && bonded_after(s, k);
    if (impulse.lambda_n == 0.0f && t.x == 0.0f && t.y == 0.0f && t.z == 0.0f && rolling.x == 0.0f &&
        rolling.y == 0.0f && rolling.z == 0.0f && !bonded)
      continue;  // a speculative contact that stayed apart
    const std::int32_t a = rank[c.a];
    const bool pair = k < n_pairs;
    if (a < 0 || (pair && rank[c.b] < 0)) continue;  // of a grain removed at the end of the step (outlets.cpp)
    r.order.push_back(pair ? -1 : dist ? dist->step_keys[c.a] : c.a);
    r.i.push_back(state.ids[a]);
    r.j.push_back(pair ? user_index(rank[c.b]) : -1);
    const WallPart* part = pair ? nullptr : &model.parts[static_cast<size_t>(-1 - c.b)];
    r.wall.push_back(part ? part->wall : -1);
    r.node.push_back(part ? part->node : -1);
    r.normal.push_back(c.n);
    r.point.push_back(state.x[a] - c.ra * c.n);
    r.force_n.push_back(inv_dt * impulse.lambda_n);
    r.force_t.push_back(inv_dt * t);
    r.torque_r.push_back(inv_dt * rolling);
    r.bonded.push_back(bonded);
  }
  return r;
}

}  // namespace peclet::dem
