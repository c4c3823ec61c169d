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
//    loops and every test still passes. With it, kernels run on crews of std::threads
//    (Crew, below): a simulation's own for its steps, one shared by the process for the
//    rest. OpenMP itself only tells how many cores there are.
//  * A future backend. The kernels take indices and views, not threads, so the same
//    bodies could be launched by Kokkos or CUDA without rewriting the physics.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <memory>
#include <mutex>
#include <system_error>
#include <thread>
#include <utility>
#include <vector>

#ifdef PECLET_HAS_OPENMP
#include <omp.h>
#endif
#if defined(__x86_64__) || defined(_M_X64) || defined(__i386__)
#include <immintrin.h>
#endif
#ifndef _WIN32
#include <unistd.h>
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

// Crews: threads kept by a simulation for its steps, and by the process for the rest.
//
// A step runs about thirty kernels, and between two of them the calling thread often
// works alone for a while (a counting sort, a prefix sum), as it does between two steps
// (the Python loop, the wall controls). With each kernel an OpenMP region of its own, a
// thread that waits longer than libgomp's spin count goes to sleep; on a virtual machine
// its core then halts, is lent to other guests, and comes back late and with cold
// caches. A long spin count avoids that (a 2-thread stirring step 0.93x on this host) but
// makes a busy machine crawl: a spinning thread holds on to the core that the thread it
// waits for needs (two simulations side by side: 2x slower at 5 000 spins, 5x at 20 000).
//
// So a simulation stepping on several threads keeps a crew: threads of its own that run
// the kernels of its steps. Between kernels, and for a couple of milliseconds after a
// step, a crew thread waits by spinning a few microseconds and then yielding its core
// (sched_yield) until the next kernel is posted: it answers within a microsecond when the
// machine is free and gives its core away at once when another thread wants it. Only
// after that does it sleep. Against a region per kernel, a stirring step takes 0.99 of
// the time alone and 0.82 beside a second simulation, and a fork's child can step (it
// makes a crew of its own; libgomp's regions never return in a child whose parent had
// used them). The shims below hand their kernels to the crew when called from a step
// (with_crew), and to the process's shared crew otherwise (CrewLease), so
// nothing runs on libgomp's threads and a fork's child can do anything its parent did.
// Which thread runs which part of a kernel never changes what it computes.
class Crew {
 public:
  // Starts size - 1 serving threads; thread 0 is the one that calls run(). Throws
  // std::system_error, with none of them left running, if the system refuses a thread.
  explicit Crew(int size) : size_(size), pid_(current_pid()) {
    try {
      for (int tid = 1; tid < size; ++tid) servers_.emplace_back([this, tid] { serve(tid); });
    } catch (...) {
      dismiss();
      throw;
    }
  }
  Crew(const Crew&) = delete;
  Crew& operator=(const Crew&) = delete;
  ~Crew() { dismiss(); }
  // Deletes a crew, except in a fork's child: the child has none of its threads to join,
  // and its copy of the crew's lock may record the parent's sleeping threads (destroying
  // it could wait for them forever), so there the crew is left alone.
  struct Deleter {
    void operator()(Crew* crew) const {
      if (!crew->forked()) delete crew;
    }
  };

  int size() const { return size_; }
  // Whether this process is a fork of the one that made the crew (its threads are not here).
  bool forked() const { return current_pid() != pid_; }

  // On thread 0: runs f(tid, threads) on threads 0..threads-1 (threads <= size()) and
  // returns when all have finished. An exception from f is rethrown here once every
  // thread is done with f (thread 0's first); f must not throw past a barrier().
  template <class F>
  void run(int threads, F& f) {
    run_erased(threads, [](void* c, int tid, int n) { (*static_cast<F*>(c))(tid, n); }, &f);
  }

  // On every thread of a kernel run by run(): waits until all of them have called it.
  void barrier() {
    const std::uint32_t round = barrier_round_.load(std::memory_order_acquire);
    if (arrived_.fetch_add(1, std::memory_order_acq_rel) == threads_ - 1) {
      arrived_.store(0, std::memory_order_relaxed);
      barrier_round_.fetch_add(1, std::memory_order_release);
    } else {
      wait_until([&] { return barrier_round_.load(std::memory_order_acquire) != round; });
    }
  }

