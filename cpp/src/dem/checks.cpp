// SPDX-License-Identifier: MIT
// The gate between a computed step and the committed state.
//
// Policy: a step whose result holds a non-finite position or velocity, or a grain outside
// the domain on a non-periodic axis, is refused with a StepError that names the first
// offending grain (its user index, where it was and where the step would put it, as
// fields of the error), and the state stays exactly as it was before the step. Nothing
// is lost silently: grains are never deleted, clamped or frozen behind the user's back.
// Grains leave only where the user said they may, and are counted (outlets.cpp): a grain
// outside the domain passes when the escape policy removes it or an outlet holds it, and
// the removal after the commit takes it. On periodic axes positions are wrapped into
// [lo, hi) here.
#include <algorithm>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "peclet/core/simd.h"
#include "periodic.h"
#include "stages.h"

namespace peclet::dem {

namespace {

inline bool finite3(Vec3 a) { return std::isfinite(a.x) && std::isfinite(a.y) && std::isfinite(a.z); }

// Whether the grains [i0, i1) certainly pass: every float of their records finite (the
// radius and the masses too, which the test below does not ask for) and every position
// inside lo..hi, which hold -inf..inf on the periodic axes and for the radius. Tested on
// lanes two grains at a time (their two position records in one register, each body
// record in one); a block this cannot clear is looked at grain by grain, which decides.
bool certainly_passes(const Scratch::Grains& grains, std::int64_t i0, std::int64_t i1, F8 lo, F8 hi) {
  const F8 zero = splat8(0.0f);
  const auto finite = [&](F8 x) { return abs8(x - x) <= zero; };  // inf - inf and NaN - NaN are NaN
  const auto* pos = reinterpret_cast<const float*>(grains.pos.data());
  const auto* body = reinterpret_cast<const float*>(grains.body.data());
  if (i1 - i0 < 2) return false;
  M8 ok = zero <= zero;
  // grains i and i + 1; an odd count ends on the last two, its second last tested twice
  for (std::int64_t k = i0; k < i1; k += 2) {
    const std::int64_t i = std::min(k, i1 - 2);
    const F8 p = load8(pos + kPointFields * i);
    const float* b = body + kBodyFields * i;
    ok = ok & finite(p) & (p >= lo) & (p <= hi) & finite(load8(b)) & finite(load8(b + kBodyFields));
  }
  return all8(ok);
}

// The bounds certainly_passes holds two position records (x, y, z, radius) to: the
// domain on its non-periodic axes, -inf..inf on the periodic ones and for the radius.
std::pair<F8, F8> record_bounds(const Model& model) {
  const float lo[3] = {model.domain_lo.x, model.domain_lo.y, model.domain_lo.z};
  const float hi[3] = {model.domain_hi.x, model.domain_hi.y, model.domain_hi.z};
  alignas(32) float l[2 * kPointFields], h[2 * kPointFields];
  for (int k = 0; k < 2 * kPointFields; ++k) {
    const int d = k % kPointFields;
    const bool bounded = d != kPointRadius && !model.periodic[d];
    l[k] = bounded ? lo[d] : -INFINITY;
    h[k] = bounded ? hi[d] : INFINITY;
  }
  return {load8(l), load8(h)};
}

}  // namespace

namespace {

StepError refusal(const std::string& message, const char* reason, const GrainRefusal& r) {
  StepError e(message, reason);
  e.grain = r.grain;
  e.count = r.count;
  e.has_positions = true;
  e.position_before = r.before;
  e.position_after = r.after;
  return e;
}

}  // namespace

void refuse_non_finite(const GrainRefusal& r) {
  throw refusal("the step produced a non-finite position or velocity for grain " + std::to_string(r.grain) +
                    " (dt too large, or non-finite input?); the state is unchanged",
                "non_finite", r);
}

void refuse_escape(const GrainRefusal& r) {
  const Vec3 p = r.after;
  throw refusal("the step would move " + std::to_string(r.count) + " grain(s) outside the domain, first grain " +
                    std::to_string(r.grain) + " at (" + std::to_string(p.x) + ", " + std::to_string(p.y) + ", " +
                    std::to_string(p.z) +
                    "); the state is unchanged (enlarge set_domain, make the axis periodic, or let grains "
                    "leave: set_domain(..., on_escape=\"remove\") or an outlet)",
                "outside_domain", r);
}

void check_state(Simulation& sim, const StepContext& ctx) {
  const Model& model = sim.model;
  auto& grains = sim.scratch().grains;
  const std::int64_t n = owned_grains(sim);  // a distributed simulation's ghosts are their own rank's to check
  const float lo[3] = {model.domain_lo.x, model.domain_lo.y, model.domain_lo.z};
  const float hi[3] = {model.domain_hi.x, model.domain_hi.y, model.domain_hi.z};
  // per fixed block: the non-finite grain and the refused escaped grain of lowest user
  // index (storage order is spatial, so "first" means the user's numbering), the counts
  // of non-finite, refused and passed escaped grains
  constexpr std::int64_t kBlock = 4096;
  const std::int64_t n_blocks = (n + kBlock - 1) / kBlock;
  std::vector<std::int64_t> first_bad(static_cast<size_t>(n_blocks), -1), first_out(first_bad), count_bad(first_bad),
      count_out(first_bad), count_passed(first_bad);
  const std::pair<F8, F8> bounds = record_bounds(model);
  const bool remove = model.on_escape == EscapePolicy::kRemove;
  const bool outlets = model.any_outlet();
  parallel_blocks(sim.threads, n, kBlock, [&](std::int64_t b, std::int64_t i0, std::int64_t i1) {
    std::int64_t bad = -1, out = -1, n_bad = 0, count = 0, passed = 0;
    geom::EvalScratch es;
    // a block cleared on lanes has nothing to report; any other is tested grain by grain
    const std::int64_t end = certainly_passes(grains, i0, i1, bounds.first, bounds.second) ? i0 : i1;
    for (std::int64_t i = i0; i < end; ++i) {
      const Vec3 p = grains.pos[i].x;
      if (!finite3(p) || !finite3(grains.body[i].v) || !finite3(grains.body[i].w)) {
        bad = lowest_user_index(sim, bad, i);
        ++n_bad;
        continue;
      }
      const float c[3] = {p.x, p.y, p.z};
      for (int d = 0; d < 3; ++d)
        if (!model.periodic[d] && (c[d] < lo[d] || c[d] > hi[d])) {
          if (remove || (outlets && model.outlet_at(p, es) >= 0)) {
            ++passed;  // the removal takes it
          } else {
            out = lowest_user_index(sim, out, i);
            ++count;
          }
          break;
        }
    }
    first_bad[b] = bad;
    first_out[b] = out;
    count_bad[b] = n_bad;
    count_out[b] = count;
    count_passed[b] = passed;
  });
  std::int64_t bad_value = -1, outside = -1, n_bad = 0, n_outside = 0, n_passed = 0;
  for (std::int64_t b = 0; b < n_blocks; ++b) {
    bad_value = lowest_user_index(sim, bad_value, first_bad[b]);
    outside = lowest_user_index(sim, outside, first_out[b]);
    n_bad += count_bad[b];
    n_outside += count_out[b];
    n_passed += count_passed[b];
  }
  GrainRefusal non_finite, escaped;
  const auto found = [&](std::int64_t i, std::int64_t count) {
    return GrainRefusal{sim.state.ids[i], count, sim.state.x[i], grains.pos[i].x};
  };
  if (bad_value >= 0) non_finite = found(bad_value, n_bad);
  if (outside >= 0) escaped = found(outside, n_outside);
  if (sim.dist) {  // every rank refuses the step, for the same grain, or none does
    agree_on_step(sim, LocalRefusal{non_finite, escaped});
  } else {
    if (non_finite.grain >= 0) refuse_non_finite(non_finite);
    if (escaped.grain >= 0) refuse_escape(escaped);
  }
  sim.scratch().removal.escaped = n_passed;
  // wrap periodic axes
  if (any_periodic(model))
    parallel_for(sim.threads, n, [&](std::int64_t i) {
      Vec3& p = grains.pos[i].x;
      float* c[3] = {&p.x, &p.y, &p.z};
      for (int d = 0; d < 3; ++d)
        if (model.periodic[d]) {
          const float L = hi[d] - lo[d];
          float u = *c[d] - lo[d];
          u -= L * std::floor(u / L);
          if (u >= L) u = 0.0f;
          *c[d] = lo[d] + u;
        }
    });
  (void)ctx;
}

}  // namespace peclet::dem
