// SPDX-License-Identifier: MIT
// Tree -> program: validation, expansion into placed nodes, postfix code, stack depths.
#include <cmath>
#include <algorithm>
#include <cstdint>
#include <string>
#include <vector>

#include "peclet/geom/csg.h"
#include "peclet/geom/mesh_sdf.h"

namespace peclet::geom {

namespace {

// A DAG that shares subtrees is expanded per path; refuse expansions beyond this size
// (about 200 MB of placed nodes) rather than exhausting memory on an adversarial tree.
constexpr std::int64_t kMaxPlacedNodes = 1 << 20;

std::string node_str(std::int64_t i) { return "node " + std::to_string(i); }

bool is_csg(std::int32_t kind) {
  return kind == kUnion || kind == kIntersection || kind == kDifference;
}

// Half extents of the local box containing a bounded leaf's solid.
Vec3 leaf_half_extents(std::int32_t kind, const float* p) {
  switch (kind) {
    case kSphere: return {p[0], p[0], p[0]};
    case kBox: return {p[0], p[1], p[2]};
    case kRoundedBox: return {p[0], p[1], p[2]};
    case kCapsule: return {p[0], p[1] + p[0], p[0]};
    case kTorus: return {p[0] + p[1], p[1], p[0] + p[1]};
    case kCone: {
      const float r = std::fmax(p[0], p[1]);
      return {r, p[2], r};
    }
    case kHollowCylinder: return {p[0], 0.5f * p[1], p[0]};
    case kHollowCylinderShell: return {p[0], p[0], 0.5f * p[2]};
    case kCylinder: return {p[0], p[1], p[0]};
    case kEllipsoid: return {p[0], p[1], p[2]};
    case kMesh: return {p[0] + p[3], p[1] + p[3], p[2] + p[3]};  // the vertices' box, grown by the sheet
    case kGrid: return {p[0], p[1], p[2]};
    default: return {0.0f, 0.0f, 0.0f};
  }
}

// World box of the local box [-h, h] under tf, padded by kCullSlack of its magnitude so
// that rounding in the corners and in the leaf's own arithmetic stays inside it.
Aabb transform_box(const Transform& tf, Vec3 h) {
  Aabb b;
  b.lo = {INFINITY, INFINITY, INFINITY};
  b.hi = {-INFINITY, -INFINITY, -INFINITY};
  for (int c = 0; c < 8; ++c) {
    const Vec3 corner{(c & 1) ? h.x : -h.x, (c & 2) ? h.y : -h.y, (c & 4) ? h.z : -h.z};
    const Vec3 w = tf.apply(corner);
    b.lo = vmin(b.lo, w);
    b.hi = vmax(b.hi, w);
  }
  const Vec3 m = vmax(vmax(-b.lo, b.hi), b.hi - b.lo);
  const float pad = kCullSlack * std::fmax(m.x, std::fmax(m.y, m.z));
  b.lo -= Vec3{pad, pad, pad};
  b.hi += Vec3{pad, pad, pad};
  return b;
}

float volume(const Aabb& b) {
  const Vec3 e = b.hi - b.lo;
  return e.x * e.y * e.z;
}

}  // namespace

const char* kind_name(std::int32_t kind) {
  switch (kind) {
    case kGrid: return "grid";
    case kSphere: return "sphere";
    case kHollowCylinder: return "hollow_cylinder";
    case kBox: return "box";
    case kHollowCylinderShell: return "hollow_cylinder_shell";
    case kCapsule: return "capsule";
    case kTorus: return "torus";
    case kCone: return "cone";
    case kEllipsoid: return "ellipsoid";
    case kSuperquadric: return "superquadric";
    case kCylinder: return "cylinder";
    case kHalfSpace: return "half_space";
    case kRoundedBox: return "rounded_box";
    case kMesh: return "mesh";
    case kData: return "data";
    case kUnion: return "union";
    case kIntersection: return "intersection";
    case kDifference: return "difference";
    default: return "";
  }
}

int leaf_param_count(std::int32_t kind) {
  switch (kind) {
    case kSphere: return 1;
    case kBox: return 3;
    case kCapsule: return 2;
    case kTorus: return 2;
    case kCone: return 3;
    case kHollowCylinder: return 3;
    case kHollowCylinderShell: return 3;
    case kEllipsoid: return 3;
    case kCylinder: return 2;
    case kHalfSpace: return 4;
    case kRoundedBox: return 4;
    case kMesh: return 4;
    case kGrid: return 3;
    default: return -1;
  }
}

bool leaf_is_exact(std::int32_t kind) { return kind != kEllipsoid && kind != kGrid; }

// Sizes and positions are squared during evaluation, and some are divisors (scales,
// ellipsoid semi-axes, the half-space normal's length): beyond 1e18, or below 1e-18 for
// a divisor, a float32 square overflows or vanishes and the SDF comes out NaN.
constexpr float kMaxMagnitude = 1e18f;
constexpr float kMinDivisor = 1e-18f;

void validate_leaf_params(std::int32_t kind, const float* p) {
  const int n = leaf_param_count(kind);
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(p[i]))
      throw GeomError(std::string(kind_name(kind)) + " parameter " + std::to_string(i) +
                      " is not finite");
    if (!(std::fabs(p[i]) <= kMaxMagnitude))
      throw GeomError(std::string(kind_name(kind)) + " parameter " + std::to_string(i) + " = " +
                      std::to_string(p[i]) + " is beyond the usable range |p| <= 1e18");
  }
  if (kind == kEllipsoid && !(p[0] >= kMinDivisor && p[1] >= kMinDivisor && p[2] >= kMinDivisor))
    throw GeomError("ellipsoid semi-axes must be >= 1e-18");
  if (kind == kHalfSpace &&
      !(std::sqrt(double(p[0]) * p[0] + double(p[1]) * p[1] + double(p[2]) * p[2]) >= kMinDivisor))
    throw GeomError("half_space normal must have length >= 1e-18");
  auto need = [&](bool ok, const char* what) {
    if (!ok) throw GeomError(std::string(kind_name(kind)) + ": " + what);
  };
  switch (kind) {
    case kSphere: need(p[0] > 0, "radius must be > 0"); break;
    case kBox: need(p[0] > 0 && p[1] > 0 && p[2] > 0, "half extents must be > 0"); break;
    case kCapsule: need(p[0] > 0 && p[1] >= 0, "needs radius > 0 and half_length >= 0"); break;
    case kTorus: need(p[0] > 0 && p[1] > 0, "needs major radius R > 0 and tube radius r > 0"); break;
    case kCone:
      need(p[0] >= 0 && p[1] >= 0 && (p[0] > 0 || p[1] > 0) && p[2] > 0,
           "needs r_bottom >= 0, r_top >= 0 (not both 0) and half_height > 0");
      break;
    case kHollowCylinder:
      need(p[0] > 0 && p[1] > 0 && p[2] > 0 && p[2] <= p[0],
           "needs r_outer > 0, height > 0 and 0 < thickness <= r_outer");
      break;
    case kHollowCylinderShell:
      need(p[0] > 0 && p[1] >= 0 && p[1] < p[0] && p[2] > 0,
           "needs r_outer > 0, 0 <= r_inner < r_outer and height > 0");
      break;
    case kEllipsoid: need(p[0] > 0 && p[1] > 0 && p[2] > 0, "semi-axes must be > 0"); break;
    case kCylinder: need(p[0] > 0 && p[1] > 0, "needs radius > 0 and half_height > 0"); break;
    case kHalfSpace:
      need(p[0] != 0 || p[1] != 0 || p[2] != 0, "normal must be non-zero");
      break;
    case kRoundedBox:
      need(p[0] > 0 && p[1] > 0 && p[2] > 0 && p[3] >= 0 &&
               p[3] <= std::fmin(p[0], std::fmin(p[1], p[2])),
           "needs half extents > 0 and 0 <= rounding radius <= smallest half extent");
      break;
    case kMesh:
      need(p[0] >= 0 && p[1] >= 0 && p[2] >= 0 && (p[0] > 0 || p[1] > 0 || p[2] > 0) && p[3] >= 0,
           "needs half extents >= 0 (not all 0) and thickness >= 0");
      break;
    case kGrid: need(p[0] > 0 && p[1] > 0 && p[2] > 0, "half extents must be > 0"); break;
    default:
      throw GeomError("kind " + std::to_string(kind) + " is not a supported leaf");
  }
}

