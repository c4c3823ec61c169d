// SPDX-License-Identifier: MIT
// The velocity pass: contact impulses by projected Gauss-Seidel, then restitution.
//
// Each contact row carries accumulated impulses: normal lambda_n >= 0, tangential
// lambda_t inside the Coulomb disc |lambda_t| <= mu lambda_n, and rolling lambda_r inside
// |lambda_r| <= mu_r r_eff lambda_n. One sweep visits every row, slab by slab, and for
// each moves its impulses to make the relative velocity at the contact point meet its
// target, then clamps them to their cones. Relative velocities are surface velocities:
// v_a + w_a x (-r_a n) minus the same for b, or minus the wall's surface velocity field,
// so spin and moving walls enter friction exactly as they should.
//
// Targets, and why the pass cannot create energy. The normal target is
//   v_n >= -gap / dt   for a contact still apart (the grains may close the gap, no more),
//   v_n >= 0           for an overlapping one (overlap is the position pass's job).
// Both targets are <= 0, so with a cold start each single-row update is a projection
// that lowers the kinetic energy, and the whole relax phase can only remove energy
// (the dual objective of the contact problem decreases monotonically from zero). The
// position pass never writes velocities. Restitution comes after, in the manner of
// Box2D: a row that carried impulse and met its partner faster than the resting
// threshold (2 |g| dt: what one step of gravity gives a resting grain) gets the Newton
// target v_n = -e v_n0 on its pre-solve approach speed v_n0, with e <= 1, and friction
// is re-projected inside the cone of the raised normal impulse (toward Walton's
// v_t = -beta v_t0). These sweeps are iterated: a single
// pass over simultaneous impacts can give energy back twice (a grain struck by two
// neighbours at 60 degrees gained 32% at e = 1), the iteration converges to the
// consistent answer. They run as many times as the relax sweeps.
//
// Resting gaps. The position pass projects pairs apart one after another, so a deep
// bed ends each step with some contacts touching and others a hair apart. Letting grains
// close those hairline gaps at gap / dt would set a resting bed creeping downward every
// step, a velocity the position pass then cancels in position only: a 32-diameter column
// never came to rest and overlapped by 6% of a diameter. A contact whose gap is below
// 0.1% of the summed radii and whose approach is slower than the resting threshold is
// therefore treated as touching (v_n >= 0); impacts keep their speculative target, so a
// closed box of colliding grains is solved exactly as before.
//
// Warm starting. Last step's converged impulses, found by contact key (grain pair, or
// grain and wall part) and rescaled by the ratio of time steps, are applied before the
// first sweep. In a resting bed they are the answer, which is what lets four sweeps
// carry the weight of a 25-layer bed down to the floor. A warm start that no longer fits
// is taken back by the sweeps, because the clamps act on the accumulated impulse.
//
// Impacts. After the relax sweeps, only the rows that carried impulse and approach faster
// than the resting threshold take part in restitution: in the stirred column about 7 % of
// the rows, spread over 45 % of the blocks. They are copied into blocks of their own,
// packed per slab as the partition packs contacts (grain-disjoint, each grain's rows in
// sweep order), the restitution sweeps run on the copies, and the impulses go back to
// their rows. Every other row's restitution update is zero, so this computes what
// sweeping all rows computes, on about a sixth of the lanes.
//
// Idle rows. Most rows are speculative: in the stirred column three in four are pairs
// still apart, and four in five end the solve carrying no impulse. A row that carries
// nothing and that the normal update leaves at zero (the grains close less than the gap
// this step) moves nothing: its friction disc has radius zero. So a relax sweep skips the
// rest of the update, and the scatter, of a block whose eight rows are all such, and the
// warm start skips the gather of a block with nothing to apply. The partition sweeps the
// rows that start so first, where they fill blocks of their own (partition.cpp). Nothing
// changes but the sign of a zero, except where the float arithmetic of the full update would
// leave its own rule (a tangential impulse whose square underflows escapes the zero
// disc, a huge spin overflows to NaN): there the skip keeps what the rule says.
//
// Materials. A uniform simulation (one material, walls with their own coefficients:
// materials.cpp) splats its one pair's friction and restitution over a block, as the
// build did before there were materials; with a table, the lanes look their pairs up
// after (mend_material_lanes), so the uniform arithmetic is untouched. Cohesion lowers
// a bonded row's normal bound below zero and widens its friction cones (cohesion.h). The
// row build is compiled apart for a table and for cohesion (template <bool Table, bool
// Cohesive>), and so are the sweeps' kernels for cohesion, so a uniform simulation without
// cohesion runs the code it always ran, with no look-up in its loops.
//
// Lanes. Rows come in blocks of kLanes = 8 that share no grain (partition.cpp), and each
// kernel below solves a whole block at once, one row per F8 lane (core/simd.h): the
// grains of the eight rows are gathered into lanes, updated, and scattered back. Because
// the rows of a block are independent, this is exactly the sequential Gauss-Seidel update
// of those rows in any order; what the lanes buy is that eight update chains run side by
// side instead of each row waiting for the one before it.
#include <algorithm>
#include <cmath>

#include "peclet/core/simd.h"
#include "bits.h"
#include "cohesion.h"
#include "pack_blocks.h"
#include "slab_schedule.h"
#include "stages.h"

namespace peclet::dem {

namespace {

// What a padding lane of the row build reads as its contact and its warm start: zeros.
constexpr ContactPoint kNoContact{0, 0, Vec3{}, 0.0f, 0.0f, 0.0f};
constexpr WarmStart kNoWarmStart{0.0f, Vec3{}};

inline Vec3 clamp_length(Vec3 v, float limit) {
  const float l2 = dot(v, v);
  if (l2 > limit * limit) {
    const float l = std::sqrt(l2);
    return l > 0.0f ? (limit / l) * v : Vec3{};
  }
  return v;
}

inline Vec3 tangential(Vec3 v, Vec3 n) { return v - dot(v, n) * n; }

// The grains of a block's eight rows, gathered into lanes: velocity v, inverse mass m,
// spin w, inverse inertia i, for a and b. A BodyState is exactly the eight floats
// (v, m, w, i), so a gather is one 8x8 transpose per side.
struct LaneBodies {
  float* pa[kLanes];
  float* pb[kLanes];
  V8 av, aw, bv, bw;
  F8 am, ai, bm, bi;

