// SPDX-License-Identifier: MIT
// The scratch: what a step rebuilds from the model and the state, grouped by the stage
// that fills it, and the records the stages work on.
//
// A checkpoint leaves it out and the next step rebuilds it: nothing here changes what a
// later step computes. It is kept between steps so that its memory is not reallocated, so
// that the wall search's values of a part that has not moved are not evaluated again
// (they are exact, so keeping them changes no result), and because the last step's
// contacts, their impulses and the commit's renumbering are what get_contacts reports
// (Simulation::last_contacts, while contacts_committed holds).
//
// The solvers' copies. The velocity solver's whole view of a grain is packed into one
// 32-byte BodyState (velocity, inverse mass, angular velocity, inverse inertia): a
// contact touches two grains, and one cache line per grain beats six scattered arrays.
// The position solver reads 16-byte (x, radius) records for the same reason. Both are
// per-step copies of the state, which is also what makes a step transactional: nothing is
// written to the state until check_state() has accepted the result (commit_step).
#pragma once

#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

#include "pack_blocks.h"
#include "peclet/core/vec3.h"
#include "peclet/dem/simulation.h"

namespace peclet::dem {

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

// The floats of a BodyState and of a PointRadius in order, as their transposes give them.
enum BodyField : int {
  kBodyVx,
  kBodyVy,
  kBodyVz,
  kBodyInvMass,
  kBodyWx,
  kBodyWy,
  kBodyWz,
  kBodyInvInertia,
  kBodyFields
};
enum PointField : int { kPointX, kPointY, kPointZ, kPointRadius, kPointFields };
static_assert(sizeof(BodyState) == kBodyFields * sizeof(float), "BodyField follows BodyState");
static_assert(sizeof(PointRadius) == kPointFields * sizeof(float), "PointField follows PointRadius");

// Narrow-phase output, in canonical order (contacts.cpp, walls.cpp). b >= 0: a grain
// pair; b < 0: grain a against wall part -(1 + b).
// Eight 4-byte fields, 16-byte aligned: the row build reads eight of them as one 8x8
// transpose (velocity_solver.cpp), and ContactField names the rows of the result.
struct alignas(16) ContactPoint {
  std::int32_t a, b;
  Vec3 n;       // unit normal, pointing from b (or the wall) to a
  float gap;    // surface separation at detection (negative = overlap)
  float ra, rb; // centre-to-contact distances along -n (a) and +n (b; 0 for walls)
};
static_assert(sizeof(ContactPoint) == 32, "a contact is eight 4-byte fields");

// The fields of a ContactPoint in order: after a transpose of eight contacts, lane l of
// row kContactGap is contact l's gap.
enum ContactField : int {
  kContactA,
  kContactB,
  kContactNx,
  kContactNy,
  kContactNz,
  kContactGap,
  kContactRa,
  kContactRb,
  kContactFields
};
static_assert(offsetof(ContactPoint, rb) == kContactRb * sizeof(float), "ContactField follows ContactPoint");

// The fields of a WarmStart in order, as its transpose gives them.
enum WarmStartField : int { kWarmLambdaN, kWarmLambdaTx, kWarmLambdaTy, kWarmLambdaTz, kWarmStartFields };
static_assert(sizeof(WarmStart) == kWarmStartFields * sizeof(float), "WarmStartField follows WarmStart");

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

// A cohesive contact's bounds, in the same blocks, only in a simulation with cohesion
// (cohesion.h): 64 bytes a block that a simulation without it does not keep.
struct alignas(32) CohesionBlock {
  float lo[kLanes];   // the lowest normal impulse: -F dt while bonded, else 0
  float adh[kLanes];  // what the bond adds to the load of the friction cones: F dt while touching, else 0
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

// A contact of a shaped grain (shapes/shape_contacts.cpp): a point of one body's surface
// against the other's SDF. b >= 0: a grain; b < 0: wall part -(1 + b). The lever arms are
// full vectors (a shape's contact point is not along the normal from its centre).
struct ShapeContact {
  std::int32_t a, b;
  Vec3 n;      // unit normal, pointing from b (or the wall) to a
  Vec3 ra, rb; // the contact point less a's centre, and less b's (a wall's: the point itself)
  float gap;   // surface separation at detection (negative = overlap)
};

// The shaped contacts' rows, solved serially (shapes/shape_contacts.cpp).
struct ShapeRow {
  Vec3 vb;            // a wall's surface velocity at the point (zero for a pair)
  float mass_n, bias, vn0, lambda_n, mu, e;
  Vec3 lambda_t;
};

// The pair search's filter output (contacts.cpp): consecutive candidate slots from
// `first`, bit l of `mask` set where slot first + l is within reach.
struct PartnerGroup {
  std::int32_t first;
  std::uint32_t mask;
};

struct Scratch {
  // This step's materials (materials.cpp): the pair table as the row build reads it.
  struct Materials {
    bool table = false;     // grains or walls of materials of their own: each row looks its pair up
    bool cohesive = false;  // a pair of the table has cohesion
    bool rolling = false;   // a pair of the table has rolling resistance
    int count = 1;          // material ids
    // every pair resolved (count^2, symmetric) with the table, else the one pair (0, 0)
    std::vector<PairMaterial> pairs;
    // per material, with cohesion: how far beyond its surface a grain of it must find its
    // partners for every bond it may hold to be a contact (contacts.cpp, walls.cpp)
    std::vector<float> reach;
  } materials;

