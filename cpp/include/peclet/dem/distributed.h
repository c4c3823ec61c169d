// SPDX-License-Identifier: MIT
// A simulation spread over the ranks of a Transport: what the bindings call.
//
// Every call here is collective: every rank calls it, in the same order, with the same
// arguments (the Python layer checks that, peclet/dem/_distributed.py). Per-grain arrays
// are the user's global arrays, in user order, on every rank; each rank takes or gives
// its own grains' rows by their user indices (State::ids). How steps divide the grains is
// in cpp/src/dem/distributed/decompose.cpp and docs/distributed.md.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include "peclet/dem/simulation.h"
#include "peclet/dem/transport.h"

namespace peclet::dem {

// Spreads sim over transport's ranks (not owned; it must outlive sim): each rank keeps
// its share of the grains sim holds, a contiguous run of the storage order.
void attach_transport(Simulation& sim, Transport* transport);
Transport* transport_of(const Simulation& sim);  // null: one process

// The grains of the whole simulation (sim.size() on one process).
std::int64_t global_grains(const Simulation& sim);
// The storage index every grain this rank holds would have in one process.
const std::vector<std::int32_t>& storage_keys(const Simulation& sim);

// set_positions with a new count: n grains with default values, each rank a run of the
// user indices; every warm start forgotten.
void resize_across_ranks(Simulation& sim, std::int64_t n);
// add_grains: k new grains (user indices from global_grains on), each rank a run of them.
void append_across_ranks(Simulation& sim, std::int64_t k, const float* x3, const float* v3, const float* w3,
                         const float* scales, const float* inv_masses);
// remove_grains: gone[u] != 0 for the user indices that leave (global_grains entries).
void remove_across_ranks(Simulation& sim, const std::uint8_t* gone);
// Whether State::inv_inertia holds explicit values (a rank without grains cannot say).
void set_user_inertia(Simulation& sim, bool explicit_values);

// The rows of a per-grain array, `width` bytes each in this rank's storage order, as one
// global array in user order, on every rank.
std::vector<char> gather_by_user(const Simulation& sim, const void* rows, std::size_t width);
// A one-process simulation with the whole state, model and results (for a checkpoint).
std::unique_ptr<Simulation> gather_simulation(const Simulation& sim);
// The last committed step's contacts of every rank, in the one-process order.
ContactReport gather_contacts(const Simulation& sim);
// Every rank's `bytes` at data, in rank order (the Python layer's check of arguments).
std::vector<char> allgather_bytes(const Simulation& sim, const void* data, std::size_t bytes);

// The last committed step's traffic and counts over all ranks (stats()).
struct DistributedStats {
  std::int64_t halo_bytes = 0, halo_messages = 0;  // point-to-point, all ranks: migration, ghosts, sweeps
  std::int64_t migrated = 0, ghosts = 0;           // grains that changed rank; ghosts held
  double talk_seconds = 0.0;  // the slowest rank's in the step's exchanges and collectives, waits included
  std::int64_t warm_starts = 0;
  std::int64_t own_grains = 0;   // this rank's grains now
  std::int32_t first_slab = 0, end_slab = 0;  // this rank's slabs in the last step
};
DistributedStats distributed_stats(const Simulation& sim);

}  // namespace peclet::dem