  PECLET_FORCE_INLINE LaneBodies(Scratch& s, const RowBlock& B) {
    for (int l = 0; l < kLanes; ++l) {
      pa[l] = reinterpret_cast<float*>(&s.grains.body[B.a[l]]);
      pb[l] = reinterpret_cast<float*>(&s.grains.body[B.b[l]]);
    }
    gather(pa, av, am, aw, ai);
    gather(pb, bv, bm, bw, bi);
  }
  PECLET_FORCE_INLINE void store() const {
    scatter(pb, bv, bm, bw, bi);
    scatter(pa, av, am, aw, ai);
  }
  // relative velocity of the surfaces at the contact point: the arms lie along n, so it
  // is (v_a - v_b) - (r_a w_a + r_b w_b) x n
  PECLET_FORCE_INLINE V8 relative_velocity(V8 n, F8 ra, F8 rb) const { return (av - bv) - cross(ra * aw + rb * bw, n); }
  // Normal impulse change dn: along n through both centres, so it moves no spin.
  // Returns the relative-velocity change.
  PECLET_FORCE_INLINE V8 push_normal(V8 n, F8 dn) {
    av += (am * dn) * n;
    bv -= (bm * dn) * n;
    return ((am + bm) * dn) * n;
  }
  // Tangential impulse change d at the contact point: a changes spin by -(i r_a) (n x d),
  // b by +(...) with its own arm, through the arm -r_a n and +r_b n.
  PECLET_FORCE_INLINE void push_tangential(V8 n, F8 ra, F8 rb, V8 d) {
    const V8 c = cross(n, d);
    av += am * d;
    bv -= bm * d;
    aw -= (ai * ra) * c;
    bw -= (bi * rb) * c;
  }

