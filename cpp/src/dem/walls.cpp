// SPDX-License-Identifier: MIT
// Walls: analytic CSG trees as constraints on grains, and the loads grains put on them.
//
// A wall's SDF is positive where grains live (a solid wall as authored; a container is an
// inverted solid). One SDF value per grain is one constraint, and that is not enough in
// a corner: a grain resting on the floor against the side of a column sees a single
// value, the nearer of the two surfaces, and nothing stops it moving into the other. So
// add_analytic_wall() splits the tree at every node that is a minimum in wall space:
//
//   wall = +union(a, b)        = min(+a, +b)       -> two constraints, +a and +b
//   wall = -intersection(a, b) = min(-a, -b)       -> two constraints, -a and -b
//   wall = -difference(a, b)   = min(-a, +b)       -> two constraints, -a and +b
//
// recursively, and stops at nodes that are a maximum in wall space (their free regions
// are the union of their children's, which one value describes correctly). The free space
// of a minimum is the intersection of its children's, so the parts are independent
// constraints and a grain may touch several at once: the column of examples/stirred-column
// becomes its side (-capsule) and its floor (-box); its impeller becomes the shaft and four
// blades. The minimum of the parts' values is the whole tree's value, so wall_sdf_at(),
// which evaluates the whole tree, is what the narrow phase reads: bit for bit when the
// operator nodes above the split carry identity frames (as in that column's trees), and up
// to the float rounding of frames composed in another order when they do not.
//
// The same holds inside one leaf: an inverted box is the minimum of its six faces, and a
// grain in its corner touches three of them, but as one value it would feel only the
// nearest. So a part that is an inverted leaf whose inside has creases (box, cylinder,
// cone, the hollow cylinders) becomes one part per face (inside_faces): a flat face is a
// half-space, a curved side the same leaf grown along its axis past a grain's reach of
// its ends. Where a face is the nearest, its value is the leaf's (bit for bit, except the
// cone's, equal to float rounding), so the minimum of the faces is still the tree's value,
// which wall_sdf_at() returns; the page's floor (the -box of its column) is such a part.
//
// A part that is a maximum in wall space (a hopper as difference(outer cone, inner cone),
// a silo as an inverted union of voids) has a value that is only a lower bound of the
// distance to its surface: the nearest point of the winning operand's surface may lie
// where the other operand leaves free space, a phantom surface such as a lid across an
// orifice. The value still culls (blocks, boxes: it never exceeds the distance), but a
// candidate contact it finds is resolved by geom::exact_distance() (closest_point.h) to
// the true nearest point of the part's boundary, which gives the gap and the normal, and
// is dropped if that lies beyond reach. wall_distance_at() returns that distance for the
// whole tree; wall_sdf_at() stays the bound. Parts without such nodes (the page's) never
// take that path.
//
// Contacts are found on the start-of-step positions against the pose set by
// set_wall_transform() for this step. Each stores the wall point and normal, the surface
// velocity v = lin + ang x (p - centre) given by set_wall_velocity() (never inferred from
// the transform: a drum needs a velocity and no motion), and the plane
// n . x >= n . p_wall + r that the position pass enforces. A non-inverted part is culled
// by its bounding boxes with the contact cutoff (radius + margin); an inverted part is
// evaluated in full. A disabled wall's parts are not evaluated at all.
//
// Reach relative to a moving wall. A wall contact is speculative within the grain's
// margin, how far the gap may close this step. Against a wall that does not move that is
// the grain's own reach (broad_phase.cpp), min(1.5 |v*| dt + 0.025 r, r). Against a part
// whose wall moves, the gap closes at the grain's speed relative to the surface, so the
// margin is min(1.5 w dt + 0.025 r, r) with w = |v* - u(x)| + 2 r |ang|: u(x) is the
// surface velocity lin + ang x (x - centre) at the grain's centre, and any contact point
// lies within 2 r of it (the margin is capped at r), where the surface velocity differs
// from u(x) by at most 2 r |ang|. A blade face moving 0.12 of a radius per step is then
// met while the gap is still open, as a speculative contact, and the velocity pass gives
// the grain the blade's normal velocity as the gap closes; with the grain's own reach a
// resting grain met the blade only once they overlapped, and the position pass pushed it
// out without momentum. A grain carried along with the blade has a small margin, as a
// grain at rest has against a still wall. A block's cutoff against a moving part is the
// cap, twice its largest radius.
//
// Block culling. Most grains are far from every part, but a container's inside is no box
// to cull by. A part whose leaves are all exact distances is 1-Lipschitz: its value at a
// grain is at least its value at any point minus their distance. So the grains are binned
// into cubic blocks of two broad-phase cells (in the broad phase, on a second thread while
// the first does the counting sort), each part is evaluated once at the centre of every
// occupied block, and where that value exceeds the block's largest cutoff by the half
// diagonal (plus a float-rounding slack far above the actual rounding) no grain of the
// block can touch the part and none evaluates it. The contacts are exactly the ones
// a full evaluation finds (tests/dem/test_wall_search.py), from a fraction of the
// evaluations. The grid keeps its size from step to step while the cells allow, and a part
// that has not moved since the last step (a container, a floor) keeps its values at the
// block centres: the stirred column's container is then evaluated only at the few blocks
// that grains newly occupy, not at every occupied block. A culled part is not evaluated
// at those grains, so its NaN check (below) only covers the grains it is evaluated for,
// as with the box culling.
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "bits.h"
#include "peclet/geom/closest_point.h"
#include "stages.h"

