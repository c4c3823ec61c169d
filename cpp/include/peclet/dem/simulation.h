// SPDX-License-Identifier: MIT
// The simulation: model (settings, walls), state (grains) and per-step scratch.
//
// Data layout. The grain state (positions, velocities, spins, orientations, masses,
// scales) lives in flat arrays in *storage order*, which is spatial: every step ends by
// permuting the grains into that step's cell order (commit_step), so grains that touch
// are close in memory and every stage after the cell sort reads memory nearly in order.
// ids[i] is the user's index of stored grain i; the bindings translate at the boundary,
// so users only ever see their own order. The velocity solver's whole view of a grain is
// packed into one 32-byte BodyState (velocity, inverse mass, angular velocity, inverse
// inertia): a contact touches two grains, and one cache line per grain beats six
// scattered arrays. The position solver reads 16-byte (x, radius) records for the same
// reason. Both are per-step copies, which is also what makes a step transactional:
// nothing is written to the state until check_state() has accepted the result.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "peclet/core/parallel.h"
#include "peclet/core/vec3.h"
#include "peclet/geom/csg.h"

namespace peclet::dem {

// A step that would corrupt the state (grains leaving the domain, non-finite values).
// The state is left as it was before the step. Becomes peclet.dem.StepError in Python.
struct StepError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Bad settings or arguments: ValueError in Python.
struct InputError : std::invalid_argument {
  using std::invalid_argument::invalid_argument;
};

struct Material {
  float restitution = 0.0f;             // Newton normal restitution e in [0, 1]
  float tangential_restitution = 0.0f;  // Walton beta in [0, 1]: colliding contacts only
  float friction = 0.0f;                // Coulomb mu >= 0
  float rolling_friction = 0.0f;        // rolling resistance mu_r >= 0 (dimensionless)
};

// One independent constraint of a wall: a subtree whose value, times `sign`, is a wall
// SDF (positive where grains live). See walls.cpp for why walls are split.
struct WallPart {
  geom::CsgProgram program;
  float sign = 1.0f;
  std::int32_t wall = 0;
  std::int64_t node = 0;  // the node of the wall's tree the part is rooted at
  bool cull_by_box = false;  // solid, exact and bounded: its box distance bounds its value
  std::uint64_t placement = 0;  // new whenever the part is made or moved: keys values cached of it
};

struct Wall {
  std::vector<std::int32_t> node_ints;  // as given, kept for checkpoints
  std::vector<float> node_reals;
  std::int64_t root = 0;
  bool invert = false;
  float restitution = 0.0f;
  float friction = 0.0f;
  Vec3 translation;
  Quat rotation;
  Vec3 lin_vel, ang_vel, center;
  geom::CsgProgram full;  // the whole tree: what wall_sdf_at evaluates
  std::int32_t first_part = 0, num_parts = 0;
  std::array<double, 3> force{};   // what grains exerted on the wall over the last step
  std::array<double, 3> moment{};  // its moment about the world origin
};

// Splits a wall into independent constraints (walls.cpp).
std::vector<WallPart> split_wall(const Wall& wall, std::int32_t id);

struct alignas(16) BodyState {  // 32 bytes: the velocity solver's view of one grain
  Vec3 v;
  float inv_mass;
  Vec3 w;
  float inv_inertia;
};

struct alignas(16) PointRadius {  // 16 bytes: the position solver's view
  Vec3 x;
  float radius;
};

// Narrow-phase output, in canonical order (contacts.cpp, walls.cpp). b >= 0: a grain
// pair; b < 0: grain a against wall part -(1 + b).
// Eight 4-byte fields, 16-byte aligned: the row build reads eight of them as one 8x8
// transpose (velocity_solver.cpp).
struct alignas(16) ContactPoint {
  std::int32_t a, b;
  Vec3 n;       // unit normal, pointing from b (or the wall) to a
  float gap;    // surface separation at detection (negative = overlap)
  float ra, rb; // centre-to-contact distances along -n (a) and +n (b; 0 for walls)
};
static_assert(sizeof(ContactPoint) == 32, "a contact is eight 4-byte fields");

// The velocity solver's rows, kLanes to a block in structure-of-arrays form: lane l of
// every field is row l of the block. The rows of one block share no grain
// (partition.cpp), so a block is solved as kLanes independent rows at once on SIMD lanes
// (velocity_solver.cpp). Blocks are stored in sweep order, so a sweep streams through
// memory. A wall contact's b is a virtual body of its own (index >= number of grains)
// that carries the wall's surface velocity and zero inverse mass, so grain-wall and
// grain-grain rows run the same code; a padding lane has a = b = a dummy body of zero
// inverse mass and solves to nothing.
constexpr int kLanes = 8;

struct alignas(32) RowBlock {
  std::int32_t a[kLanes], b[kLanes];
  float nx[kLanes], ny[kLanes], nz[kLanes];  // unit normal, from b to a
  float ra[kLanes], rb[kLanes];              // centre-to-contact distances (rb = 0 for walls)
  float ltx[kLanes], lty[kLanes], ltz[kLanes];  // accumulated tangential impulse
  float mass_n[kLanes], mass_t[kLanes];      // effective masses, normal and tangential
  float bias[kLanes];                        // lowest allowed relative normal velocity
  float vn0[kLanes];                         // relative normal velocity before the solve
  float lambda_n[kLanes];                    // accumulated normal impulse
  float mu[kLanes];                          // Coulomb friction coefficient
};

// What only the restitution sweeps read, in the same blocks.
struct alignas(32) ImpactBlock {
  float e[kLanes];                            // Newton restitution
  float vtx[kLanes], vty[kLanes], vtz[kLanes];  // tangential relative velocity before the solve
};

// Per row, in sweep order, only with rolling resistance (mu_r > 0): 16 bytes a row that a
// simulation without it does not keep.
struct RowRolling {
  float mass_r;  // effective mass of rolling resistance
  Vec3 lambda_r;
};

// The position pass's rows, in the same blocks as the velocity rows. A pair keeps
// |x_a - x_b| >= plane = r_a + r_b; a wall contact keeps n . x_a >= plane, and its b (like
// a padding lane's a and b) is a dummy position slot past the grains.
struct alignas(32) PositionBlock {
  std::int32_t a[kLanes], b[kLanes];
  float nx[kLanes], ny[kLanes], nz[kLanes];
  float plane[kLanes];
  float wa[kLanes], wb[kLanes];  // inverse masses
  float pair[kLanes];            // 1 for a grain pair, 0 for a wall contact or padding
};

// The pair search's filter output (contacts.cpp): consecutive candidate slots from
// `first`, bit l of `mask` set where slot first + l is within reach.
struct PartnerGroup {
  std::int32_t first;
  std::uint32_t mask;
};

// Of one grain, the latest block of the row packing named by a stamp that holds it: the
// two in one 64-bit word (grain_mark in step.h).
using GrainMark = std::uint64_t;

// A contact's impulses: last step's, as this step's warm start (zeros if it had none),
// or this step's, at the end of its velocity pass. 16 bytes, so the row build reads a
// block's eight warm starts as one transpose (velocity_solver.cpp).
struct alignas(16) WarmStart {
  float lambda_n;
  Vec3 lambda_t;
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
// j or the wall to i, and the point is i's committed centre less its radius along it.
struct ContactReport {
  std::vector<std::int32_t> i, j, wall;
  std::vector<std::int64_t> node;
  std::vector<Vec3> normal, point, force_t, torque_r;
  std::vector<float> force_n;
};

class Simulation {
 public:
  explicit Simulation(std::int64_t capacity);