 private:
  PECLET_FORCE_INLINE static void gather(float* const p[kLanes], V8& v, F8& m, V8& w, F8& i) {
    F8 t[kBodyFields];
    transpose8(p, t);
    v = {t[kBodyVx], t[kBodyVy], t[kBodyVz]}, m = t[kBodyInvMass];
    w = {t[kBodyWx], t[kBodyWy], t[kBodyWz]}, i = t[kBodyInvInertia];
  }
  PECLET_FORCE_INLINE static void scatter(float* const p[kLanes], V8 v, F8 m, V8 w, F8 i) {
    const F8 t[kBodyFields] = {v.x, v.y, v.z, m, w.x, w.y, w.z, i};  // in BodyField order
    untranspose8(t, p);
  }
};

inline V8 load_v8(const float* x, const float* y, const float* z) { return {load8(x), load8(y), load8(z)}; }
inline void store_v8(float* x, float* y, float* z, V8 v) {
  store8(x, v.x);
  store8(y, v.y);
  store8(z, v.z);
}

// The row build: rows in sweep order from the canonical contacts, with last step's
// impulses. Body indices: grains, then one virtual body per wall contact, then one dummy
// per slab for the padding lanes. Per block, the eight contacts' own fields (grains,
// normal, gap, arms) and their warm starts come into lanes as an 8x8 and an 8x4
// transpose, not lane by lane; what depends on the kind of row (partner body, friction,
// restitution, plane) is stored for a grain pair on all lanes, then rewritten on the few
// wall and padding lanes (with the wall's surface velocity), and the rolling warm start
// has a pass of its own; then one pass on eight lanes computes what needs the grains'
// velocities and masses: effective masses, the pre-solve approach speed, the bias.
struct RowBuild {
  Scratch& s;
  const Model& model;
  const Scratch::Materials& mats;
  const std::vector<std::uint8_t>& material;  // the grains' (State::material)
  const WarmStartMemory& memory;
  std::int64_t n;            // grains: the first virtual body of a wall contact
  std::int64_t first_wall;   // the first wall contact
  std::int64_t first_dummy;  // the padding's dummy body of the first slab
  bool warm;                 // whether last step's impulses warm-start this step
  bool rolling;              // whether the rows keep rolling resistance
  bool dynamics;
  float warm_scale;          // the ratio of the time steps, which rescales the impulses
  float dt, rest_threshold;
};

// One block's lanes: per lane its contact (-1: padding) and where the transposes read its
// fields and its warm start; the wall and padding lanes as bit masks.
struct BlockLanes {
  std::int32_t contact[kLanes];
  const float* fields[kLanes];
  const float* warm_start[kLanes];
  unsigned walls = 0, padding = 0;
};

// The scratch's rows, sized for this step's contacts, and the virtual bodies and dummy
// slots zeroed.
void size_rows(Simulation& sim, bool rolling) {
  Scratch& s = sim.scratch();
  const auto& mats = s.materials;
  const std::int64_t n = sim.size();
  const auto n_contacts = s.contacts.list.size();
  const std::int64_t first_dummy = n + static_cast<std::int64_t>(n_contacts) - s.contacts.n_pairs;
  const std::int64_t n_rows = s.partition.slab_rows.back();
  const size_t n_slabs = s.partition.slab_rows.size() - 1;
  s.grains.body.resize(static_cast<size_t>(first_dummy) + n_slabs);
  std::fill(s.grains.body.begin() + first_dummy, s.grains.body.end(), BodyState{});
  s.rows.blocks.resize(static_cast<size_t>(n_rows / kLanes));
  s.rows.impacts.resize(s.rows.blocks.size());
  s.rows.contact_row.resize(rolling ? n_contacts : 0);
  s.rows.rolling.resize(rolling ? static_cast<size_t>(n_rows) : 0);
  s.rows.rolling_mu.resize(rolling && mats.table ? static_cast<size_t>(n_rows) : 0);
  s.rows.cohesion.resize(mats.cohesive ? s.rows.blocks.size() : 0);
  s.contacts.bond.resize(mats.cohesive ? n_contacts : 0);
  s.rows.positions.resize(s.rows.blocks.size());
  s.grains.pos.resize(static_cast<size_t>(n) + n_slabs);  // a dummy slot per slab
  std::fill(s.grains.pos.begin() + n, s.grains.pos.end(), PointRadius{});
}

// Per lane of block `blk` of the slab at sweep position `slab`, its contact, found through
// its row, and for rolling resistance each contact's row.
PECLET_FORCE_INLINE BlockLanes lanes_of_block(const RowBuild& build, std::int64_t blk, int slab) {
  Scratch& s = build.s;
  BlockLanes lanes;
  const std::int32_t* packed = s.partition.packed[static_cast<size_t>(slab_at_position(s.partition, slab))].data() +
                               (blk * kLanes - s.partition.slab_rows[slab]);
  for (int l = 0; l < kLanes; ++l) {
    const std::int64_t row = blk * kLanes + l;
    const std::int32_t k = packed[l];
    lanes.contact[l] = k;
    if (k < 0) {  // padding: a dummy body against itself, no mass, no effect
      lanes.fields[l] = reinterpret_cast<const float*>(&kNoContact);
      lanes.warm_start[l] = reinterpret_cast<const float*>(&kNoWarmStart);
      lanes.padding |= 1u << l;
      continue;
    }
    lanes.fields[l] = reinterpret_cast<const float*>(&s.contacts.list[k]);
    lanes.warm_start[l] = reinterpret_cast<const float*>(build.warm ? &s.contacts.impulse[k] : &kNoWarmStart);
    if (build.rolling) s.rows.contact_row[k] = static_cast<std::int32_t>(row);
    lanes.walls |= static_cast<unsigned>(k >= build.first_wall) << l;
  }
  return lanes;
}

// The contacts' fields in lanes (the padding's are zeros), stored as grain pairs on every
// lane; the wall and padding lanes are mended after (a branch per lane on the kind of
// contact would wait for the contact's load).
PECLET_FORCE_INLINE void store_pair_rows(const F8 field[kContactFields], const PairMaterial& mat, RowBlock& B,
                                         ImpactBlock& I, PositionBlock& P) {
  store8(reinterpret_cast<float*>(B.a), field[kContactA]);
  store8(reinterpret_cast<float*>(P.a), field[kContactA]);
  store8(reinterpret_cast<float*>(B.b), field[kContactB]);
  store8(reinterpret_cast<float*>(P.b), field[kContactB]);
  const V8 normal{field[kContactNx], field[kContactNy], field[kContactNz]};
  store_v8(B.nx, B.ny, B.nz, normal);
  store_v8(P.nx, P.ny, P.nz, normal);
  store8(B.ra, field[kContactRa]);
  store8(B.rb, field[kContactRb]);
  store8(B.mu, splat8(mat.friction));
  store8(I.e, splat8(mat.restitution));
  store8(P.pair, splat8(1.0f));
  store8(P.plane, field[kContactRa] + field[kContactRb]);  // a pair's plane: r_a + r_b
}

// A wall lane's partner is its own virtual body, moving with the wall's surface velocity
// at the contact; its friction and restitution are the wall's, and its position row keeps
// the grain above the plane through the wall point.
PECLET_FORCE_INLINE void mend_wall_lanes(const RowBuild& build, const BlockLanes& lanes, int slab, RowBlock& B,
                                         ImpactBlock& I, PositionBlock& P) {
  Scratch& s = build.s;
  for (unsigned m = lanes.walls; m != 0; m &= m - 1) {
    const int l = lowest_set_bit(m);
    const std::int32_t k = lanes.contact[l];
    const ContactPoint& c = s.contacts.list[k];
    const WallPart& part = build.model.parts[static_cast<size_t>(-1 - c.b)];
    const Wall& wall = build.model.walls[static_cast<size_t>(part.wall)];
    const auto b = static_cast<std::int32_t>(build.n + (k - build.first_wall));
    const Vec3 xa = s.grains.pos[c.a].x;
    const Vec3 p_wall = xa - (c.gap + c.ra) * c.n;
    s.grains.body[b] = {wall.lin_vel + cross(wall.ang_vel, p_wall - wall.center), 0.0f, Vec3{}, 0.0f};
    B.b[l] = b;
    B.mu[l] = wall.friction;
    I.e[l] = wall.restitution;
    P.b[l] = static_cast<std::int32_t>(build.n + slab);
    P.plane[l] = dot(c.n, xa) - c.gap;
    P.pair[l] = 0.0f;
  }
}

// A padding lane is the slab's dummy body against itself: no mass, no friction, a plane
// that always holds.
PECLET_FORCE_INLINE void mend_padding_lanes(const RowBuild& build, unsigned padding, int slab, RowBlock& B,
                                            ImpactBlock& I, PositionBlock& P) {
  for (unsigned m = padding; m != 0; m &= m - 1) {
    const int l = lowest_set_bit(m);
    B.a[l] = B.b[l] = static_cast<std::int32_t>(build.first_dummy + slab);
    B.mu[l] = 0.0f;
    I.e[l] = 0.0f;
    P.a[l] = P.b[l] = static_cast<std::int32_t>(build.n + slab);
    P.plane[l] = -INFINITY;
    P.pair[l] = 0.0f;
  }
}

inline int material_of(const RowBuild& build, std::int32_t grain) {
  return build.material.empty() ? 0 : build.material[static_cast<size_t>(grain)];
}

// With a table: contact c's pair material, its grains' or, for a wall of a material, its
// grain's and its wall's; null for a wall that keeps coefficients of its own.
inline const PairMaterial* pair_of(const RowBuild& build, const ContactPoint& c) {
  const auto& mats = build.mats;
  const size_t first = static_cast<size_t>(material_of(build, c.a)) * static_cast<size_t>(mats.count);
  if (c.b >= 0) return &mats.pairs[first + static_cast<size_t>(material_of(build, c.b))];
  const std::int32_t wall_material =
      build.model.walls[static_cast<size_t>(build.model.parts[static_cast<size_t>(-1 - c.b)].wall)].material;
  return wall_material >= 0 ? &mats.pairs[first + static_cast<size_t>(wall_material)] : nullptr;
}

// With a table, each lane's friction and restitution from its pair (a wall of its own
// coefficients keeps what mend_wall_lanes gave it), and its rolling friction: its pair's,
// or for such a wall its grain's own material's.
PECLET_FORCE_INLINE void mend_material_lanes(const RowBuild& build, const BlockLanes& lanes, std::int64_t blk,
                                             RowBlock& B, ImpactBlock& I) {
  Scratch& s = build.s;
  for (unsigned m = ~lanes.padding & ((1u << kLanes) - 1); m != 0; m &= m - 1) {
    const int l = lowest_set_bit(m);
    const ContactPoint& c = s.contacts.list[lanes.contact[l]];
    const PairMaterial* pair = pair_of(build, c);
    if (pair) {
      B.mu[l] = pair->friction;
      I.e[l] = pair->restitution;
    }
    if (build.rolling) {
      const int own = material_of(build, c.a);
      const PairMaterial& rolling = pair ? *pair : build.mats.pairs[static_cast<size_t>(own) * build.mats.count + own];
      s.rows.rolling_mu[static_cast<size_t>(blk * kLanes + l)] = rolling.rolling_friction;
    }
  }
}

// With cohesion, each lane's bounds and each contact's bond (cohesion.h): the law of its
// pair (uniform: grain pairs only), and its bond of the last step from the memory.
PECLET_FORCE_INLINE void cohesion_lanes(const RowBuild& build, const BlockLanes& lanes, std::int64_t blk) {
  Scratch& s = build.s;
  CohesionBlock& C = s.rows.cohesion[static_cast<size_t>(blk)];
  for (int l = 0; l < kLanes; ++l) {
    const std::int32_t k = lanes.contact[l];
    ContactCohesion cc;
    if (k >= 0) {
      const ContactPoint& c = s.contacts.list[k];
      const PairMaterial* pair = build.mats.table ? pair_of(build, c) : c.b >= 0 ? &build.mats.pairs[0] : nullptr;
      if (pair) {
        const std::int32_t entry = build.warm ? s.contacts.warm_entry[k] : -1;
        cc = contact_cohesion(pair->cohesion, c, entry >= 0 && build.memory.bonded_at(entry), build.dt);
      }
      s.contacts.bond[static_cast<size_t>(k)] = cc.bond;
    }
    C.lo[l] = cc.lo;
    C.adh[l] = cc.adh;
  }
}

// Each lane's rolling warm start: the memory's rolling impulse, oriented for a, in this
// step's tangent plane, rescaled, inside the rolling cone of the rescaled normal impulse
// (with cohesion, of its load: the impulse and the bond's adh, at least the bond's bound).
template <bool Table, bool Cohesive>
PECLET_FORCE_INLINE void rolling_warm_starts(const RowBuild& build, const BlockLanes& lanes, std::int64_t blk) {
  Scratch& s = build.s;
  const float single_mu_r = build.mats.pairs[0].rolling_friction;
  for (int l = 0; l < kLanes; ++l) {
    const std::int64_t row = blk * kLanes + l;
    const std::int32_t k = lanes.contact[l];
    Vec3 lr;
    const std::int32_t entry = build.warm && k >= 0 ? s.contacts.warm_entry[k] : -1;
    if (entry >= 0) {
      const ContactPoint& c = s.contacts.list[k];
      const float mu_r = Table ? s.rows.rolling_mu[static_cast<size_t>(row)] : single_mu_r;
      float ln = build.warm_scale * s.contacts.impulse[k].lambda_n;
      if constexpr (Cohesive) {
        const CohesionBlock& C = s.rows.cohesion[static_cast<size_t>(blk)];
        ln = std::max(std::max(ln, C.lo[l]) + C.adh[l], 0.0f);
      }
      const float r_eff = c.b >= 0 ? c.ra * c.rb / (c.ra + c.rb) : c.ra;
      // kept for a when the entry is one of a's, else for b
      const float orient = entry < build.memory.start[c.a + 1] && entry >= build.memory.start[c.a] ? 1.0f : -1.0f;
      const Vec3 kept = build.memory.rolling_of(entry);
      lr = clamp_length((orient * build.warm_scale) * tangential(kept, c.n), mu_r * r_eff * ln);
    }
    s.rows.rolling[row] = {0.0f, lr};
  }
}

// What needs the lanes' grains: the warm start's impulses (the tangential one in this
// step's tangent plane, scaled, inside the friction cone; with cohesion the normal one no
// lower than the bond's bound, the cone on its load), the effective masses, the pre-solve
// relative velocity and the bias.
template <bool Cohesive>
PECLET_FORCE_INLINE void solve_inputs(const RowBuild& build, const BlockLanes& lanes, const F8 field[kContactFields],
                                      std::int64_t blk, RowBlock& B, ImpactBlock& I, PositionBlock& P) {
  const F8 zero = splat8(0.0f);
  // the warm starts in lanes (zeros: none, or cold)
  F8 impulse[kWarmStartFields];
  transpose8x4(lanes.warm_start, impulse);
  const F8 scale = splat8(build.warm_scale);
  F8 lambda_n = scale * impulse[kWarmLambdaN], load = lambda_n;
  if constexpr (Cohesive) {
    const CohesionBlock& C = build.s.rows.cohesion[static_cast<size_t>(blk)];
    lambda_n = max8(lambda_n, load8(C.lo));
    load = max8(lambda_n + load8(C.adh), zero);
  }
  store8(B.lambda_n, lambda_n);
  // the lanes' grains (a wall's virtual body and the padding's dummy have no mass)
  const LaneBodies L(build.s, B);
  const V8 nrm{field[kContactNx], field[kContactNy], field[kContactNz]};
  const F8 ra = field[kContactRa], rb = field[kContactRb], g = field[kContactGap];
  // clamp_length on eight lanes; no warm start gives +0 on every lane, as the scale would
  const V8 kept{impulse[kWarmLambdaTx], impulse[kWarmLambdaTy], impulse[kWarmLambdaTz]};
  V8 lt = scale * (kept - dot(kept, nrm) * nrm);
  const F8 limit = load8(B.mu) * load, l2 = dot(lt, lt), len = sqrt8(l2);
  lt = select8(l2 > limit * limit, select8(len > zero, (limit / len) * lt, V8{zero, zero, zero}), lt);
  store_v8(B.ltx, B.lty, B.ltz, lt);
  const F8 im = L.am + L.bm;
  const F8 ii = ra * ra * L.ai + rb * rb * L.bi;
  const F8 iw = L.ai + L.bi;
  const V8 vr = (L.av + cross(L.aw, (-ra) * nrm)) - (L.bv + cross(L.bw, rb * nrm));
  const F8 vn0 = dot(vr, nrm);
  const V8 vt0 = vr - vn0 * nrm;
  // a slow contact within the slop counts as touching: see "Resting gaps" above
  const M8 resting = (g <= splat8(kRestingSlop) * (ra + rb)) & (vn0 >= splat8(-build.rest_threshold));
  store8(P.wa, L.am);
  store8(P.wb, L.bm);  // 0 for a wall's virtual body and the padding's dummy
  store8(B.mass_n, select8(im > zero, splat8(1.0f) / im, zero));
  store8(B.mass_t, select8(im + ii > zero, splat8(1.0f) / (im + ii), zero));
  store8(B.bias, build.dynamics ? select8(andnot8(resting, g > zero), (-g) / splat8(build.dt), zero) : zero);
  store8(B.vn0, vn0);
  store_v8(I.vtx, I.vty, I.vtz, vt0);
  if (build.rolling) {
    alignas(16) float mass_r[kLanes];
    store8(mass_r, select8(iw > zero, splat8(1.0f) / iw, zero));
    for (int l = 0; l < kLanes; ++l) build.s.rows.rolling[blk * kLanes + l].mass_r = mass_r[l];
  }
}

// Block `blk` of the slab at sweep position `slab`, which names its dummy body and
// position slot.
template <bool Table, bool Cohesive>
PECLET_FORCE_INLINE void build_block(const RowBuild& build, std::int64_t blk, int slab) {
  RowBlock& B = build.s.rows.blocks[blk];
  ImpactBlock& I = build.s.rows.impacts[blk];
  PositionBlock& P = build.s.rows.positions[blk];
  const BlockLanes lanes = lanes_of_block(build, blk, slab);
  F8 field[kContactFields];
  transpose8(lanes.fields, field);
  store_pair_rows(field, build.mats.pairs[0], B, I, P);
  mend_wall_lanes(build, lanes, slab, B, I, P);
  mend_padding_lanes(build, lanes.padding, slab, B, I, P);
  if constexpr (Table) mend_material_lanes(build, lanes, blk, B, I);
  if constexpr (Cohesive) cohesion_lanes(build, lanes, blk);
  if (build.rolling) rolling_warm_starts<Table, Cohesive>(build, lanes, blk);
  solve_inputs<Cohesive>(build, lanes, field, blk, B, I, P);
}

void build_rows(Simulation& sim, const StepContext& ctx) {
  Scratch& s = sim.scratch();
  const bool rolling = s.materials.rolling;
  size_rows(sim, rolling);
  const bool warm = warm_starts_apply(sim, ctx);  // matched to the contacts (warm_starts.cpp)
  const std::int64_t n = sim.size();
  const RowBuild build{s,
                    sim.model,
                    s.materials,
                    sim.state.material,
                    sim.state.warm,
                    n,
                    s.contacts.n_pairs,
                    n + static_cast<std::int64_t>(s.contacts.list.size()) - s.contacts.n_pairs,
                    warm,
                    rolling,
                    ctx.dynamics,
                    warm ? ctx.dt / sim.state.warm.dt : 0.0f,
                    ctx.dt,
                    ctx.rest_threshold};
  // slab by slab, each on the thread that sweeps it
  const auto& slab_rows = s.partition.slab_rows;
  const auto build_slabs = [&](auto table, auto cohesive) {
    for_each_slab(sim, [&](int slab) {
      for (std::int64_t blk = slab_rows[slab] / kLanes; blk < slab_rows[slab + 1] / kLanes; ++blk)
        build_block<decltype(table)::value, decltype(cohesive)::value>(build, blk, slab);
    });
  };
  if (!s.materials.table && !s.materials.cohesive) build_slabs(std::false_type{}, std::false_type{});
  else if (!s.materials.table) build_slabs(std::false_type{}, std::true_type{});
  else if (!s.materials.cohesive) build_slabs(std::true_type{}, std::false_type{});
  else build_slabs(std::true_type{}, std::true_type{});
}

// Moves the tangential impulses of lanes `on` toward the target tangential velocity,
// inside the Coulomb disc of radius `limit`, and applies the change. Returns the lanes
// whose relative velocity changed by more than tol (|change| = |impulse change| / mass,
// compared without the square root and the division).
PECLET_FORCE_INLINE M8 relax_tangential(RowBlock& B, LaneBodies& L, V8 n, F8 ra, F8 rb, V8 vr, V8 target, F8 limit, M8 on, F8 tol) {
  const F8 mass_t = load8(B.mass_t);
  const V8 vt = vr - dot(vr, n) * n;
  const V8 lt0 = load_v8(B.ltx, B.lty, B.ltz);
  V8 lt = lt0 + mass_t * (target - vt);
  // clamped to the disc where it left it; the square root and the division wait for
  // the block's grains, so a block whose rows all stick inside their discs skips them
  const F8 l2 = dot(lt, lt);
  const M8 outside = on & (l2 > limit * limit);
  if (any8(outside)) lt = select8(outside, (limit / sqrt8(l2)) * lt, lt);
  lt = select8(on, lt, lt0);
  const V8 d = lt - lt0;
  store_v8(B.ltx, B.lty, B.ltz, lt);
  L.push_tangential(n, ra, rb, d);
  const F8 bound = tol * mass_t;
  return on & (dot(d, d) > bound * bound);
}

// The lanes whose rows carry no impulse, normal or tangential (exact zeros of either sign).
inline M8 carries_nothing(const RowBlock& B, F8 lambda_n) {
  const F8 zero = splat8(0.0f);
  return (abs8(lambda_n) <= zero) & (abs8(load8(B.ltx)) <= zero) & (abs8(load8(B.lty)) <= zero) &
         (abs8(load8(B.ltz)) <= zero);
}

// The load of the friction cones: the normal impulse, and with cohesion the bond's adh
// (cohesion.h).
template <bool Cohesive>
PECLET_FORCE_INLINE F8 cone_load(F8 ln, const CohesionBlock* C) {
  if constexpr (Cohesive) return max8(ln + load8(C->adh), splat8(0.0f));
  else return ln;
}

// The lowest normal impulse: 0, or with cohesion the bond's bound.
template <bool Cohesive>
PECLET_FORCE_INLINE F8 normal_bound(const CohesionBlock* C) {
  if constexpr (Cohesive) return load8(C->lo);
  else return splat8(0.0f);
}

// One projected Gauss-Seidel update of a block's rows (C: its bonds' bounds, with
// cohesion). Returns whether a row changed its relative velocity by more than tol. This
// is the inner loop of the solver.
template <bool Cohesive>
inline bool relax_block(Scratch& s, RowBlock& B, const CohesionBlock* C, F8 tol) {
  const F8 mass_n = load8(B.mass_n), lambda_n = load8(B.lambda_n), zero = splat8(0.0f);
  const bool unloaded = all8(carries_nothing(B, lambda_n));
  LaneBodies L(s, B);
  const V8 n = load_v8(B.nx, B.ny, B.nz);
  const F8 ra = load8(B.ra), rb = load8(B.rb);
  const M8 live = mass_n > zero;
  V8 vr = L.relative_velocity(n, ra, rb);
  // normal
  const F8 pushed = lambda_n + mass_n * (load8(B.bias) - dot(vr, n));
  const F8 lo = normal_bound<Cohesive>(C);
  // rows at rest and still apart (and none bonded): see "Idle rows"
  if constexpr (Cohesive) {
    if (unloaded && all8((pushed <= zero) & (lo >= zero))) return false;
  } else {
    if (unloaded && all8(pushed <= zero)) return false;
  }
  const F8 ln = max8(pushed, lo);
  const F8 dn = ln - lambda_n;
  store8(B.lambda_n, ln);
  vr += L.push_normal(n, dn);
  const M8 moved = live & (abs8(dn) > tol * mass_n);
  // Coulomb friction on the surface velocity
  const F8 mu = load8(B.mu);
  const M8 slid = relax_tangential(B, L, n, ra, rb, vr, V8{zero, zero, zero}, mu * cone_load<Cohesive>(ln, C),
                                   live & (mu > zero), tol);
  L.store();
  return any8(moved | slid);
}

// Restitution and impact friction for the colliding rows of a block: the Newton target
// v_n = -e v_n0 on the pre-solve approach speed, then friction inside the cone of the
// raised normal impulse, toward v_t = -beta v_t0 (0 without tangential restitution), so a
// sliding impact gets its full mu (1 + e) m v_n of friction. Iterated like the relax
// sweeps: one sweep over simultaneous impacts can leave a pair separating faster than
// it came in, and the iteration converges to the energy-consistent answer.
template <bool Cohesive>
inline bool restitute_block(Scratch& s, RowBlock& B, const ImpactBlock& I, const CohesionBlock* C, F8 threshold,
                            F8 beta, F8 tol) {
  const F8 mass_n = load8(B.mass_n), lambda_n = load8(B.lambda_n), vn0 = load8(B.vn0), zero = splat8(0.0f);
  const M8 colliding = (mass_n > zero) & (lambda_n > zero) & (vn0 < zero - threshold);
  if (!any8(colliding)) return false;
  LaneBodies L(s, B);
  const V8 n = load_v8(B.nx, B.ny, B.nz);
  const F8 ra = load8(B.ra), rb = load8(B.rb), e = load8(I.e);
  V8 vr = L.relative_velocity(n, ra, rb);
  const M8 bounce = colliding & (e > zero);
  const F8 ln =
      select8(bounce, max8(lambda_n + mass_n * ((zero - e) * vn0 - dot(vr, n)), normal_bound<Cohesive>(C)), lambda_n);
  const F8 dn = ln - lambda_n;
  store8(B.lambda_n, ln);
  vr += L.push_normal(n, dn);
  const M8 moved = bounce & (abs8(dn) > tol * mass_n);
  const F8 mu = load8(B.mu);
  const V8 target = (zero - beta) * load_v8(I.vtx, I.vty, I.vtz);
  const M8 slid =
      relax_tangential(B, L, n, ra, rb, vr, target, mu * cone_load<Cohesive>(ln, C), colliding & (mu > zero), tol);
  L.store();
  return any8(moved | slid);
}

// Last step's impulses, applied once before the sweeps.
inline void warm_start_block(Scratch& s, RowBlock& B) {
  if (all8(carries_nothing(B, load8(B.lambda_n)))) return;  // nothing to apply
  LaneBodies L(s, B);
  const V8 n = load_v8(B.nx, B.ny, B.nz);
  const F8 ra = load8(B.ra), rb = load8(B.rb), ln = load8(B.lambda_n);
  const V8 j = ln * n + load_v8(B.ltx, B.lty, B.ltz);
  L.av += L.am * j;
  L.aw += L.ai * cross((splat8(0.0f) - ra) * n, j);
  L.bv -= L.bm * j;
  L.bw -= L.bi * cross(rb * n, j);
  L.store();
}

// Rolling resistance of one row: an angular impulse against the relative rolling rate,
// bounded by mu_r r_eff times its load (the normal impulse; with cohesion, cone_load's).
// Runs after the block's lanes (its rows are independent).
inline void relax_rolling(Scratch& s, const RowBlock& B, int l, RowRolling& x, float mu_r, float load) {
  if (!(x.mass_r > 0.0f)) return;
  BodyState& A = s.grains.body[B.a[l]];
  BodyState& Bb = s.grains.body[B.b[l]];
  const Vec3 n{B.nx[l], B.ny[l], B.nz[l]};
  const float ra = B.ra[l], rb = B.rb[l];
  const Vec3 wr = tangential(A.w - Bb.w, n);
  const float r_eff = rb > 0.0f ? ra * rb / (ra + rb) : ra;
  const Vec3 lr = clamp_length(x.lambda_r - x.mass_r * wr, mu_r * r_eff * load);
  const Vec3 d = lr - x.lambda_r;
  x.lambda_r = lr;
  A.w += A.inv_inertia * d;
  Bb.w -= Bb.inv_inertia * d;
}

// The rows that take part in restitution, copied into blocks of their own ("Impacts" in
// the essay): per slab, the rows that carried impulse and approach faster than the
// resting threshold, in sweep order, packed grain-disjoint as the partition packs
// contacts. restitution.rows names each lane's row (-1: padding), restitution.slab_rows
// each slab's range.
void gather_impacts(Simulation& sim, const StepContext& ctx) {
  Scratch& s = sim.scratch();
  auto& restitution = s.restitution;
  const std::int64_t n = sim.size();
  const auto& rows = s.partition.slab_rows;
  const int n_slabs = static_cast<int>(rows.size()) - 1;
  const float threshold = ctx.rest_threshold;
  const auto lane = [&](std::int32_t row) { return std::pair{&s.rows.blocks[row / kLanes], row % kLanes}; };
  restitution.packed.resize(static_cast<size_t>(std::max(n_slabs, 0)));
  restitution.colliding.resize(restitution.packed.size());
  // slabs of one parity share no grain, so they may pack at once (stamps: pack_blocks.h)
  sweep_slabs(sim, 1, [&](int p) {
    auto& colliding = restitution.colliding[p];
    colliding.clear();
    // a block's colliding lanes as a bit mask, tested on the lanes, without a branch per
    // row: about one row in fourteen collides, in no pattern a predictor learns
    const F8 zero = splat8(0.0f), fast = splat8(0.0f - threshold);
    for (std::int32_t blk = rows[p] / kLanes; blk < rows[p + 1] / kLanes; ++blk) {
      const RowBlock& B = s.rows.blocks[blk];
      unsigned mask = bits8((load8(B.mass_n) > zero) & (load8(B.lambda_n) > zero) & (load8(B.vn0) < fast));
      for (; mask != 0; mask &= mask - 1) colliding.push_back(blk * kLanes + lowest_set_bit(mask));
    }
    pack_blocks<kLanes>(
        static_cast<std::int64_t>(colliding.size()),
        [&](std::int64_t i) {
          const auto [B, l] = lane(colliding[i]);
          return std::pair{B->a[l], B->b[l] < n ? B->b[l] : -1};  // a wall's virtual body is no grain
        },
        [&](std::int64_t i) { return colliding[i]; }, s.partition.first_stamp + n_slabs + p, s.partition.grain_marks,
        restitution.packed[p]);
  });
  auto& at = restitution.slab_rows;
  at.assign(static_cast<size_t>(std::max(n_slabs, 0)) + 1, 0);
  for (int p = 0; p < n_slabs; ++p) at[p + 1] = at[p] + static_cast<std::int32_t>(restitution.packed[p].size());
  restitution.rows.resize(static_cast<size_t>(at.back()));
  for (int p = 0; p < n_slabs; ++p)
    std::copy(restitution.packed[p].begin(), restitution.packed[p].end(), restitution.rows.begin() + at[p]);
  const std::int64_t first_dummy = n + static_cast<std::int64_t>(s.contacts.list.size()) - s.contacts.n_pairs;
  restitution.blocks.resize(restitution.rows.size() / kLanes);
  restitution.impacts.resize(restitution.blocks.size());
  const bool cohesive = !s.rows.cohesion.empty();
  restitution.cohesion.resize(cohesive ? restitution.blocks.size() : 0);
  const auto copy_block = [&](std::int64_t blk, std::int32_t slab) {
    RowBlock& C = restitution.blocks[blk];
    ImpactBlock& J = restitution.impacts[blk];
    for (int l = 0; l < kLanes; ++l) {
      const std::int32_t row = restitution.rows[blk * kLanes + l];
      if (row < 0) {  // padding: the slab's dummy body against itself, no mass
        C.a[l] = C.b[l] = static_cast<std::int32_t>(first_dummy + slab);
        C.nx[l] = C.ny[l] = C.nz[l] = C.ra[l] = C.rb[l] = C.ltx[l] = C.lty[l] = C.ltz[l] = 0.0f;
        C.mass_n[l] = C.mass_t[l] = C.bias[l] = C.vn0[l] = C.lambda_n[l] = C.mu[l] = 0.0f;
        J.e[l] = J.vtx[l] = J.vty[l] = J.vtz[l] = 0.0f;
        if (cohesive) restitution.cohesion[blk].lo[l] = restitution.cohesion[blk].adh[l] = 0.0f;
        continue;
      }
      const RowBlock& B = s.rows.blocks[row / kLanes];
      const ImpactBlock& I = s.rows.impacts[row / kLanes];
      const int k = row % kLanes;
      C.a[l] = B.a[k], C.b[l] = B.b[k];
      C.nx[l] = B.nx[k], C.ny[l] = B.ny[k], C.nz[l] = B.nz[k], C.ra[l] = B.ra[k], C.rb[l] = B.rb[k];
      C.ltx[l] = B.ltx[k], C.lty[l] = B.lty[k], C.ltz[l] = B.ltz[k];
      C.mass_n[l] = B.mass_n[k], C.mass_t[l] = B.mass_t[k], C.bias[l] = B.bias[k], C.vn0[l] = B.vn0[k];
      C.lambda_n[l] = B.lambda_n[k], C.mu[l] = B.mu[k];
      J.e[l] = I.e[k], J.vtx[l] = I.vtx[k], J.vty[l] = I.vty[k], J.vtz[l] = I.vtz[k];
      if (cohesive) {
        const CohesionBlock& from = s.rows.cohesion[row / kLanes];
        restitution.cohesion[blk].lo[l] = from.lo[k], restitution.cohesion[blk].adh[l] = from.adh[k];
      }
    }
  };
  for_each_slab(sim, [&](int p) {
    for (std::int64_t blk = at[p] / kLanes; blk < at[p + 1] / kLanes; ++blk) copy_block(blk, p);
  });
}

// The relax sweeps, then the restitution sweeps, on the rows (with cohesion, on their bounds).
template <bool Cohesive>
void sweep_rows(Simulation& sim, const StepContext& ctx) {
  Scratch& s = sim.scratch();
  const auto& rows = s.partition.slab_rows;
  const bool rolling = s.materials.rolling, table = s.materials.table;
  const float mu_r = s.materials.pairs[0].rolling_friction;
  const auto bounds = [&](std::vector<CohesionBlock>& blocks, std::int64_t blk) {
    return Cohesive ? &blocks[static_cast<size_t>(blk)] : nullptr;
  };
  // sweeps stop early once no row changes a relative velocity by more than 2% of the
  // resting threshold; with no gravity they always run to the count
  const F8 tol = splat8(0.02f * ctx.rest_threshold);
  sim.stats.relax_sweeps = sweep_slabs_until(sim, rows, sim.model.velocity_iterations, [&](int k) {
    bool moved = false;
    for (std::int64_t blk = rows[k] / kLanes; blk < rows[k + 1] / kLanes; ++blk) {
      RowBlock& B = s.rows.blocks[blk];
      const CohesionBlock* C = bounds(s.rows.cohesion, blk);
      moved |= relax_block<Cohesive>(s, B, C, tol);
      if (!rolling) continue;
      for (int l = 0; l < kLanes; ++l) {
        const std::int64_t row = blk * kLanes + l;
        float load = B.lambda_n[l];
        if constexpr (Cohesive) load = std::max(load + C->adh[l], 0.0f);
        relax_rolling(s, B, l, s.rows.rolling[row], table ? s.rows.rolling_mu[row] : mu_r, load);
      }
    }
    return moved;
  }, Halo::kBodies);
  gather_impacts(sim, ctx);
  const F8 threshold = splat8(ctx.rest_threshold), beta = splat8(sim.model.material.tangential_restitution);
  const auto& impact_rows = s.restitution.slab_rows;
  sim.stats.restitution_sweeps = sweep_slabs_until(
      sim, impact_rows, std::max(1, sim.model.velocity_iterations), [&](int k) {
        bool moved = false;
        for (std::int64_t blk = impact_rows[k] / kLanes; blk < impact_rows[k + 1] / kLanes; ++blk)
          moved |= restitute_block<Cohesive>(s, s.restitution.blocks[blk], s.restitution.impacts[blk],
                                             bounds(s.restitution.cohesion, blk), threshold, beta, tol);
        return moved;
      }, Halo::kBodies);
}

}  // namespace

void solve_velocities(Simulation& sim, const StepContext& ctx) {
  build_rows(sim, ctx);
  if (!ctx.dynamics) return;
  Scratch& s = sim.scratch();
  const bool rolling = s.materials.rolling;
  // warm start: apply last step's impulses
  const auto& rows = s.partition.slab_rows;
  sweep_slabs(sim, 1, [&](int k) {
    for (std::int64_t blk = rows[k] / kLanes; blk < rows[k + 1] / kLanes; ++blk) {
      RowBlock& B = s.rows.blocks[blk];
      warm_start_block(s, B);
      if (!rolling) continue;
      for (int l = 0; l < kLanes; ++l) {
        const Vec3 lr = s.rows.rolling[blk * kLanes + l].lambda_r;
        BodyState& A = s.grains.body[B.a[l]];
        BodyState& Bb = s.grains.body[B.b[l]];
        A.w += A.inv_inertia * lr;
        Bb.w -= Bb.inv_inertia * lr;
      }
    }
  }, Halo::kBodies);
  if (s.materials.cohesive) sweep_rows<true>(sim, ctx);
  else sweep_rows<false>(sim, ctx);
  const auto& impact_rows = s.restitution.slab_rows;
  // the impulses back to their rows, then every row's to its contact, over its warm start
  // (read by now), for the wall loads and the commit: a slab's rows hold a narrow range of
  // the contacts, so these writes stay close together (read through each contact's row,
  // the commit would jump through the blocks)
  s.contacts.impulse.resize(s.contacts.list.size());
  for_each_slab(sim, [&](int p) {
    for (std::int32_t i = impact_rows[p]; i < impact_rows[p + 1]; ++i) {
      const std::int32_t row = s.restitution.rows[i];
      if (row < 0) continue;
      const RowBlock& C = s.restitution.blocks[i / kLanes];
      RowBlock& B = s.rows.blocks[row / kLanes];
      const std::int32_t l = i % kLanes, k = row % kLanes;
      B.lambda_n[k] = C.lambda_n[l], B.ltx[k] = C.ltx[l], B.lty[k] = C.lty[l], B.ltz[k] = C.ltz[l];
    }
    const std::int32_t* contact = s.partition.packed[static_cast<size_t>(slab_at_position(s.partition, p))].data();
    WarmStart padding;  // the padding lanes' impulses go here
    for (std::int64_t blk = rows[p] / kLanes; blk < rows[p + 1] / kLanes; ++blk) {
      const RowBlock& B = s.rows.blocks[blk];
      float* to[kLanes];
      for (int l = 0; l < kLanes; ++l) {
        const std::int32_t k = contact[blk * kLanes - rows[p] + l];
        to[l] = reinterpret_cast<float*>(k >= 0 ? &s.contacts.impulse[k] : &padding);
      }
      const F8 lanes[kWarmStartFields] = {load8(B.lambda_n), load8(B.ltx), load8(B.lty), load8(B.ltz)};
      untranspose8x4(lanes, to);
    }
  });
}

}  // namespace peclet::dem
