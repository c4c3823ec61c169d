// SPDX-License-Identifier: MIT
// Time integration: the explicit half of the step around the contact solve.
//
// predict_velocities() copies the state into the solver's per-grain records and adds
// gravity (v* = v + g dt) to every grain with mass, after the thermostat's rescaling if
// one is on (thermostat.cpp); a grain of zero inverse mass is kinematic: it keeps the
// velocity the user gave it. The solved velocities then move the
// grains (x' = x + v dt, symplectic Euler) and turn their orientations (commit_step,
// commit.cpp), and the position pass corrects x' without touching v, so overlap removal
// never creates kinetic energy.
#include <cmath>

#include <type_traits>

#include "stages.h"

namespace peclet::dem {

void predict_velocities(Simulation& sim, const StepContext& ctx) {
  auto& grains = sim.scratch().grains;
  const State& state = sim.state;
  const std::int64_t n = sim.size();
  grains.body.resize(static_cast<size_t>(n));
  grains.pos.resize(static_cast<size_t>(n));
  grains.radius.resize(static_cast<size_t>(n));
  const bool user_inertia = !state.inv_inertia.empty();
  const Vec3 dv = ctx.dynamics ? ctx.dt * sim.model.gravity : Vec3{};
  const float base = sim.model.base_radius * sim.model.global_scale;
  const ThermostatScale heat = thermostat_scale(sim, ctx);  // thermostat.cpp
  const bool shaped = !state.shape.empty();
  // one kernel per case, so that a simulation of spheres runs the loop it always ran
  const auto predict = [&](auto has_shapes) {
    constexpr bool kShaped = decltype(has_shapes)::value;
    parallel_for(sim.threads, n, [&](std::int64_t i) {
      // a shaped grain's radius is its bounding sphere's (shape.h)
      const float r = kShaped && state.shape[i] != 0
                          ? sim.model.shape(state.shape[i]).bounding_radius * (sim.model.global_scale * state.scale[i])
                          : base * state.scale[i];
      const float im = state.inv_mass[i];
      BodyState& b = grains.body[i];
      b.inv_mass = im;
      // a uniform solid sphere of the grain's actual radius: I = (2/5) m r^2
      b.inv_inertia = user_inertia ? state.inv_inertia[i] : 2.5f * im / (r * r);
      const Vec3 v = heat.on && im > 0.0f ? heat.mean + heat.factor * (state.v[i] - heat.mean) : state.v[i];
      b.v = im > 0.0f ? v + dv : v;
      b.w = state.w[i];
      grains.pos[i] = {state.x[i], r};
      grains.radius[i] = r;
    });
  };
  if (shaped) predict(std::true_type{});
  else predict(std::false_type{});
}

void integrate_positions(Simulation& sim, const StepContext& ctx) {
  auto& grains = sim.scratch().grains;
  if (!ctx.dynamics) return;
  const float dt = ctx.dt;
  const State& state = sim.state;
  parallel_for(sim.threads, sim.size(), [&](std::int64_t i) {
    grains.pos[i].x = state.x[i] + dt * grains.body[i].v;
  });
}

}  // namespace peclet::dem