  // model
  std::int64_t capacity;
  Vec3 domain_lo{-1e3f, -1e3f, -1e3f}, domain_hi{1e3f, 1e3f, 1e3f};
  bool periodic[3] = {false, false, false};
  Vec3 gravity;
  float base_radius = 1.0f, global_scale = 1.0f;
  Material material;
  int position_iterations = 4, velocity_iterations = 4;
  float dt = 0.0f;  // set_dt: the default for run()
  ThreadPolicy threads;
  // the threads of its steps (core/parallel.h), made by own_crew()
  OwnedCrew crew;
  std::vector<Wall> walls;
  std::vector<WallPart> parts;
  std::uint64_t placements = 0;  // the last WallPart::placement handed out

  // state, in storage order; ids[i] is the user's index of stored grain i
  std::vector<Vec3> x, v, w;
  std::vector<Quat> q;
  std::vector<float> inv_mass, scale;
  std::vector<float> inv_inertia;  // explicit values, or empty: solid spheres of the real radius
  std::vector<std::int32_t> ids;
  double time = 0.0;

  // warm-start memory, CSR by grain (storage indices): an entry per contact of the last
  // step, under one of its grains, oriented for that grain (step.cpp). An entry is its
  // partner (the other grain, or -(1 + part)) and its impulses, in two arrays, so that the
  // match tests a grain's partners as one group (warm_starts.cpp); past the last partner
  // come kWarmGroup that match none.
  static constexpr int kWarmGroup = 8;
  static constexpr std::int32_t kNoPartner = INT32_MIN;
  std::vector<std::int32_t> cache_start;
  std::vector<std::int32_t> cache_partner;
  std::vector<WarmStart> cache_impulse;
  void size_warm_memory(std::size_t entries) {
    cache_partner.resize(entries + kWarmGroup);
    std::fill(cache_partner.end() - kWarmGroup, cache_partner.end(), kNoPartner);
    cache_impulse.resize(entries);
  }
  // each entry's rolling impulse, or empty when all are zero: a step without rolling rows
  // leaves it empty (12 bytes a contact that a simulation without rolling resistance does
  // not write), and so does a checkpoint that holds only zeros
  std::vector<Vec3> cache_rolling;
  Vec3 cached_rolling(std::int32_t entry) const { return cache_rolling.empty() ? Vec3{} : cache_rolling[entry]; }
  float cache_dt = 0.0f;
  void forget_warm_starts();  // empties the memory: grains replaced, wall parts renumbered

