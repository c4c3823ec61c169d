// SPDX-License-Identifier: MIT
// The halo: what the phases of a sweep hand across the cuts of a distributed simulation.
//
// A cut's layer (the first layer of the upper rank's first slab; the lower rank holds it
// as ghosts) is touched by two slabs: the lower rank's last, which has the parity of
// slab cut - 1, and the upper rank's first, of the parity of slab cut. Slabs alternate,
// so one phase of a sweep writes the layer on the lower rank and the other on the upper,
// never both. After each phase the rank that just wrote it sends the layer's grains to
// the other, which takes them in place of its copy: the velocity records (BodyState) in
// the velocity pass's sweeps, the position records (PointRadius) in the position pass's.
// Both ranks then hold what one process would hold when its next phase starts. The upper
// rank's layer is its first slots (grid.sorted[0, grains)), the lower rank's copy is its
// ghosts, stored contiguously after its own grains, so only the upper side packs.
//
// The sweeps stop early when no row moved; a rank's rows say nothing of the others', so
// thread 0 asks all ranks (an allreduce of one flag) after each sweep's last exchange,
// and every rank stops after the same sweep, as one process's threads do.
#include <algorithm>
#include <cstring>

#include "../stages.h"

namespace peclet::dem {

namespace {

constexpr int kTagHalo = 500;

}  // namespace

void exchange_halo(Simulation& sim, Halo halo, int parity) {
  Distributed& d = *sim.dist;
  const Decomposition& layout = d.layout;
  Scratch& s = sim.scratch();
  const size_t width = halo == Halo::kBodies ? sizeof(BodyState) : sizeof(PointRadius);
  char* records = halo == Halo::kBodies ? reinterpret_cast<char*>(s.grains.body.data())
                                        : reinterpret_cast<char*>(s.grains.pos.data());
  const int n_slabs = static_cast<int>(layout.slab_layer.size()) - 1;
  Transport::Message sends[2], receives[2];
  int n_sends = 0, n_receives = 0;
  bool unpack = false;
  // my first layer: written by my first slab (parity of the cut) or by the rank below
  const Boundary& down = layout.down;
  if (down.peer >= 0 && down.grains > 0) {
    const auto bytes = static_cast<size_t>(down.grains) * width;
    const std::int32_t* slot_grain = s.grid.sorted.data();
    if (down.cut % 2 == parity) {
      d.halo_out.resize(bytes);
      for (std::int64_t j = 0; j < down.grains; ++j)
        std::memcpy(d.halo_out.data() + j * width, records + slot_grain[j] * width, width);
      sends[n_sends++] = {down.peer, kTagHalo + down.cut, d.halo_out.data(), bytes};
    } else {
      d.halo_in.resize(bytes);
      receives[n_receives++] = {down.peer, kTagHalo + down.cut, d.halo_in.data(), bytes};
      unpack = true;
    }
  }
  // my ghosts: written by my last slab (parity of the slab below the cut) or by the rank above
  const Boundary& up = layout.up;
  if (up.peer >= 0 && up.grains > 0) {
    const auto bytes = static_cast<size_t>(up.grains) * width;
    char* ghosts = records + static_cast<size_t>(layout.owned) * width;
    if ((up.cut + n_slabs - 1) % n_slabs % 2 == parity) sends[n_sends++] = {up.peer, kTagHalo + up.cut, ghosts, bytes};
    else receives[n_receives++] = {up.peer, kTagHalo + up.cut, ghosts, bytes};
  }
  if (n_sends + n_receives == 0) return;
  {
    const TalkTimer timer(d.traffic.seconds);
    d.transport->exchange(sends, n_sends, receives, n_receives);
  }
  for (int k = 0; k < n_sends; ++k) d.traffic.bytes += static_cast<std::int64_t>(sends[k].bytes);
  d.traffic.messages += n_sends;
  if (!unpack) return;
  const std::int32_t* slot_grain = s.grid.sorted.data();
  for (std::int64_t j = 0; j < down.grains; ++j)
    std::memcpy(records + slot_grain[j] * width, d.halo_in.data() + j * width, width);
}

bool any_rank_moved(Simulation& sim, bool moved) {
  std::int64_t flag = moved ? 1 : 0;
  const TalkTimer timer(sim.dist->traffic.seconds);
  sim.dist->transport->allreduce(&flag, 1, Transport::Op::kMax);
  return flag != 0;
}

}  // namespace peclet::dem