namespace peclet::dem {

namespace {

struct PartRoot {
  std::int64_t node;
  Transform ancestors;
  float sign;
};

// One face of a leaf's inside as a leaf of its own (see the essay): its kind and
// parameters, and either the authored leaf's frame or (own_frame) that frame followed by
// a shift along the leaf's axis.
struct InsideFace {
  std::int32_t kind;
  float params[8];
  bool own_frame = false;
  float shift = 0.0f;
};

InsideFace half_space(float nx, float ny, float nz, float d) { return {geom::kHalfSpace, {nx, ny, nz, d}}; }

// The faces of an inverted leaf whose inside has creases, or none if it has none (a
// sphere, capsule, torus or ellipsoid is smooth inside) or its faces are not written here
// (a rounded box, whose rounded edges are creases for grains larger than their radius;
// mesh and grid leaves). Each face's value inside is the leaf's there, where that face is
// the nearest: a flat face is the half-space of its plane (bit for bit: n . p - d is |p_i| - h_i
// for a unit axis n); a curved side is the same leaf grown along its axis until its end
// faces are farther than the side from every point inside the leaf and a grain's radius
// past it (bit for bit for the cylinders, whose side value does not read their height). The
// cone's side is a cone along the same line, grown to its apex at the narrow end (no face
// there, its apex lies on the side) and past the wide end: its segment is another, so its
// value agrees with the leaf's to float rounding only, as do the cone's end faces (the cone
// measures them through its segments).
std::vector<InsideFace> inside_faces(std::int32_t kind, const float* p) {
  switch (kind) {
    case geom::kBox:
      return {half_space(1, 0, 0, p[0]), half_space(-1, 0, 0, p[0]), half_space(0, 1, 0, p[1]),
              half_space(0, -1, 0, p[1]), half_space(0, 0, 1, p[2]), half_space(0, 0, -1, p[2])};
    case geom::kCylinder:  // radius, half height, along y
      return {{geom::kCylinder, {p[0], 2.0f * (p[1] + p[0])}}, half_space(0, 1, 0, p[1]), half_space(0, -1, 0, p[1])};
    case geom::kHollowCylinder:  // r_outer, height, thickness, along y: its two sides stay one part
      return {{geom::kHollowCylinder, {p[0], 4.0f * (p[1] + p[0]), p[2]}}, half_space(0, 1, 0, 0.5f * p[1]),
              half_space(0, -1, 0, 0.5f * p[1])};
    case geom::kHollowCylinderShell:  // r_outer, r_inner, height, along z
      return {{geom::kHollowCylinderShell, {p[0], p[1], 4.0f * (p[2] + p[0])}}, half_space(0, 0, 1, 0.5f * p[2]),
              half_space(0, 0, -1, 0.5f * p[2])};
    case geom::kCone: {  // r_bottom, r_top, half height, along y
      const float rb = p[0], rt = p[1], hh = p[2];
      const float slope = (rt - rb) / (2.0f * hh);  // dr / dy
      const float grow = 2.0f * hh + std::fmax(rb, rt);
      // each end moved out by `grow`, the narrow one only to the apex
      float lo = -hh - grow, hi = hh + grow;
      if (slope > 0.0f) lo = std::fmax(lo, -hh - rb / slope);
      if (slope < 0.0f) hi = std::fmin(hi, hh - rt / slope);
      const float r_lo = slope > 0.0f && lo > -hh - grow ? 0.0f : rb + slope * (lo + hh);
      const float r_hi = slope < 0.0f && hi < hh + grow ? 0.0f : rt + slope * (hi - hh);
      InsideFace side{geom::kCone, {r_lo, r_hi, 0.5f * (hi - lo)}, true, 0.5f * (hi + lo)};
      std::vector<InsideFace> faces{side};
      if (rt > 0.0f) faces.push_back(half_space(0, 1, 0, hh));
      if (rb > 0.0f) faces.push_back(half_space(0, -1, 0, hh));
      return faces;
    }
    default:
      return {};
  }
}

}  // namespace

std::vector<WallPart> split_wall(const Wall& wall, std::int32_t id) {
  const std::int32_t* ints = wall.node_ints.data();
  const float* reals = wall.node_reals.data();
  const auto n_nodes = static_cast<std::int64_t>(wall.node_ints.size() / geom::kNodeInts);
  std::vector<PartRoot> todo{{wall.root, Transform{}, wall.invert ? -1.0f : 1.0f}};
  std::vector<WallPart> out;
  while (!todo.empty()) {
    const PartRoot r = todo.back();
    todo.pop_back();
    const std::int32_t kind = ints[geom::kNodeInts * r.node];
    const bool is_min = (kind == geom::kUnion && r.sign > 0) ||
                        (kind == geom::kIntersection && r.sign < 0) ||
                        (kind == geom::kDifference && r.sign < 0);
    if (is_min) {
      const Transform frame = compose(r.ancestors, geom::make_transform(reals + geom::kNodeReals * r.node + 8));
      const std::int64_t left = ints[geom::kNodeInts * r.node + 1];
      const std::int64_t right = ints[geom::kNodeInts * r.node + 2];
      const float right_sign = kind == geom::kDifference ? -r.sign : r.sign;
      todo.push_back({right, frame, right_sign});  // popped second: parts keep tree order
      todo.push_back({left, frame, r.sign});
      continue;
    }
    const auto add_part = [&](geom::CsgProgram program) {
      WallPart part;
      part.program = std::move(program);
      part.sign = r.sign;
      part.wall = id;
      part.node = r.node;
      part.cull_by_box = r.sign > 0 && part.program.all_leaves_exact() && part.program.bounds().bounded;
      out.push_back(std::move(part));
    };
    const std::vector<InsideFace> faces =
        r.sign < 0 ? inside_faces(kind, reals + geom::kNodeReals * r.node) : std::vector<InsideFace>{};
    if (faces.empty()) {
      add_part(geom::CsgProgram::compile(ints, reals, n_nodes, r.node, r.ancestors));
      continue;
    }
    for (const InsideFace& f : faces) {
      // a one-node tree: the face's leaf in the authored leaf's frame (or a frame below it)
      const std::int32_t face_ints[geom::kNodeInts] = {f.kind, -1, -1};
      float face_reals[geom::kNodeReals] = {};
      std::copy(f.params, f.params + 8, face_reals);
      if (f.own_frame) {
        face_reals[9] = f.shift;  // translation along the leaf's axis, identity rotation and scale
        face_reals[14] = face_reals[15] = 1.0f;
        const Transform leaf = geom::make_transform(reals + geom::kNodeReals * r.node + 8);
        add_part(geom::CsgProgram::compile(face_ints, face_reals, 1, 0, compose(r.ancestors, leaf)));
      } else {
        std::copy(reals + geom::kNodeReals * r.node + 8, reals + geom::kNodeReals * (r.node + 1), face_reals + 8);
        add_part(geom::CsgProgram::compile(face_ints, face_reals, 1, 0, r.ancestors));
      }
    }
  }
  return out;
}

// Chunks of grains whose contacts are gathered separately and concatenated in order.
constexpr std::int64_t kWallChunk = 512;

namespace {

// Block culling (see the essay): cubic blocks of about kBlockCells broad-phase cells tile
// the domain from its low corner; parts past the first kBlockParts are never block culled,
// and the values of the first kCachedParts are kept while they do not move.
constexpr float kBlockCells = 2.0f;
constexpr size_t kBlockParts = 64;
constexpr size_t kCachedParts = 8;
constexpr std::int64_t kBlockChunk = 64;
// float rounding allowance, relative to the magnitudes involved (errors are ~2^-20)
constexpr float kBlockSlack = 1.0f / 4096.0f;

struct BlockGrid {
  Vec3 lo;
  float size, inv_size;
  std::int64_t dims[3];

