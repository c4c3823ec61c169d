// SPDX-License-Identifier: MIT
// The block packer: rows into blocks of kLanes that share no grain.
//
// The velocity solver runs a block as one SIMD row per lane (velocity_solver.cpp). In
// canonical order all contacts of a grain are neighbours: solved one after another, each
// row waits for the previous one's velocity update, one long chain of dependent
// arithmetic. Packing is greedy and keeps each grain's rows in their order: a row goes to
// the oldest open block that comes after every block already holding one of its grains,
// or opens a new one; blocks more than 64 behind the newest are closed (padded). Rows that
// share no grain commute, so a sweep computes exactly what the one-row-at-a-time
// Gauss-Seidel sweep in that order computes, only with eight rows in flight; the packing
// depends on the rows given and their order only. The partition packs each slab's
// contacts (partition.cpp), the velocity solver its impact rows.
//
// Stamps. Of each grain the packer remembers the latest block that holds it, together
// with a stamp that names the packing, in one 64-bit GrainMark. A mark of another stamp
// reads as "not yet in a block", so the marks are never cleared between packings: each
// packing of a step takes a stamp of its own (partition.cpp hands them out), and the marks
// are reset only when the stamps run out.
#pragma once

#include <algorithm>
#include <cstdint>
#include <vector>

#include "bits.h"

namespace peclet::dem {

// Of one grain, the latest block of the packing named by a stamp that holds it: the stamp
// in the low half, the block in the high half.
using GrainMark = std::uint64_t;

inline GrainMark grain_mark(std::int32_t stamp, std::int32_t block) {
  return std::uint64_t{static_cast<std::uint32_t>(stamp)} | std::uint64_t{static_cast<std::uint32_t>(block)} << 32;
}
inline std::int32_t mark_stamp(GrainMark m) { return static_cast<std::int32_t>(static_cast<std::uint32_t>(m)); }
inline std::int32_t mark_block(GrainMark m) { return static_cast<std::int32_t>(static_cast<std::uint32_t>(m >> 32)); }

// Packs items 0..count-1, in order, into blocks of `lanes` that share no grain, keeping
// each grain's items in their order (see the essay). grains(i) gives item i's two grains
// (-1: none), id(i) what its lane stores; out gets `lanes` entries per block, -1 for
// padding. marks remember, per grain, the latest block of the packing named `stamp` that
// holds it: packings that may share a grain need distinct stamps and must not run at the
// same time. Past the grains' marks are two more: one that no packing writes, read for a
// missing grain, and one that none reads, written for it, so every look-up and update is
// a plain load and store (a branch on "seen in this packing yet" missed once per grain).
template <int lanes, class Grains, class Id>
void pack_blocks(std::int64_t count, Grains&& grains, Id&& id, std::int32_t stamp, std::vector<GrainMark>& marks,
                 std::vector<std::int32_t>& out) {
  constexpr int kOpenWindow = 64;  // bits of the open-block mask
  // items placed in each open block, at blk % kOpenWindow: a block is only touched while
  // open, and a slot is reused only once the window has slid past its previous block
  std::int32_t fill[kOpenWindow];
  std::int32_t n_blocks = 0;
  std::uint64_t open = 0;  // bit i: block base + i is open
  std::int32_t base = 0;
  out.clear();
  // Through plain pointers, each mark one 64-bit word: the next item usually looks up
  // one of the grains just marked, and its load is forwarded from a single store of the
  // same width, while nothing else needs reloading after it.
  GrainMark* const mark = marks.data();
  std::int32_t* slot = out.data();
  const auto unread = static_cast<std::int32_t>(marks.size()) - 2, unwritten = unread + 1;
  const auto last = [&](std::int32_t g) {
    const GrainMark m = mark[g >= 0 ? g : unread];
    return mark_stamp(m) == stamp ? mark_block(m) : -1;
  };
  for (std::int64_t i = 0; i < count; ++i) {
    const auto [a, b] = grains(i);
    const int skip = std::max(last(a), last(b)) + 1 - base;  // open blocks before this are taken
    const std::uint64_t allowed = skip <= 0 ? open : skip >= kOpenWindow ? 0 : open & (~std::uint64_t{0} << skip);
    std::int32_t blk;
    if (allowed != 0) {
      blk = base + lowest_set_bit(allowed);
    } else {
      blk = n_blocks++;
      fill[blk % kOpenWindow] = 0;
      const size_t end = static_cast<size_t>(n_blocks) * lanes;  // grown in doubling steps, trimmed below
      if (end > out.size()) {
        out.resize(std::max(end, 2 * out.size()), -1);
        slot = out.data();
      }
      if (blk - base >= kOpenWindow) {  // slide the window, closing the blocks left behind
        const int drop = blk - base - (kOpenWindow - 1);
        open = drop >= kOpenWindow ? 0 : open >> drop;
        base += drop;
      }
      open |= std::uint64_t{1} << (blk - base);
    }
    std::int32_t& placed = fill[blk % kOpenWindow];
    slot[static_cast<size_t>(blk) * lanes + placed] = id(i);
    const GrainMark m = grain_mark(stamp, blk);
    mark[a >= 0 ? a : unwritten] = m;
    mark[b >= 0 ? b : unwritten] = m;
    if (++placed == lanes) open &= ~(std::uint64_t{1} << (blk - base));
  }
  out.resize(static_cast<size_t>(n_blocks) * lanes);
}

}  // namespace peclet::dem
