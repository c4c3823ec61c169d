// SPDX-License-Identifier: MIT
// The end of a distributed step's computation: the ranks agree on its outcome.
//
// One process refuses a step as soon as a check fails (a wall that evaluates to NaN in
// the narrow phase, a non-finite value or an escaped grain in check_state), naming the
// grain of lowest user index. A rank that threw alone would leave the others waiting in
// their next exchange, so a rank records what it found and goes on (a NaN wall contact is
// left out: the numbers that follow are garbage, but finite work), and at the end of
// check_state every rank sends every other a summary: its refusals, its largest overlap,
// its wall-load sums per slab, its counts. Every rank then reads the same summaries in the
// same order and so raises the same StepError, for the same grain and with the same text
// as one process, or commits with the same results: the overlap a maximum, the loads the
// slab sums added in slab order (the ranks' slabs ascend with their rank), which is the
// one-process order (walls.cpp). The summaries also carry each rank's grain count, whose
// sum must be the simulation's: migration never loses or duplicates a grain.
#include <algorithm>
#include <cstring>
#include <stdexcept>
#include <string>
#include <vector>

#include "../stages.h"
#include "records.h"

namespace peclet::dem {

namespace {

struct Summary {
  std::int64_t owned;
  std::int64_t wall_nan_grain;
  std::int32_t wall_nan_wall;
  GrainRefusal non_finite, escaped;
  float max_overlap;
  std::int64_t particle_contacts, wall_contacts, rows, warm_starts;
  Distributed::Traffic traffic;
  std::int64_t load_slabs;  // followed by load_slabs * sums_per_slab doubles (add_wall_loads)
};

template <class T>
void put(std::vector<char>& out, const T& v) {
  ByteWriter(out).put(v);
}

}  // namespace

void agree_on_step(Simulation& sim, const LocalRefusal& mine) {
  Distributed& d = *sim.dist;
  Scratch& s = sim.scratch();
  const size_t n_walls = sim.model.walls.size();
  Summary m{};
  m.owned = d.layout.owned;
  m.wall_nan_grain = d.wall_nan_grain;
  m.wall_nan_wall = d.wall_nan_wall;
  m.non_finite = mine.non_finite;
  m.escaped = mine.escaped;
  m.max_overlap = measure_overlap(sim);
  m.particle_contacts = sim.stats.particle_contacts;
  m.wall_contacts = sim.stats.wall_contacts;
  m.rows = sim.stats.rows;
  m.warm_starts = sim.warm_started_contacts();
  m.traffic = d.traffic;
  // per slab a wall's sums, then with a material table its materials' (add_wall_loads)
  const size_t sums_per_slab = (n_walls + s.wall_material_loads.size()) * kLoadSums;
  m.load_slabs = n_walls > 0 ? static_cast<std::int64_t>(s.wall_load_slabs.size() / sums_per_slab) : 0;
  std::vector<char> out;
  put(out, m);
  const size_t load_bytes = s.wall_load_slabs.size() * sizeof(double);
  out.resize(sizeof(Summary) + load_bytes);
  if (load_bytes > 0) std::memcpy(out.data() + sizeof(Summary), s.wall_load_slabs.data(), load_bytes);
  std::vector<char> all;
  std::vector<size_t> at;
  {
    const TalkTimer timer(d.traffic.seconds);
    d.transport->allgatherv(out.data(), out.size(), all, at);
  }
  const int ranks = d.transport->size();
  std::vector<Summary> every(static_cast<size_t>(ranks));
  for (int r = 0; r < ranks; ++r) std::memcpy(&every[r], all.data() + at[r], sizeof(Summary));
  // the grain count, then the refusals in the order one process meets them
  std::int64_t total = 0;
  for (const Summary& e : every) total += e.owned;
  if (total != d.n_global)
    throw std::logic_error("distributed step: the ranks hold " + std::to_string(total) + " grains, the simulation " +
                           std::to_string(d.n_global));
  const auto lowest = [&](auto field) {
    int best = -1;
    for (int r = 0; r < ranks; ++r)
      if (every[r].*field >= 0 && (best < 0 || every[r].*field < every[best].*field)) best = r;
    return best;
  };
  // the first grain over all ranks, the count of all ranks' (as one process counts them)
  const auto first_of_all = [&](GrainRefusal Summary::*field) {
    GrainRefusal first;
    for (const Summary& e : every) {
      const GrainRefusal& f = e.*field;
      if (f.grain >= 0 && (first.grain < 0 || f.grain < first.grain)) {
        first.grain = f.grain;
        first.before = f.before;
        first.after = f.after;
      }
      first.count += f.count;
    }
    return first;
  };
  if (const int r = lowest(&Summary::wall_nan_grain); r >= 0) refuse_wall_nan(every[r].wall_nan_wall, every[r].wall_nan_grain);
  if (const GrainRefusal f = first_of_all(&Summary::non_finite); f.grain >= 0) refuse_non_finite(f);
  if (const GrainRefusal f = first_of_all(&Summary::escaped); f.grain >= 0) refuse_escape(f);
  // the step stands: its results and counts over all ranks
  d.max_overlap = 0.0f;
  Distributed::Traffic traffic;
  sim.stats.particle_contacts = sim.stats.wall_contacts = sim.stats.rows = d.warm_starts = 0;
  s.wall_loads.assign(n_walls, WallLoad{});
  s.wall_material_loads.assign(s.wall_material_loads.size(), WallLoad{});
  for (int r = 0; r < ranks; ++r) {
    const Summary& e = every[r];
    d.max_overlap = std::max(d.max_overlap, e.max_overlap);
    sim.stats.particle_contacts += e.particle_contacts;
    sim.stats.wall_contacts += e.wall_contacts;
    sim.stats.rows += e.rows;
    d.warm_starts += e.warm_starts;
    traffic.bytes += e.traffic.bytes, traffic.messages += e.traffic.messages;
    traffic.migrated += e.traffic.migrated, traffic.ghosts += e.traffic.ghosts;
    traffic.seconds = std::max(traffic.seconds, e.traffic.seconds);
    std::vector<double> sums(static_cast<size_t>(e.load_slabs) * sums_per_slab);
    if (!sums.empty()) std::memcpy(sums.data(), all.data() + at[r] + sizeof(Summary), sums.size() * sizeof(double));
    add_wall_loads(sums.data(), e.load_slabs, s.wall_loads, s.wall_material_loads);
  }
  d.step_traffic = traffic;
}

}  // namespace peclet::dem
