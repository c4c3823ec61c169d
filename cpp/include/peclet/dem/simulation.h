// SPDX-License-Identifier: MIT
// The simulation: a model, a state, and what runs steps on them.
//
// Three types carry the split between what was set, what evolves and what a step
// rebuilds:
//
//   Model    what the user set: domain, gravity, radii, material, sweeps, walls (model.h)
//   State    what evolves: the grains in storage order, the time, the warm-start memory
//            (state.h)
//   Scratch  what a step rebuilds from the two: cell grid, contacts, solver rows (the
//            internal cpp/src/dem/scratch.h; only the stages see it)
//
// A checkpoint is the model and the state (checkpoint.cpp); the scratch is never saved,
// since the next step rebuilds it, and neither are the threads (results are bit-identical
// at every thread count). A Simulation holds the three, the threads that run its steps,
// and what a step reports.
//
// What a step reports is neither model nor state: no step reads it. The rule for it:
// - results (wall loads, largest overlap, the grains removed and the counts of the
//   outlets) describe the last *committed* step: the loads accumulate in the scratch,
//   commit_step publishes them with the overlap it measures, and the removal after it
//   (outlets.cpp) writes the counts, so a refused step leaves them as they were. A
//   checkpoint carries them, so that a loaded simulation reads the same; a rank of a
//   domain decomposition would hold its own share, to be summed (loads, counts) or maxed
//   (overlap) across ranks.
// - stats are the solver's counts and stage times as the stages run (for performance
//   work), and the step counter; the bindings put the counts back after a refused step.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "peclet/core/parallel.h"
#include "peclet/core/vec3.h"
#include "peclet/dem/model.h"
#include "peclet/dem/state.h"

namespace peclet::dem {

// A step that would corrupt the state (grains leaving the domain, non-finite values).
// The state is left as it was before the step. Becomes peclet.dem.StepError in Python,
// whose attributes are these fields, so that a caller acts on them without parsing the
// message (which says the same for a reader).
struct StepError : std::runtime_error {
  // What refused the step: "outside_domain", "non_finite", "wall_nan" or
  // "periodic_axis_too_short".
  std::string reason;
  std::int64_t grain = -1;  // the user index of the first offending grain (-1: none)
  std::int64_t count = 0;   // how many grains offended
  std::int32_t wall = -1;   // the wall involved (-1: none)
  bool has_positions = false;  // whether the two positions below are the grain's
  Vec3 position_before;        // the grain's centre at the start of the step
  Vec3 position_after;         // where the step would have put it

  StepError(const std::string& message, std::string why) : std::runtime_error(message), reason(std::move(why)) {}
};

// Bad settings or arguments: ValueError in Python.
struct InputError : std::invalid_argument {
  using std::invalid_argument::invalid_argument;
};

// What grains exerted on one wall over the last committed step.
struct WallLoad {
  std::array<double, 3> force{};
  std::array<double, 3> moment{};  // about the world origin
};

// Grains removed at the end of steps, by one outlet or for leaving the domain.
struct RemovalCounts {
  std::int64_t number = 0;  // in the last committed step
  double mass = 0.0;        // their mass (a kinematic grain, inverse mass 0, adds none)
  std::int64_t total_number = 0;  // since the outlet was added (the simulation made, for escapes)
  double total_mass = 0.0;
};

// The grains the last committed step removed, by user index in the numbering of that
// step (before the others closed up), ascending: where the step left them.
struct RemovedGrains {
  std::vector<std::int32_t> ids;
  std::vector<std::int32_t> outlet;  // the outlet that took it, -1 for leaving the domain
  std::vector<Vec3> x, v;
  std::vector<float> inv_mass;

