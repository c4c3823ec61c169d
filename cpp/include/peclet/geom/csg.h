// SPDX-License-Identifier: MIT
// CSG trees of analytic primitives, compiled once into a flat program.
//
// The encoding (shared with upstream, so trees stay portable) is 3 int32 per node,
// [kind, left, right], and 16 reals, [p0..p7, tx, ty, tz, qx, qy, qz, qw, scale]. A node's
// frame maps its local point to its parent as x_parent = R(q) (scale x_local) + t; union
// is min, intersection max, difference (left minus right) max(a, -b).
//
// Why a compiled program and not a recursive walk: a recursive evaluator caps the depth
// (upstream gives up at 16 and returns "infinitely far", so a 20-blade impeller built as
// a left-deep union chain silently vanishes) and re-composes transforms on every query.
// compile() instead expands the tree (shared subtrees are duplicated per path, cycles
// refused) into a postfix program over "placed" nodes, each holding its fully composed
// world transform, and records the stack depths the program needs. There is no depth
// limit: the stacks are sized at compile time.
//
// Culling. A contact query only needs the distance where it is below a cutoff (the
// grain radius plus the contact margin). Every exact leaf, and every union of cullable
// children, has a world-space box that contains its solid. Outside that box the distance
// to the box is a lower bound of the SDF (inside it is no bound at all: the SDF is
// negative there), so a subtree whose box is farther than max(cutoff, 0) is skipped and
// reported by that lower bound. The boxes are padded and the bound shrunk by a relative
// 2^-15, so float rounding can never make the bound exceed the value a full evaluation
// computes. The cutoff is threaded through the program: the right child of a union
// only matters below the left child's value, the right child of a difference only below
// minus the left child's value, and an intersection or difference whose left child is
// already at or above the cutoff skips its right child. The cutoff a node sees is kept
// beside the value slot its result will occupy, so it needs no stack of its own. Values
// below the cutoff are bit-identical to a full evaluation (same leaf, same arithmetic);
// values at or above it are only guaranteed to be at or above it. evaluate() with an
// infinite cutoff is the full evaluation, which is what `wall_sdf_at` returns.
//
// The gradient travels with the value through min/max selection, so each query costs
// one pass; it is the analytic gradient of the winning leaf, rotated to the world.
//
// Mesh and grid leaves (mesh_sdf.h) carry their triangles or samples as data records in
// the same arrays, so every reader of a wall's arrays (its parts, checkpoints) keeps them.
// compile() builds each one's search structures once and shares them between the leaves
// that name the same data. A mesh leaf is exact and bounded, so it is culled like a box; it
// also receives the cutoff, which its own bound grid uses to answer far queries early.
#pragma once

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "peclet/core/vec3.h"

