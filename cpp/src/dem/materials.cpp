// SPDX-License-Identifier: MIT
// Materials: the pair table, and what a step reads of it.
//
// The table is the user's (Model::materials, materials.h); resolve_materials, the first
// stage of a step, turns it into the rows' view (Scratch::materials): every pair with the
// global material filled in where set_pair_material gave none, whether rows must look
// their pair up at all, whether any pair has cohesion or rolling resistance, and how far
// a grain's bonds may reach.
//
// One material, one arithmetic. A simulation whose grains are all of material 0 and
// whose walls keep their own coefficients is *uniform*: the row build splats the one
// pair (0, 0) over a block as it always did, and a row's coefficients are exactly the
// floats they were before the table existed (the page's column keeps its state hash).
// Only a simulation that holds grains or walls of other materials looks each row's pair
// up, per lane; when those pairs carry the same numbers, it computes the same bits
// (tests/dem/test_materials.py checks both).
#include <algorithm>
#include <string>
#include <vector>

#include "stages.h"

namespace peclet::dem {

void MaterialTable::set_pair(int a, int b, const PairMaterial& m) {
  const int n = std::max(count(), std::max(a, b) + 1);
  if (n > count()) {  // grow the dense table, keeping what it holds
    std::vector<PairMaterial> grown(static_cast<size_t>(n) * n);
    std::vector<std::uint8_t> grown_given(grown.size(), 0);
    for (int i = 0; i < count(); ++i)
      for (int j = 0; j < count(); ++j) {
        grown[static_cast<size_t>(i) * n + j] = pairs[pair_index(i, j)];
        grown_given[static_cast<size_t>(i) * n + j] = given[pair_index(i, j)];
      }
    pairs.swap(grown);
    given.swap(grown_given);
    species.resize(static_cast<size_t>(n));
  }
  species[static_cast<size_t>(a)].defined = species[static_cast<size_t>(b)].defined = true;
  pairs[pair_index(a, b)] = pairs[pair_index(b, a)] = m;
  given[pair_index(a, b)] = given[pair_index(b, a)] = 1;
}

bool MaterialTable::any_cohesion() const {
  for (size_t p = 0; p < pairs.size(); ++p)
    if (given[p] && pairs[p].cohesion.any()) return true;
  return false;
}

// Cohesion acts through the sphere rows' bounds (cohesion.h), which the shaped grains'
// contacts (shapes/shape_contacts.cpp) do not carry: a shaped grain of a material with a
// cohesive pair (with grains, or with a wall of a material) is refused before the step
// computes anything, rather than stepped without its bonds (ISSUES.md).
static void refuse_shaped_cohesion(const Simulation& sim) {
  const State& state = sim.state;
  if (state.shape.empty()) return;
  const auto& mats = sim.scratch().materials;
  std::vector<std::uint8_t> cohesive(static_cast<size_t>(mats.count), 0);
  for (int a = 0; a < mats.count; ++a) {
    for (int b = 0; b < mats.count; ++b)
      if (mats.pairs[static_cast<size_t>(a) * mats.count + b].cohesion.any()) cohesive[static_cast<size_t>(a)] = 1;
  }
  for (std::int64_t i = 0; i < sim.size(); ++i) {
    if (state.shape[static_cast<size_t>(i)] == 0) continue;
    const int m = mats.table ? state.material_of(i) : 0;
    if (cohesive[static_cast<size_t>(m)])
      throw InputError("cohesion with grain shapes is not supported yet: grain " +
                       std::to_string(state.ids[static_cast<size_t>(i)]) + " has a shape and material " +
                       std::to_string(m) + ", which has a cohesive pair");
  }
}

void resolve_materials(Simulation& sim, const StepContext& ctx) {
  const Model& model = sim.model;
  const MaterialTable& table = model.materials;
  auto& mats = sim.scratch().materials;
  const int n = table.count();
  const auto resolved = [&](int a, int b) {
    if (table.given[table.pair_index(a, b)]) return table.pairs[table.pair_index(a, b)];
    PairMaterial m;
    m.restitution = model.material.restitution;
    m.friction = model.material.friction;
    m.rolling_friction = model.material.rolling_friction;
    return m;
  };
  const bool walls_of_materials =
      std::any_of(model.walls.begin(), model.walls.end(), [](const Wall& w) { return w.material >= 0; });
  mats.table = !sim.state.material.empty() || walls_of_materials;
  mats.count = mats.table ? n : 1;
  mats.pairs.resize(static_cast<size_t>(mats.count) * mats.count);
  for (int a = 0; a < mats.count; ++a)
    for (int b = 0; b < mats.count; ++b) mats.pairs[static_cast<size_t>(a) * mats.count + b] = resolved(a, b);
  mats.cohesive = std::any_of(mats.pairs.begin(), mats.pairs.end(), [](const PairMaterial& m) { return m.cohesion.any(); });
  mats.rolling =
      std::any_of(mats.pairs.begin(), mats.pairs.end(), [](const PairMaterial& m) { return m.rolling_friction > 0.0f; });
  // a pair is found when its gap is below the sum of the two grains' reaches, and a wall
  // contact below the grain's own: half of every grain pair's rupture distance, and the
  // whole of every wall's, make every bond a contact
  mats.reach.assign(mats.cohesive ? static_cast<size_t>(mats.count) : 0, 0.0f);
  if (!mats.cohesive) return;
  refuse_shaped_cohesion(sim);
  for (int a = 0; a < mats.count; ++a) {
    float& reach = mats.reach[static_cast<size_t>(a)];
    for (int b = 0; b < mats.count; ++b) {
      const Cohesion& law = mats.pairs[static_cast<size_t>(a) * mats.count + b].cohesion;
      if (law.any()) reach = std::max(reach, 0.5f * law.rupture_distance);
    }
    for (const Wall& w : model.walls) {
      if (w.material < 0 || w.material >= mats.count) continue;
      const Cohesion& law = mats.pairs[static_cast<size_t>(a) * mats.count + w.material].cohesion;
      if (law.any()) reach = std::max(reach, law.rupture_distance);
    }
  }
  (void)ctx;
}

}  // namespace peclet::dem
