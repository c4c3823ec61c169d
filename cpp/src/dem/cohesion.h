// SPDX-License-Identifier: MIT
// Cohesion in the position-based solver: a bond as an attractive bound of the normal impulse.
//
// A contact row's normal impulse is bounded below by zero: the grains push, never pull.
// A bonded contact (materials.h says when a bond forms and breaks) lowers that bound to
// lo = -F(s) dt, with F the cohesion law's force at the contact's gap s at detection. The
// relax sweeps then move the impulse toward the same targets as for any contact (close a
// gap no faster than gap / dt, stop a touching pair's approach), and may pull, by at most
// F dt, where the grains would separate. So a bond
//   - holds a touching pair together against a pull up to F (the constraint's answer),
//   - accelerates an apart pair toward each other by F dt / m, but never past closing
//     the gap in the step (the speculative target caps the pull),
// and it is the force F(s) of the law applied at the start-of-step separation, as an
// explicit force would be. That is what keeps the energy honest: F falls with s, so
// evaluated at the start of a step it does less work than the potential releases while
// the grains approach and more than it stores while they separate (symplectic Euler on a
// monotone attraction dissipates both ways); a bond forming at contact lowers the
// potential; a bond breaking at its rupture distance leaves it continuous.
// tests/dem/test_cohesion.py checks the balance against the law's potential.
//
// Friction and rolling resistance of a touching bonded pair act on the compressive load
// the grains carry, which is the net normal impulse plus what the bond pulls with: the
// cones' load is lambda_n + F dt (adh), so a bond that holds grains together also lets
// them carry shear, as the cohesion c of Mohr-Coulomb does in bulk. An apart pair has no
// contact to rub on: adh = 0 and its cones close.
//
// History. A contact's bond is one byte of the warm-start memory (State::warm.bonded),
// written by commit_step: a bond held this step, or formed by a contact that touched
// (its gap within the resting slop) or carried a compressive impulse. A pair that falls
// out of the contacts (its gap beyond every reach, which covers every rupture distance:
// Scratch::Materials::reach) has no entry and no bond.
#pragma once

#include <algorithm>
#include <cstdint>

#include "peclet/dem/materials.h"
#include "scratch.h"
#include "stages.h"

namespace peclet::dem {

// A contact's cohesion this step: no law, a law and no bond, or a bond that holds.
enum Bond : std::uint8_t { kBondNone = 0, kBondFree = 1, kBondHeld = 2 };

struct ContactCohesion {
  float lo = 0.0f, adh = 0.0f;
  Bond bond = kBondNone;
};

// Touching: within the resting slop of the solver (velocity_solver.cpp, "Resting gaps").
inline float touching_gap(const ContactPoint& c) { return kRestingSlop * (c.ra + c.rb); }

// Contact c under `law`, bonded last step or not, for a step of dt.
inline ContactCohesion contact_cohesion(const Cohesion& law, const ContactPoint& c, bool was_bonded, float dt) {
  if (!law.any()) return {};
  const float touch = touching_gap(c);
  const bool touching = c.gap <= touch;
  if (!((was_bonded || touching) && c.gap <= std::max(law.rupture_distance, touch))) return {0.0f, 0.0f, kBondFree};
  const float impulse = law.force(c.gap, c.ra, c.rb) * dt;
  return {-impulse, touching ? impulse : 0.0f, kBondHeld};
}

// Whether contact k is bonded at the end of its step: held, or formed by a compressive impulse.
inline bool bonded_after(const Scratch& s, std::int64_t k) {
  const std::uint8_t b = s.contacts.bond[static_cast<size_t>(k)];
  return b == kBondHeld || (b == kBondFree && s.contacts.impulse[static_cast<size_t>(k)].lambda_n > 0.0f);
}

}  // namespace peclet::dem
