// SPDX-License-Identifier: MIT
// Outlets and the escape policy: grains leave the simulation at the end of a step.
//
// An outlet is a region, a CSG tree like a wall's but never a constraint: a grain whose
// centre the step leaves inside the region's solid (the tree's SDF below 0) is removed
// at the end of that step. Under EscapePolicy::kRemove a grain that the step moves
// outside the domain on a non-periodic axis is removed too, and counted apart. So a silo
// is a container with an orifice and a box below it, and its discharge rate is the
// outlet's count per step, read without a callback.
//
// When. The removal is a stage of its own after commit_step (step.cpp): check_state has
// accepted the step and commit_step has written the state in the step's storage order,
// so the removal reads the committed positions, and a refused step removes nothing and
// counts nothing. check_state refuses a grain outside the domain unless the policy
// removes it or an outlet holds it (an outlet may reach past the domain: a bin below
// it). A grain in two outlets is the lower id's; one outside the domain inside an outlet
// is that outlet's, not an escape.
//
// How. Simulation::remove_grains, as between steps: every other grain keeps its state,
// its storage order and its warm starts (with grains and with walls), and the user
// indices of the others close up in order (grain 7 becomes 5 when grains 2 and 4 leave).
// The last step's contact report stays at hand: the commit's renumbering is carried
// through the removal, and contacts of a removed grain leave the report.
//
// What is recorded. Per outlet, and for the escapes, the number and the mass removed by
// the last committed step and since the outlet was added (the simulation made, for the
// escapes); and which grains the last step removed (RemovedGrains: user indices in that
// step's numbering, ascending, with where the step left them). Masses are summed in
// ascending user index, in double, so the counts are the same at every thread count.
//
// Cost when unused: one test of whether any outlet takes grains and whether check_state
// let any grain leave the domain, per step. With outlets, each grain is evaluated against
// each outlet once per step (culled by the outlet tree's own boxes), in parallel.
#include <algorithm>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "stages.h"

