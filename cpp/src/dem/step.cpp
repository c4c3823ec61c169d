// SPDX-License-Identifier: MIT
// One step: the stages, listed once, in order.
//
// peclet's solver is position-based DEM with one substep per step(dt):
//
//   predict_velocities     v* = v + g dt                                (integrate.cpp)
//   build_cell_grid        counting sort of grains into cells           (broad_phase.cpp)
//   find_particle_contacts grain pairs within the margin, canonical     (contacts.cpp)
//   find_wall_contacts     grains against each wall part                (walls.cpp)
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

#include "step.h"

namespace peclet::dem {

float measure_overlap(const Simulation& sim);  // position_solver.cpp

namespace {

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

void Simulation::step(float step_dt) {
  if (!(step_dt >= 0.0f) || !std::isfinite(step_dt))
    throw InputError("dt must be a finite number >= 0, got " + std::to_string(step_dt));
  const StepContext ctx{step_dt, step_dt > 0.0f, 2.0f * step_dt * length(gravity)};
  StageTimer timer{stats};
  predict_velocities(*this, ctx);
  timer.lap(kStagePredict);
  build_cell_grid(*this, ctx);
  timer.lap(kStageBroadPhase);
  find_particle_contacts(*this, ctx);
  timer.lap(kStageParticleContacts);
  find_wall_contacts(*this, ctx);
  timer.lap(kStageWallContacts);
  partition_contacts(*this, ctx);
  timer.lap(kStagePartition);
  solve_velocities(*this, ctx);
  timer.lap(kStageVelocitySolve);
  integrate_positions(*this, ctx);
  timer.lap(kStageIntegrate);
  solve_positions(*this, ctx);
  timer.lap(kStagePositionSolve);
  accumulate_wall_loads(*this, ctx);
  timer.lap(kStageWallLoads);
  check_state(*this, ctx);
  commit_step(*this, ctx);
  timer.lap(kStageCheck);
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
  std::vector<std::int32_t> rank(static_cast<size_t>(n));
  parallel_for(sim.threads, n, [&](std::int64_t j) {
    const std::int32_t i = s.sorted[j];
    rank[i] = static_cast<std::int32_t>(j);
    sim.x[j] = s.pos[i].x;
    sim.v[j] = s.body[i].v;
    sim.w[j] = s.body[i].w;
    g.q[j] = integrate_orientation(sim.q[i], s.body[i].w, ctx.dt);
    g.inv_mass[j] = sim.inv_mass[i];
    g.scale[j] = sim.scale[i];
    if (user_inertia) g.inv_inertia[j] = sim.inv_inertia[i];
    g.ids[j] = sim.ids[i];
  });
  // warm-start memory in the new numbering, CSR by the key's first grain, impulses
  // oriented for that grain; pair keys are (min, max), which renumbering can swap. A
  // pair's second grain comes after its first in cell order (the half stencil of
  // contacts.cpp), so nearly every row of a slab has its first grain among the slab's own
  // grains: each slab counts and fills its own part of the CSR, slabs in parallel, and
  // the entries are the ones a serial pass over all rows writes, in the same order. A
  // periodic z axis wraps the stencil from the last layer into the first, and those rows
  // of the last slab key grains of the first: they are set aside and added after the
  // slabs, serially and in row order, at the end of their grains' runs (a grain's keys
  // are distinct, so the order inside its run does not matter to the look-up).
  const auto& extra = s.extra;
  const auto key = [&](const RowExtra& x, float& orient) {
    if (x.second < 0) return std::pair{rank[x.first], x.second};
    const std::int32_t f = rank[x.first], g = rank[x.second];
    if (f < g) return std::pair{f, g};
    orient = -orient;
    return std::pair{g, f};
  };
  const auto& slab_rows = s.slab_rows;
  const int n_slabs = static_cast<int>(slab_rows.size()) - 1;
  const std::int64_t per_layer = static_cast<std::int64_t>(s.dims[0]) * s.dims[1];
  const bool wraps = sim.periodic[2] && n_slabs > 1;  // then the slab count is even
  const std::int32_t last_slab_first = wraps ? s.cell_start[s.slab_layer[n_slabs - 1] * per_layer] : 0;
  std::vector<std::int32_t> wrapped;  // rows of the last slab keyed by a grain of the first
  const auto any_grain = [](std::int32_t) { return true; };
  const auto last_slab_grain = [&](std::int32_t g) { return g >= last_slab_first; };
  // f(lo, hi, own) for each slab's rows [lo, hi); own(g): is grain g the slab's
  const auto over_slabs = [&](auto&& f) {
    if (n_slabs <= 1) return f(std::int64_t{0}, static_cast<std::int64_t>(extra.size()), any_grain);
    sweep_slabs(sim, 1, [&](int p) {
      const std::int64_t lo = slab_rows[p], hi = slab_rows[p + 1];
      if (wraps && p == n_slabs - 1) f(lo, hi, last_slab_grain);  // the last in sweep order too
      else f(lo, hi, any_grain);
    });
  };
  sim.cache_start.assign(static_cast<size_t>(n) + 1, 0);
  over_slabs([&](std::int64_t lo, std::int64_t hi, auto own) {
    for (std::int64_t k = lo; k < hi; ++k) {
      float orient = 1.0f;
      if (extra[k].first < 0) continue;
      const std::int32_t first = key(extra[k], orient).first;
      if (own(first)) ++sim.cache_start[first + 1];
      else wrapped.push_back(static_cast<std::int32_t>(k));
    }
  });
  for (const std::int32_t k : wrapped) {
    float orient = 1.0f;
    ++sim.cache_start[key(extra[k], orient).first + 1];
  }
  for (std::int64_t i = 0; i < n; ++i) sim.cache_start[i + 1] += sim.cache_start[i];
  sim.cache.resize(static_cast<size_t>(sim.cache_start[n]));
  std::vector<std::int32_t> fill(sim.cache_start.begin(), sim.cache_start.end() - 1);
  const auto write_entry = [&](std::int64_t k, auto own) {
    const RowExtra& x = extra[k];
    if (x.first < 0) return;
    const RowBlock& B = s.blocks[k / kLanes];
    const std::int64_t l = k % kLanes;
    float orient = B.a[l] == x.first ? 1.0f : -1.0f;
    const auto [first, second] = key(x, orient);
    if (!own(first)) return;
    const Vec3 lt{B.ltx[l], B.lty[l], B.ltz[l]};
    sim.cache[fill[first]++] = {second, B.lambda_n[l], orient * lt, orient * rolling_impulse(s, k)};
  };
  over_slabs([&](std::int64_t lo, std::int64_t hi, auto own) {
    for (std::int64_t k = lo; k < hi; ++k) write_entry(k, own);
  });
  for (const std::int32_t k : wrapped) write_entry(k, any_grain);
  sim.q.swap(g.q);
  sim.inv_mass.swap(g.inv_mass), sim.scale.swap(g.scale), sim.inv_inertia.swap(g.inv_inertia);
  sim.ids.swap(g.ids);
  sim.cache_dt = ctx.dt;
  sim.time += ctx.dt;
  sim.stats.steps += 1;
}

}  // namespace peclet::dem