Transform make_transform(const float* tqs) {
  for (int i = 0; i < 8; ++i)
    if (!std::isfinite(tqs[i])) throw GeomError("transform value " + std::to_string(i) + " is not finite");
  for (int i = 0; i < 3; ++i)
    if (!(std::fabs(tqs[i]) <= kMaxMagnitude))
      throw GeomError("translation " + std::to_string(tqs[i]) + " is beyond the usable range |t| <= 1e18");
  Quat q{tqs[3], tqs[4], tqs[5], tqs[6]};
  const double n2 = double(q.x) * q.x + double(q.y) * q.y + double(q.z) * q.z + double(q.w) * q.w;
  if (!(n2 > 1e-24)) throw GeomError("rotation quaternion is zero");
  const float inv = static_cast<float>(1.0 / std::sqrt(n2));
  q = {q.x * inv, q.y * inv, q.z * inv, q.w * inv};
  if (!(tqs[7] > 0.0f)) throw GeomError("scale must be > 0");
  if (!(tqs[7] >= kMinDivisor && tqs[7] <= kMaxMagnitude))
    throw GeomError("scale " + std::to_string(tqs[7]) + " is outside the usable range 1e-18 .. 1e18");
  Transform tf;
  tf.rot = to_matrix(q);
  tf.t = {tqs[0], tqs[1], tqs[2]};
  tf.scale = tqs[7];
  return tf;
}

