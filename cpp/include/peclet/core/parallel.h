// SPDX-License-Identifier: MIT
// The one place the solver touches a threading backend.
//
// Every hot loop in peclet is a kernel over an index range, written through the two
// shims below, with its data in flat arrays. That keeps three promises:
//
//  * Determinism. `parallel_for` uses a static schedule and kernels only write to
//    disjoint memory, so the answer does not depend on how indices are split between
//    threads. `parallel_sum` reduces in fixed blocks of kReduceBlock indices whose
//    partial sums are combined serially in block order: the rounding is the same for
//    1, 2 or 64 threads. There is no `omp reduction` on floats and no float atomic.
//  * Portability. Without OpenMP (PECLET_HAS_OPENMP undefined) both shims are plain
//    loops and every test still passes.
//  * A future backend. The kernels take indices and views, not threads, so the same
//    bodies could be launched by Kokkos or CUDA without rewriting the physics.
#pragma once

#include <cstdint>
#include <vector>

#ifdef PECLET_HAS_OPENMP
#include <omp.h>
#endif

namespace peclet {

// Threads a simulation may use; set per Simulation, never through global OpenMP state.
struct ThreadPolicy {
  int num_threads = 1;
};

// Below this many indices a kernel runs on the calling thread: the fork costs more.
constexpr std::int64_t kSerialBelow = 512;

template <class F>
inline void parallel_for(const ThreadPolicy& pol, std::int64_t n, F&& f) {
#ifdef PECLET_HAS_OPENMP
  if (pol.num_threads > 1 && n >= kSerialBelow) {
#pragma omp parallel for schedule(static) num_threads(pol.num_threads)
    for (std::int64_t i = 0; i < n; ++i) f(i);
    return;
  }
#endif
  for (std::int64_t i = 0; i < n; ++i) f(i);
}

// Runs f(block, begin, end) for fixed-size blocks of [0, n); block boundaries depend on
// n and block only, never on the thread count.
template <class F>
inline void parallel_blocks(const ThreadPolicy& pol, std::int64_t n, std::int64_t block, F&& f) {
  const std::int64_t nb = (n + block - 1) / block;
#ifdef PECLET_HAS_OPENMP
  if (pol.num_threads > 1 && nb > 1) {
#pragma omp parallel for schedule(static) num_threads(pol.num_threads)
    for (std::int64_t b = 0; b < nb; ++b) f(b, b * block, (b + 1) * block < n ? (b + 1) * block : n);
    return;
  }
#endif
  for (std::int64_t b = 0; b < nb; ++b) f(b, b * block, (b + 1) * block < n ? (b + 1) * block : n);
}

// Runs f(i) for i in [0, n), handing the indices to threads one at a time: for a few
// coarse tasks of uneven size that write disjoint memory, so the result cannot depend
// on which thread runs which task.
template <class F>
inline void parallel_tasks(const ThreadPolicy& pol, std::int64_t n, F&& f) {
#ifdef PECLET_HAS_OPENMP
  if (pol.num_threads > 1 && n > 1) {
#pragma omp parallel for schedule(dynamic, 1) num_threads(pol.num_threads)
    for (std::int64_t i = 0; i < n; ++i) f(i);
    return;
  }
#endif
  for (std::int64_t i = 0; i < n; ++i) f(i);
}

constexpr std::int64_t kReduceBlock = 1024;

// Deterministic sum of f(i) over [0, n) in double precision: per-block partial sums,
// combined in block order.
template <class F>
inline double parallel_sum(const ThreadPolicy& pol, std::int64_t n, F&& f) {
  const std::int64_t nb = (n + kReduceBlock - 1) / kReduceBlock;
  std::vector<double> partial(static_cast<size_t>(nb), 0.0);
  parallel_blocks(pol, n, kReduceBlock, [&](std::int64_t b, std::int64_t lo, std::int64_t hi) {
    double s = 0.0;
    for (std::int64_t i = lo; i < hi; ++i) s += f(i);
    partial[static_cast<size_t>(b)] = s;
  });
  double total = 0.0;
  for (double s : partial) total += s;
  return total;
}

inline int max_hardware_threads() {
#ifdef PECLET_HAS_OPENMP
  return omp_get_num_procs();
#else
  return 1;
#endif
}

inline bool has_openmp() {
#ifdef PECLET_HAS_OPENMP
  return true;
#else
  return false;
#endif
}

}  // namespace peclet
