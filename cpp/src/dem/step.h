// SPDX-License-Identifier: MIT
// The stages of one step, each a verb_noun function in its own file; step.cpp runs them.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "peclet/core/simd.h"
#include "peclet/dem/simulation.h"

namespace peclet::dem {

struct StepContext {
  float dt;
  bool dynamics;  // false for dt == 0: a relaxation step
  float rest_threshold;  // below this approach speed a contact is resting: no restitution
};

void predict_velocities(Simulation& sim, const StepContext& ctx);      // integrate.cpp
void build_cell_grid(Simulation& sim, const StepContext& ctx);         // broad_phase.cpp
void find_particle_contacts(Simulation& sim, const StepContext& ctx);  // contacts.cpp
void find_wall_contacts(Simulation& sim, const StepContext& ctx);      // walls.cpp
void match_warm_starts(Simulation& sim, const StepContext& ctx);       // warm_starts.cpp
void partition_contacts(Simulation& sim, const StepContext& ctx);      // partition.cpp
void partition_slabs(Simulation& sim);                                  // partition.cpp
void bin_wall_blocks(Simulation& sim);                                  // walls.cpp
void solve_velocities(Simulation& sim, const StepContext& ctx);        // velocity_solver.cpp
void integrate_positions(Simulation& sim, const StepContext& ctx);     // integrate.cpp
void solve_positions(Simulation& sim, const StepContext& ctx);         // position_solver.cpp
void accumulate_wall_loads(Simulation& sim, const StepContext& ctx);   // walls.cpp
void check_state(Simulation& sim, const StepContext& ctx);             // checks.cpp
void commit_step(Simulation& sim, const StepContext& ctx);             // step.cpp

// Whether last step's impulses warm-start this step: a dynamic step after a dynamic step
// whose memory is in this numbering (match_warm_starts fills s.impulse with warm starts
// then, and only then).
inline bool warm_starts_apply(const Simulation& sim, const StepContext& ctx) {
  return ctx.dynamics && sim.cache_dt > 0.0f && sim.cache_start.size() == static_cast<size_t>(sim.size()) + 1;
}

// Orientation: q' = normalise(q + dt/2 (w, 0) q), w in the world frame. Spheres do not
// need it for their physics; it is kept so that output and user fields can show the
// spin. commit_step applies it on its pass over the state, so it lives here to be inlined
// (with one division, not four: 0.4 ms of a 16.5 ms stirring step at 1 thread).
inline Quat integrate_orientation(Quat q, Vec3 w, float dt) {
  const Quat dq = qmul(Quat{w.x, w.y, w.z, 0.0f}, q);
  const float h = 0.5f * dt;
  const Quat r{q.x + h * dq.x, q.y + h * dq.y, q.z + h * dq.z, q.w + h * dq.w};
  const float inv = 1.0f / std::sqrt(r.x * r.x + r.y * r.y + r.z * r.z + r.w * r.w);
  return {inv * r.x, inv * r.y, inv * r.z, inv * r.w};
}

// The rolling-resistance impulse of contact k (zero when the step keeps no rolling rows).
inline Vec3 rolling_impulse(const Simulation::Scratch& s, std::int64_t k) {
  return s.rolling.empty() ? Vec3{} : s.rolling[s.contact_row[k]].lambda_r;
}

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

// A GrainMark (simulation.h) holds a packing's stamp in its low half, a block in its high half.
inline GrainMark grain_mark(std::int32_t stamp, std::int32_t block) {
  return std::uint64_t{static_cast<std::uint32_t>(stamp)} | std::uint64_t{static_cast<std::uint32_t>(block)} << 32;
}
inline std::int32_t mark_stamp(GrainMark m) { return static_cast<std::int32_t>(static_cast<std::uint32_t>(m)); }
inline std::int32_t mark_block(GrainMark m) { return static_cast<std::int32_t>(static_cast<std::uint32_t>(m >> 32)); }

// Packs items 0..count-1, in order, into blocks of kLanes that share no grain, keeping
// each grain's items in their order (the rule and why: partition.cpp). grains(i) gives
// item i's two grains (-1: none), id(i) what its lane stores; out gets kLanes entries per
// block, -1 for padding. marks remember, per grain, the latest block of the packing named
// `stamp` that holds it: packings that may share a grain need distinct stamps and must
// not run at the same time, and since the marks are not reset between steps, a stamp is
// never reused until they are (partition.cpp). Past the grains' marks are two more: one
// that no packing writes, read for a missing grain, and one that none reads, written for
// it, so every look-up and update is a plain load and store (a branch on "seen in this
// packing yet" missed once per grain).
template <class Grains, class Id>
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
      const size_t end = static_cast<size_t>(n_blocks) * kLanes;  // grown in doubling steps, trimmed below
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
    slot[static_cast<size_t>(blk) * kLanes + placed] = id(i);
    const GrainMark m = grain_mark(stamp, blk);
    mark[a >= 0 ? a : unwritten] = m;
    mark[b >= 0 ? b : unwritten] = m;
    if (++placed == kLanes) open &= ~(std::uint64_t{1} << (blk - base));
  }
  out.resize(static_cast<size_t>(n_blocks) * kLanes);
}

