// SPDX-License-Identifier: MIT
// One step: the stages, listed once, in order.
//
// peclet's solver is position-based DEM with one substep per step(dt):
//
//   resolve_materials      the pair table as the rows read it           (materials.cpp)
//   predict_velocities     v* = v + g dt, the thermostat's rescaling    (integrate.cpp)
//   build_cell_grid        counting sort of grains into cells, and      (broad_phase.cpp)
//                          beside it their wall-search blocks           (walls.cpp)
//   find_particle_contacts grain pairs within the margin, canonical     (contacts.cpp)
//   find_wall_contacts     grains against each wall part                (walls.cpp)
//   find_shape_contacts    shaped grains' surfaces (their bounding-     (shapes/shape_contacts.cpp)
//                          sphere contacts taken out of the list)
//   match_warm_starts      each contact's impulses from the last step   (warm_starts.cpp)
//   partition_contacts     slabs of contacts for parallel Gauss-Seidel  (partition.cpp)
//   solve_velocities       warm start, relax sweeps, restitution        (velocity_solver.cpp)
//   solve_shape_velocities the same for shaped contacts, serially      (shapes/shape_contacts.cpp)
//   integrate_positions    x' = x + v dt                                (integrate.cpp)
//   solve_positions        overlap projection, velocities untouched     (position_solver.cpp)
//   solve_shape_positions  the same for shaped contacts                 (shapes/shape_contacts.cpp)
//   accumulate_wall_loads  force and moment grains put on each wall     (walls.cpp)
//   add_shape_wall_loads   and those of shaped grains' contacts         (shapes/shape_contacts.cpp)
//   check_state            refuse non-finite or escaped grains          (checks.cpp)
//   commit_step            the new state in spatial order, warm starts  (commit.cpp)
//   remove_leaving_grains  grains in an outlet, or escaped, removed     (outlets.cpp)
//
// Contacts are found once per step, on the start-of-step positions, with a speculative
// margin that covers the step's motion; the sweeps then re-use them. dt == 0 is a
// relaxation step: the same contacts and position pass, no velocity change, no time.
// Every stage before commit_step works in the scratch, so a stage that throws (or
// check_state refusing the result) leaves the state and the results as they were; the
// removal after the commit only takes grains out of the committed state. (A rank of a
// distributed simulation may hold other grains than before a refused step, and the same
// global state: distributed/decompose.cpp.)
// Each stage's wall-clock time is accumulated in stats (Simulation.stage_times()).
#include <chrono>
#include <cmath>
#include <string>

#include "stages.h"

namespace peclet::dem {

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

void run_stages(Simulation& sim, const StepContext& ctx) {
  StageTimer timer{sim.stats};
  resolve_materials(sim, ctx);
  // a rank of a distributed simulation first takes this step's grains: its own, by the
  // cells every rank agreed on, and the ghosts above them (distributed/decompose.cpp;
  // timed with the broad phase, whose grid it cuts)
  if (sim.dist) {
    distribute_grains(sim, ctx);
    timer.lap(kStageBroadPhase);
  }
  predict_velocities(sim, ctx);
  timer.lap(kStagePredict);
  build_cell_grid(sim, ctx);
  timer.lap(kStageBroadPhase);
  find_particle_contacts(sim, ctx);
  timer.lap(kStageParticleContacts);
  find_wall_contacts(sim, ctx);
  find_shape_contacts(sim, ctx);
  timer.lap(kStageWallContacts);
  match_warm_starts(sim, ctx);
  timer.lap(kStageWarmStartMatch);
  partition_contacts(sim, ctx);
  timer.lap(kStagePartition);
  solve_velocities(sim, ctx);
  solve_shape_velocities(sim, ctx);
  timer.lap(kStageVelocitySolve);
  integrate_positions(sim, ctx);
  timer.lap(kStageIntegrate);
  solve_positions(sim, ctx);
  solve_shape_positions(sim, ctx);
  timer.lap(kStagePositionSolve);
  accumulate_wall_loads(sim, ctx);
  add_shape_wall_loads(sim, ctx);
  timer.lap(kStageWallLoads);
  check_state(sim, ctx);
  commit_step(sim, ctx);
  timer.lap(kStageCheck);
  remove_leaving_grains(sim, ctx);
  timer.lap(kStageOutlets);
}

}  // namespace

void Simulation::step(float step_dt) {
  if (!(step_dt >= 0.0f) || !std::isfinite(step_dt))
    throw InputError("dt must be a finite number >= 0, got " + std::to_string(step_dt));
  const StepContext ctx{step_dt, step_dt > 0.0f, 2.0f * step_dt * length(model.gravity)};
  contacts_committed = false;  // the scratch is about to hold this step's, committed or not
  // the stages' kernels run on the simulation's crew (core/parallel.h)
  with_crew(own_crew(), [&] {
    try {
      run_stages(*this, ctx);
    } catch (const std::exception& e) {
      // a rank of a distributed simulation raises a StepError only where every rank does
      // (distributed/agreement.cpp); anything else has this rank alone
      if (dist && !dynamic_cast<const StepError*>(&e)) abort_ranks(*this, e.what());
      if (dist) drop_ghosts(*this);  // its own grains are the state it had, only moved between ranks
      throw;
    }
  });
}

}  // namespace peclet::dem