CsgProgram CsgProgram::compile(const std::int32_t* ints, const float* reals, std::int64_t n_nodes,
                               std::int64_t root) {
  return compile(ints, reals, n_nodes, root, Transform{});
}

CsgProgram CsgProgram::compile(const std::int32_t* ints, const float* reals, std::int64_t n_nodes,
                               std::int64_t root, const Transform& ancestors) {
  return compile_tree(ints, reals, n_nodes, root, ancestors, true);
}

Aabb CsgProgram::tree_bounds(const std::int32_t* ints, const float* reals, std::int64_t n_nodes, std::int64_t root) {
  return compile_tree(ints, reals, n_nodes, root, Transform{}, false).bounds();
}

CsgProgram CsgProgram::compile_tree(const std::int32_t* ints, const float* reals, std::int64_t n_nodes,
                                    std::int64_t root, const Transform& ancestors, bool build_payloads) {
  if (n_nodes <= 0) throw GeomError("the tree has no nodes");
  if (root < 0 || root >= n_nodes)
    throw GeomError("root " + std::to_string(root) + " is out of range [0, " +
                    std::to_string(n_nodes) + ")");

  // validate every node reachable from the root, and refuse cycles (iterative 3-colour DFS)
  std::vector<std::uint8_t> colour(static_cast<size_t>(n_nodes), 0);  // 0 new, 1 open, 2 done
  std::vector<std::int64_t> expanded(static_cast<size_t>(n_nodes), 0);
  std::vector<std::pair<std::int64_t, int>> dfs{{root, 0}};
  while (!dfs.empty()) {
    const std::int64_t i = dfs.back().first;
    int& state = dfs.back().second;
    const std::int32_t kind = ints[kNodeInts * i];
    if (state == 0) {
      colour[i] = 1;
      if (is_csg(kind)) {
        for (int side = 1; side <= 2; ++side) {
          const std::int64_t c = ints[kNodeInts * i + side];
          if (c < 0 || c >= n_nodes)
            throw GeomError(node_str(i) + " (" + kind_name(kind) + ") has child " +
                            std::to_string(c) + " out of range [0, " + std::to_string(n_nodes) + ")");
        }
      } else if (kind == kData) {
        throw GeomError(node_str(i) + " is a data record of a mesh or grid leaf, not a tree node: no node may "
                        "name it as a child, nor may it be the root");
      } else if (kind == kMesh || kind == kGrid) {
        // [kind, data header, open (mesh: 0 or 1) or order (grid: 1 or 3)]
        const std::int32_t flag = ints[kNodeInts * i + 2];
        if (kind == kMesh && flag != 0 && flag != 1)
          throw GeomError(node_str(i) + " (mesh): its third int is the open-surface flag, 0 or 1, not " +
                          std::to_string(flag));
        if (kind == kGrid && flag != 1 && flag != 3)
          throw GeomError(node_str(i) + " (grid): its third int is the interpolation order, 1 or 3, not " +
                          std::to_string(flag));
        try {
          validate_leaf_params(kind, reals + kNodeReals * i);
          read_data_block(ints, reals, n_nodes, ints[kNodeInts * i + 1], kind);
        } catch (const GeomError& e) {
          throw GeomError(node_str(i) + ": " + e.what());
        }
        if (kind == kMesh && flag == 0 && reals[kNodeReals * i + 3] != 0.0f)
          throw GeomError(node_str(i) + " (mesh): a closed mesh has no thickness (parameter 3 must be 0)");
      } else if (kind == kSuperquadric) {
        throw GeomError(node_str(i) + " is a superquadric, which peclet does not support");
      } else if (leaf_param_count(kind) < 0) {
        throw GeomError(node_str(i) + " has unknown kind " + std::to_string(kind));
      } else {
        if (ints[kNodeInts * i + 1] != -1 || ints[kNodeInts * i + 2] != -1)
          throw GeomError(node_str(i) + " (" + kind_name(kind) + ") is a leaf but has children " +
                          std::to_string(ints[kNodeInts * i + 1]) + ", " +
                          std::to_string(ints[kNodeInts * i + 2]) + " (leaves need -1, -1)");
        try {
          validate_leaf_params(kind, reals + kNodeReals * i);
        } catch (const GeomError& e) {
          throw GeomError(node_str(i) + ": " + e.what());
        }
      }
      for (int k = 0; k < 8; ++k)
        if (!std::isfinite(reals[kNodeReals * i + k]))
          throw GeomError(node_str(i) + ": parameter slot " + std::to_string(k) +
                          " is not finite (unused slots must be finite too)");
      try {
        make_transform(reals + kNodeReals * i + 8);
      } catch (const GeomError& e) {
        throw GeomError(node_str(i) + ": " + e.what());
      }
      state = 1;  // set before push_back invalidates the reference
      if (is_csg(kind)) {
        for (int side = 2; side >= 1; --side) {
          const std::int64_t c = ints[kNodeInts * i + side];
          if (colour[c] == 1) throw GeomError("the tree has a cycle through " + node_str(c));
          if (colour[c] == 0) dfs.push_back({c, 0});
        }
      }
      continue;
    }
    // post-order: size of this node's expansion
    std::int64_t size = 1;
    if (is_csg(kind)) {
      size += expanded[ints[kNodeInts * i + 1]] + expanded[ints[kNodeInts * i + 2]];
      if (size > kMaxPlacedNodes)
        throw GeomError("the tree expands to more than " + std::to_string(kMaxPlacedNodes) +
                        " nodes (shared subtrees are expanded per path)");
    }
    expanded[i] = size;
    colour[i] = 2;
    dfs.pop_back();
  }

  // expand into placed nodes, preorder (parents before children)
  // payloads are built once per data block (and open flag) and shared by the leaves naming it
  std::vector<std::pair<std::int64_t, std::shared_ptr<const MeshSdf>>> meshes;
  std::vector<std::pair<std::int64_t, std::shared_ptr<const GridSdf>>> grids;
  CsgProgram prog;
  prog.nodes_.reserve(static_cast<size_t>(expanded[root]));
  std::vector<std::pair<std::int64_t, std::int32_t>> todo{{root, -1}};  // authored, parent slot
  std::vector<int> todo_side{0};  // which child slot of the parent to fill: 1 left, 2 right
  while (!todo.empty()) {
    const auto [i, parent] = todo.back();
    const int side = todo_side.back();
    todo.pop_back();
    todo_side.pop_back();
    PlacedNode n;
    n.kind = ints[kNodeInts * i];
    for (int k = 0; k < 8; ++k) n.params[k] = reals[kNodeReals * i + k];
    n.local = make_transform(reals + kNodeReals * i + 8);
    if (build_payloads && (n.kind == kMesh || n.kind == kGrid)) {
      const std::int64_t header = ints[kNodeInts * i + 1];
      const std::int32_t flag = ints[kNodeInts * i + 2];
      try {
        if (n.kind == kMesh) {
          const std::int64_t key = 2 * header + flag;
          auto it = std::find_if(meshes.begin(), meshes.end(), [&](const auto& m) { return m.first == key; });
          if (it == meshes.end()) {
            meshes.emplace_back(key, MeshSdf::build(ints, reals, n_nodes, header, flag == 1));
            it = meshes.end() - 1;
          }
          n.mesh = it->second;
          const Vec3 h = n.mesh->half_extents();
          if (!(h.x <= n.params[0] && h.y <= n.params[1] && h.z <= n.params[2]))
            throw GeomError("the half extents [" + std::to_string(n.params[0]) + ", " + std::to_string(n.params[1]) +
                            ", " + std::to_string(n.params[2]) + "] do not contain the vertices, which need [" +
                            std::to_string(h.x) + ", " + std::to_string(h.y) + ", " + std::to_string(h.z) + "]");
        } else {
          const std::int64_t key = 4 * header + flag;
          const Vec3 h{n.params[0], n.params[1], n.params[2]};  // the grid's size is the leaf's
          auto it = std::find_if(grids.begin(), grids.end(), [&](const auto& g) {
            const Vec3 gh = g.second->half_extents();
            return g.first == key && gh.x == h.x && gh.y == h.y && gh.z == h.z;
          });
          if (it == grids.end()) {
            grids.emplace_back(key, GridSdf::build(ints, reals, n_nodes, header, flag, h));
            it = grids.end() - 1;
          }
          n.grid = it->second;
        }
      } catch (const GeomError& e) {
        throw GeomError(node_str(i) + " (" + kind_name(n.kind) + "): " + e.what());
      }
    }
    const auto slot = static_cast<std::int32_t>(prog.nodes_.size());
    prog.nodes_.push_back(n);
    if (parent >= 0) (side == 1 ? prog.nodes_[parent].left : prog.nodes_[parent].right) = slot;
    if (is_csg(n.kind)) {
      todo.push_back({ints[kNodeInts * i + 2], slot});
      todo_side.push_back(2);
      todo.push_back({ints[kNodeInts * i + 1], slot});
      todo_side.push_back(1);
    } else {
      ++prog.num_leaves_;
      prog.all_exact_ = prog.all_exact_ && leaf_is_exact(n.kind);
    }
  }

  // which sides have max nodes: a node's orientation is the sign its value carries into
  // the root's, flipped under the right child of a difference
  std::vector<std::int8_t> orientation(prog.nodes_.size(), 1);
  for (size_t k = 0; k < prog.nodes_.size(); ++k) {
    const PlacedNode& n = prog.nodes_[k];
    if (!is_csg(n.kind)) continue;
    orientation[n.left] = orientation[k];
    orientation[n.right] = n.kind == kDifference ? -orientation[k] : orientation[k];
    const bool is_max = (n.kind == kUnion) == (orientation[k] < 0);
    (is_max ? prog.max_outside_ : prog.max_inside_) = true;
  }

  // postfix code with skip targets, and the stack depths it needs
  std::vector<std::pair<std::int32_t, int>> walk{{0, 0}};
  std::vector<size_t> patch;  // per open CSG node: index of its Enter
  std::vector<size_t> patch_mid;
  int v = 0;
  prog.value_depth_ = 0;
  while (!walk.empty()) {
    const std::int32_t slot = walk.back().first;
    int& state = walk.back().second;
    const PlacedNode& n = prog.nodes_[slot];
    if (!is_csg(n.kind)) {
      prog.code_.push_back({kOpLeaf, slot, -1});
      prog.value_depth_ = std::max(prog.value_depth_, ++v);
      walk.pop_back();
      continue;
    }
    if (state == 0) {
      patch.push_back(prog.code_.size());
      prog.code_.push_back({kOpEnter, slot, -1});
      state = 1;
      walk.push_back({n.left, 0});
    } else if (state == 1) {
      patch_mid.push_back(prog.code_.size());
      prog.code_.push_back({kOpMid, slot, -1});
      state = 2;
      walk.push_back({n.right, 0});
    } else {
      prog.code_.push_back({kOpCombine, slot, -1});
      --v;
      const auto end = static_cast<std::int32_t>(prog.code_.size());
      prog.code_[patch.back()].jump = end;
      prog.code_[patch_mid.back()].jump = end;
      patch.pop_back();
      patch_mid.pop_back();
      walk.pop_back();
    }
  }
  prog.ancestors_ = ancestors;
  prog.update_world();
  return prog;
}

