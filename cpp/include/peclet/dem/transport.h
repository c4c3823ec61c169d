// SPDX-License-Identifier: MIT
// How the ranks of one distributed simulation talk to each other.
//
// The core never links MPI: a simulation spread over several processes talks through
// this interface, and the optional module peclet._peclet_mpi implements it with C MPI
// calls on a duplicate of the mpi4py communicator the user passed (cpp/mpi/). Why C
// calls and not mpi4py's Python ones: a step makes some forty exchanges with the GIL
// released, and each one taken through Python would wait for the GIL, which another
// Python thread may hold for a whole switch interval (docs/distributed.md, "Transport").
//
// The set is the smallest the decomposition needs (cpp/src/dem/distributed/): messages
// to neighbours whose sizes both sides know, reductions of small arrays of integers and
// of non-negative floats (order-free: maxima, minima, integer sums), gathers, a
// broadcast, and an abort for a rank that cannot go on. Floating-point sums are never
// reduced here: the decomposition gathers partial sums and adds them in a fixed order on
// every rank, which is what keeps a distributed run bit-identical to one process.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace peclet::dem {

class Transport {
 public:
  virtual ~Transport() = default;

  virtual int rank() const = 0;
  virtual int size() const = 0;

  // One message of an exchange: to or from rank `peer`, `bytes` at `data`.
  struct Message {
    int peer;
    int tag;
    void* data;
    std::size_t bytes;
  };
  // Posts every receive and every send, then waits for all of them. The sizes are known
  // to both sides in advance; a tag tells apart messages between the same two ranks.
  virtual void exchange(const Message* sends, int n_sends, const Message* receives, int n_receives) = 0;

  enum class Op { kSum, kMax, kMin };
  // In place, over all ranks: integer sums, maxima or minima of n values.
  virtual void allreduce(std::int64_t* values, int n, Op op) = 0;
  // In place: maxima or minima of n floats (exact in any order; sums are refused).
  virtual void allreduce(float* values, int n, Op op) = 0;
  // Every rank's `bytes` at `mine`, in rank order, into all (size() * bytes).
  virtual void allgather(const void* mine, std::size_t bytes, void* all) = 0;
  // Every rank's bytes, of any length, in rank order; offsets gets size() + 1 entries.
  virtual void allgatherv(const void* mine, std::size_t bytes, std::vector<char>& all,
                          std::vector<std::size_t>& offsets) = 0;
  // count[r] of this rank's values for rank r, out: what each rank has for this one.
  virtual void alltoall(const std::int64_t* counts, std::int64_t* out) = 0;
  virtual void broadcast(void* data, std::size_t bytes, int root) = 0;
  // Ends every rank's process: for a failure that would leave the others waiting.
  [[noreturn]] virtual void abort(const char* why) = 0;
};

}  // namespace peclet::dem