namespace peclet::dem {

std::int32_t Model::add_outlet(const std::int32_t* ints, const float* reals, std::int64_t n_nodes,
                               std::int64_t root) {
  Outlet outlet;
  outlet.program = geom::CsgProgram::compile(ints, reals, n_nodes, root);  // validates the tree
  outlet.node_ints.assign(ints, ints + geom::kNodeInts * n_nodes);
  outlet.node_reals.assign(reals, reals + geom::kNodeReals * n_nodes);
  outlet.root = root;
  outlets.push_back(std::move(outlet));
  return static_cast<std::int32_t>(outlets.size()) - 1;
}

bool Model::any_outlet() const {
  return std::any_of(outlets.begin(), outlets.end(), [](const Outlet& o) { return !o.removed; });
}

std::int32_t Model::outlet_at(Vec3 p, geom::EvalScratch& es) const {
  for (size_t k = 0; k < outlets.size(); ++k) {
    const Outlet& outlet = outlets[k];
    if (outlet.removed) continue;
    outlet.program.make_scratch(es);
    Vec3 g;
    // below a cutoff of 0 the value is exact, so its sign is the solid's
    if (outlet.program.evaluate(p, &g, 0.0f, es) < 0.0f) return static_cast<std::int32_t>(k);
  }
  return -1;
}

std::int32_t Simulation::add_outlet(const std::int32_t* ints, const float* reals, std::int64_t n_nodes,
                                    std::int64_t root) {
  const std::int32_t id = model.add_outlet(ints, reals, n_nodes, root);
  results.outlet_counts.emplace_back();
  return id;
}

void Simulation::remove_outlet(std::int32_t outlet) {
  model.outlets[static_cast<size_t>(outlet)].removed = true;
  RemovalCounts& counts = results.outlet_counts[static_cast<size_t>(outlet)];
  counts.number = 0;
  counts.mass = 0.0;
}

namespace {

constexpr std::int64_t kRemovalBlock = 2048;  // grains per task of the search
constexpr std::int32_t kEscaped = -1;        // what took a grain: an outlet id, or this

bool outside_domain(const Model& model, Vec3 p) {
  const float c[3] = {p.x, p.y, p.z};
  const float lo[3] = {model.domain_lo.x, model.domain_lo.y, model.domain_lo.z};
  const float hi[3] = {model.domain_hi.x, model.domain_hi.y, model.domain_hi.z};
  for (int d = 0; d < 3; ++d)
    if (!model.periodic[d] && (c[d] < lo[d] || c[d] > hi[d])) return true;
  return false;
}

// The committed grains to remove, as (user index, storage index, what took it), by user
// index.
std::vector<std::tuple<std::int32_t, std::int32_t, std::int32_t>> find_leaving(Simulation& sim) {
  const Model& model = sim.model;
  const State& state = sim.state;
  auto& found = sim.scratch().removal.found;
  const bool outlets = model.any_outlet();
  const bool escapes = model.on_escape == EscapePolicy::kRemove && sim.scratch().removal.escaped > 0;
  const std::int64_t n = sim.size();
  found.resize(static_cast<size_t>((n + kRemovalBlock - 1) / kRemovalBlock));
  parallel_blocks(sim.threads, n, kRemovalBlock, [&](std::int64_t b, std::int64_t lo, std::int64_t hi) {
    auto& mine = found[static_cast<size_t>(b)];
    mine.clear();
    geom::EvalScratch es;
    for (std::int64_t i = lo; i < hi; ++i) {
      const Vec3 p = state.x[static_cast<size_t>(i)];
      std::int32_t taken = outlets ? model.outlet_at(p, es) : -1;
      if (taken < 0 && escapes && outside_domain(model, p)) taken = kEscaped;
      else if (taken < 0) continue;
      mine.emplace_back(static_cast<std::int32_t>(i), taken);
    }
  });
  std::vector<std::tuple<std::int32_t, std::int32_t, std::int32_t>> leaving;
  for (const auto& block : found)
    for (const auto& [i, taken] : block) leaving.emplace_back(state.ids[static_cast<size_t>(i)], i, taken);
  std::sort(leaving.begin(), leaving.end());
  return leaving;
}

}  // namespace

void remove_leaving_grains(Simulation& sim, const StepContext& ctx) {
  (void)ctx;
  StepResults& results = sim.results;
  for (RemovalCounts& c : results.outlet_counts) c.number = 0, c.mass = 0.0;
  results.escape_counts.number = 0, results.escape_counts.mass = 0.0;
  results.removed.clear();
  if (!sim.model.any_outlet() && sim.scratch().removal.escaped == 0) return;
  const auto leaving = find_leaving(sim);
  if (leaving.empty()) return;
  const State& state = sim.state;
  std::vector<std::uint8_t> gone(static_cast<size_t>(sim.size()), 0);
  RemovedGrains& removed = results.removed;
  for (const auto& [id, i, taken] : leaving) {
    const auto at = static_cast<size_t>(i);
    const float inv_mass = state.inv_mass[at];
    RemovalCounts& counts = taken == kEscaped ? results.escape_counts : results.outlet_counts[static_cast<size_t>(taken)];
    const double mass = inv_mass > 0.0f ? 1.0 / static_cast<double>(inv_mass) : 0.0;
    counts.number += 1, counts.total_number += 1;
    counts.mass += mass, counts.total_mass += mass;
    removed.ids.push_back(id);
    removed.outlet.push_back(taken);
    removed.x.push_back(state.x[at]);
    removed.v.push_back(state.v[at]);
    removed.inv_mass.push_back(inv_mass);
    gone[static_cast<size_t>(id)] = 1;
  }
  // the commit's renumbering (last step's storage index -> committed one) carried through
  // the removal, so that the last step's contacts stay reported
  const bool reported = sim.contacts_committed;
  const std::vector<std::int32_t> slot = sim.remove_grains(gone.data());
  if (reported) {
    for (std::int32_t& r : sim.scratch().commit.rank) r = slot[static_cast<size_t>(r)];
    sim.contacts_committed = true;
  }
}

}  // namespace peclet::dem