  // committed-state diagnostics
  float max_overlap = 0.0f;
  StepStats stats;
  // whether the scratch's contacts and impulses are the last committed step's: set by a
  // step of dt > 0, cleared when a step starts and when grains or wall parts are replaced
  bool contacts_committed = false;
  ContactReport last_contacts() const;  // step.cpp

  // per-step scratch (kept to avoid reallocation)
  struct Scratch {
    std::vector<BodyState> body;
    std::vector<PointRadius> pos;
    std::vector<float> radius;
    // cell grid
    Vec3 grid_lo;
    float cell = 1.0f;
    int dims[3] = {1, 1, 1};
    std::vector<std::int32_t> cell_start, cell_of, sorted;
    std::vector<float> reach;  // per grain: how far its surface may move this step
    std::vector<float> sorted_x, sorted_y, sorted_z, sorted_radius, sorted_reach;  // in slot order
    // contacts in canonical order and the solver rows, in sweep order
    std::vector<ContactPoint> contacts;
    std::int64_t n_particle_contacts = 0;
    // n + 1 entries, the pair list as CSR by slot: slot i's pairs are [pair_first[i],
    // pair_first[i + 1]); set by the pair search, read by commit_step of the same step
    std::vector<std::int32_t> pair_first;
    std::vector<std::int32_t> slab_layer;  // first cell layer (z) of each slab, and the end
    std::vector<std::int32_t> slab_rows;   // row range of each slab, in sweep order (kLanes multiples)
    std::int32_t n_even_slabs = 0;         // sweep order: even slabs, then odd slabs
    std::vector<std::int32_t> contact_row; // the row of each contact, for rolling resistance (row build)
    // each contact's impulses: its warm start (warm_starts.cpp), then, from the end of the
    // velocity pass, this step's (velocity_solver.cpp)
    std::vector<WarmStart> impulse;
    std::vector<std::int32_t> warm_entry;  // each contact's warm-start entry (in cache_partner, cache_impulse, cache_rolling), or -1
    std::vector<RowBlock> blocks;
    std::vector<ImpactBlock> impacts;
    // commit_step's: each grain's new index (which last_contacts reads after the step),
    // its number of wall contacts (by new index), and each wall contact's warm-start entry
    std::vector<std::int32_t> rank, wall_count, wall_entry;
    std::vector<RowRolling> rolling;       // empty without rolling resistance
    std::vector<PositionBlock> pblocks;
    // the restitution sweeps' rows (velocity_solver.cpp): each lane's row, copies of those
    // rows in blocks, and each slab's range; per slab, its colliding rows and their packing
    std::vector<std::int32_t> impact_rows, impact_slab_rows;
    std::vector<RowBlock> impact_blocks;
    std::vector<ImpactBlock> impact_iblocks;
    std::vector<std::vector<std::int32_t>> impact_colliding, impact_packed;
    float margin = 0.0f;  // the largest per-grain reach
    // partition_contacts' working arrays: each slab's contacts in sweep order, its wall contacts
    std::vector<std::int32_t> by_slab, walls_by_slab;
    std::vector<std::pair<std::int32_t, std::int32_t>> slab_grains;  // by_slab's grains, as the packer reads them
    std::vector<GrainMark> grain_marks;  // pack_blocks' (step.h): a grain's latest block
    std::int32_t first_stamp = 0, next_stamp = 0;  // this step's first packing stamp, the next step's
    std::vector<std::vector<std::int32_t>> packed;  // per slab, the canonical contact of each row (-1: padding)
    std::vector<std::vector<ContactPoint>> wall_chunks;  // the wall search's, per fixed chunk of grains
    std::vector<std::vector<PartnerGroup>> pair_groups;  // the pair search's, per chunk (contacts.cpp)
    // the next state's arrays that commit_step cannot write in place (new storage order)
    struct {
      std::vector<Quat> q;
      std::vector<float> inv_mass, scale, inv_inertia;
      std::vector<std::int32_t> ids;
    } next;
    // wall contacts (walls.cpp): per block of grains, the largest cutoff and the parts in reach
    std::vector<float> wall_block_cutoff;
    std::vector<std::uint64_t> wall_block_parts;
    std::vector<std::int64_t> wall_block;  // per grain: its block, or -1 off the grid
    // the blocks' size; the grid (size, corner, dims) on which the cached values were
    // found, and for the first few parts the value at each block centre (a bit per block
    // and part once set), kept while the part does not move
    float block_size = 0.0f;
    float block_values_size = 0.0f;
    Vec3 block_lo;
    std::int64_t block_dims[3] = {0, 0, 0};
    std::vector<float> block_values;
    std::vector<std::uint8_t> block_known;
    std::vector<std::uint64_t> block_placement;  // per cached part: the placement of its values
    std::uint8_t block_kept = 0;                 // the cached parts that may have values set
    std::uint8_t block_still = 0;                // this step's cached parts that have not moved
  } s;

