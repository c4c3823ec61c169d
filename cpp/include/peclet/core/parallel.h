// SPDX-License-Identifier: MIT
// The one place the solver touches a threading backend.
//
// Every hot loop in peclet is a kernel over an index range, written through the shims
// below, with its data in flat arrays. That keeps three promises:
//
//  * Determinism. Kernels only write to disjoint memory, so the answer does not depend
//    on how indices are split between threads (static shares with stealing at the end;
//    the only atomics hand out work). `parallel_sum` reduces in fixed blocks of kReduceBlock indices whose
//    partial sums are combined serially in block order: the rounding is the same for
//    1, 2 or 64 threads. There is no `omp reduction` on floats and no float atomic.
//  * Portability. Without OpenMP (PECLET_HAS_OPENMP undefined) the shims are plain
//    loops and every test still passes.
//  * A future backend. The kernels take indices and views, not threads, so the same
//    bodies could be launched by Kokkos or CUDA without rewriting the physics.
#pragma once

#include <atomic>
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

// A run of work items [lo, hi) that one thread owns: the owner takes items from the
// front, threads that finished their own runs steal from the back. Each thread starts on
// the items a static split would give it (cache locality, the same split every time),
// and a thread that starts late or meets costlier items than the others is helped
// instead of waited for, so threads reach the closing barrier together and spin there
// briefly instead of going to sleep. Who runs an item never changes what it computes.
// A run must be empty (as constructed) whenever another thread may reset it.
class StealableRun {
 public:
  void reset(std::int32_t lo, std::int32_t hi) { range_.store(pack(lo, hi)); }
  std::int32_t take_front() { return take(true); }
  std::int32_t take_back() { return take(false); }

 private:
  alignas(64) std::atomic<std::uint64_t> range_{0};  // front << 32 | back
  static std::uint64_t pack(std::int32_t lo, std::int32_t hi) {
    return std::uint64_t{static_cast<std::uint32_t>(lo)} << 32 | static_cast<std::uint32_t>(hi);
  }
  std::int32_t take(bool front) {
    std::uint64_t r = range_.load();
    for (;;) {
      const auto lo = static_cast<std::int32_t>(r >> 32), hi = static_cast<std::int32_t>(r & 0xffffffffu);
      if (lo >= hi) return -1;
      if (range_.compare_exchange_weak(r, front ? pack(lo + 1, hi) : pack(lo, hi - 1))) return front ? lo : hi - 1;
    }
  }
};

// On thread `tid` of `threads`: resets its own run to [lo, hi), then calls f(item) for
// every item it takes, its own run first, then the other runs' far ends.
template <class F>
inline void run_and_steal(std::vector<StealableRun>& runs, int tid, int threads, std::int32_t lo, std::int32_t hi, F&& f) {
  runs[static_cast<size_t>(tid)].reset(lo, hi);
  for (std::int32_t k; (k = runs[static_cast<size_t>(tid)].take_front()) >= 0;) f(k);
  for (int o = 1; o < threads; ++o)
    for (std::int32_t k; (k = runs[static_cast<size_t>((tid + o) % threads)].take_back()) >= 0;) f(k);
}

// Runs f(block, begin, end) for fixed-size blocks of [0, n); block boundaries depend on
// n and block only, never on the thread count. Each thread owns a contiguous share of
// the blocks and steals from the others when it runs out (StealableRun).
template <class F>
inline void parallel_blocks(const ThreadPolicy& pol, std::int64_t n, std::int64_t block, F&& f) {
  const std::int64_t nb = (n + block - 1) / block;
  const auto run = [&](std::int64_t b) { f(b, b * block, (b + 1) * block < n ? (b + 1) * block : n); };
#ifdef PECLET_HAS_OPENMP
  if (pol.num_threads > 1 && nb > 1 && nb < (std::int64_t{1} << 31)) {
    std::vector<StealableRun> runs(static_cast<size_t>(pol.num_threads));
#pragma omp parallel num_threads(pol.num_threads)
    {
      const int tid = omp_get_thread_num(), threads = omp_get_num_threads();
      run_and_steal(runs, tid, threads, static_cast<std::int32_t>(nb * tid / threads),
                    static_cast<std::int32_t>(nb * (tid + 1) / threads), run);
    }
    return;
  }
#endif
  for (std::int64_t b = 0; b < nb; ++b) run(b);
}

// Below this many indices a kernel runs on the calling thread: the fork costs more.
constexpr std::int64_t kSerialBelow = 512;
// parallel_for hands out indices in chunks of this many.
constexpr std::int64_t kForChunk = 1024;

// Runs f(i) for i in [0, n): each thread starts on its static share and steals chunks
// of the others' when done (parallel_blocks), so a thread that wakes late for the fork
// does not hold the others back.
template <class F>
inline void parallel_for(const ThreadPolicy& pol, std::int64_t n, F&& f) {
  if (pol.num_threads > 1 && n >= kSerialBelow) {
    parallel_blocks(pol, n, kForChunk, [&](std::int64_t, std::int64_t lo, std::int64_t hi) {
      for (std::int64_t i = lo; i < hi; ++i) f(i);
    });
    return;
  }
  for (std::int64_t i = 0; i < n; ++i) f(i);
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