// Of two stored grains (-1: none), the one with the lower user index (i on a tie): errors
// name the lowest user index involved, whatever the (spatial) storage order.
inline std::int64_t lowest_user_index(const Simulation& sim, std::int64_t i, std::int64_t j) {
  return j >= 0 && (i < 0 || sim.ids[j] < sim.ids[i]) ? j : i;
}

inline bool any_periodic(const Simulation& sim) { return sim.periodic[0] || sim.periodic[1] || sim.periodic[2]; }

// Whether the pair search uses the half stencil on this step's grid (contacts.cpp): not
// when a periodic axis has fewer than three cells, which would meet a cell twice.
inline bool uses_half_stencil(const Simulation& sim) {
  for (int d = 0; d < 3; ++d)
    if (sim.periodic[d] && sim.s.dims[d] < 3) return false;
  return true;
}

// The minimum image of a separation on the periodic axes: x - L nearbyint(x / L) on an
// axis of period L. Within a quarter period the quotient rounds to zero and the result is
// x + 0 (the sum turns -0 into +0, as the formula does), so neighbours skip the division
// and the rounding (a library call on SSE2).
inline float wrap_axis(float x, float L) {
  return std::fabs(x) < 0.25f * L ? x + 0.0f : x - L * std::nearbyint(x / L);
}
// The same on four or eight lanes (F: F4 or F8), bit for bit; the full formula runs when
// any lane needs it. Below 2^23, adding and subtracting 2^23 rounds a magnitude to an
// integer, ties to even, as nearbyint does; from 2^23 on every float is an integer already.
template <class F>
inline F wrap_axis(F x, float L) {
  using Ops = Lanes<F>;
  const F zero = Ops::splat(0.0f);
  const typename Ops::M near = Ops::abs(x) < Ops::splat(0.25f * L);
  if (Ops::all(near)) return x + zero;
  const F l = Ops::splat(L), two23 = Ops::splat(8388608.0f);
  const F q = x / l, mag = Ops::abs(q);
  const F r = Ops::select(mag < two23, (mag + two23) - two23, mag);
  return Ops::select(near, x + zero, x - l * Ops::select(q < zero, -r, r));
}
// d: a Vec3, or a V4 or V8 of separations
template <class V>
inline V minimum_image(const Simulation& sim, V d) {
  const Vec3 ext = sim.domain_hi - sim.domain_lo;
  if (sim.periodic[0]) d.x = wrap_axis(d.x, ext.x);
  if (sim.periodic[1]) d.y = wrap_axis(d.y, ext.y);
  if (sim.periodic[2]) d.z = wrap_axis(d.z, ext.z);
  return d;
}

// The slab at sweep position pos: the even slabs come first, then the odd (partition.cpp).
inline int slab_at_position(const Simulation::Scratch& s, int pos) {
  return pos < s.n_even_slabs ? 2 * pos : 2 * (pos - s.n_even_slabs) + 1;
}

// Slabs and threads. Slabs of one parity share no grain (partition.cpp), so any thread
// may solve any of them and the answer is the same. Which thread does is still worth
// choosing: each thread owns one contiguous run of the even slabs and one of the odd
// slabs, cut where the rows reach equal shares, the same runs for the whole step. The rows
// it builds are the rows it sweeps, and the grains of its slabs stay in its core's cache
// from sweep to sweep instead of moving between cores (handing every slab out dynamically
// left each thread 15-20 % slower than alone). Equal rows are not equal time, so a thread
// that finishes its run steals slabs from the far end of another's (StealableRun in
// core/parallel.h); the phase then ends within one slab of balanced, and waiting threads
// spin instead of going to sleep. The runs depend on the rows and the thread count, the
// results on neither.
struct OwnedSlabs {
  int even_lo, even_hi, odd_lo, odd_hi;  // slab ranges in sweep order
};