  std::int64_t size() const { return static_cast<std::int64_t>(x.size()); }
  float radius_of(std::int64_t i) const { return base_radius * global_scale * scale[i]; }
  // contacts of the last step that found the impulses of the step before
  std::int64_t warm_started_contacts() const;

  void step(float step_dt);
  // The crew for this simulation's thread count, made or remade as needed (none at one
  // thread or without OpenMP).
  Crew* own_crew();
  void require_capacity(std::int64_t n) const;  // InputError if n grains would not fit
  void resize(std::int64_t n);
  // k more grains (user indices n .. n + k - 1) from user arrays: positions, velocities
  // and spins (3 floats each), scales and inverse masses; every other grain keeps its
  // state and its warm starts, and the last step's contacts stay valid (simulation.cpp)
  void append_grains(std::int64_t k, const float* x3, const float* v3, const float* w3, const float* scales,
                     const float* inv_masses);
  // the grains whose user index i has gone[i] != 0 leave; the others keep their state,
  // their storage order and their warm starts with each other and with the walls, and
  // their user indices close up in order
  void remove_grains(const std::uint8_t* gone);
  std::int32_t add_wall(const std::int32_t* ints, const float* reals, std::int64_t n_nodes,
                        std::int64_t root, bool invert, float restitution, float friction);
  void set_wall_transform(std::int32_t wall, Vec3 t, Quat q);
  float wall_sdf(std::int32_t wall, Vec3 p, geom::EvalScratch& es) const;
};

}  // namespace peclet::dem