  BlockGrid(const Model& model, float block_size) : lo(model.domain_lo), size(block_size), inv_size(1.0f / size) {
    const Vec3 ext = model.domain_hi - model.domain_lo;
    const float e[3] = {ext.x, ext.y, ext.z};
    for (int d = 0; d < 3; ++d)
      dims[d] = std::max<std::int64_t>(1, static_cast<std::int64_t>(std::ceil(static_cast<double>(e[d]) / size)));
  }
  std::int64_t count() const { return dims[0] * dims[1] * dims[2]; }
  // The block holding x (up to rounding, which the slack covers), or -1 if x is off the
  // grid or not finite.
  std::int64_t block_of(Vec3 x) const {
    const float cx = (x.x - lo.x) * inv_size, cy = (x.y - lo.y) * inv_size, cz = (x.z - lo.z) * inv_size;
    if (!(cx >= 0.0f && cx < static_cast<float>(dims[0]) && cy >= 0.0f && cy < static_cast<float>(dims[1]) &&
          cz >= 0.0f && cz < static_cast<float>(dims[2])))
      return -1;
    return static_cast<std::int64_t>(cx) +
           dims[0] * (static_cast<std::int64_t>(cy) + dims[1] * static_cast<std::int64_t>(cz));
  }
  // A block's coordinates on the grid, stepped along with its index rather than divided
  // out of it (three 64-bit divisions per occupied block).
  struct Coords {
    std::int64_t x, y, z;
  };
  Coords coords(std::int64_t b) const { return {b % dims[0], (b / dims[0]) % dims[1], b / (dims[0] * dims[1])}; }
  void next(Coords& c) const {
    if (++c.x < dims[0]) return;
    c.x = 0;
    if (++c.y < dims[1]) return;
    c.y = 0;
    ++c.z;
  }
  Vec3 centre(Coords c) const {
    const auto ix = static_cast<float>(c.x), iy = static_cast<float>(c.y), iz = static_cast<float>(c.z);
    return {lo.x + (ix + 0.5f) * size, lo.y + (iy + 0.5f) * size, lo.z + (iz + 0.5f) * size};
  }
};

void size_scratch(const Model& model, geom::EvalScratch& es) {
  int depth = 0;
  for (const auto& part : model.parts) depth = std::max(depth, part.program.value_depth());
  es.values.resize(static_cast<size_t>(depth) + 1);
  es.grads.resize(static_cast<size_t>(depth) + 1);
  es.cutoffs.resize(static_cast<size_t>(depth) + 2);
}

inline float max_abs(Vec3 v) { return std::max(std::fabs(v.x), std::max(std::fabs(v.y), std::fabs(v.z))); }

// The blocks of this step. Their size follows the cells (which follow the fastest grain)
// only when it leaves 1.5-3 cells, so that from step to step the grid, and the values
// cached at its block centres, stay the same; any size culls exactly. `still` gets a bit
// for each cached part that has not moved since the last step.
BlockGrid block_grid(Simulation& sim, std::uint8_t& still) {
  auto& blocks = sim.scratch().wall_blocks;
  const auto& parts = sim.model.parts;
  const float cell = sim.scratch().grid.cell;
  if (!(blocks.size >= 1.5f * cell && blocks.size <= 3.0f * cell)) blocks.size = kBlockCells * cell;
  const BlockGrid grid(sim.model, blocks.size);
  const bool same = grid.size == blocks.values_size && grid.lo.x == blocks.values_lo.x &&
                    grid.lo.y == blocks.values_lo.y && grid.lo.z == blocks.values_lo.z &&
                    std::equal(grid.dims, grid.dims + 3, blocks.values_dims);
  const size_t n_cached = std::min(parts.size(), kCachedParts);
  if (!same || blocks.placement.size() != n_cached) {
    blocks.values_size = grid.size;
    blocks.values_lo = grid.lo;
    std::copy(grid.dims, grid.dims + 3, blocks.values_dims);
    blocks.known.assign(static_cast<size_t>(grid.count()), 0);
    blocks.values.resize(static_cast<size_t>(grid.count()) * n_cached);
    blocks.placement.assign(n_cached, 0);
    blocks.kept = 0;
  }
  // a part that moved forgets its values, and keeps new ones from the next step on if it
  // stays (one that moves every step, like an impeller, is never cached, and so has
  // nothing to forget)
  std::uint8_t moved = 0;
  for (size_t p = 0; p < n_cached; ++p)
    if (blocks.placement[p] != parts[p].placement) {
      blocks.placement[p] = parts[p].placement;
      moved |= static_cast<std::uint8_t>(1u << p);
    }
  if ((moved & blocks.kept) != 0)
    for (auto& known : blocks.known) known &= static_cast<std::uint8_t>(~moved);
  still = static_cast<std::uint8_t>(((1u << n_cached) - 1) & ~static_cast<unsigned>(moved));
  blocks.kept = static_cast<std::uint8_t>((blocks.kept & ~moved) | still);
  return grid;
}

}  // namespace

// Each grain's block, and per block of grains the largest cutoff r + reach of its grains
// (-inf if empty). It needs only the positions, the reaches and the cell size, so the
// broad phase runs it, serially, on a second thread beside its counting sort
// (broad_phase.cpp).
void bin_wall_blocks(Simulation& sim) {
  if (sim.model.parts.empty()) return;
  const Scratch& s = sim.scratch();
  auto& blocks = sim.scratch().wall_blocks;
  const BlockGrid grid = block_grid(sim, blocks.still);
  const std::int64_t n = owned_grains(sim);
  blocks.of_grain.resize(static_cast<size_t>(n));
  blocks.cutoff.assign(static_cast<size_t>(grid.count()), -INFINITY);
  blocks.cutoff_moving.assign(static_cast<size_t>(grid.count()), -INFINITY);
  // through plain pointers (the vectors' own would be reloaded after every store)
  std::int64_t* block = blocks.of_grain.data();
  const PointRadius* pos = s.grains.pos.data();
  const float* reach = s.grid.reach.data();
  float* cutoff = blocks.cutoff.data();
  float* cutoff_moving = blocks.cutoff_moving.data();
  for (std::int64_t i = 0; i < n; ++i) {
    block[i] = grid.block_of(pos[i].x);
    if (block[i] >= 0) {
      cutoff[block[i]] = std::max(cutoff[block[i]], pos[i].radius + reach[i]);
      cutoff_moving[block[i]] = std::max(cutoff_moving[block[i]], 2.0f * pos[i].radius);
    }
  }
}

namespace {

// Per block of grains (binned by bin_wall_blocks) a bit per part that may be within reach
// of one of its grains. The value of a part that has not moved since the last step is
// read from, or kept in, the cache (exact, so it decides as the cutoff-evaluated value
// would).
void cull_blocks(Simulation& sim) {
  auto& blocks = sim.scratch().wall_blocks;
  const auto& parts = sim.model.parts;
  const std::uint8_t still = blocks.still;
  const BlockGrid grid(sim.model, blocks.size);
  const std::int64_t n_blocks = grid.count();
  const size_t n_cached = blocks.placement.size();
  blocks.parts.resize(static_cast<size_t>(n_blocks));
  const size_t n_parts = std::min(parts.size(), kBlockParts);
  std::vector<float> magnitude(n_parts);
  for (size_t p = 0; p < n_parts; ++p) magnitude[p] = parts[p].program.magnitude();
  const float half_diagonal = 0.5f * std::sqrt(3.0f) * grid.size;
  const float lo_scale = max_abs(grid.lo);
  parallel_blocks(sim.threads, n_blocks, kBlockChunk, [&](std::int64_t, std::int64_t lo, std::int64_t hi) {
    geom::EvalScratch es;
    size_scratch(sim.model, es);
    BlockGrid::Coords xyz = grid.coords(lo);
    for (std::int64_t b = lo; b < hi; ++b, grid.next(xyz)) {
      const float cut_still = blocks.cutoff[b];
      if (cut_still == -INFINITY) continue;
      const Vec3 c = grid.centre(xyz);
      std::uint64_t bits = 0;
      for (size_t p = 0; p < n_parts; ++p) {
        const WallPart& part = parts[p];
        if (!sim.model.part_active(p)) continue;  // a disabled wall: no grain reaches it
        const float cut = sim.model.part_moving(p) ? blocks.cutoff_moving[b] : cut_still;
        if (part.program.all_leaves_exact()) {
          const float slack = kBlockSlack * (max_abs(c) + lo_scale + magnitude[p] + half_diagonal + cut);
          const float threshold = cut + half_diagonal + slack;
          if (part.cull_by_box &&
              std::sqrt(geom::box_distance2(part.program.bounds(), c)) * (1.0f - geom::kCullSlack) >= threshold)
            continue;  // the box alone is far enough
          const bool cached = p < n_cached && (still >> p & 1) != 0;
          const size_t at = static_cast<size_t>(b) * n_cached + p;
          float value;
          if (cached && (blocks.known[b] >> p & 1)) {
            value = blocks.values[at];
          } else {
            Vec3 g;
            value = part.sign * part.program.evaluate(c, &g, part.sign > 0 && !cached ? threshold : INFINITY, es);
            if (cached) {
              blocks.values[at] = value;
              blocks.known[b] |= static_cast<std::uint8_t>(1u << p);
            }
          }
          if (value >= threshold) continue;  // no grain of the block reaches the part
        }
        bits |= std::uint64_t{1} << p;
      }
      blocks.parts[b] = bits;
    }
  });
}

// Replaces dst[offset:] with the chunks' contents in chunk order, copying the chunks in
// parallel (each lands at a fixed offset, so the result is the same for any thread count).
void gather_chunks(const ThreadPolicy& threads, std::vector<ContactPoint>& dst, size_t offset,
                   const std::vector<std::vector<ContactPoint>>& chunks, std::int64_t n_chunks) {
  std::vector<size_t> at(static_cast<size_t>(n_chunks) + 1, offset);
  for (std::int64_t c = 0; c < n_chunks; ++c) at[c + 1] = at[c] + chunks[c].size();
  dst.resize(at.back());
  parallel_blocks(threads, n_chunks, 1, [&](std::int64_t c, std::int64_t, std::int64_t) {
    std::copy(chunks[c].begin(), chunks[c].end(), dst.begin() + static_cast<std::ptrdiff_t>(at[c]));
  });
}

}  // namespace

void find_wall_contacts(Simulation& sim, const StepContext& ctx) {
  Scratch& s = sim.scratch();
  const auto& parts = sim.model.parts;
  const std::int64_t n = owned_grains(sim);  // a distributed simulation's ghosts touch walls on their own rank
  const std::int64_t n_chunks = (n + kWallChunk - 1) / kWallChunk;
  // per chunk, kept between steps (lists past the count keep their memory)
  auto& chunks = s.contacts.wall_chunks;
  if (chunks.size() < static_cast<size_t>(n_chunks)) chunks.resize(static_cast<size_t>(n_chunks));
  std::vector<std::int64_t> bad_grain(static_cast<size_t>(std::max<std::int64_t>(n_chunks, 1)), -1);
  std::vector<std::int32_t> bad_part(bad_grain.size(), -1);
  if (!parts.empty()) {
    cull_blocks(sim);
    std::uint64_t culled =  // a bit for each of the parts that blocks cull, of the enabled walls
        parts.size() >= kBlockParts ? ~std::uint64_t{0} : (std::uint64_t{1} << parts.size()) - 1;
    for (size_t p = 0; p < std::min(parts.size(), kBlockParts); ++p)
      if (!sim.model.part_active(p)) culled &= ~(std::uint64_t{1} << p);
    const float travel = ctx.dynamics ? 1.5f * ctx.dt : 0.0f;  // as the grain's own reach's
    const std::vector<float>& bond_reach = s.materials.reach;   // per material; empty without cohesion
    parallel_blocks(sim.threads, n, kWallChunk, [&](std::int64_t c, std::int64_t lo, std::int64_t hi) {
      auto& out = chunks[static_cast<size_t>(c)];
      out.clear();
      geom::EvalScratch es;
      geom::ExactScratch xs;
      size_scratch(sim.model, es);
      for (std::int64_t i = lo; i < hi; ++i) {
        const Vec3 xi = s.grains.pos[i].x;
        const float ri = s.grains.pos[i].radius;
        const float own_reach = s.grid.reach[i];
        const auto visit = [&](size_t p) {
          const WallPart& part = parts[p];
          float margin = own_reach;
          if (sim.model.part_moving(p)) {  // the speed relative to the surface (see the essay)
            const Wall& wall = sim.model.walls[static_cast<size_t>(part.wall)];
            const Vec3 u = wall.lin_vel + cross(wall.ang_vel, xi - wall.center);
            const float relative = length(s.grains.body[i].v - u) + 2.0f * ri * length(wall.ang_vel);
            margin = std::min(travel * relative + 0.025f * ri, ri);
            // and, with cohesion, at least what the grain's bonds span (materials.cpp)
            if (!bond_reach.empty())
              margin = std::max(margin, bond_reach[static_cast<size_t>(sim.state.material_of(i))]);
          }
          const float cutoff = part.sign > 0 ? ri + margin : INFINITY;
          if (part.cull_by_box) {
            // a solid part whose box is out of reach: no contact (evaluate would say so too)
            const float reach = cutoff / (1.0f - geom::kCullSlack);
            if (geom::box_distance2(part.program.bounds(), xi) >= reach * reach) return;
          }
          Vec3 g;
          float value = part.sign * part.program.evaluate(xi, &g, cutoff, es);
          if (std::isnan(value)) {
            // never read NaN as "no contact": the grain would pass through the wall
            if (lowest_user_index(sim, bad_grain[c], i) != bad_grain[c]) {
              bad_grain[c] = i;
              bad_part[c] = static_cast<std::int32_t>(p);
            }
            return;
          }
          if (!(value - ri < margin)) return;
          // where the part's value is only a bound (a max node on this side), the exact
          // distance decides: a candidate the bound found may lie beyond reach (closest_point.h)
          const float f = part.sign * value;
          if (part.program.has_max_node(f >= 0.0f) && geom::refines(part.program, f >= 0.0f)) {
            value = part.sign * geom::exact_distance(part.program, xi, f, ri + margin, &g, xs);
            if (!(value - ri < margin)) return;
          }
          const float gap = value - ri;
          g = part.sign * g;
          const float gl = length(g);
          const Vec3 nrm = gl > 0.0f ? (1.0f / gl) * g : Vec3{0.0f, 1.0f, 0.0f};
          out.push_back({static_cast<std::int32_t>(i), -(1 + static_cast<std::int32_t>(p)), nrm, gap, ri, 0.0f});
        };
        // the block-culled parts that may be in reach, bit by bit, then any parts past them
        const std::int64_t blk = s.wall_blocks.of_grain[i];
        for (std::uint64_t todo = (blk >= 0 ? s.wall_blocks.parts[blk] : ~std::uint64_t{0}) & culled; todo != 0;
             todo &= todo - 1)
          visit(static_cast<size_t>(lowest_set_bit(todo)));
        for (size_t p = kBlockParts; p < parts.size(); ++p)
          if (sim.model.part_active(p)) visit(p);
      }
    });
  } else {
    for (auto& chunk : chunks) chunk.clear();
  }
  size_t bad = 0;
  for (size_t c = 1; c < bad_grain.size(); ++c)
    if (lowest_user_index(sim, bad_grain[bad], bad_grain[c]) != bad_grain[bad]) bad = c;
  if (bad_grain[bad] >= 0) {
    const std::int32_t wall = parts[static_cast<size_t>(bad_part[bad])].wall;
    const std::int64_t grain = sim.state.ids[bad_grain[bad]];
    if (!sim.dist) refuse_wall_nan(wall, grain);
    // the ranks refuse the step together at its end (distributed/agreement.cpp); the
    // grain's contact with the wall is left out until then
    sim.dist->wall_nan_grain = grain;
    sim.dist->wall_nan_wall = wall;
  }
  gather_chunks(sim.threads, s.contacts.list, static_cast<size_t>(s.contacts.n_pairs), chunks, n_chunks);
  sim.stats.wall_contacts = static_cast<std::int64_t>(s.contacts.list.size()) - s.contacts.n_pairs;
}

void refuse_wall_nan(std::int32_t wall, std::int64_t user_index) {
  StepError e("wall " + std::to_string(wall) + " evaluates to NaN at grain " + std::to_string(user_index) +
                  " (extreme geometry for float32?); the state is unchanged",
              "wall_nan");
  e.grain = user_index;
  e.count = 1;
  e.wall = wall;
  throw e;
}

void add_wall_loads(const double* slab_sums, std::int64_t n_slabs, std::vector<WallLoad>& loads,
                    std::vector<WallLoad>& material_loads) {
  const size_t n_sums = loads.size() + material_loads.size();
  const auto sum_into = [](WallLoad& load, const double* force) {
    const double* moment = force + 3;
    for (int d = 0; d < 3; ++d) {
      load.force[d] += force[d];
      load.moment[d] += moment[d];
    }
  };
  for (std::int64_t k = 0; k < n_slabs; ++k) {
    const double* slab = slab_sums + static_cast<size_t>(k) * n_sums * kLoadSums;
    for (size_t wall = 0; wall < loads.size(); ++wall) sum_into(loads[wall], slab + wall * kLoadSums);
    for (size_t w = 0; w < material_loads.size(); ++w)
      sum_into(material_loads[w], slab + (loads.size() + w) * kLoadSums);
  }
}

// The loads are summed slab by slab, each slab's wall contacts in canonical order, and the
// slabs' sums in slab order: slabs are what the ranks of a distributed simulation divide,
// so their sums can be added in the same order whichever rank holds which slab
// (distributed/agreement.cpp), and they are what the threads divide here.
void accumulate_wall_loads(Simulation& sim, const StepContext& ctx) {
  Scratch& s = sim.scratch();
  const size_t n_walls = sim.model.walls.size();
  // with a table, the loads are also split by the material of the grains that put them
  const size_t n_materials = s.materials.table ? static_cast<size_t>(s.materials.count) : 0;
  s.wall_loads.assign(n_walls, WallLoad{});
  s.wall_material_loads.assign(n_walls * n_materials, WallLoad{});
  const auto& walls = s.partition.walls_by_slab;  // each slab's wall contacts, in canonical order
  const auto& slab_walls = s.partition.slab_walls;
  const auto n_slabs = static_cast<std::int64_t>(slab_walls.size()) - 1;
  const size_t per_slab = n_walls * (1 + n_materials) * kLoadSums;
  auto& partial = s.wall_load_slabs;
  const bool loads = n_walls > 0 && ctx.dynamics;
  partial.assign(loads ? static_cast<size_t>(n_slabs) * per_slab : 0, 0.0);
  if (!loads) return;
  const float inv_dt = 1.0f / ctx.dt;
  parallel_tasks(sim.threads, n_slabs, [&](std::int64_t slab) {
    double* acc = &partial[static_cast<size_t>(slab) * per_slab];
    double* by_material = acc + n_walls * kLoadSums;
    for (std::int64_t i = slab_walls[slab]; i < slab_walls[slab + 1]; ++i) {
      const std::int32_t k = walls[i];
      const ContactPoint& c = s.contacts.list[k];
      const WarmStart& impulse = s.contacts.impulse[k];
      const size_t wall = static_cast<size_t>(sim.model.parts[static_cast<size_t>(-1 - c.b)].wall);
      // the impulse on the grain, reversed: what the grain exerts on the wall
      const Vec3 f = -inv_dt * (impulse.lambda_n * c.n + impulse.lambda_t);
      const Vec3 p = sim.state.x[c.a] - c.ra * c.n;
      const Vec3 m = cross(p, f) - inv_dt * rolling_impulse(s, k);
      const auto add = [&](double* force) {
        double* moment = force + 3;
        force[0] += f.x; force[1] += f.y; force[2] += f.z;
        moment[0] += m.x; moment[1] += m.y; moment[2] += m.z;
      };
      add(acc + wall * kLoadSums);
      if (n_materials > 0)
        add(by_material + (wall * n_materials + static_cast<size_t>(sim.state.material_of(c.a))) * kLoadSums);
    }
  });
  // ranks add theirs at the step's end
  if (!sim.dist) add_wall_loads(partial.data(), n_slabs, s.wall_loads, s.wall_material_loads);
}

}  // namespace peclet::dem