  void clear() { ids.clear(), outlet.clear(), x.clear(), v.clear(), inv_mass.clear(); }
};

// Of the last committed step (see the essay).
struct StepResults {
  std::vector<WallLoad> wall_loads;  // per wall
  // with a material table in use (grains or walls of materials of their own), per wall and
  // grain material: wall_material_loads[wall * load_materials + id]; else empty
  std::vector<WallLoad> wall_material_loads;
  std::int32_t load_materials = 0;
  float max_overlap = 0.0f;          // the largest overlap left among its contacts
  std::vector<RemovalCounts> outlet_counts;  // per outlet
  RemovalCounts escape_counts;               // grains removed for leaving the domain
  RemovedGrains removed;
};

enum Stage : int {
  kStagePredict,
  kStageBroadPhase,
  kStageParticleContacts,
  kStageWallContacts,
  kStageWarmStartMatch,
  kStagePartition,
  kStageVelocitySolve,
  kStageIntegrate,
  kStagePositionSolve,
  kStageWallLoads,
  kStageCheck,
  kStageOutlets,
  kStageCount
};
const char* stage_name(int stage);

struct StepStats {
  double seconds[kStageCount] = {};  // accumulated wall-clock time per stage
  std::int64_t steps = 0;
  std::int64_t particle_contacts = 0;  // of the last step
  std::int64_t wall_contacts = 0;
  std::int32_t slabs = 0;
  std::int64_t rows = 0;  // solver rows of the last step: contacts plus padding lanes
  std::int32_t relax_sweeps = 0, restitution_sweeps = 0;  // run in the last step (early exit)
};

// The contacts of the last committed step that carried an impulse (Simulation.get_contacts),
// in user indices: grain i against grain j or wall `wall` (the other is -1), and for a wall
// the node of its tree that the touched part is rooted at (walls.cpp splits walls; -1 for
// a pair).
// Forces and the rolling torque act on i (j feels their opposite); the normal points from
// j or the wall to i, and the point is i's committed centre less its radius along it. A
// contact that a cohesive bond holds (materials.h) is reported, and marked bonded, even
// when it carried no impulse.
struct ContactReport {
  // a wall row's grain's storage index at the step's start (the wall rows' order), -1 for a pair
  std::vector<std::int32_t> order;
  std::vector<std::int32_t> i, j, wall;
  std::vector<std::int64_t> node;
  std::vector<Vec3> normal, point, force_t, torque_r;
  std::vector<float> force_n;
  std::vector<std::uint8_t> bonded;
};

struct Scratch;      // cpp/src/dem/scratch.h
struct Distributed;  // cpp/src/dem/distributed/distributed.h

class Simulation {
 public:
  explicit Simulation(std::int64_t capacity);
  ~Simulation();

  Model model;
  State state;
  StepResults results;
  StepStats stats;
  ThreadPolicy threads;
  OwnedCrew crew;  // the threads of its steps (core/parallel.h), made by own_crew()
  // whether the scratch's contacts and impulses are the last committed step's: set by a
  // step of dt > 0, cleared when a step starts and when grains or wall parts are replaced
  bool contacts_committed = false;
  // this rank's part of a simulation spread over several processes, or null: one process
  // (cpp/src/dem/distributed/; made by attach_transport)
  std::unique_ptr<Distributed> dist;

  Scratch& scratch() { return *scratch_; }
  const Scratch& scratch() const { return *scratch_; }

  std::int64_t size() const { return state.size(); }
  float radius_of(std::int64_t i) const { return model.radius(state.scale[i]); }

  void step(float step_dt);  // step.cpp
  // The crew for this simulation's thread count, made or remade as needed (none at one
  // thread or without OpenMP).
  Crew* own_crew();

  // Of the last step (the scratch): contacts that found the impulses of the step before,
  // the largest reach of a grain's surface, the broad phase's cell size.
  std::int64_t warm_started_contacts() const;
  float contact_margin() const;
  float cell_size() const;
  ContactReport last_contacts() const;  // commit.cpp

  void require_capacity(std::int64_t n) const;  // InputError if n grains would not fit
  void resize(std::int64_t n);
  // k more grains (user indices n .. n + k - 1) from user arrays: positions, velocities
  // and spins (3 floats each), scales, inverse masses, material ids (null: material 0)
  // and shape ids (null: spheres); every other grain keeps its state and its warm starts,
  // and the last step's contacts stay valid (simulation.cpp)
  void append_grains(std::int64_t k, const float* x3, const float* v3, const float* w3, const float* scales,
                     const float* inv_masses, const std::uint8_t* materials, const std::int32_t* shapes = nullptr);
  // The grains' material ids, from a user array (n ids, defined ones); all 0 keeps none.
  void set_materials(const std::uint8_t* user_ids);
  // Registers a grain shape (shape.h) and returns its id (1, 2, ...).
  std::int32_t add_shape(ShapeSpec spec);
  // Gives grain i (storage index) shape `id`, keeping the orientation of its tree frame.
  void set_shape(std::int64_t i, std::int32_t id);
  std::int32_t shape_of(std::int64_t i) const { return state.shape.empty() ? 0 : state.shape[static_cast<size_t>(i)]; }
  // the grains whose user index i has gone[i] != 0 leave; the others keep their state,
  // their storage order and their warm starts with each other and with the walls, and
  // their user indices close up in order. Returns each stored grain's new storage index
  // (-1: removed).
  std::vector<std::int32_t> remove_grains(const std::uint8_t* gone);
  void forget_warm_starts();  // empties the memory: grains replaced, wall parts renumbered
  // Model::add_wall, with a load of its own and the warm starts forgotten (the wall part
  // keys are renumbered).
  std::int32_t add_wall(const std::int32_t* ints, const float* reals, std::int64_t n_nodes, std::int64_t root,
                        bool invert, float restitution, float friction);
  // A tombstone: the wall makes no more contacts and carries no load, its id and its
  // parts' keep their numbers (model.h).
  void remove_wall(std::int32_t wall);
  // Model::add_outlet, with counts of its own (outlets.cpp).
  std::int32_t add_outlet(const std::int32_t* ints, const float* reals, std::int64_t n_nodes, std::int64_t root);
  void remove_outlet(std::int32_t outlet);

 private:
  std::unique_ptr<Scratch> scratch_;
};

}  // namespace peclet::dem
