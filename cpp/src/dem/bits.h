// SPDX-License-Identifier: MIT
// Bit masks of lanes and slots, as the stages walk them.
#pragma once

#include <cstdint>

namespace peclet::dem {

// The index of the lowest set bit of m != 0.
inline int lowest_set_bit(std::uint64_t m) {
#if defined(__GNUC__) || defined(__clang__)
  return __builtin_ctzll(m);
#else
  int i = 0;
  for (; !(m & 1); m >>= 1) ++i;
  return i;
#endif
}

}  // namespace peclet::dem