  // The solvers' copies of the grains by storage index (predict_velocities), moved by the
  // passes and written to the state by commit_step. The row build appends to body a
  // virtual body per wall contact and a dummy per slab, and to pos a dummy slot per slab.
  struct Grains {
    std::vector<BodyState> body;
    std::vector<PointRadius> pos;
    std::vector<float> radius;
  } grains;

  // The broad phase's cell grid (broad_phase.cpp).
  struct Grid {
    Vec3 lo;
    float cell = 1.0f;
    int dims[3] = {1, 1, 1};
    // the axes the pair search wraps (the model's; a rank's window of a distributed grid
    // does not wrap z, its ghost layer is the next one), and whether it searches half of a
    // grain's neighbourhood (contacts.cpp; decided on the whole grid)
    bool periodic[3] = {false, false, false};
    bool half = true;
    std::vector<std::int32_t> cell_start, cell_of, sorted;  // sorted[slot] = grain, in cell order
    std::vector<float> reach;  // per grain: how far its surface may move this step
    float margin = 0.0f;       // the largest reach
    std::vector<float> sorted_x, sorted_y, sorted_z, sorted_radius, sorted_reach;  // in slot order
  } grid;

  // The narrow phase's contacts in canonical order, grain pairs first (contacts.cpp,
  // walls.cpp), and their impulses (warm_starts.cpp, velocity_solver.cpp).
  struct Contacts {
    std::vector<ContactPoint> list;
    std::int64_t n_pairs = 0;
    // n + 1 entries, the pair list as CSR by slot: slot i's pairs are [pair_first[i],
    // pair_first[i + 1]); set by the pair search, read by commit_step of the same step
    std::vector<std::int32_t> pair_first;
    std::vector<std::vector<PartnerGroup>> pair_groups;  // the pair search's, per chunk of slots
    std::vector<std::vector<ContactPoint>> wall_chunks;  // the wall search's, per chunk of grains
    // each contact's impulses: its warm start (warm_starts.cpp), then, from the end of the
    // velocity pass, this step's (velocity_solver.cpp)
    std::vector<WarmStart> impulse;
    std::vector<std::int32_t> warm_entry;  // each contact's entry in the warm-start memory, or -1
    std::vector<std::uint8_t> bond;        // with cohesion, each contact's Bond (cohesion.h)
  } contacts;

  // The wall search's blocks of grains (walls.cpp): per block the largest cutoff and the
  // parts in reach, and for the first few parts the value at each block centre, kept
  // while the part does not move.
  struct WallBlocks {
    float size = 0.0f;                  // the blocks' edge
    std::vector<std::int64_t> of_grain;  // per grain: its block, or -1 off the grid
    std::vector<float> cutoff;         // per block: its grains' largest radius + reach
    std::vector<float> cutoff_moving;  // per block: the same against a moving part, 2 r at most
    std::vector<std::uint64_t> parts;  // a bit per block-culled part
    // the grid (size, corner, dims) on which the kept values were found, the values (a
    // bit per block and part once set), and per kept part the placement of its values
    float values_size = 0.0f;
    Vec3 values_lo;
    std::int64_t values_dims[3] = {0, 0, 0};
    std::vector<float> values;
    std::vector<std::uint8_t> known;
    std::vector<std::uint64_t> placement;
    std::uint8_t kept = 0;   // the kept parts that may have values set
    std::uint8_t still = 0;  // this step's kept parts that have not moved
  } wall_blocks;

