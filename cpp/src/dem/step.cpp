// SPDX-License-Identifier: MIT
// One step: the stages, listed once, in order.
//
// peclet's solver is position-based DEM with one substep per step(dt):
//
//   predict_velocities     v* = v + g dt                                (integrate.cpp)
//   build_cell_grid        counting sort of grains into cells, and      (broad_phase.cpp)
//                          beside it their wall-search blocks           (walls.cpp)
//   find_particle_contacts grain pairs within the margin, canonical     (contacts.cpp)
//   find_wall_contacts     grains against each wall part                (walls.cpp)
//   match_warm_starts      each contact's impulses from the last step   (warm_starts.cpp)
//   partition_contacts     slabs of contacts for parallel Gauss-Seidel  (partition.cpp)
//   solve_velocities       warm start, relax sweeps, restitution        (velocity_solver.cpp)
//   integrate_positions    x' = x + v dt                                (integrate.cpp)
//   solve_positions        overlap projection, velocities untouched     (position_solver.cpp)
//   accumulate_wall_loads  force and moment grains put on each wall     (walls.cpp)
//   check_state            refuse non-finite or escaped grains          (checks.cpp)
//   commit_step            the new state in spatial order, warm starts  (here)
//
// Contacts are found once per step, on the start-of-step positions, with a speculative
// margin that covers the step's motion; the sweeps then re-use them. dt == 0 is a
// relaxation step: the same contacts and position pass, no velocity change, no time.
// Each stage's wall-clock time is accumulated in stats (Simulation.stage_times()).
#include <chrono>
#include <cmath>
#include <utility>
#include <vector>

#include "step.h"

