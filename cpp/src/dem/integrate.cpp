// SPDX-License-Identifier: MIT
// Time integration: the explicit half of the step around the contact solve.
//
// predict_velocities() copies the state into the solver's per-grain records and adds
// gravity (v* = v + g dt) to every grain with mass; a grain of zero inverse mass is
// kinematic: it keeps the velocity the user gave it. The solved velocities then move the
// grains (x' = x + v dt, symplectic Euler) and turn their orientations (in commit_step,
// with integrate_orientation of step.h), and the position pass corrects x' without
// touching v, so overlap removal never creates kinetic energy.
#include <cmath>

#include "step.h"

namespace peclet::dem {

void predict_velocities(Simulation& sim, const StepContext& ctx) {
  auto& s = sim.s;
  const std::int64_t n = sim.size();
  s.body.resize(static_cast<size_t>(n));
  s.pos.resize(static_cast<size_t>(n));
  s.radius.resize(static_cast<size_t>(n));
  const bool user_inertia = !sim.inv_inertia.empty();
  const Vec3 dv = ctx.dynamics ? ctx.dt * sim.gravity : Vec3{};
  const float base = sim.base_radius * sim.global_scale;
  parallel_for(sim.threads, n, [&](std::int64_t i) {
    const float r = base * sim.scale[i];
    const float im = sim.inv_mass[i];
    BodyState& b = s.body[i];
    b.inv_mass = im;
    // a uniform solid sphere of the grain's actual radius: I = (2/5) m r^2
    b.inv_inertia = user_inertia ? sim.inv_inertia[i] : 2.5f * im / (r * r);
    b.v = im > 0.0f ? sim.v[i] + dv : sim.v[i];
    b.w = sim.w[i];
    s.pos[i] = {sim.x[i], r};
    s.radius[i] = r;
  });
}

void integrate_positions(Simulation& sim, const StepContext& ctx) {
  auto& s = sim.s;
  if (!ctx.dynamics) return;
  const float dt = ctx.dt;
  parallel_for(sim.threads, sim.size(), [&](std::int64_t i) {
    s.pos[i].x = sim.x[i] + dt * s.body[i].v;
  });
}

}  // namespace peclet::dem
