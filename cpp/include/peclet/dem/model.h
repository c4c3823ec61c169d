// SPDX-License-Identifier: MIT
// The model: what the user set, which every step reads and no step writes.
//
// The domain and its periodic axes, gravity, the grains' radius scales, the material and
// the table of pair materials (materials.h), the thermostat, the solver's sweep counts,
// the default time step, the walls (their trees, poses, surface velocities and
// materials) and the grain shapes (shape.h). A new setting of the physics (a contact
// model's parameters) is a field here, set through the bindings and written by the
// checkpoint's model sections (checkpoint.cpp).
//
// Derived data is kept beside what it is derived from, and rebuilt from it, never
// stored on its own: a shape keeps its spec and what make_grain_shape derives from it; a
// wall keeps its tree as given (node_ints, node_reals, root, invert) and, compiled from
// it, the whole tree (`full`, what wall_sdf evaluates) and its parts (what the narrow
// phase evaluates, walls.cpp). Compilation is deterministic and a
// pose is absolute, so add_wall() and set_wall_transform() on the stored tree and pose
// rebuild exactly the same programs; that is how a checkpoint restores them.
//
// A step never writes the model. What a step finds out about the walls (the loads the
// grains put on them) and about the outlets (the grains they took) is a result of the
// step and lives with the step's results (simulation.h).
//
// Ids are stable. A wall or an outlet that is removed stays in its vector as a tombstone
// (`removed`): later ids keep their numbers, a wall's parts keep theirs (the warm-start
// memory keys wall contacts by part), and a checkpoint writes the tombstone in its place.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "peclet/core/vec3.h"
#include "peclet/dem/materials.h"
#include "peclet/dem/shape.h"
#include "peclet/geom/csg.h"

namespace peclet::dem {

// The global material: every pair of the table that set_pair_material has not given
// takes its restitution, friction and rolling friction (materials.h).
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
  std::vector<std::int32_t> node_ints;  // as given: kNodeInts per node (geom/csg.h)
  std::vector<float> node_reals;        // kNodeReals per node
  std::int64_t root = 0;
  bool invert = false;
  float restitution = 0.0f;
  float friction = 0.0f;
  std::int32_t material = -1;  // a material id: its contacts take the pair table's values, not these two
  Vec3 translation;
  Quat rotation;
  Vec3 lin_vel, ang_vel, center;  // the surface velocity lin + ang x (p - center)
  geom::CsgProgram full;  // the whole tree, placed: what wall_sdf evaluates
  std::int32_t first_part = 0, num_parts = 0;  // its parts in Model::parts
  bool enabled = true;   // a disabled wall makes no contacts, so it carries no load
  bool removed = false;  // a tombstone: never enabled again, its settings refused
};

// An outlet: a region whose solid takes every grain whose centre a step leaves inside it
// (outlets.cpp). Its tree is kept as given, like a wall's, and compiled beside it.
struct Outlet {
  std::vector<std::int32_t> node_ints;
  std::vector<float> node_reals;
  std::int64_t root = 0;
  geom::CsgProgram program;
  bool removed = false;  // a tombstone: takes no grains, keeps its id and its totals
};

// What a step does with a grain that it moves outside the domain on a non-periodic axis.
enum class EscapePolicy : std::uint8_t {
  kRefuse,  // StepError, the state as it was (the default)
  kRemove,  // the grain is removed at the end of the step and counted (outlets.cpp)
};

// Splits a wall into independent constraints (walls.cpp).
std::vector<WallPart> split_wall(const Wall& wall, std::int32_t id);

struct Model {
  explicit Model(std::int64_t capacity) : capacity(capacity) {}

  std::int64_t capacity;  // the most grains the simulation may hold
  Vec3 domain_lo{-1e3f, -1e3f, -1e3f}, domain_hi{1e3f, 1e3f, 1e3f};
  bool periodic[3] = {false, false, false};
  Vec3 gravity;
  float base_radius = 1.0f, global_scale = 1.0f;  // a grain's radius: base_radius * global_scale * its scale
  Material material;
  MaterialTable materials;
  Thermostat thermostat;
  int position_iterations = 4, velocity_iterations = 4;  // sweeps of the two passes
  float dt = 0.0f;  // set_dt: the default for run()
  std::vector<Wall> walls;
  std::vector<WallPart> parts;   // every wall's parts, wall after wall
  std::uint64_t placements = 0;  // the last WallPart::placement handed out
  std::vector<Outlet> outlets;
  EscapePolicy on_escape = EscapePolicy::kRefuse;
  // the registered grain shapes: shape id k >= 1 is shapes[k - 1]; id 0 is the sphere
  std::vector<GrainShape> shapes;

  float radius(float scale) const { return base_radius * global_scale * scale; }
  const GrainShape& shape(std::int32_t id) const { return shapes[static_cast<size_t>(id - 1)]; }

  // A wall from the user's node arrays (kNodeInts and kNodeReals per node), compiled and
  // split into parts; returns its index. Throws geom::GeomError for a malformed tree.
  std::int32_t add_wall(const std::int32_t* ints, const float* reals, std::int64_t n_nodes, std::int64_t root,
                        bool invert, float restitution, float friction);
  // Places the wall and its parts at pose (t, q), and gives its parts new placements.
  void set_wall_transform(std::int32_t wall, Vec3 t, Quat q);
  // The wall's SDF at p (positive where grains live), from the whole tree.
  float wall_sdf(std::int32_t wall, Vec3 p, geom::EvalScratch& es) const;
  // Whether part p's wall makes contacts this step (enabled, not removed).
  bool part_active(std::size_t p) const { return walls[static_cast<std::size_t>(parts[p].wall)].enabled; }
  // Whether part p's surface moves (a surface velocity set): its contacts reach by the
  // grain's speed relative to it (walls.cpp).
  bool part_moving(std::size_t p) const {
    const Wall& w = walls[static_cast<std::size_t>(parts[p].wall)];
    return dot(w.lin_vel, w.lin_vel) != 0.0f || dot(w.ang_vel, w.ang_vel) != 0.0f;
  }

  // An outlet from a tree (kNodeInts and kNodeReals per node); returns its id. Throws
  // geom::GeomError for a malformed tree.
  std::int32_t add_outlet(const std::int32_t* ints, const float* reals, std::int64_t n_nodes, std::int64_t root);
  // The outlets that take grains (not removed).
  bool any_outlet() const;
  // The lowest id of an outlet whose solid holds p, or -1.
  std::int32_t outlet_at(Vec3 p, geom::EvalScratch& es) const;
};

}  // namespace peclet::dem
