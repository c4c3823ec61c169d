// SPDX-License-Identifier: MIT
// The stages of one step, each a verb_noun function in its own file; step.cpp lists them
// in order and runs them. A stage reads the model and the state, and works in the scratch
// (scratch.h); only commit_step writes the state and the step's results.
#pragma once

#include <cstdint>
#include <vector>

#include "distributed/rank.h"
#include "peclet/dem/simulation.h"
#include "scratch.h"

namespace peclet::dem {

// Slow contacts with gaps below this fraction of the summed radii are resting: the
// velocity pass treats them as touching (velocity_solver.cpp, "Resting gaps"), and a
// cohesive bond forms at them (cohesion.h).
constexpr float kRestingSlop = 0.001f;

struct StepContext {
  float dt;
  bool dynamics;  // false for dt == 0: a relaxation step
  float rest_threshold;  // below this approach speed a contact is resting: no restitution
};

void resolve_materials(Simulation& sim, const StepContext& ctx);       // materials.cpp
void predict_velocities(Simulation& sim, const StepContext& ctx);      // integrate.cpp
void build_cell_grid(Simulation& sim, const StepContext& ctx);         // broad_phase.cpp
void find_particle_contacts(Simulation& sim, const StepContext& ctx);  // contacts.cpp
void find_wall_contacts(Simulation& sim, const StepContext& ctx);      // walls.cpp
void match_warm_starts(Simulation& sim, const StepContext& ctx);       // warm_starts.cpp
void partition_contacts(Simulation& sim, const StepContext& ctx);      // partition.cpp
void solve_velocities(Simulation& sim, const StepContext& ctx);        // velocity_solver.cpp
void integrate_positions(Simulation& sim, const StepContext& ctx);     // integrate.cpp
void solve_positions(Simulation& sim, const StepContext& ctx);         // position_solver.cpp
void accumulate_wall_loads(Simulation& sim, const StepContext& ctx);   // walls.cpp
void check_state(Simulation& sim, const StepContext& ctx);             // checks.cpp
void commit_step(Simulation& sim, const StepContext& ctx);             // commit.cpp
void remove_leaving_grains(Simulation& sim, const StepContext& ctx);   // outlets.cpp

// The shaped grains' parts of the stages above (shapes/shape_contacts.cpp); each returns
// at once when no grain has a shape.
void find_shape_contacts(Simulation& sim, const StepContext& ctx);   // after find_wall_contacts
void solve_shape_velocities(Simulation& sim, const StepContext& ctx);  // after solve_velocities
void solve_shape_positions(Simulation& sim, const StepContext& ctx);   // after solve_positions
void add_shape_wall_loads(Simulation& sim, const StepContext& ctx);    // after accumulate_wall_loads

// Parts of the stages above that another stage runs.
void partition_slabs(Simulation& sim);        // partition.cpp, from build_cell_grid
void bin_wall_blocks(Simulation& sim);        // walls.cpp, from build_cell_grid
float measure_overlap(const Simulation& sim);  // position_solver.cpp, from commit_step
// thermostat.cpp, from predict_velocities: the factor and mean velocity of this step's
// rescaling of the grains' velocities (factor 1 with the thermostat off)
struct ThermostatScale {
  bool on = false;
  Vec3 mean;
  float factor = 1.0f;
};
ThermostatScale thermostat_scale(const Simulation& sim, const StepContext& ctx);

// The slab cut of a grid of `dims` cells holding n grains, below[z] of them in the layers
// under layer z (partition.cpp; the decomposition cuts the whole grid of a distributed
// simulation with it).
void cut_slabs(const Model& model, const int (&dims)[3], std::int64_t n, const std::int64_t* below,
               std::vector<std::int32_t>& slab_layer);

// The StepErrors of a refused step, raised where a check finds the refusal or, in a
// distributed simulation, where the ranks agree on it (checks.cpp, walls.cpp): the first
// offending grain (user index, -1: none), how many offended, and where the grain was
// before the step and would be after it (GrainRefusal, distributed/rank.h).
[[noreturn]] void refuse_non_finite(const GrainRefusal& r);
[[noreturn]] void refuse_escape(const GrainRefusal& r);
[[noreturn]] void refuse_wall_nan(std::int32_t wall, std::int64_t user_index);

// The wall loads' sums per slab (kLoadSums per slab and wall: the force, then the moment
// about the origin; with a material table then kLoadSums per wall and grain material),
// added slab after slab into loads and material_loads (walls.cpp).
constexpr size_t kLoadSums = 6;
void add_wall_loads(const double* slab_sums, std::int64_t n_slabs, std::vector<WallLoad>& loads,
                    std::vector<WallLoad>& material_loads);

// The grains this step works for: all of them in one process; a rank of a distributed
// simulation also holds ghosts, stored after its own grains, which it only reads and
// hands back (distributed/decompose.cpp).
inline std::int64_t owned_grains(const Simulation& sim) { return sim.dist ? sim.dist->layout.owned : sim.size(); }

// Whether last step's impulses warm-start this step: a dynamic step after a dynamic step
// whose memory is in this numbering (match_warm_starts fills the contacts' impulses with
// warm starts then, and only then).
inline bool warm_starts_apply(const Simulation& sim, const StepContext& ctx) {
  const WarmStartMemory& warm = sim.state.warm;
  return ctx.dynamics && warm.dt > 0.0f && warm.start.size() == static_cast<size_t>(sim.size()) + 1;
}

// The rolling-resistance impulse of contact k (zero when the step keeps no rolling rows).
inline Vec3 rolling_impulse(const Scratch& s, std::int64_t k) {
  return s.rows.rolling.empty() ? Vec3{} : s.rows.rolling[s.rows.contact_row[k]].lambda_r;
}

// Of two stored grains (-1: none), the one with the lower user index (i on a tie): errors
// name the lowest user index involved, whatever the (spatial) storage order.
inline std::int64_t lowest_user_index(const Simulation& sim, std::int64_t i, std::int64_t j) {
  return j >= 0 && (i < 0 || sim.state.ids[j] < sim.state.ids[i]) ? j : i;
}

}  // namespace peclet::dem
