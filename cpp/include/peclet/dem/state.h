// SPDX-License-Identifier: MIT
// The state: what evolves, and all a checkpoint must carry besides the model for a
// continuation that is bit-identical to a run never interrupted.
//
// Storage order. The grain arrays (positions, velocities, spins, orientations, inverse
// masses, scales, inverse inertias, material ids, shape ids) are flat and in *storage
// order*, which is spatial: every step ends by permuting the grains into that step's cell
// order (commit_step, commit.cpp), so grains that touch are close in memory and every
// stage after the cell sort reads memory nearly in order. ids[i] is the user's index of
// stored grain i; the bindings translate at the boundary, so users only ever see their own order.
//
// The warm-start memory is state, not scratch: a step's impulses start from the last
// step's, so a continuation that lost them would take a different path. It is kept CSR
// by grain, in storage order, which is why it is renumbered with the grains.
//
// The state holds no step scratch and no threads: it is the part of a simulation that
// another process would need to hold some of the grains (a rank of a domain
// decomposition holds the state of its grains, and the model whole).
#pragma once

#include <algorithm>
#include <climits>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "peclet/core/vec3.h"

namespace peclet::dem {

// A contact's impulses: last step's, as this step's warm start (zeros if it had none),
// or this step's, at the end of its velocity pass. 16 bytes, so the row build reads a
// block's eight warm starts as one transpose (velocity_solver.cpp).
struct alignas(16) WarmStart {
  float lambda_n;
  Vec3 lambda_t;
};

// The impulses of every contact of the last committed step, CSR by grain (storage
// indices): an entry per contact, under one of its grains, oriented for that grain
// (commit.cpp). An entry is its partner (the other grain, or -(1 + part) for a wall
// part) and its impulses, in two arrays, so that the match tests a grain's partners as
// one group (warm_starts.cpp); past the last partner come kGroup that match none.
struct WarmStartMemory {
  static constexpr int kGroup = 8;
  static constexpr std::int32_t kNoPartner = INT32_MIN;

  std::vector<std::int32_t> start;    // grain i's entries are [start[i], start[i + 1])
  std::vector<std::int32_t> partner;  // per entry, then kGroup of kNoPartner
  std::vector<WarmStart> impulse;     // per entry
  // each entry's rolling impulse, or empty when all are zero: a step without rolling rows
  // leaves it empty (12 bytes a contact that a simulation without rolling resistance does
  // not write), and so does a checkpoint that holds only zeros
  std::vector<Vec3> rolling;
  // each entry's bond (1: its cohesion holds the pair, materials.h), or empty when none
  // is: a simulation without cohesion keeps no byte of it
  std::vector<std::uint8_t> bonded;
  float dt = 0.0f;  // the step the impulses were accumulated over (0: none); scales them

  std::size_t entries() const { return impulse.size(); }
  void size_entries(std::size_t n) {
    partner.resize(n + kGroup);
    std::fill(partner.end() - kGroup, partner.end(), kNoPartner);
    impulse.resize(n);
  }
  Vec3 rolling_of(std::int32_t entry) const { return rolling.empty() ? Vec3{} : rolling[entry]; }
  bool bonded_at(std::int32_t entry) const { return !bonded.empty() && bonded[entry] != 0; }
  // No entries, for `grains` grains.
  void forget(std::size_t grains) {
    start.assign(grains + 1, 0);
    size_entries(0);
    rolling.clear();
    bonded.clear();
  }
};

struct State {
  std::vector<Vec3> x, v, w;
  std::vector<Quat> q;
  std::vector<float> inv_mass, scale;
  std::vector<float> inv_inertia;  // explicit values, or empty: solid spheres of the real radius
  std::vector<std::uint8_t> material;  // material ids (materials.h), or empty: every grain is material 0
  std::vector<std::int32_t> shape;  // each grain's shape id (Model::shapes), or empty: all spheres
  std::vector<std::int32_t> ids;   // ids[i]: the user's index of stored grain i
  double time = 0.0;
  WarmStartMemory warm;

  std::int64_t size() const { return static_cast<std::int64_t>(x.size()); }
  int material_of(std::int64_t i) const { return material.empty() ? 0 : material[static_cast<size_t>(i)]; }
};

}  // namespace peclet::dem