// The runs of thread `thread` of `threads`, over the row ranges sim.s.slab_rows.
inline OwnedSlabs owned_slabs(const Simulation& sim, int thread, int threads) {
  const auto& rows = sim.s.slab_rows;
  const int n_even = sim.s.n_even_slabs, n_slabs = static_cast<int>(rows.size()) - 1;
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

// Below this many rows a sweep runs on the calling thread: two barriers per sweep cost
// more than the work of a couple of thousand rows (about 25 us on one core). The stirred
// column's restitution sweeps (about 4 000 colliding rows) are above it.
constexpr std::int64_t kParallelSweepRows = 2048;

inline bool sweep_in_parallel(const Simulation& sim, std::int64_t rows) {
#ifdef PECLET_HAS_OPENMP
  return sim.threads.num_threads > 1 && sim.s.slab_rows.size() > 2 && rows >= kParallelSweepRows;
#else
  (void)sim, (void)rows;
  return false;
#endif
}

// Runs f(k) for every slab k, `sweeps` times: each sweep solves the even slabs, then the
// odd slabs; f works through its slab in order on one thread.
template <class F>
void sweep_slabs(const Simulation& sim, int sweeps, F&& f) {
  const int n_slabs = static_cast<int>(sim.s.slab_rows.size()) - 1;
  if (n_slabs <= 0 || sweeps <= 0) return;
  if (sweep_in_parallel(sim, sim.s.slab_rows.back())) {
    std::vector<StealableRun> runs(static_cast<size_t>(sim.threads.num_threads));
    run_team(sim.threads, [&](int tid, int threads) {
      const OwnedSlabs own = owned_slabs(sim, tid, threads);
      for (int it = 0; it < sweeps; ++it) {
        run_and_steal(runs, tid, threads, own.even_lo, own.even_hi, f);
        team_barrier();
        run_and_steal(runs, tid, threads, own.odd_lo, own.odd_hi, f);
        team_barrier();
      }
    });
    return;
  }
  for (int it = 0; it < sweeps; ++it)
    for (int k = 0; k < n_slabs; ++k) f(k);
}

// Runs f(k) once for every slab k, for passes whose slabs share nothing they write (the
// row build, copies of rows): the even and the odd runs as in sweep_slabs, but with runs
// of their own, so no barrier comes between them.
template <class F>
void for_each_slab(const Simulation& sim, F&& f) {
  const int n_slabs = static_cast<int>(sim.s.slab_rows.size()) - 1;
  if (n_slabs <= 0) return;
  if (sweep_in_parallel(sim, sim.s.slab_rows.back())) {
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
// in which none did (at most max_sweeps); `rows` (sim.s.slab_rows, or another row set
// laid out the same way) only decides whether the sweeps are worth threads. Returns the
// sweeps run. Whether any slab moved does not depend on which thread solved it, so every
// thread stops at the same sweep: early exit without losing determinism. Two barriers per
// sweep: the one after the odd slabs also publishes the threads' flags, which alternate
// between two sets of slots so that a slot is never rewritten while a slower thread may
// still read it.
template <class F>
int sweep_slabs_until(const Simulation& sim, const std::vector<std::int32_t>& rows, int max_sweeps, F&& f) {
  const int n_slabs = static_cast<int>(rows.size()) - 1;
  if (n_slabs <= 0 || max_sweeps <= 0) return 0;
  if (sweep_in_parallel(sim, rows.back())) {
    const int max_threads = sim.threads.num_threads;
    std::vector<StealableRun> runs(static_cast<size_t>(max_threads));
    std::vector<char> moved(2 * static_cast<size_t>(max_threads), 0);
    int done = max_sweeps;
    run_team(sim.threads, [&](int tid, int threads) {
      const OwnedSlabs own = owned_slabs(sim, tid, threads);
      for (int it = 0; it < max_sweeps; ++it) {
        bool m = false;
        const auto g = [&](int k) { m |= f(k); };
        run_and_steal(runs, tid, threads, own.even_lo, own.even_hi, g);
        team_barrier();
        run_and_steal(runs, tid, threads, own.odd_lo, own.odd_hi, g);
        char* slots = moved.data() + (it % 2) * max_threads;
        slots[tid] = m;
        team_barrier();
        if (std::find(slots, slots + max_threads, char{1}) == slots + max_threads) {
          if (tid == 0) done = it + 1;
          break;
        }
      }
    });
    return done;
  }
  for (int it = 0; it < max_sweeps; ++it) {
    bool m = false;
    for (int k = 0; k < n_slabs; ++k) m |= f(k);
    if (!m) return it + 1;
  }
  return max_sweeps;
}

}  // namespace peclet::dem