namespace peclet::geom {

// Node kinds. 0-9 and 32-34 are upstream's codes; 10-14 are peclet's additions. A grid
// (0) or mesh (13) leaf names a block of data records (14) that carries its samples or
// triangles inside the node arrays (mesh_sdf.h).
enum Kind : std::int32_t {
  kGrid = 0,
  kSphere = 1,
  kHollowCylinder = 2,
  kBox = 3,
  kHollowCylinderShell = 4,
  kCapsule = 5,
  kTorus = 6,
  kCone = 7,
  kEllipsoid = 8,
  kSuperquadric = 9,
  kCylinder = 10,
  kHalfSpace = 11,
  kRoundedBox = 12,
  kMesh = 13,
  kData = 14,
  kUnion = 32,
  kIntersection = 33,
  kDifference = 34,
};

constexpr int kNodeInts = 3;
constexpr int kNodeReals = 16;

// A malformed tree or argument: becomes ValueError in Python.
struct GeomError : std::invalid_argument {
  using std::invalid_argument::invalid_argument;
};

// Padding of culling boxes and shrink of box distances (relative), see the essay.
constexpr float kCullSlack = 1.0f / 32768.0f;

// Name of a kind ("box", "union", ...) or "" if unknown.
const char* kind_name(std::int32_t kind);
// Number of parameters a leaf kind reads, or -1 if the kind is not a supported leaf.
int leaf_param_count(std::int32_t kind);
// Throws GeomError if the parameters of a leaf are out of range (negative sizes, ...).
void validate_leaf_params(std::int32_t kind, const float* params);
// Whether a leaf kind's value is an exact distance (true) or a bound (false).
bool leaf_is_exact(std::int32_t kind);

class MeshSdf;
class GridSdf;

struct Aabb {
  Vec3 lo, hi;
  bool bounded = true;  // false for a half-space: never culled
};

// Squared distance from x to a box; 0 inside.
inline float box_distance2(const Aabb& b, Vec3 x) {
  const auto max = [](float p, float q) { return p > q ? p : q; };
  const float dx = max(max(b.lo.x - x.x, x.x - b.hi.x), 0.0f);
  const float dy = max(max(b.lo.y - x.y, x.y - b.hi.y), 0.0f);
  const float dz = max(max(b.lo.z - x.z, x.z - b.hi.z), 0.0f);
  return dx * dx + dy * dy + dz * dz;
}

struct PlacedNode {
  std::int32_t kind = 0;
  bool cullable = false;  // box distance is a lower bound of this node's value
  float params[8] = {};
  Transform local;  // authored frame of this node in its parent
  Transform world;  // composed frame: placement * ancestors * local
  float inv_scale = 1.0f;  // 1 / world.scale, so a query multiplies instead of divides
  Aabb box;         // world box containing the solid (valid if cullable)
  std::int32_t left = -1, right = -1;  // placed children (CSG nodes only)
  std::shared_ptr<const MeshSdf> mesh;  // a mesh leaf's triangles, shared by copies
  std::shared_ptr<const GridSdf> grid;  // a grid leaf's samples
};

enum Op : std::uint8_t { kOpLeaf, kOpEnter, kOpMid, kOpCombine };

struct Instr {
  Op op;
  std::int32_t node;  // placed node index
  std::int32_t jump;  // kOpEnter / kOpMid: instruction index just after this node's code
};

// Per-query scratch; one slot per value-stack entry (CsgProgram::value_depth() + 1).
// make_scratch() only ever grows it, so one scratch can serve several programs.
struct EvalScratch {
  std::vector<float> values;
  std::vector<Vec3> grads;
  std::vector<float> cutoffs;  // cutoffs[k]: the cutoff of the node whose value goes to slot k
};

class CsgProgram {
 public:
  // Compiles node arrays of n_nodes nodes rooted at `root`. Throws GeomError on unknown
  // kinds, children out of range, cycles, bad parameters, zero quaternions or bad scales.
  static CsgProgram compile(const std::int32_t* ints, const float* reals, std::int64_t n_nodes,
                            std::int64_t root);
  // The same for a subtree whose ancestors' composed frame is `ancestors` (the frame of
  // the subtree root's parent): used to split a wall into independent constraints.
  static CsgProgram compile(const std::int32_t* ints, const float* reals, std::int64_t n_nodes,
                            std::int64_t root, const Transform& ancestors);
  // World box of the tree's solid, from the nodes' parameters alone: mesh and grid payloads
  // are located but not decoded or built (a cheap look before a full compile).
  static Aabb tree_bounds(const std::int32_t* ints, const float* reals, std::int64_t n_nodes, std::int64_t root);

  // Places the whole tree in the world: composed onto the authored root transform, never
  // onto a previous placement. Identity restores the authored pose.
  void place(const Transform& placement);

  // Signed distance at x (world) and its gradient. Exact below `cutoff`; at or above it
  // the value is only guaranteed to be >= cutoff.
  float evaluate(Vec3 x, Vec3* grad, float cutoff, EvalScratch& s) const;

  // A scale of the coordinates and lengths evaluate() works with (the largest leaf
  // translation plus scaled parameter): its float rounding error at x is a small multiple
  // of 2^-24 (|x| + magnitude()).
  float magnitude() const;

  // Grows s to this program's needs (never shrinks it).
  void make_scratch(EvalScratch& s) const;

  std::int64_t num_nodes() const { return static_cast<std::int64_t>(nodes_.size()); }
  std::int64_t num_leaves() const { return num_leaves_; }
  int value_depth() const { return value_depth_; }
  bool all_leaves_exact() const { return all_exact_; }
  // Whether the program has a max node in the orientation of the side `outside` (f > 0)
  // or inside (f < 0): a node whose value there is only a bound of the distance even with
  // exact children (closest_point.h makes it exact). Outside, intersections and
  // differences; inside, unions; each with its orientation flipped under the right child
  // of a difference.
  bool has_max_node(bool outside) const { return outside ? max_outside_ : max_inside_; }
  // The placed nodes, root first, parents before children.
  const std::vector<PlacedNode>& nodes() const { return nodes_; }
  // World box of the solid (root's box); unbounded if any leaf is a half-space.
  const Aabb& bounds() const { return nodes_.front().box; }

 private:
  static CsgProgram compile_tree(const std::int32_t* ints, const float* reals, std::int64_t n_nodes,
                                 std::int64_t root, const Transform& ancestors, bool build_payloads);
  void update_world();
  std::vector<PlacedNode> nodes_;  // nodes_[0] is the root
  std::vector<Instr> code_;
  Transform placement_;
  Transform ancestors_;
  int value_depth_ = 0;
  std::int64_t num_leaves_ = 0;
  bool all_exact_ = true;
  bool max_outside_ = false, max_inside_ = false;
};

Transform make_transform(const float* tqs);  // [tx, ty, tz, qx, qy, qz, qw, scale]

}  // namespace peclet::geom
