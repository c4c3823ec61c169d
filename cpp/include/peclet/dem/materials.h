// SPDX-License-Identifier: MIT
// Materials: per-grain material ids, a symmetric table of pair materials, and cohesion.
//
// A grain carries a material id (State::material; empty while every grain is material 0),
// a wall may carry one (Wall::material, -1 while it keeps its own restitution and
// friction), and a contact takes its coefficients from the pair of its two ids. The
// table is dense and symmetric, indexed by the ids: a pair that set_pair_material never
// named follows the global Material (set_material_params), which so seeds every pair.
// An id exists once set_pair_material has named it (0 always does): a simulation never
// holds a grain or wall of a material nobody described.
//
// What belongs to one material whatever it touches is a field of Species, indexed by the
// id; what belongs to a pair is a field of PairMaterial. A contact model with elastic
// constants would keep each material's Young's modulus and Poisson ratio in Species and
// combine two of them per contact, as the solver combines nothing today (its pair
// coefficients are given per pair).
//
// Cohesion is a pair property: a law that lets the normal impulse of a bonded contact go
// negative, down to -F dt, with F the law's force at the contact's gap (the solver's side
// of it is in cpp/src/dem/cohesion.h). Two laws:
//
//   liquid bridge  a pendular bridge of volume V, surface tension gamma and contact angle
//                  theta. Its force is the closed form of Willett, Darton, Hill & Seville,
//                  Langmuir 16 (2000) 9396, for spheres of radii R1, R2 taken at their
//                  harmonic mean R = 2 R1 R2 / (R1 + R2) (a plane: R = 2 R1):
//                      F(s) = 2 pi R gamma cos(theta) / (1 + 2.1 S + 10 S^2),
//                      S = (s / 2) sqrt(R / V),
//                  at the surface separation s (s <= 0: F(0)). It ruptures beyond
//                  s_c = (1 + theta / 2) V^(1/3) (Lian, Thornton & Adams, J. Colloid
//                  Interface Sci. 161 (1993) 138) unless a rupture distance is given.
//   adhesion       a dry adhesion of constant pull-off force F = F0 + k R*, with
//                  R* = R1 R2 / (R1 + R2) (a plane: R1): a force given outright (k = 0),
//                  or from the work of adhesion W as JKR's 1.5 pi W R* or DMT's
//                  2 pi W R* (F0 = 0). It ruptures once the grains are apart by more than
//                  its rupture distance (default 0: once they no longer touch).
//
// A bond forms when its grains touch, holds while they stay within its rupture distance
// and breaks beyond it; it forms again only at the next touch (the convention of Lian et
// al. and Willett et al.: the liquid of a bridge is gathered at contact).
#pragma once

#include <cmath>
#include <cstdint>
#include <vector>

namespace peclet::dem {

enum class CohesionLaw : std::int32_t { kNone = 0, kLiquidBridge = 1, kAdhesion = 2 };

struct Cohesion {
  CohesionLaw law = CohesionLaw::kNone;
  // liquid bridge: gamma, theta (radians), V
  float surface_tension = 0.0f, contact_angle = 0.0f, volume = 0.0f;
  // adhesion: F = pull_off_force + pull_off_per_radius * R*
  float pull_off_force = 0.0f, pull_off_per_radius = 0.0f;
  // the surface separation beyond which a bond breaks (a liquid bridge's default is set
  // when the law is made: Lian's s_c)
  float rupture_distance = 0.0f;

  bool any() const { return law != CohesionLaw::kNone; }
  static constexpr float kPi = 3.14159265358979f;

  // The force of the law at surface separation `gap` between spheres of radii ra and rb
  // (rb = 0: a plane), for a bond within its rupture distance.
  float force(float gap, float ra, float rb) const {
    if (law == CohesionLaw::kLiquidBridge) {
      const float r = rb > 0.0f ? 2.0f * ra * rb / (ra + rb) : 2.0f * ra;
      const float s = gap > 0.0f ? 0.5f * gap * std::sqrt(r / volume) : 0.0f;
      return 2.0f * kPi * r * surface_tension * std::cos(contact_angle) / (1.0f + s * (2.1f + 10.0f * s));
    }
    if (law == CohesionLaw::kAdhesion) {
      const float r_star = rb > 0.0f ? ra * rb / (ra + rb) : ra;
      return pull_off_force + pull_off_per_radius * r_star;
    }
    return 0.0f;
  }
};

// The coefficients of a contact between two materials.
struct PairMaterial {
  float restitution = 0.0f;       // Newton e in [0, 1]
  float friction = 0.0f;          // Coulomb mu >= 0
  float rolling_friction = 0.0f;  // mu_r >= 0
  Cohesion cohesion;
};

// One material on its own (see the essay): whether set_pair_material has named it.
struct Species {
  bool defined = false;
};

struct MaterialTable {
  static constexpr int kMaxMaterials = 256;  // ids are bytes

  std::vector<Species> species{Species{true}};  // by id; material 0 always exists
  std::vector<PairMaterial> pairs{PairMaterial{}};  // dense, species.size()^2, symmetric
  std::vector<std::uint8_t> given{0};  // per pair: set by set_pair_material, or following the global material

  int count() const { return static_cast<int>(species.size()); }
  bool defined(int id) const { return id >= 0 && id < count() && species[static_cast<size_t>(id)].defined; }
  size_t pair_index(int a, int b) const { return static_cast<size_t>(a) * species.size() + static_cast<size_t>(b); }
  // Names materials a and b (growing the table) and gives their pair these coefficients.
  void set_pair(int a, int b, const PairMaterial& m);
  // Any given pair with cohesion.
  bool any_cohesion() const;
};

// A Berendsen-like thermostat on the grains' granular temperature (thermostat.cpp).
struct Thermostat {
  bool on = false;
  float temperature = 0.0f;    // target: (1/3) sum m |v - u|^2 / sum m, u the mean velocity
  float coupling_time = 0.0f;  // tau: the temperature relaxes to the target as exp(-t / tau)
};

}  // namespace peclet::dem