  // The partition into slabs and each slab's packing into blocks (partition.cpp).
  struct Partition {
    std::vector<std::int32_t> slab_layer;  // first cell layer (z) of each slab, and the end
    std::vector<std::int32_t> slab_rows;   // row range of each slab, in sweep order (kLanes multiples)
    std::int32_t n_even_slabs = 0;         // sweep order: even slabs, then odd slabs
    // 1 when the first slab is odd in the whole grid (a rank of a distributed simulation):
    // even and odd are the slabs' parities there, which is what the two phases share
    std::int32_t parity_shift = 0;
    // each slab's contacts in sweep order, its wall contacts, and by_slab's grains as the
    // packer reads them
    std::vector<std::int32_t> by_slab, walls_by_slab;
    std::vector<std::int64_t> slab_walls;  // each slab's range of walls_by_slab, and the end
    std::vector<std::pair<std::int32_t, std::int32_t>> slab_grains;
    std::vector<GrainMark> grain_marks;            // pack_blocks': a grain's latest block
    std::int32_t first_stamp = 0, next_stamp = 0;  // this step's first packing stamp, the next step's
    std::vector<std::vector<std::int32_t>> packed;  // per slab, the canonical contact of each row (-1: padding)
  } partition;

  // The velocity and position passes' rows, in sweep order (velocity_solver.cpp).
  struct Rows {
    std::vector<RowBlock> blocks;
    std::vector<ImpactBlock> impacts;
    std::vector<RowRolling> rolling;       // empty without rolling resistance
    std::vector<float> rolling_mu;         // per row, with rolling resistance and a table: its mu_r
    std::vector<CohesionBlock> cohesion;   // empty without cohesion
    std::vector<PositionBlock> positions;
    std::vector<std::int32_t> contact_row;  // the row of each contact, for rolling resistance
  } rows;

  // The restitution sweeps' rows (velocity_solver.cpp): each lane's row, copies of those
  // rows in blocks, and each slab's range; per slab, its colliding rows and their packing.
  struct Restitution {
    std::vector<std::int32_t> rows, slab_rows;
    std::vector<RowBlock> blocks;
    std::vector<ImpactBlock> impacts;
    std::vector<CohesionBlock> cohesion;  // empty without cohesion
    std::vector<std::vector<std::int32_t>> colliding, packed;
  } restitution;

  // Shaped grains (shapes/shape_contacts.cpp): the bounding-sphere contacts the pair and
  // wall searches found for them, moved out of the contact list; the contacts of their
  // surfaces, each candidate's first contact (CSR) and the rows; each grain's world inverse
  // inertia. Empty while no grain has a shape.
  struct Shapes {
    std::vector<ContactPoint> candidates;
    std::vector<std::vector<ShapeContact>> chunks;
    std::vector<ShapeContact> list;
    std::vector<ShapeRow> rows;
    std::vector<Mat3> inv_inertia;
  } shapes;

  // accumulate_wall_loads': per slab the force and moment summed over the slab's wall
  // contacts, per wall (and with a table, per wall and material of the grains), and their
  // sums in slab order, which commit_step publishes
  std::vector<double> wall_load_slabs;
  std::vector<WallLoad> wall_loads, wall_material_loads;

  // What remove_leaving_grains reads (outlets.cpp): how many grains check_state let leave
  // the domain (to be removed, or taken by an outlet that reaches past it), and per block
  // of grains the storage indices it removes and what took them.
  struct Removal {
    std::int64_t escaped = 0;
    std::vector<std::vector<std::pair<std::int32_t, std::int32_t>>> found;
  } removal;

  // commit_step's (commit.cpp): each grain's new index (which last_contacts reads after the
  // step), its number of wall contacts (by new index), each wall contact's warm-start
  // entry, and the next state's arrays that cannot be written in place (new storage order).
  struct Commit {
    std::vector<std::int32_t> rank, wall_count, wall_entry;
    std::vector<Quat> q;
    std::vector<float> inv_mass, scale, inv_inertia;
    std::vector<std::int32_t> shape, ids;
    std::vector<std::uint8_t> material;
  } commit;
};

}  // namespace peclet::dem
