// SPDX-License-Identifier: MIT
// The slab scheduler: which thread solves which slab, and the sweeps over slabs.
//
// Slabs of one parity share no grain (partition.cpp), so any thread may solve any of them
// and the answer is the same. Which thread does is still worth choosing: each thread owns
// one contiguous run of the even slabs and one of the odd slabs, cut where the rows reach
// equal shares, the same runs for the whole step. The rows it builds are the rows it
// sweeps, and the grains of its slabs stay in its core's cache from sweep to sweep
// instead of moving between cores, as they do when every slab is handed out dynamically.
// Equal rows are not equal time, so a thread that finishes its run steals slabs from the
// far end of another's (StealableRun in core/parallel.h); the phase then ends within one
// slab of balanced, and waiting threads spin instead of going to sleep. The runs depend
// on the rows and the thread count, the results on neither.
#pragma once

#include <algorithm>
#include <cstdint>
#include <vector>

#include "distributed/rank.h"
#include "peclet/core/parallel.h"
#include "scratch.h"

namespace peclet::dem {

// The slab at sweep position pos: the even slabs come first, then the odd (partition.cpp).
inline int slab_at_position(const Scratch::Partition& partition, int pos) {
  const int shift = partition.parity_shift;
  return pos < partition.n_even_slabs ? 2 * pos + shift : 2 * (pos - partition.n_even_slabs) + 1 - shift;
}

struct OwnedSlabs {
  int even_lo, even_hi, odd_lo, odd_hi;  // slab ranges in sweep order
};

// The runs of thread `thread` of `threads`, over the partition's row ranges.
inline OwnedSlabs owned_slabs(const Simulation& sim, int thread, int threads) {
  const auto& partition = sim.scratch().partition;
  const auto& rows = partition.slab_rows;
  const int n_even = partition.n_even_slabs, n_slabs = static_cast<int>(rows.size()) - 1;
  // the slab boundary of [first, last) closest to share u / threads of its rows
  const auto cut = [&](int first, int last, int u) {
    if (u == 0 || u == threads) return u == 0 ? first : last;
    const std::int64_t lo = rows[first], target = lo + (rows[last] - lo) * u / threads;
    int k = first;
    while (k < last && rows[k + 1] <= target) ++k;
    if (k < last && rows[k + 1] - target < target - rows[k]) ++k;
    return k;
  };
  return {cut(0, n_even, thread), cut(0, n_even, thread + 1), cut(n_even, n_slabs, thread),
          cut(n_even, n_slabs, thread + 1)};
}

// Below this many rows a sweep runs on the calling thread: its two barriers cost more
// than the work of a couple of thousand rows. The stirred column's restitution sweeps
// (about 4 000 colliding rows) are above it.
constexpr std::int64_t kParallelSweepRows = 2048;

inline bool sweep_in_parallel(const Simulation& sim, std::int64_t rows) {
#ifdef PECLET_HAS_OPENMP
  return sim.threads.num_threads > 1 && sim.scratch().partition.slab_rows.size() > 2 && rows >= kParallelSweepRows;
#else
  (void)sim, (void)rows;
  return false;
#endif
}

// Whether the sweeps of this step exchange `halo` between their phases: on a rank of a
// distributed simulation whose slabs are spread over several ranks (distributed/halo.cpp).
// Then every rank, even one without slabs, runs every sweep, since the ranks decide
// together when to stop.
inline bool exchanges_halo(const Simulation& sim, Halo halo) {
  return halo != Halo::kNone && sim.dist && sim.dist->layout.spread;
}

// Runs f(k) for every slab k, `sweeps` times: each sweep solves the even slabs, then the
// odd slabs; f works through its slab in order on one thread. On a rank of a distributed
// simulation the cut layers go where they are read next after each phase (`halo`).
template <class F>
void sweep_slabs(Simulation& sim, int sweeps, F&& f, Halo halo = Halo::kNone) {
  const auto& partition = sim.scratch().partition;
  const int n_slabs = static_cast<int>(partition.slab_rows.size()) - 1;
  const bool shared = exchanges_halo(sim, halo);
  if ((n_slabs <= 0 && !shared) || sweeps <= 0) return;
  if (sweep_in_parallel(sim, partition.slab_rows.back())) {
    std::vector<StealableRun> runs(static_cast<size_t>(sim.threads.num_threads));
    run_team(sim.threads, [&](int tid, int threads) {
      const OwnedSlabs own = owned_slabs(sim, tid, threads);
      for (int it = 0; it < sweeps; ++it) {
        for (int parity = 0; parity < 2; ++parity) {
          run_and_steal(runs, tid, threads, parity == 0 ? own.even_lo : own.odd_lo,
                        parity == 0 ? own.even_hi : own.odd_hi, f);
          team_barrier();
          if (!shared) continue;
          if (tid == 0) exchange_halo(sim, halo, parity);
          team_barrier();
        }
      }
    });
    return;
  }
  for (int it = 0; it < sweeps; ++it) {
    for (int k = 0; k < partition.n_even_slabs; ++k) f(k);
    if (shared) exchange_halo(sim, halo, 0);
    for (int k = partition.n_even_slabs; k < n_slabs; ++k) f(k);
    if (shared) exchange_halo(sim, halo, 1);
  }
}

// Runs f(k) once for every slab k, for passes whose slabs share nothing they write (the
// row build, copies of rows): the even and the odd runs as in sweep_slabs, but with runs
// of their own, so no barrier comes between them.
template <class F>
void for_each_slab(const Simulation& sim, F&& f) {
  const auto& slab_rows = sim.scratch().partition.slab_rows;
  const int n_slabs = static_cast<int>(slab_rows.size()) - 1;
  if (n_slabs <= 0) return;
  if (sweep_in_parallel(sim, slab_rows.back())) {
    std::vector<StealableRun> even(static_cast<size_t>(sim.threads.num_threads)), odd(even.size());
    run_team(sim.threads, [&](int tid, int threads) {
      const OwnedSlabs own = owned_slabs(sim, tid, threads);
      run_and_steal(even, tid, threads, own.even_lo, own.even_hi, f);
      run_and_steal(odd, tid, threads, own.odd_lo, own.odd_hi, f);
    });
    return;
  }
  for (int k = 0; k < n_slabs; ++k) f(k);
}

// Like sweep_slabs, but f(k) returns whether a row of slab k still changed its relative
// velocity by more than the solver's tolerance, and sweeping stops after the first sweep
// in which none did (at most max_sweeps); `rows` (the partition's slab_rows, or another
// row set laid out the same way) only decides whether the sweeps are worth threads.
// Returns the sweeps run. Whether any slab moved does not depend on which thread solved
// it, so every thread stops at the same sweep: early exit without losing determinism. Two
// barriers per sweep: the one after the odd slabs also publishes the threads' flags,
// which alternate between two sets of slots so that a slot is never rewritten while a
// slower thread may still read it. The ranks of a distributed simulation stop together
// too: thread 0 asks whether any rank moved (any_rank_moved) behind a third barrier.
template <class F>
int sweep_slabs_until(Simulation& sim, const std::vector<std::int32_t>& rows, int max_sweeps, F&& f,
                      Halo halo = Halo::kNone) {
  const int n_slabs = static_cast<int>(rows.size()) - 1;
  const int n_even = sim.scratch().partition.n_even_slabs;
  const bool shared = exchanges_halo(sim, halo);
  if ((n_slabs <= 0 && !shared) || max_sweeps <= 0) return 0;
  if (sweep_in_parallel(sim, rows.back())) {
    const int max_threads = sim.threads.num_threads;
    std::vector<StealableRun> runs(static_cast<size_t>(max_threads));
    std::vector<char> moved(2 * static_cast<size_t>(max_threads), 0);
    char any_moved[2] = {0, 0};  // of every rank, per sweep parity
    int done = max_sweeps;
    run_team(sim.threads, [&](int tid, int threads) {
      const OwnedSlabs own = owned_slabs(sim, tid, threads);
      for (int it = 0; it < max_sweeps; ++it) {
        bool m = false;
        const auto g = [&](int k) { m |= f(k); };
        run_and_steal(runs, tid, threads, own.even_lo, own.even_hi, g);
        team_barrier();
        if (shared) {
          if (tid == 0) exchange_halo(sim, halo, 0);
          team_barrier();
        }
        run_and_steal(runs, tid, threads, own.odd_lo, own.odd_hi, g);
        char* slots = moved.data() + (it % 2) * max_threads;
        slots[tid] = m;
        team_barrier();
        bool go_on = std::find(slots, slots + max_threads, char{1}) != slots + max_threads;
        if (shared) {
          if (tid == 0) {
            exchange_halo(sim, halo, 1);
            any_moved[it % 2] = any_rank_moved(sim, go_on);
          }
          team_barrier();
          go_on = any_moved[it % 2] != 0;
        }
        if (!go_on) {
          if (tid == 0) done = it + 1;
          break;
        }
      }
    });
    return done;
  }
  for (int it = 0; it < max_sweeps; ++it) {
    bool m = false;
    for (int k = 0; k < n_even; ++k) m |= f(k);
    if (shared) exchange_halo(sim, halo, 0);
    for (int k = n_even; k < n_slabs; ++k) m |= f(k);
    if (shared) {
      exchange_halo(sim, halo, 1);
      m = any_rank_moved(sim, m);
    }
    if (!m) return it + 1;
  }
  return max_sweeps;
}

}  // namespace peclet::dem
