// SPDX-License-Identifier: MIT
// Warm starts: last step's impulses found for this step's contacts.
//
// commit_step keeps every contact's converged impulses, CSR by grain in the new storage
// order (commit.cpp). Here each of this step's contacts looks its own up, by grain pair or
// by grain and wall part, and gets a copy next to it in canonical order: zeros, and entry
// -1, for none, with the tangential impulse oriented for its a. The memory keeps a pair
// under last step's a, which is this step's a unless the two changed order (they swapped
// cells, or a periodic wrap made the later grain the first), so a pair is looked for
// under a, then, rarely, under b.
//
// The match runs before the partition, which orders each slab by what it finds: a contact
// still apart with no impulse to carry over is idle, and the idle rows are packed apart
// from the others (partition.cpp). It runs over the contacts in canonical order,
// which visits the memory's grains in ascending order, as it is stored; read from the
// rows, in sweep order, it would jump through the memory and wait on it. Only rolling
// resistance goes back to the entry; the impulses are 16 bytes, which the row
// build reads as one transpose (velocity_solver.cpp).
#include "bits.h"
#include "stages.h"

namespace peclet::dem {

void match_warm_starts(Simulation& sim, const StepContext& ctx) {
  auto& contacts = sim.scratch().contacts;
  const auto n_contacts = static_cast<std::int64_t>(contacts.list.size());
  if (!warm_starts_apply(sim, ctx)) {
    contacts.impulse.clear(), contacts.warm_entry.clear();
    return;
  }
  contacts.impulse.resize(static_cast<size_t>(n_contacts));
  contacts.warm_entry.resize(static_cast<size_t>(n_contacts));
  // A grain's first kGroup entries are tested at once (a padded group of lanes), without
  // a branch on where the partner is: the loop's exit would miss about once a contact.
  // The lowest hit is the first match, as the scan in order finds it.
  const WarmStartMemory& warm = sim.state.warm;
  constexpr int group = WarmStartMemory::kGroup;
  const std::int32_t* partners = warm.partner.data();
  const auto find = [&](std::int32_t grain, std::int32_t partner) {
    const std::int32_t first = warm.start[grain], count = warm.start[grain + 1] - first;
    std::uint32_t hit = 0;
    for (int l = 0; l < group; ++l) hit |= std::uint32_t{partners[first + l] == partner} << l;
    if (count < group) hit &= (std::uint32_t{1} << count) - 1;
    if (hit != 0) return first + lowest_set_bit(hit);
    for (std::int32_t e = first + group; e < first + count; ++e)
      if (partners[e] == partner) return e;
    return std::int32_t{-1};
  };
  // A partner is kept by its storage index; a rank of a distributed simulation, whose
  // storage holds only some of the grains, keeps it by its one-process one (its key).
  const std::int32_t* key = sim.dist ? sim.dist->key.data() : nullptr;
  const auto kept_as = [&](std::int32_t grain) { return key && grain >= 0 ? key[grain] : grain; };
  parallel_for(sim.threads, n_contacts, [&](std::int64_t k) {
    const ContactPoint& c = contacts.list[k];
    std::int32_t e = find(c.a, kept_as(c.b));
    float orient = 1.0f;
    if (e < 0 && c.b >= 0) {  // kept under b, oriented for b
      e = find(c.b, kept_as(c.a));
      orient = -1.0f;
    }
    contacts.impulse[k] =
        e < 0 ? WarmStart{0.0f, Vec3{}} : WarmStart{warm.impulse[e].lambda_n, orient * warm.impulse[e].lambda_t};
    contacts.warm_entry[k] = e;
  });
}

}  // namespace peclet::dem