  // Where the calling thread is: thread 0 of a crew's step (the shims hand it their
  // kernels), inside a crew's kernel, inside kernels run serially (how deep).
  struct Where {
    Crew* leading = nullptr;
    Crew* kernel = nullptr;
    int serial = 0;
  };
  static Where& where() {
    thread_local Where w;
    return w;
  }

 private:
  static long current_pid() {
#ifdef _WIN32
    return 0;  // no fork
#else
    return static_cast<long>(getpid());
#endif
  }

  void dismiss() {
    dismissed_ = true;
    post();
    for (auto& t : servers_) t.join();
  }

  // run() without the kernel's type: one copy of this, not one per kernel (inlined into
  // every kernel's caller, it had pushed the solver's own helpers out of line)
  [[gnu::noinline]] void run_erased(int threads, void (*fn)(void*, int, int), void* ctx) {
    fn_ = fn;
    ctx_ = ctx;
    threads_ = threads;
    pending_.store(size_ - 1, std::memory_order_relaxed);
    post();
    where().kernel = this;
    std::exception_ptr error;
    try {
      fn(ctx, 0, threads);
    } catch (...) {
      error = std::current_exception();
    }
    where().kernel = nullptr;
    wait_until([&] { return pending_.load(std::memory_order_acquire) == 0; });
    if (!error) std::swap(error, server_error_);
    server_error_ = nullptr;
    if (error) std::rethrow_exception(error);
  }

  // Spins a few microseconds, then yields the core, until `done`.
  template <class P>
  static void wait_until(P&& done) {
    constexpr int kSpins = 256;
    for (int i = 0; i < kSpins; ++i) {
      if (done()) return;
#if defined(__x86_64__) || defined(_M_X64) || defined(__i386__)
      _mm_pause();
#endif
    }
    while (!done()) std::this_thread::yield();
  }

  void post() {
    posted_.fetch_add(1, std::memory_order_seq_cst);
    if (sleepers_.load(std::memory_order_seq_cst) > 0) {
      { const std::lock_guard<std::mutex> lock(mutex_); }
      wake_.notify_all();
    }
  }

  // A serving thread: waits for each kernel, as above, then sleeps once no kernel has
  // come for kLinger.
  void serve(int tid) {
    constexpr auto kLinger = std::chrono::milliseconds(2);
    std::uint32_t seen = 0;
    const auto posted = [&] { return posted_.load(std::memory_order_seq_cst) != seen; };
    for (;;) {
      const auto give_up = std::chrono::steady_clock::now() + kLinger;
      int tries = 0;
      wait_until([&] { return posted() || (++tries % 64 == 0 && std::chrono::steady_clock::now() > give_up); });
      if (!posted()) {
        std::unique_lock<std::mutex> lock(mutex_);
        sleepers_.fetch_add(1, std::memory_order_seq_cst);
        wake_.wait(lock, posted);
        sleepers_.fetch_sub(1, std::memory_order_seq_cst);
      }
      seen = posted_.load(std::memory_order_acquire);
      if (dismissed_) return;
      if (tid < threads_) {
        where().kernel = this;
        try {
          fn_(ctx_, tid, threads_);
        } catch (...) {
          const std::lock_guard<std::mutex> lock(mutex_);
          if (!server_error_) server_error_ = std::current_exception();
        }
        where().kernel = nullptr;
      }
      pending_.fetch_sub(1, std::memory_order_acq_rel);
    }
  }

  const int size_;
  const long pid_;
  std::vector<std::thread> servers_;
  void (*fn_)(void*, int, int) = nullptr;
  void* ctx_ = nullptr;
  int threads_ = 1;
  bool dismissed_ = false;  // written before a post, read after it is seen
  std::exception_ptr server_error_;  // the first exception of a serving thread's f
  std::mutex mutex_;
  std::condition_variable wake_;
  alignas(64) std::atomic<std::uint32_t> posted_{0};
  alignas(64) std::atomic<int> sleepers_{0};
  alignas(64) std::atomic<int> pending_{0};
  alignas(64) std::atomic<int> arrived_{0};
  alignas(64) std::atomic<std::uint32_t> barrier_round_{0};
};

using OwnedCrew = std::unique_ptr<Crew, Crew::Deleter>;

// Whether kernels may run on several threads (the build found OpenMP).
inline bool has_openmp() {
#ifdef PECLET_HAS_OPENMP
  return true;
#else
  return false;
#endif
}

