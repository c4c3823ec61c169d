// SPDX-License-Identifier: MIT
// Periodic geometry: the minimum image of a separation, on one value or on SIMD lanes.
//
// The pair search's filter (contacts.cpp), its contact arithmetic and the position pass
// (position_solver.cpp) all take the minimum image of a pair's separation, and the filter
// and the arithmetic must agree bit for bit on which pairs are in reach. So there is one
// formula, x - L nearbyint(x / L) on an axis of period L, and its lane versions compute
// it with the same float operations lane by lane.
#pragma once

#include <cmath>

#include "peclet/core/simd.h"
#include "peclet/dem/model.h"

namespace peclet::dem {

inline bool any_periodic(const Model& model) { return model.periodic[0] || model.periodic[1] || model.periodic[2]; }

// Whether the pair search uses the half stencil on a grid of `dims` cells (contacts.cpp):
// not when a periodic axis has fewer than three cells, which would meet a cell twice.
inline bool uses_half_stencil(const Model& model, const int (&dims)[3]) {
  for (int d = 0; d < 3; ++d)
    if (model.periodic[d] && dims[d] < 3) return false;
  return true;
}

// The minimum image of a separation on an axis of period L. Within a quarter period the
// quotient rounds to zero and the result is x + 0 (the sum turns -0 into +0, as the
// formula does), so neighbours skip the division and the rounding (a library call on
// SSE2).
inline float wrap_axis(float x, float L) {
  return std::fabs(x) < 0.25f * L ? x + 0.0f : x - L * std::nearbyint(x / L);
}
// The same on four or eight lanes (F: F4 or F8), bit for bit; the full formula runs when
// any lane needs it. Below 2^23, adding and subtracting 2^23 rounds a magnitude to an
// integer, ties to even, as nearbyint does; from 2^23 on every float is an integer already.
template <class F>
inline F wrap_axis(F x, float L) {
  using Ops = Lanes<F>;
  const F zero = Ops::splat(0.0f);
  const typename Ops::M near = Ops::abs(x) < Ops::splat(0.25f * L);
  if (Ops::all(near)) return x + zero;
  const F l = Ops::splat(L), two23 = Ops::splat(8388608.0f);
  const F q = x / l, mag = Ops::abs(q);
  const F r = Ops::select(mag < two23, (mag + two23) - two23, mag);
  return Ops::select(near, x + zero, x - l * Ops::select(q < zero, -r, r));
}
// d: a Vec3, or a V4 or V8 of separations
template <class V>
inline V minimum_image(const Model& model, V d) {
  const Vec3 ext = model.domain_hi - model.domain_lo;
  if (model.periodic[0]) d.x = wrap_axis(d.x, ext.x);
  if (model.periodic[1]) d.y = wrap_axis(d.y, ext.y);
  if (model.periodic[2]) d.z = wrap_axis(d.z, ext.z);
  return d;
}

}  // namespace peclet::dem