namespace peclet::dem {

float measure_overlap(const Simulation& sim);  // position_solver.cpp

namespace {

constexpr std::int64_t kCommitChunk = 1024;  // grains per task of the warm-start write

struct StageTimer {
  StepStats& stats;
  std::chrono::steady_clock::time_point t0 = std::chrono::steady_clock::now();
  void lap(int stage) {
    const auto t1 = std::chrono::steady_clock::now();
    stats.seconds[stage] += std::chrono::duration<double>(t1 - t0).count();
    t0 = t1;
  }
};

}  // namespace

namespace {

void run_stages(Simulation& sim, const StepContext& ctx) {
  StageTimer timer{sim.stats};
  predict_velocities(sim, ctx);
  timer.lap(kStagePredict);
  build_cell_grid(sim, ctx);
  timer.lap(kStageBroadPhase);
  find_particle_contacts(sim, ctx);
  timer.lap(kStageParticleContacts);
  find_wall_contacts(sim, ctx);
  timer.lap(kStageWallContacts);
  match_warm_starts(sim, ctx);
  timer.lap(kStageWarmStartMatch);
  partition_contacts(sim, ctx);
  timer.lap(kStagePartition);
  solve_velocities(sim, ctx);
  timer.lap(kStageVelocitySolve);
  integrate_positions(sim, ctx);
  timer.lap(kStageIntegrate);
  solve_positions(sim, ctx);
  timer.lap(kStagePositionSolve);
  accumulate_wall_loads(sim, ctx);
  timer.lap(kStageWallLoads);
  check_state(sim, ctx);
  commit_step(sim, ctx);
  timer.lap(kStageCheck);
}

}  // namespace

void Simulation::step(float step_dt) {
  if (!(step_dt >= 0.0f) || !std::isfinite(step_dt))
    throw InputError("dt must be a finite number >= 0, got " + std::to_string(step_dt));
  const StepContext ctx{step_dt, step_dt > 0.0f, 2.0f * step_dt * length(gravity)};
  contacts_committed = false;  // the scratch is about to hold this step's, committed or not
  // the stages' kernels run on the simulation's crew (core/parallel.h)
  with_crew(own_crew(), [&] { run_stages(*this, ctx); });
}

Crew* Simulation::own_crew() {
  if (!has_openmp() || threads.num_threads <= 1) return nullptr;  // a serial build stays serial
  // (the crew it replaces is joined, or in a fork's child left alone: Crew::Deleter)
  if (!crew || crew->size() != threads.num_threads || crew->forked()) crew.reset(new Crew(threads.num_threads));
  return crew.get();
}

void commit_step(Simulation& sim, const StepContext& ctx) {
  auto& s = sim.s;
  const std::int64_t n = sim.size();
  sim.max_overlap = measure_overlap(sim);
  if (!ctx.dynamics) {
    parallel_for(sim.threads, n, [&](std::int64_t i) { sim.x[i] = s.pos[i].x; });
    return;
  }
  // The new state, stored in this step's cell order (s.sorted[new] = old; see
  // simulation.h), in one pass: x, v and w come from the solver's copies, the rest goes
  // through spare arrays swapped in below.
  auto& g = s.next;
  const bool user_inertia = !sim.inv_inertia.empty();
  g.q.resize(static_cast<size_t>(n));
  g.inv_mass.resize(static_cast<size_t>(n));
  g.scale.resize(static_cast<size_t>(n));
  g.inv_inertia.resize(user_inertia ? static_cast<size_t>(n) : 0);
  g.ids.resize(static_cast<size_t>(n));
  auto& rank = s.rank;  // rank[old] = new
  rank.resize(static_cast<size_t>(n));
  auto& wall_count = s.wall_count;  // per new index, counted below
  wall_count.resize(static_cast<size_t>(n));
  parallel_for(sim.threads, n, [&](std::int64_t j) {
    const std::int32_t i = s.sorted[j];
    rank[i] = static_cast<std::int32_t>(j);
    wall_count[j] = 0;
    sim.x[j] = s.pos[i].x;
    sim.v[j] = s.body[i].v;
    sim.w[j] = s.body[i].w;
    g.q[j] = integrate_orientation(sim.q[i], s.body[i].w, ctx.dt);
    g.inv_mass[j] = sim.inv_mass[i];
    g.scale[j] = sim.scale[i];
    if (user_inertia) g.inv_inertia[j] = sim.inv_inertia[i];
    g.ids[j] = sim.ids[i];
  });
  // Warm-start memory in the new numbering, CSR by grain: every contact is an entry of
  // its grain a, with its partner renumbered and its impulses as its row holds them,
  // oriented for a. The pair list is CSR by the slot of a (contacts.cpp), which is the
  // new numbering; a grain's entries are its pairs in list order, then its wall contacts.
  // So the pairs are written in list order, grain by grain, each entry after the one
  // before, reading each contact's impulses (s.impulse), and each grain's first entry
  // is its first pair plus the wall contacts of the grains before it: counted serially
  // over the wall contacts (a few thousand) per grain and per task of kCommitChunk
  // grains, and summed by each task over its own grains, so no serial pass runs over the
  // grains (it had taken 1 % of a stirring step at 2 threads). (A thread's run of grains
  // lies mostly in the slabs whose rows it swept, which helps its cache; the result does
  // not depend on it.)
  const auto& contacts = s.contacts;
  const std::int64_t n_pairs = s.n_particle_contacts;
  const auto n_walls = static_cast<std::int64_t>(contacts.size()) - n_pairs;
  const auto& pair_first = s.pair_first;  // by slot, which is the new index
  const std::int64_t n_tasks = (n + kCommitChunk - 1) / kCommitChunk;
  std::vector<std::int32_t> walls_before(static_cast<size_t>(n_tasks) + 1, 0);  // of each task's grains
  for (std::int64_t j = n_pairs; j < n_pairs + n_walls; ++j) {
    const std::int32_t grain = rank[contacts[j].a];
    ++wall_count[grain];
    ++walls_before[grain / kCommitChunk + 1];
  }
  for (std::int64_t b = 0; b < n_tasks; ++b) walls_before[b + 1] += walls_before[b];
  sim.size_warm_memory(contacts.size());
  const bool rolling = !s.rolling.empty();
  sim.cache_rolling.resize(rolling ? contacts.size() : 0);
  const auto write_entry = [&](std::int64_t k, std::int32_t entry, std::int32_t partner) {
    sim.cache_partner[entry] = partner;
    sim.cache_impulse[entry] = s.impulse[k];
    if (rolling) sim.cache_rolling[entry] = rolling_impulse(s, k);
  };
  sim.cache_start.resize(static_cast<size_t>(n) + 1);
  parallel_blocks(sim.threads, n, kCommitChunk, [&](std::int64_t task, std::int64_t lo, std::int64_t hi) {
    std::int32_t walls = walls_before[task];
    for (std::int64_t j = lo; j < hi; ++j) {
      std::int32_t entry = pair_first[j] + walls;
      sim.cache_start[j] = entry;
      for (std::int32_t k = pair_first[j]; k < pair_first[j + 1]; ++k) write_entry(k, entry++, rank[contacts[k].b]);
      walls += wall_count[j];
    }
  });
  sim.cache_start[n] = pair_first[n] + walls_before[n_tasks];
  // each wall contact after its grain's pairs and the grain's wall contacts before it (a
  // grain's wall contacts are neighbours in the list: the wall search finds them together)
  auto& wall_entry = s.wall_entry;
  wall_entry.resize(static_cast<size_t>(n_walls));
  for (std::int64_t j = 0; j < n_walls; ++j) {
    const ContactPoint& c = contacts[n_pairs + j];
    const std::int32_t grain = rank[c.a];
    const bool next_of_grain = j > 0 && contacts[n_pairs + j - 1].a == c.a;
    wall_entry[j] = next_of_grain ? wall_entry[j - 1] + 1 : sim.cache_start[grain] + (pair_first[grain + 1] - pair_first[grain]);
  }
  parallel_for(sim.threads, n_walls, [&](std::int64_t j) {
    write_entry(n_pairs + j, wall_entry[j], contacts[n_pairs + j].b);
  });
  sim.q.swap(g.q);
  sim.inv_mass.swap(g.inv_mass), sim.scale.swap(g.scale), sim.inv_inertia.swap(g.inv_inertia);
  sim.ids.swap(g.ids);
  sim.cache_dt = ctx.dt;
  sim.time += ctx.dt;
  sim.stats.steps += 1;
  sim.contacts_committed = true;
}

ContactReport Simulation::last_contacts() const {
  ContactReport r;
  if (!contacts_committed) return r;
  const float inv_dt = 1.0f / cache_dt;
  const auto n_pairs = s.n_particle_contacts;
  for (std::int64_t k = 0; k < static_cast<std::int64_t>(s.contacts.size()); ++k) {
    const ContactPoint& c = s.contacts[k];
    const WarmStart& impulse = s.impulse[k];
    const Vec3 rolling = rolling_impulse(s, k);
    const Vec3& t = impulse.lambda_t;
    if (impulse.lambda_n == 0.0f && t.x == 0.0f && t.y == 0.0f && t.z == 0.0f && rolling.x == 0.0f &&
        rolling.y == 0.0f && rolling.z == 0.0f)
      continue;  // a speculative contact that stayed apart
    const std::int32_t a = s.rank[c.a];  // contacts hold last step's storage indices
    const bool pair = k < n_pairs;
    r.i.push_back(ids[a]);
    r.j.push_back(pair ? ids[s.rank[c.b]] : -1);
    const WallPart* part = pair ? nullptr : &parts[static_cast<size_t>(-1 - c.b)];
    r.wall.push_back(part ? part->wall : -1);
    r.node.push_back(part ? part->node : -1);
    r.normal.push_back(c.n);
    r.point.push_back(x[a] - c.ra * c.n);
    r.force_n.push_back(inv_dt * impulse.lambda_n);
    r.force_t.push_back(inv_dt * t);
    r.torque_r.push_back(inv_dt * rolling);
  }
  return r;
}

}  // namespace peclet::dem