// The process's shared crew, for kernels run outside a simulation's steps (today the
// geometry module's evaluation and wall_sdf_at), held by one caller at a time: a
// lease locks it, made on first use, remade larger when more threads are asked for, and
// made anew in a fork's child (whose copy has no threads). A caller that finds it held
// (in a fork's child: held by a parent's thread when it forked), or a system that refuses
// threads, gets no crew and runs the kernel serially: the same answer. It is never
// destroyed: its threads sleep at exit.
class CrewLease {
 public:
  explicit CrewLease(int threads) : lock_(mutex(), std::try_to_lock) {
    if (!lock_.owns_lock()) return;
    Crew*& crew = shared();
    if (crew == nullptr || crew->forked() || crew->size() < threads) {
      if (crew != nullptr) Crew::Deleter{}(crew);  // nobody else holds it
      crew = nullptr;
      try {
        crew = new Crew(threads);
      } catch (const std::exception&) {  // refused a thread, or out of memory
        return;
      }
    }
    crew_ = crew;
  }
  Crew* get() const { return crew_; }

 private:
  static std::mutex& mutex() {
    static std::mutex m;
    return m;
  }
  static Crew*& shared() {
    static Crew* crew = nullptr;
    return crew;
  }
  std::unique_lock<std::mutex> lock_;
  Crew* crew_ = nullptr;
};

// Runs body() on the calling thread as thread 0 of `crew` (none: body() alone): the
// shims it calls run their kernels on the crew.
template <class F>
inline void with_crew(Crew* crew, F&& body) {
  auto& where = Crew::where();
  if (crew == nullptr || where.leading != nullptr || where.kernel != nullptr || where.serial != 0) {
    body();
    return;
  }
  struct Lead {
    Crew::Where& w;
    ~Lead() { w.leading = nullptr; }
  } lead{where};
  where.leading = crew;
  body();
}

// Runs f(tid, threads) on up to pol.num_threads threads at once and returns when all are
// done; inside, team_barrier() waits for the others. On the step's crew when called from
// its thread 0, on the shared crew otherwise, and serially (tid 0 of 1) inside a kernel or
// without a crew.
template <class F>
inline void run_team(const ThreadPolicy& pol, F&& f) {
  auto& where = Crew::where();
  if (pol.num_threads > 1 && where.kernel == nullptr && where.serial == 0) {
    if (Crew* crew = where.leading; crew != nullptr) {
      crew->run(pol.num_threads < crew->size() ? pol.num_threads : crew->size(), f);
      return;
    }
    if (has_openmp()) {  // a serial build stays serial
      const CrewLease lease(pol.num_threads);
      if (Crew* crew = lease.get(); crew != nullptr) {
        crew->run(pol.num_threads, f);
        return;
      }
    }
  }
  struct Serial {  // undone however f leaves
    Crew::Where& w;
    explicit Serial(Crew::Where& where) : w(where) { ++w.serial; }
    ~Serial() { --w.serial; }
  } serial{where};
  f(0, 1);
}

// Inside run_team's f: waits until every thread of the team has called it.
inline void team_barrier() {
  const auto& where = Crew::where();
  if (where.serial > 0) return;
  if (where.kernel != nullptr) where.kernel->barrier();
}

// Runs f(block, begin, end) for fixed-size blocks of [0, n); block boundaries depend on
// n and block only, never on the thread count. Each thread owns a contiguous share of
// the blocks and steals from the others when it runs out (StealableRun).
template <class F>
inline void parallel_blocks(const ThreadPolicy& pol, std::int64_t n, std::int64_t block, F&& f) {
  const std::int64_t nb = (n + block - 1) / block;
  const auto run = [&](std::int64_t b) { f(b, b * block, (b + 1) * block < n ? (b + 1) * block : n); };
  if (pol.num_threads > 1 && nb > 1 && nb < (std::int64_t{1} << 31)) {
    std::vector<StealableRun> runs(static_cast<size_t>(pol.num_threads));
    run_team(pol, [&](int tid, int threads) {
      run_and_steal(runs, tid, threads, static_cast<std::int32_t>(nb * tid / threads),
                    static_cast<std::int32_t>(nb * (tid + 1) / threads), run);
    });
    return;
  }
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
  if (pol.num_threads > 1 && n > 1) {
    std::atomic<std::int64_t> next{0};
    run_team(pol, [&](int, int) {
      for (std::int64_t i; (i = next.fetch_add(1, std::memory_order_relaxed)) < n;) f(i);
    });
    return;
  }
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

}  // namespace peclet
