// SPDX-License-Identifier: MIT
// Contacts of shaped grains: their narrow phase, and velocity and position passes of their own.
//
// Why a separate path. The sphere solver's rows (velocity_solver.cpp) are built on two facts
// of spheres: the contact point lies on the normal through each centre (a lever arm is a
// scalar along n), and the inverse inertia is a scalar. Neither holds for a shape, where a
// normal impulse also turns the body and the inertia is a tensor. Rather than widen every
// sphere row for the few shaped ones (and slow the sphere bed down), a shaped grain's
// contacts leave the sphere solver altogether: the pair and wall searches find them as
// usual on the grain's bounding sphere (predict_velocities gives a shaped grain its
// bounding radius; the reach adds its spin), and find_shape_contacts moves those
// candidates out of the contact list (keeping the list's CSR by slot exact) and replaces
// each with the contacts of the real surfaces. A simulation in which no grain has a shape
// never enters any of this: its contacts, rows and results are the bits they always were.
//
// Narrow phase: surface samples against the exact SDF (shape.h). A shape's samples are
// tested against the other body's SDF in that body's frame, both ways for two shapes, so
// that an edge of either is found; clusters whose bounding ball lies farther than the
// reach are skipped on one evaluation (a CSG value is at most the true distance outside,
// so the skip is safe). Each cluster gives at most one contact, its deepest sample, and a
// candidate keeps at most four of those, the deepest and then each time the one farthest
// from those kept: a face lying on a face gets a manifold of well spread points (a tablet
// rests flat, a cylinder stands on its end) at the cost of four rows, not dozens. A sphere against a shape is exact: its centre against the shape's SDF. Walls are
// their parts (walls.cpp) evaluated at the samples. Candidates are handled in fixed chunks
// whose contacts land in chunk order, so the list is the same at any thread count.
//
// The velocity pass is projected Gauss-Seidel with full lever arms r_a, r_b and world
// inverse inertia tensors R diag(1 / I_k) R^T (start-of-step orientation), the sphere
// pass's targets (v_n >= -gap / dt apart, v_n >= 0 overlapping), Coulomb friction in the
// disc of the normal impulse, then Newton restitution on the rows that carried impulse
// and met faster than the resting threshold. It is serial in canonical order, so it is
// deterministic; without warm starts it runs four times the sphere pass's sweeps. The
// position pass projects each contact's linearised gap (its detected gap plus the normal
// component of both contact points' displacement this step, the turn included) to zero by
// translating the grains, weighted by their inverse masses; rotation is left to the
// velocity pass. Contacts between a shape and a sphere are solved here too, so the sphere's
// other contacts see its shaped neighbours one pass later (a mixture converges a little
// more slowly, not differently).
#include <algorithm>
#include <cmath>
#include <vector>

#include "dem/periodic.h"
#include "dem/stages.h"

