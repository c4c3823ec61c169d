// SPDX-License-Identifier: MIT
// Checkpoints: the whole state of a Simulation as bytes, and back (checkpoint.cpp).
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "peclet/dem/simulation.h"

namespace peclet::dem {

// A file that is not a readable peclet checkpoint (foreign, truncated, corrupt, or from
// a newer format): ValueError in Python.
struct CheckpointError : InputError {
  using InputError::InputError;
};

constexpr std::uint32_t kCheckpointVersion = 6;

// Everything a resumed run needs to continue bit for bit, as one byte string.
std::string save_checkpoint(const Simulation& sim);

// The simulation a byte string describes; throws CheckpointError if it is not one.
std::unique_ptr<Simulation> load_checkpoint(const char* data, std::size_t size);

}  // namespace peclet::dem
