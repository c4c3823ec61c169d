// SPDX-License-Identifier: MIT
// The free rotation of a shaped grain over one step: the gyroscopic term of a full inertia.
//
// A sphere's spin never changes between contacts, so its orientation only has to follow
// it (commit.cpp). A body with three different moments tumbles: its angular velocity
// changes with no torque at all (Euler's equations), and an integrator that merely turns
// the body by w dt pumps energy in or out and lets |L| drift. The splitting of
// Dullweber, Leimkuhler and McLachlan (J. Chem. Phys. 107, 5840, 1997) does not. In the
// principal frame the kinetic energy is a sum of three terms L_k^2 / (2 I_k), and the flow
// of each alone is exact and elementary: a turn of the body about its axis k at the rate
// L_k / I_k, which turns the body-frame angular momentum about that axis the other way.
// Composing them symmetrically, k = 1, 2 for half a step, 3 for a whole step, then 2 and 1
// for half a step each, gives a second-order symplectic, time-reversible integrator whose
// every sub-step is a rotation: |L| is conserved exactly (to rounding) and the energy
// error stays bounded, with no drift, over any number of steps. The intermediate-axis
// flip of a free box (tests/dem/test_rotation.py) is its test.
//
// The contact impulses of the step are in the angular velocity the velocity pass left
// (solved at the start-of-step orientation), so the commit turns that angular momentum,
// L = R I R^T w, through the free flow over dt and stores the new world angular velocity
// w' = R' I^-1 R'^T L. The arithmetic is in double precision: the state keeps floats, so a
// step rounds once, not at each of its sub-steps. A grain of zero inverse mass (and so zero
// inverse inertia) is kinematic: it keeps its angular velocity and turns by it.
#include <cmath>

#include "shapes.h"

namespace peclet::dem {

namespace {

struct Qd {
  double x, y, z, w;
};

inline Qd mul(const Qd& a, const Qd& b) {
  return {a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y, a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
          a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w, a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z};
}

// R(q) v and R(q)^T v for a unit quaternion.
inline void rotate(const Qd& q, const double v[3], double out[3], bool transpose) {
  const double s = transpose ? -1.0 : 1.0;
  const double qx = s * q.x, qy = s * q.y, qz = s * q.z, qw = q.w;
  // v + 2 q_v x (q_v x v + w v)
  const double tx = qy * v[2] - qz * v[1] + qw * v[0];
  const double ty = qz * v[0] - qx * v[2] + qw * v[1];
  const double tz = qx * v[1] - qy * v[0] + qw * v[2];
  out[0] = v[0] + 2.0 * (qy * tz - qz * ty);
  out[1] = v[1] + 2.0 * (qz * tx - qx * tz);
  out[2] = v[2] + 2.0 * (qx * ty - qy * tx);
}

// The exact flow of L_k^2 / (2 I_k) for time tau: the body turns about its axis k by
// theta = tau L_k / I_k, and L (body frame) turns about that axis by -theta.
inline void turn_about(int k, double tau, const double inv[3], double L[3], Qd& q) {
  const double theta = tau * inv[k] * L[k];
  const double c = std::cos(theta), s = std::sin(theta);
  const int a = (k + 1) % 3, b = (k + 2) % 3;
  const double la = L[a], lb = L[b];
  L[a] = c * la + s * lb;
  L[b] = c * lb - s * la;
  double h[3] = {0.0, 0.0, 0.0};
  h[k] = std::sin(0.5 * theta);
  q = mul(q, Qd{h[0], h[1], h[2], std::cos(0.5 * theta)});
}

inline Qd normalised(Qd q) {
  const double n = 1.0 / std::sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w);
  return {n * q.x, n * q.y, n * q.z, n * q.w};
}

}  // namespace

void rotate_rigid_body(Quat& q, Vec3& w, Vec3 inv_moments, float dt) {
  Qd qd = normalised({q.x, q.y, q.z, q.w});
  const double ww[3] = {w.x, w.y, w.z};
  const double inv[3] = {inv_moments.x, inv_moments.y, inv_moments.z};
  if (!(inv[0] > 0.0 && inv[1] > 0.0 && inv[2] > 0.0)) {
    // kinematic: a turn by |w| dt about w, w kept
    const double wl = std::sqrt(ww[0] * ww[0] + ww[1] * ww[1] + ww[2] * ww[2]);
    if (wl > 0.0) {
      const double half = 0.5 * wl * dt, s = std::sin(half) / wl;
      qd = normalised(mul(Qd{s * ww[0], s * ww[1], s * ww[2], std::cos(half)}, qd));
    }
    q = {static_cast<float>(qd.x), static_cast<float>(qd.y), static_cast<float>(qd.z), static_cast<float>(qd.w)};
    return;
  }
  double wb[3], L[3];
  rotate(qd, ww, wb, true);
  for (int k = 0; k < 3; ++k) L[k] = wb[k] / inv[k];
  const double h = dt;
  turn_about(0, 0.5 * h, inv, L, qd);
  turn_about(1, 0.5 * h, inv, L, qd);
  turn_about(2, h, inv, L, qd);
  turn_about(1, 0.5 * h, inv, L, qd);
  turn_about(0, 0.5 * h, inv, L, qd);
  qd = normalised(qd);
  for (int k = 0; k < 3; ++k) wb[k] = inv[k] * L[k];
  double wn[3];
  rotate(qd, wb, wn, false);
  q = {static_cast<float>(qd.x), static_cast<float>(qd.y), static_cast<float>(qd.z), static_cast<float>(qd.w)};
  w = {static_cast<float>(wn[0]), static_cast<float>(wn[1]), static_cast<float>(wn[2])};
}

}  // namespace peclet::dem