namespace peclet::dem {

namespace {

constexpr std::int64_t kCandidateChunk = 64;
constexpr int kSweepFactor = 4;  // sweeps per sphere-pass sweep: no warm start here
constexpr int kManifold = 4;     // contacts kept per candidate (reduce_manifold)

inline bool has_shape(const State& state, std::int32_t i) { return state.shape[static_cast<size_t>(i)] != 0; }

// Takes every contact that involves a shaped grain out of the list, in order, into
// `candidates`; the pairs' CSR by slot (pair_first) and n_pairs follow.
void divert_candidates(Simulation& sim) {
  Scratch& s = sim.scratch();
  const State& state = sim.state;
  auto& list = s.contacts.list;
  auto& first = s.contacts.pair_first;
  auto& candidates = s.shapes.candidates;
  candidates.clear();
  const std::int64_t n = sim.size();
  std::int32_t kept = 0, begin = first.empty() ? 0 : first[0];
  for (std::int64_t slot = 0; slot < n; ++slot) {
    const std::int32_t end = first[slot + 1];
    first[slot] = kept;
    for (std::int32_t k = begin; k < end; ++k) {
      const ContactPoint& c = list[k];
      if (has_shape(state, c.a) || has_shape(state, c.b)) candidates.push_back(c);
      else list[kept++] = c;
    }
    begin = end;
  }
  if (!first.empty()) first[n] = kept;
  const std::int32_t n_pairs = kept;
  for (auto k = static_cast<size_t>(s.contacts.n_pairs); k < list.size(); ++k) {
    const ContactPoint c = list[k];
    if (has_shape(state, c.a)) candidates.push_back(c);
    else list[kept++] = c;
  }
  list.resize(static_cast<size_t>(kept));
  s.contacts.n_pairs = n_pairs;
  sim.stats.particle_contacts = n_pairs;
  sim.stats.wall_contacts = kept - n_pairs;
}

// A grain's placement: centre, rotation (principal frame to world) and size.
struct Placement {
  Vec3 x;
  Mat3 rot;
  float size;
};

Placement placement_of(const Simulation& sim, std::int32_t i) {
  const auto u = static_cast<size_t>(i);
  return {sim.scratch().grains.pos[u].x, to_matrix(sim.state.q[u]), sim.model.global_scale * sim.state.scale[u]};
}

// The samples of shape `sa` placed at `pa` against the SDF of shape `sb` placed at `pb`;
// at most one contact per cluster (its deepest sample within `margin`). `flip`: a is the
// contact's b (the normal then points from the sampled body to the other).
void samples_against_shape(const GrainShape& sa, const Placement& pa, const GrainShape& sb, const Placement& pb,
                           float margin, bool flip, std::int32_t a, std::int32_t b, geom::EvalScratch& es,
                           std::vector<ShapeContact>& out) {
  const float inv_b = 1.0f / pb.size;
  const auto local_b = [&](Vec3 p) { return inv_b * mul_transpose(pb.rot, p - pb.x); };
  Vec3 g;
  const float whole = pa.size * sa.bounding_radius + margin;  // a's bounding ball out of reach: no contact
  if (pb.size * sb.program.evaluate(local_b(pa.x), &g, whole * inv_b, es) >= whole) return;
  for (const SampleCluster& cl : sa.clusters) {
    const Vec3 cw = pa.x + pa.size * mul(pa.rot, cl.centre);
    const float reach = pa.size * cl.radius + margin;
    if (pb.size * sb.program.evaluate(local_b(cw), &g, reach * inv_b, es) >= reach) continue;
    float best = margin;
    ShapeContact found{};
    bool any = false;
    for (std::int32_t k = cl.first; k < cl.first + cl.count; ++k) {
      const Vec3 p = pa.x + pa.size * mul(pa.rot, sa.samples[static_cast<size_t>(k)]);
      const float value = pb.size * sb.program.evaluate(local_b(p), &g, margin * inv_b, es);
      if (!(value < best)) continue;
      const float gl = length(g);
      if (!(gl > 0.0f)) continue;
      const Vec3 nb = (1.0f / gl) * mul(pb.rot, g);  // out of the SDF's body, towards the sample
      best = value;
      any = true;
      // the sampled body is a unless flipped; the normal points from the contact's b to a
      found = flip ? ShapeContact{b, a, -nb, p - pb.x, p - pa.x, value} : ShapeContact{a, b, nb, p - pa.x, p - pb.x, value};
    }
    if (any) out.push_back(found);
  }
}

// A sphere of radius r at x against shape `sh` placed at `p`: the point of the sphere
// nearest the shape; its normal points from the shape to the sphere.
bool sphere_against_shape(Vec3 x, float r, const GrainShape& sh, const Placement& p, float margin,
                          geom::EvalScratch& es, Vec3& n, float& gap) {
  Vec3 g;
  const float value = p.size * sh.program.evaluate((1.0f / p.size) * mul_transpose(p.rot, x - p.x), &g,
                                                   (r + margin) / p.size, es);
  gap = value - r;
  const float gl = length(g);
  if (!(gap < margin) || !(gl > 0.0f)) return false;
  n = (1.0f / gl) * mul(p.rot, g);
  return true;
}

// At most kManifold of a candidate's contacts: the deepest, then each time the one
// farthest from those kept (of their lever arms on a), so a flat face keeps its corners.
void reduce_manifold(const std::vector<ShapeContact>& found, std::vector<ShapeContact>& out) {
  if (found.size() <= static_cast<size_t>(kManifold)) {
    out.insert(out.end(), found.begin(), found.end());
    return;
  }
  size_t pick = 0;
  for (size_t k = 1; k < found.size(); ++k)
    if (found[k].gap < found[pick].gap) pick = k;
  std::vector<float> nearest(found.size(), INFINITY);
  for (int kept = 0; kept < kManifold; ++kept) {
    out.push_back(found[pick]);
    size_t next = pick;
    float far = -1.0f;
    for (size_t k = 0; k < found.size(); ++k) {
      const Vec3 d = found[k].ra - found[pick].ra;
      nearest[k] = std::min(nearest[k], dot(d, d));
      if (nearest[k] > far) far = nearest[k], next = k;
    }
    if (!(far > 0.0f)) break;
    pick = next;
  }
}

// The contacts of one candidate (a bounding-sphere contact of the pair or wall searches).
void narrow_phase(const Simulation& sim, const ContactPoint& c, geom::EvalScratch& es,
                  std::vector<ShapeContact>& out) {
  const Scratch& s = sim.scratch();
  const Model& model = sim.model;
  const State& state = sim.state;
  const std::int32_t a = c.a;
  const float reach_a = s.grid.reach[static_cast<size_t>(a)];
  if (c.b < 0) {  // a shaped grain against a wall part
    const WallPart& part = model.parts[static_cast<size_t>(-1 - c.b)];
    const GrainShape& sh = model.shape(state.shape[static_cast<size_t>(a)]);
    const Placement pa = placement_of(sim, a);
    for (const SampleCluster& cl : sh.clusters) {
      const Vec3 cw = pa.x + pa.size * mul(pa.rot, cl.centre);
      const float reach = pa.size * cl.radius + reach_a;
      Vec3 g;
      if (part.sign > 0 && part.program.evaluate(cw, &g, reach, es) >= reach) continue;
      float best = reach_a;
      ShapeContact found{};
      bool any = false;
      for (std::int32_t k = cl.first; k < cl.first + cl.count; ++k) {
        const Vec3 p = pa.x + pa.size * mul(pa.rot, sh.samples[static_cast<size_t>(k)]);
        const float value = part.sign * part.program.evaluate(p, &g, part.sign > 0 ? reach_a : INFINITY, es);
        if (!(value < best)) continue;
        const Vec3 gs = part.sign * g;
        const float gl = length(gs);
        if (!(gl > 0.0f)) continue;
        best = value;
        any = true;
        found = {a, c.b, (1.0f / gl) * gs, p - pa.x, p, value};
      }
      if (any) out.push_back(found);
    }
    return;
  }
  const std::int32_t b = c.b;
  const float margin = reach_a + s.grid.reach[static_cast<size_t>(b)];
  Placement pa = placement_of(sim, a), pb = placement_of(sim, b);
  pb.x = pa.x - minimum_image(model, pa.x - pb.x);  // b's image nearest a
  const std::int32_t sa = state.shape[static_cast<size_t>(a)], sb = state.shape[static_cast<size_t>(b)];
  if (sa != 0 && sb != 0) {
    samples_against_shape(model.shape(sa), pa, model.shape(sb), pb, margin, false, a, b, es, out);
    samples_against_shape(model.shape(sb), pb, model.shape(sa), pa, margin, true, b, a, es, out);
    return;
  }
  Vec3 n;
  float gap;
  if (sa == 0) {  // a is the sphere: the normal points from b's surface to a
    const float r = model.radius(state.scale[static_cast<size_t>(a)]);
    if (!sphere_against_shape(pa.x, r, model.shape(sb), pb, margin, es, n, gap)) return;
    const Vec3 p = pa.x - r * n;
    out.push_back({a, b, n, p - pa.x, p - pb.x, gap});
  } else {  // b is the sphere
    const float r = model.radius(state.scale[static_cast<size_t>(b)]);
    if (!sphere_against_shape(pb.x, r, model.shape(sa), pa, margin, es, n, gap)) return;
    const Vec3 p = pb.x - r * n;
    out.push_back({a, b, -n, p - pa.x, p - pb.x, gap});
  }
}

inline Mat3 diagonal_in(const Mat3& r, Vec3 d) {  // r diag(d) r^T
  Mat3 m;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      m.m[i][j] = r.m[i][0] * d.x * r.m[j][0] + r.m[i][1] * d.y * r.m[j][1] + r.m[i][2] * d.z * r.m[j][2];
  return m;
}

// What a row needs of its two bodies (a wall is a body of no mass that moves at vb).
struct RowBodies {
  BodyState* a;
  BodyState* b;  // null for a wall
  const Mat3* ia;
  const Mat3* ib;
};

inline Vec3 relative_velocity(const ShapeContact& c, const ShapeRow& row, const RowBodies& bodies) {
  const Vec3 va = bodies.a->v + cross(bodies.a->w, c.ra);
  const Vec3 vb = bodies.b ? bodies.b->v + cross(bodies.b->w, c.rb) : row.vb;
  return va - vb;
}

inline float effective_inverse_mass(const ShapeContact& c, const RowBodies& bodies, Vec3 dir) {
  const Vec3 ta = cross(c.ra, dir);
  float k = bodies.a->inv_mass + dot(ta, mul(*bodies.ia, ta));
  if (bodies.b) {
    const Vec3 tb = cross(c.rb, dir);
    k += bodies.b->inv_mass + dot(tb, mul(*bodies.ib, tb));
  }
  return k;
}

inline void apply_impulse(const ShapeContact& c, const RowBodies& bodies, Vec3 impulse) {
  bodies.a->v += bodies.a->inv_mass * impulse;
  bodies.a->w += mul(*bodies.ia, cross(c.ra, impulse));
  if (bodies.b) {
    bodies.b->v -= bodies.b->inv_mass * impulse;
    bodies.b->w -= mul(*bodies.ib, cross(c.rb, impulse));
  }
}

inline Vec3 limit_length(Vec3 v, float limit) {
  const float l = length(v);
  return l > limit ? (limit / l) * v : v;
}

// One Gauss-Seidel update of a row: the normal impulse to meet `target`, then friction.
void relax_row(const ShapeContact& c, ShapeRow& row, const RowBodies& bodies, float target) {
  const Vec3 vr = relative_velocity(c, row, bodies);
  const float ln = std::max(0.0f, row.lambda_n + row.mass_n * (target - dot(vr, c.n)));
  apply_impulse(c, bodies, (ln - row.lambda_n) * c.n);
  row.lambda_n = ln;
  const Vec3 vr2 = relative_velocity(c, row, bodies);
  const Vec3 vt = vr2 - dot(vr2, c.n) * c.n;
  const float speed = length(vt);
  const float limit = row.mu * row.lambda_n;
  if (!(speed > 0.0f) && length(row.lambda_t) <= limit) return;
  Vec3 lt = row.lambda_t;
  if (speed > 0.0f) {
    const Vec3 t = (1.0f / speed) * vt;
    const float k = effective_inverse_mass(c, bodies, t);
    if (k > 0.0f) lt -= (speed / k) * t;
  }
  lt = limit_length(lt, limit);
  apply_impulse(c, bodies, lt - row.lambda_t);
  row.lambda_t = lt;
}

}  // namespace

void find_shape_contacts(Simulation& sim, const StepContext& ctx) {
  Scratch& s = sim.scratch();
  auto& sh = s.shapes;
  sh.list.clear();
  if (sim.state.shape.empty()) return;
  divert_candidates(sim);
  const auto n_cand = static_cast<std::int64_t>(sh.candidates.size());
  const std::int64_t n_chunks = (n_cand + kCandidateChunk - 1) / kCandidateChunk;
  if (sh.chunks.size() < static_cast<size_t>(n_chunks)) sh.chunks.resize(static_cast<size_t>(n_chunks));
  int depth = 0;
  for (const auto& part : sim.model.parts) depth = std::max(depth, part.program.value_depth());
  for (const auto& shape : sim.model.shapes) depth = std::max(depth, shape.program.value_depth());
  parallel_blocks(sim.threads, n_cand, kCandidateChunk, [&](std::int64_t chunk, std::int64_t lo, std::int64_t hi) {
    auto& out = sh.chunks[static_cast<size_t>(chunk)];
    out.clear();
    geom::EvalScratch es;
    es.values.resize(static_cast<size_t>(depth) + 1);
    es.grads.resize(static_cast<size_t>(depth) + 1);
    es.cutoffs.resize(static_cast<size_t>(depth) + 2);
    std::vector<ShapeContact> found;
    for (std::int64_t k = lo; k < hi; ++k) {
      found.clear();
      narrow_phase(sim, sh.candidates[static_cast<size_t>(k)], es, found);
      reduce_manifold(found, out);
    }
  });
  for (std::int64_t chunk = 0; chunk < n_chunks; ++chunk) {
    const auto& out = sh.chunks[static_cast<size_t>(chunk)];
    sh.list.insert(sh.list.end(), out.begin(), out.end());
  }
  (void)ctx;
}

void solve_shape_velocities(Simulation& sim, const StepContext& ctx) {
  Scratch& s = sim.scratch();
  auto& sh = s.shapes;
  if (sh.list.empty() || !ctx.dynamics) return;
  const Model& model = sim.model;
  const State& state = sim.state;
  // each involved grain's world inverse inertia (a sphere's is its scalar)
  sh.inv_inertia.resize(static_cast<size_t>(sim.size()));
  const auto set_inertia = [&](std::int32_t i) {
    const auto u = static_cast<size_t>(i);
    const std::int32_t id = state.shape[u];
    if (id == 0) {
      const float k = s.grains.body[u].inv_inertia;
      sh.inv_inertia[u] = diagonal_in(to_matrix(Quat{}), {k, k, k});
    } else {
      sh.inv_inertia[u] = diagonal_in(to_matrix(state.q[u]), principal_inv_inertia(
                                                                   model.shape(id), state.inv_mass[u],
                                                                   model.global_scale * state.scale[u]));
    }
  };
  for (const ShapeContact& c : sh.list) {
    set_inertia(c.a);
    if (c.b >= 0) set_inertia(c.b);
  }
  const auto bodies_of = [&](const ShapeContact& c) {
    RowBodies r{&s.grains.body[static_cast<size_t>(c.a)], nullptr, &sh.inv_inertia[static_cast<size_t>(c.a)], nullptr};
    if (c.b >= 0) r.b = &s.grains.body[static_cast<size_t>(c.b)], r.ib = &sh.inv_inertia[static_cast<size_t>(c.b)];
    return r;
  };
  // the pair table as resolve_materials left it: every pair with the table, else the one
  // pair (0, 0), the global material
  const auto& mats = s.materials;
  const auto material_of = [&](std::int32_t i) { return mats.table ? state.material_of(i) : 0; };
  const auto pair_at = [&](int a, int b) -> const PairMaterial& {
    return mats.pairs[static_cast<size_t>(a) * static_cast<size_t>(mats.count) + static_cast<size_t>(b)];
  };
  sh.rows.resize(sh.list.size());
  for (size_t k = 0; k < sh.list.size(); ++k) {
    const ShapeContact& c = sh.list[k];
    ShapeRow& row = sh.rows[k];
    row = ShapeRow{};
    // the coefficients of the pair's materials, as the sphere rows take them (velocity_solver.cpp:
    // pair_of): a wall keeps its own unless it has a material and the table is in use
    const PairMaterial* pair = nullptr;
    if (c.b < 0) {
      const Wall& wall = model.walls[static_cast<size_t>(model.parts[static_cast<size_t>(-1 - c.b)].wall)];
      row.vb = wall.lin_vel + cross(wall.ang_vel, c.rb - wall.center);
      row.mu = wall.friction;
      row.e = wall.restitution;
      if (mats.table && wall.material >= 0) pair = &pair_at(material_of(c.a), wall.material);
    } else {
      pair = &pair_at(material_of(c.a), material_of(c.b));
    }
    if (pair) {
      row.mu = pair->friction;
      row.e = pair->restitution;
    }
    const RowBodies bodies = bodies_of(c);
    const float k_n = effective_inverse_mass(c, bodies, c.n);
    row.mass_n = k_n > 0.0f ? 1.0f / k_n : 0.0f;
    row.bias = c.gap > 0.0f ? -c.gap / ctx.dt : 0.0f;
    row.vn0 = dot(relative_velocity(c, row, bodies), c.n);
  }
  const int sweeps = kSweepFactor * model.velocity_iterations;
  for (int sweep = 0; sweep < sweeps; ++sweep)
    for (size_t k = 0; k < sh.list.size(); ++k) relax_row(sh.list[k], sh.rows[k], bodies_of(sh.list[k]), sh.rows[k].bias);
  // restitution: the rows that carried impulse and met faster than a resting contact
  for (int sweep = 0; sweep < sweeps; ++sweep)
    for (size_t k = 0; k < sh.list.size(); ++k) {
      ShapeRow& row = sh.rows[k];
      if (!(row.lambda_n > 0.0f && row.vn0 < -ctx.rest_threshold && row.e > 0.0f)) continue;
      relax_row(sh.list[k], row, bodies_of(sh.list[k]), std::max(row.bias, -row.e * row.vn0));
    }
}

void solve_shape_positions(Simulation& sim, const StepContext& ctx) {
  Scratch& s = sim.scratch();
  const auto& sh = s.shapes;
  if (sh.list.empty()) return;
  const State& state = sim.state;
  const float dt = ctx.dynamics ? ctx.dt : 0.0f;
  // the displacement of a contact point of grain i this step: its translation and its turn
  const auto moved = [&](std::int32_t i, Vec3 r) {
    const auto u = static_cast<size_t>(i);
    return (s.grains.pos[u].x - state.x[u]) + dt * cross(s.grains.body[u].w, r);
  };
  const int sweeps = kSweepFactor * sim.model.position_iterations;
  for (int sweep = 0; sweep < sweeps; ++sweep)
    for (size_t k = 0; k < sh.list.size(); ++k) {
      const ShapeContact& c = sh.list[k];
      const float wa = s.grains.body[static_cast<size_t>(c.a)].inv_mass;
      Vec3 d = moved(c.a, c.ra);
      float wb = 0.0f;
      if (c.b >= 0) {
        wb = s.grains.body[static_cast<size_t>(c.b)].inv_mass;
        d -= moved(c.b, c.rb);
      } else if (ctx.dynamics) {
        d -= dt * sh.rows[k].vb;  // the wall's surface moved too
      }
      const float gap = c.gap + dot(c.n, d);
      if (!(gap < 0.0f) || !(wa + wb > 0.0f)) continue;
      const float push = -gap / (wa + wb);
      s.grains.pos[static_cast<size_t>(c.a)].x += (wa * push) * c.n;
      if (c.b >= 0) s.grains.pos[static_cast<size_t>(c.b)].x -= (wb * push) * c.n;
    }
}

void add_shape_wall_loads(Simulation& sim, const StepContext& ctx) {
  Scratch& s = sim.scratch();
  const auto& sh = s.shapes;
  if (sh.list.empty() || !ctx.dynamics || s.wall_loads.empty()) return;
  const size_t n_materials = s.materials.table ? static_cast<size_t>(s.materials.count) : 0;
  const float inv_dt = 1.0f / ctx.dt;
  for (size_t k = 0; k < sh.list.size(); ++k) {
    const ShapeContact& c = sh.list[k];
    if (c.b >= 0) continue;
    const ShapeRow& row = sh.rows[k];
    // the impulse on the grain, reversed, at the contact point (rb: the point on a wall)
    const Vec3 f = -inv_dt * (row.lambda_n * c.n + row.lambda_t);
    const Vec3 m = cross(c.rb, f);
    const auto wall = static_cast<size_t>(sim.model.parts[static_cast<size_t>(-1 - c.b)].wall);
    const auto add = [&](WallLoad& load) {
      load.force[0] += f.x, load.force[1] += f.y, load.force[2] += f.z;
      load.moment[0] += m.x, load.moment[1] += m.y, load.moment[2] += m.z;
    };
    add(s.wall_loads[wall]);
    // with a table, also split by the grain's material, as accumulate_wall_loads does (walls.cpp)
    if (n_materials > 0) add(s.wall_material_loads[wall * n_materials + static_cast<size_t>(sim.state.material_of(c.a))]);
  }
}

}  // namespace peclet::dem