void CsgProgram::place(const Transform& placement) {
  placement_ = placement;
  update_world();
}

void CsgProgram::update_world() {
  // frames, parents first (preorder)
  nodes_[0].world = compose(compose(placement_, ancestors_), nodes_[0].local);
  for (auto& n : nodes_) {
    n.inv_scale = 1.0f / n.world.scale;
    if (n.left < 0) continue;
    nodes_[n.left].world = compose(n.world, nodes_[n.left].local);
    nodes_[n.right].world = compose(n.world, nodes_[n.right].local);
  }
  // boxes, children first (reverse preorder)
  for (auto it = nodes_.rbegin(); it != nodes_.rend(); ++it) {
    PlacedNode& n = *it;
    if (n.left < 0) {
      n.box.bounded = n.kind != kHalfSpace;
      n.cullable = n.box.bounded && leaf_is_exact(n.kind);
      if (n.box.bounded) {
        const Aabb b = transform_box(n.world, leaf_half_extents(n.kind, n.params));
        n.box.lo = b.lo;
        n.box.hi = b.hi;
      }
      continue;
    }
    const PlacedNode& a = nodes_[n.left];
    const PlacedNode& b = nodes_[n.right];
    if (n.kind == kUnion) {
      n.cullable = a.cullable && b.cullable;
      n.box.bounded = a.box.bounded && b.box.bounded;
      n.box.lo = vmin(a.box.lo, b.box.lo);
      n.box.hi = vmax(a.box.hi, b.box.hi);
    } else if (n.kind == kIntersection) {
      // max(a, b) is at least either child's value, so either child's box bounds it, and
      // the solid lies in both: prefer a cullable box, then the smaller one
      auto better = [](const PlacedNode& x, const PlacedNode& y) {  // is y's box preferable?
        if (x.cullable != y.cullable) return y.cullable;
        if (x.box.bounded != y.box.bounded) return y.box.bounded;
        return y.box.bounded && volume(y.box) < volume(x.box);
      };
      const PlacedNode& pick = better(a, b) ? b : a;
      n.cullable = pick.cullable;
      n.box = pick.box;
    } else {
      // difference: max(a, -b) >= a, and the solid lies in a
      n.cullable = a.cullable;
      n.box = a.box;
    }
  }
}

void CsgProgram::make_scratch(EvalScratch& s) const {
  const size_t need = static_cast<size_t>(value_depth_) + 1;
  if (s.values.size() < need) s.values.resize(need);
  if (s.grads.size() < need) s.grads.resize(need);
  if (s.cutoffs.size() < need) s.cutoffs.resize(need);
}

}  // namespace peclet::geom
