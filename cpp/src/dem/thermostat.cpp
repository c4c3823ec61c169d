// SPDX-License-Identifier: MIT
// The thermostat: a Berendsen-like rescaling of the grains' velocity fluctuations.
//
// Granular gases cool: every inelastic collision takes energy out (Haff's law). A study
// of a driven steady state needs the energy put back, and the simplest way that leaves
// the dynamics between collisions alone is Berendsen's (Berendsen, Postma, van Gunsteren,
// DiNola & Haak, J. Chem. Phys. 81 (1984) 3684): at the start of each step the velocities'
// fluctuations about the mean are scaled by
//     lambda = sqrt(1 + (dt / tau) (T0 / T - 1)),
// so that the granular temperature relaxes to the target T0 as dT/dt = (T0 - T) / tau.
// Here T = (1/3) sum m |v - u|^2 / sum m over the grains with mass, u their mass-weighted
// mean velocity (which the rescaling keeps: no momentum is created); spins are left alone.
// In a gas that cools at the rate zeta(T) (dT/dt = -zeta T) the steady state is
// T = T0 / (1 + zeta tau) (tests/dem/test_thermostat.py). A bed at T = 0 stays at 0: there
// is no fluctuation to scale.
//
// The sums run in fixed blocks of grains in double precision and are combined in block
// order, so the factor, and the step, are the same at every thread count.
#include <algorithm>
#include <cmath>
#include <vector>

#include "stages.h"

namespace peclet::dem {

ThermostatScale thermostat_scale(const Simulation& sim, const StepContext& ctx) {
  const Thermostat& thermostat = sim.model.thermostat;
  ThermostatScale scale;
  if (!thermostat.on || !ctx.dynamics) return scale;
  const State& state = sim.state;
  const std::int64_t n = sim.size();
  constexpr std::int64_t kBlock = 4096;
  constexpr int kSums = 5;  // mass, mass * v (3), mass * |v|^2
  const std::int64_t n_blocks = (n + kBlock - 1) / kBlock;
  std::vector<double> partial(static_cast<size_t>(n_blocks) * kSums, 0.0);
  parallel_blocks(sim.threads, n, kBlock, [&](std::int64_t b, std::int64_t lo, std::int64_t hi) {
    double* sum = &partial[static_cast<size_t>(b) * kSums];
    for (std::int64_t i = lo; i < hi; ++i) {
      const float im = state.inv_mass[i];
      if (!(im > 0.0f)) continue;  // kinematic grains are driven, not heated
      const double m = 1.0 / static_cast<double>(im);
      const Vec3 v = state.v[i];
      sum[0] += m;
      sum[1] += m * v.x, sum[2] += m * v.y, sum[3] += m * v.z;
      sum[4] += m * (static_cast<double>(v.x) * v.x + static_cast<double>(v.y) * v.y + static_cast<double>(v.z) * v.z);
    }
  });
  double total[kSums] = {};
  for (std::int64_t b = 0; b < n_blocks; ++b)
    for (int k = 0; k < kSums; ++k) total[k] += partial[static_cast<size_t>(b) * kSums + k];
  if (!(total[0] > 0.0)) return scale;
  const double ux = total[1] / total[0], uy = total[2] / total[0], uz = total[3] / total[0];
  const double temperature = (total[4] / total[0] - (ux * ux + uy * uy + uz * uz)) / 3.0;
  if (!(temperature > 0.0)) return scale;
  const double ratio = static_cast<double>(ctx.dt) / thermostat.coupling_time;
  const double lambda2 = 1.0 + ratio * (thermostat.temperature / temperature - 1.0);
  scale.on = true;
  scale.mean = {static_cast<float>(ux), static_cast<float>(uy), static_cast<float>(uz)};
  scale.factor = static_cast<float>(std::sqrt(std::max(lambda2, 0.0)));
  return scale;
}

}  // namespace peclet::dem
