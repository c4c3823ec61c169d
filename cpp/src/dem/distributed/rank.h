// SPDX-License-Identifier: MIT
// A rank's part of a simulation spread over several processes: what it holds besides the
// model and its grains' state, and the functions the stages call where ranks meet.
//
// The design is in decompose.cpp's essay and docs/distributed.md. In short: every rank
// holds the whole model, and the state of the grains in its slabs, stored by their
// one-process storage index (`key`); each step it agrees with the others on the grid and
// the slab cut, sends grains that crossed a cut to their new rank, takes the layer of
// grains just above its last slab as ghosts, and then runs the one-process stages on its
// share, exchanging the ghost layer's velocities or positions between the two phases of
// every sweep. A single process has no Distributed at all (Simulation::dist is null).
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "../grid.h"
#include "peclet/core/vec3.h"
#include "peclet/dem/transport.h"

namespace peclet::dem {

class Simulation;
struct StepContext;
struct State;

// One cut between two ranks' slabs: the layer of grains just above it is the first layer
// of the upper rank's first slab, which the lower rank's last slab also touches.
struct Boundary {
  int peer = -1;            // the rank on the other side, -1: no cut there
  int cut = 0;              // the first slab above the cut
  std::int64_t grains = 0;  // in the layer just above it
};

// This step's decomposition, the same on every rank but for the last group of fields.
struct Decomposition {
  float margin = 0.0f;    // the largest reach of any rank's grain (the grid's margin)
  GridGeometry geometry;  // the grid every rank builds
  std::vector<std::int64_t> below;       // per layer of the grid, and one past: grains below it
  std::vector<std::int32_t> slab_layer;  // every slab's first layer, and the end
  std::vector<std::int32_t> first_slab;  // per rank, and one past: its first slab
  bool spread = false;  // more than one rank owns slabs: sweeps exchange halos, agree on stopping

  // this rank's
  int slab_lo = 0, slab_hi = 0;  // its slabs
  bool whole = true;             // it owns every slab, so it runs them as one process does
  std::vector<std::int32_t> window_of_layer;  // per layer of the grid, its layer in this rank's window, or -1
  int window_layers = 1;                      // its own layers and the ghost layer
  Boundary down, up;        // the cut below its first slab, and the cut above its last
  std::int64_t owned = 0;   // its grains: the first `owned` stored; the ghosts follow
  std::int64_t first_key = 0, up_first_key = 0;  // the new keys of its first slot and of the first ghost
};

// What sweeps exchange between their phases across the cuts (halo.cpp).
enum class Halo { kNone, kBodies, kPositions };

// Adds the seconds of its lifetime to `seconds`: the time a rank spends talking.
class TalkTimer {
 public:
  explicit TalkTimer(double& seconds) : seconds_(seconds), t0_(std::chrono::steady_clock::now()) {}
  ~TalkTimer() { seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count(); }

 private:
  double& seconds_;
  std::chrono::steady_clock::time_point t0_;
};

struct Distributed {
  explicit Distributed(Transport* t) : transport(t) {}

  Transport* transport;    // not owned: the Python object that made it keeps it alive
  std::int64_t n_global = 0;   // grains over all ranks
  bool user_inertia = false;   // explicit inverse inertias, on every rank whatever it holds
  std::vector<std::int32_t> key;  // per stored grain, its storage index in the one-process order
  Decomposition layout;

  // per grain of the step (owned, then ghosts), its key after the commit (commit.cpp),
  // and its key in the step (what the last step's contacts are ordered by)
  std::vector<std::int32_t> committed_key, step_keys;
  std::vector<std::int32_t> ghost_ids;  // the user indices of the last committed step's ghosts

  // found during a step, agreed on at its end (agreement.cpp)
  std::int64_t wall_nan_grain = -1;  // lowest user index whose wall evaluated to NaN
  std::int32_t wall_nan_wall = -1;
  float max_overlap = 0.0f;  // of every rank's rows

  struct Traffic {
    std::int64_t bytes = 0, messages = 0;  // point-to-point, sent by this rank
    std::int64_t migrated = 0, ghosts = 0;  // grains arrived from other ranks, ghosts received
    double seconds = 0.0;  // in the step's exchanges and its collective calls, waits included
  } traffic, step_traffic;  // this rank's in this step; all ranks' in the last committed step (the
                            // slowest rank's seconds)
  std::int64_t warm_starts = 0;  // all ranks' warm-started contacts of the last step

  // exchange buffers, kept between steps
  std::vector<char> halo_out, halo_in;
};

// decompose.cpp: the step's decomposition and its grains (before the stages); the ghosts
// left out again (after a refused step; commit_step keeps its own grains itself).
void distribute_grains(Simulation& sim, const StepContext& ctx);
void drop_ghosts(Simulation& sim);
// A failure on this rank alone (a broken invariant, memory refused), which would leave the
// others waiting in their next exchange: said on stderr, then every rank's process ends.
[[noreturn]] void abort_ranks(const Simulation& sim, const std::string& what);

// halo.cpp: after the sweep phase of `parity`, the cut layers to the rank that did not
// write them; whether any rank's rows moved (every rank stops sweeping together).
void exchange_halo(Simulation& sim, Halo halo, int parity);
bool any_rank_moved(Simulation& sim, bool moved);

// agreement.cpp: at the end of the step's computation, every rank learns every rank's
// refusals (and raises the same StepError), the largest overlap, the wall loads summed
// slab by slab in slab order, and the step's counts.
// A refusal of check_state: the first offending grain (user index, -1: none), how many
// offended, and where the grain was before the step and would be after it.
struct GrainRefusal {
  std::int64_t grain = -1;
  std::int64_t count = 0;
  Vec3 before, after;
};
struct LocalRefusal {
  GrainRefusal non_finite, escaped;  // of this rank's grains
};
void agree_on_step(Simulation& sim, const LocalRefusal& mine);

// commit.cpp's renumbering: every grain of the step's new key; then only its own grains kept.
void number_committed_grains(Simulation& sim);
void keep_own_grains(Simulation& sim);

}  // namespace peclet::dem
