// SPDX-License-Identifier: MIT
// Narrow phase for grain pairs, in canonical order.
//
// Contacts and determinism. The contact list is the input of every later stage, so its
// order must be a pure function of the state. Grains are visited in cell order (the
// stable counting sort of broad_phase.cpp) and each looks at half of its neighbourhood:
// the later grains of its own cell, the next cell of its row, and the nine cells of the
// row layer above plus three of its own layer. Every pair is then met exactly once, in an
// order fixed by the grid. Grains are split into fixed chunks of sorted slots whose
// contacts land in chunk order, so the list is identical for any number of threads.
// Colouring, warm starting and the solvers see the same rows in the same order.
// The list is also CSR by slot: the pairs of the grain in slot i, which is its a, are
// [pair_first[i], pair_first[i + 1]); commit_step files warm starts by it.
//
// A periodic axis with fewer than three cells would make the half stencil meet a cell
// twice; such grids use the full stencil with a b > a filter instead.
//
// A pair is a contact when its gap is below the sum of the grains' reaches: the speculative
// band lets the velocity solver stop grains that would meet during the step instead of
// discovering them overlapped on the next one.
//
// The search runs in two passes over fixed chunks of slots. A filter decides which slots
// are within reach of each grain and records them, a group of consecutive slots and a bit
// mask at a time (8 bytes), with each slot's number of groups and each chunk's number of
// pairs; the chunks' counts give every contact its place in the list, and the contact
// arithmetic (for about one candidate in ten) expands the masks and writes each contact
// there: no contact is buffered per chunk and copied (a 32-byte write and a copy per
// contact), and a group is stored as a mask, not as its passing slots. With SSE2 the filter
// tests four consecutive slots at once (eight with AVX2), read straight from the sorted
// copies, which are structure-of-arrays for that (x, y, z, radius, reach; a group's worth
// of padding), lane by lane with the scalar test's float operations in the scalar order,
// so it passes exactly the candidates the scalar test passes.
#include <algorithm>
#include <array>
#include <cmath>
#include <initializer_list>
#include <utility>

#include "peclet/core/simd.h"
#include "bits.h"
#include "periodic.h"
#include "stages.h"

namespace peclet::dem {

namespace {

constexpr std::int64_t kPairChunk = 256;
// slots the filter tests at once
#if defined(__AVX2__)
constexpr int kGroup = 8;
#else
constexpr int kGroup = 4;
#endif

// Cell coordinate c + o on an axis: wrapped if periodic, -1 if off a bounded grid.
inline int offset_cell(int c, int o, int dim, bool periodic) {
  int k = c + o;
  if (periodic) return (k % dim + dim) % dim;
  return (k < 0 || k >= dim) ? -1 : k;
}

// The grains' sorted copies, as the search reads them; padded: a group of kGroup slots
// may be read from any slot below the end.
struct Candidates {
  const Model& model;
  const std::int32_t* sorted;
  const float *x, *y, *z, *radius, *reach;
  bool any_periodic;
  Vec3 at(std::int32_t j) const { return {x[j], y[j], z[j]}; }
};

// The filter of a chunk's grains, one grain a at a time: a's candidate ranges are tested
// a group of kGroup consecutive slots at a time, and every group with a slot within reach
// is appended to the chunk's list as its first slot and a bit mask of the passing slots.
// Storing the mask, not the passing slots, takes a lane table, a shift and a 32-byte store
// off each group. Keeping the contact arithmetic out of this loop keeps it free of calls
// and its constants in registers; the arithmetic runs once every contact's place is
// known, and expands the masks.
class ChunkFilter {
 public:
  ChunkFilter(const Candidates& c, std::vector<PartnerGroup>& groups) : c_(c), groups_(groups) {}

  std::int32_t groups() const { return n_; }
  std::int32_t contacts() const { return contacts_; }

  // Makes the grain in `slot` the one whose candidates scan() filters.
  void begin_grain(std::int64_t slot) {
    xa_ = c_.at(static_cast<std::int32_t>(slot));
    ra_ = c_.radius[slot];
    ma_ = c_.reach[slot];
  }

  // Appends the groups of the candidates j0 <= j < j1 of the current grain that are within reach.
  void scan(std::int32_t j0, std::int32_t j1) {
    const size_t need = static_cast<size_t>(n_) + static_cast<size_t>((j1 - j0 + kGroup - 1) / kGroup) + 1;
    if (need > groups_.size()) groups_.resize(std::max(need, 2 * groups_.size()));
    if (c_.any_periodic) filter<true>(j0, j1);
    else filter<false>(j0, j1);
  }

  // Keeps only the partners from group `first` on whose grain index is above a's (the full
  // stencil meets every pair twice).
  void keep_greater(std::int64_t slot, std::int32_t first) {
    const std::int32_t a = c_.sorted[slot];
    std::int32_t kept = first;
    for (std::int32_t k = first; k < n_; ++k) {
      PartnerGroup g = groups_[k];
      for (std::uint32_t m = g.mask; m != 0; m &= m - 1) {
        const int l = lowest_set_bit(m);
        if (!(c_.sorted[g.first + l] > a)) g.mask &= ~(std::uint32_t{1} << l), --contacts_;
      }
      if (g.mask != 0) groups_[kept++] = g;
    }
    n_ = kept;
  }

 private:
  const Candidates& c_;
  // a group is stored whether it passes or not (and kept only if it does), so the list is
  // kept one longer than its count; never shrunk
  std::vector<PartnerGroup>& groups_;
  std::int32_t n_ = 0, contacts_ = 0;
  Vec3 xa_;
  float ra_ = 0.0f, ma_ = 0.0f;

  // Appends the groups of [j0, j1) with a slot within reach.
  template <bool Periodic>
  void filter(std::int32_t j0, std::int32_t j1) {
    const float* reach = c_.reach;
    // locals, not members: stores through the list may alias anything, and the loop would
    // reload every member after each of them
    PartnerGroup* groups = groups_.data();
    std::int32_t n = n_, contacts = contacts_;
#if defined(__AVX2__)
    // eight slots at once; the same float operations per lane
    const float *xs = c_.x, *ys = c_.y, *zs = c_.z, *radius = c_.radius;
    const Vec3 ext = c_.model.domain_hi - c_.model.domain_lo;
    const bool wrap_x = c_.model.periodic[0], wrap_y = c_.model.periodic[1], wrap_z = c_.model.periodic[2];
    const __m256 ax = _mm256_set1_ps(xa_.x), ay = _mm256_set1_ps(xa_.y), az = _mm256_set1_ps(xa_.z);
    const __m256 ra = _mm256_set1_ps(ra_), ma = _mm256_set1_ps(ma_);
    for (std::int32_t j = j0; j < j1; j += 8) {
      __m256 dx = _mm256_sub_ps(ax, _mm256_loadu_ps(xs + j));
      __m256 dy = _mm256_sub_ps(ay, _mm256_loadu_ps(ys + j));
      __m256 dz = _mm256_sub_ps(az, _mm256_loadu_ps(zs + j));
      if (Periodic) {
        if (wrap_x) dx = wrap_axis(F8{dx}, ext.x).v;
        if (wrap_y) dy = wrap_axis(F8{dy}, ext.y).v;
        if (wrap_z) dz = wrap_axis(F8{dz}, ext.z).v;
      }
      const __m256 reach_ab = _mm256_add_ps(_mm256_add_ps(_mm256_add_ps(ra, _mm256_loadu_ps(radius + j)), ma),
                                            _mm256_loadu_ps(reach + j));
      const __m256 d2 = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)), _mm256_mul_ps(dz, dz));
      // !(d2 >= reach^2), as the scalar test reads; lanes past j1 are dropped
      const auto mask = static_cast<std::uint32_t>(
          _mm256_movemask_ps(_mm256_cmp_ps(d2, _mm256_mul_ps(reach_ab, reach_ab), _CMP_NGE_US)) &
          ((1 << std::min(j1 - j, 8)) - 1));
      groups[n] = {j, mask};
      n += mask != 0;
      contacts += kPopCount[mask];
    }
#elif defined(PECLET_SIMD_SSE2)
    const float *xs = c_.x, *ys = c_.y, *zs = c_.z, *radius = c_.radius;
    const __m128 ax = _mm_set1_ps(xa_.x), ay = _mm_set1_ps(xa_.y), az = _mm_set1_ps(xa_.z);
    const __m128 ra = _mm_set1_ps(ra_), ma = _mm_set1_ps(ma_);
    const Vec3 ext = c_.model.domain_hi - c_.model.domain_lo;
    const bool wrap_x = c_.model.periodic[0], wrap_y = c_.model.periodic[1], wrap_z = c_.model.periodic[2];
    for (std::int32_t j = j0; j < j1; j += 4) {
      const __m128 x = _mm_loadu_ps(xs + j), y = _mm_loadu_ps(ys + j), z = _mm_loadu_ps(zs + j);
      const __m128 r = _mm_loadu_ps(radius + j);
      __m128 dx = _mm_sub_ps(ax, x), dy = _mm_sub_ps(ay, y), dz = _mm_sub_ps(az, z);
      if (Periodic) {
        if (wrap_x) dx = wrap_axis(F4{dx}, ext.x).v;
        if (wrap_y) dy = wrap_axis(F4{dy}, ext.y).v;
        if (wrap_z) dz = wrap_axis(F4{dz}, ext.z).v;
      }
      const __m128 reach_ab = _mm_add_ps(_mm_add_ps(_mm_add_ps(ra, r), ma), _mm_loadu_ps(reach + j));
      const __m128 d2 = _mm_add_ps(_mm_add_ps(_mm_mul_ps(dx, dx), _mm_mul_ps(dy, dy)), _mm_mul_ps(dz, dz));
      // !(d2 >= reach^2), as the scalar test reads; lanes past j1 are dropped
      const auto mask = static_cast<std::uint32_t>(_mm_movemask_ps(_mm_cmpnge_ps(d2, _mm_mul_ps(reach_ab, reach_ab))) &
                                                   ((1 << std::min(j1 - j, 4)) - 1));
      groups[n] = {j, mask};
      n += mask != 0;
      contacts += kPopCount[mask];
    }
#else
    for (std::int32_t j = j0; j < j1; ++j) {
      Vec3 d = xa_ - c_.at(j);
      if (Periodic) d = minimum_image(c_.model, d);
      const float reach_ab = ra_ + c_.radius[j] + ma_ + reach[j];
      if (!(dot(d, d) >= reach_ab * reach_ab)) groups[n++] = {j, 1u}, ++contacts;
    }
#endif
    n_ = n;
    contacts_ = contacts;
  }

  // the number of set bits of a group's mask
  static constexpr auto kPopCount = [] {
    std::array<std::uint8_t, 1 << kGroup> t{};
    for (int m = 0; m < (1 << kGroup); ++m)
      for (int l = 0; l < kGroup; ++l) t[m] += m >> l & 1;
    return t;
  }();
};

// The slot ranges of a cell's neighbour cells that a grain of the cell filters: the half
// stencil (see the essay) or, on a grid where it would meet a cell twice, the full one.
// Adjacent cells join into one contiguous range. Recomputed when the visited cell changes.
class NeighbourRanges {
 public:
  explicit NeighbourRanges(const Scratch::Grid& grid)
      : dims_(grid.dims), periodic_(grid.periodic), cell_start_(grid.cell_start.data()), half_(grid.half),
        row_stride_(grid.dims[0]),
        layer_stride_(static_cast<std::int64_t>(grid.dims[0]) * grid.dims[1]) {}

  bool half() const { return half_; }
  int count() const { return n_; }
  std::int32_t lo(int k) const { return lo_[k]; }
  std::int32_t hi(int k) const { return hi_[k]; }

  // The ranges of `cell`'s neighbours.
  void move_to(std::int32_t cell) {
    locate(cell);
    n_ = 0;
    const bool interior = cx_ >= 1 && cx_ + 1 < dims_[0] && cy_ >= 1 && cy_ + 1 < dims_[1] && cz_ + 1 < dims_[2];
    if (half_ && interior) add_half_interior(cell);
    else if (half_) add_half_at_faces();
    else add_full();
  }

 private:
  const int* dims_;
  const bool* periodic_;
  const std::int32_t* cell_start_;
  bool half_;
  std::int64_t row_stride_, layer_stride_;
  std::int32_t lo_[27], hi_[27];
  int n_ = 0;
  // the current cell's coordinates, and the first cell of its row
  std::int32_t row_first_ = -1;
  int cx_ = 0, cy_ = 0, cz_ = 0;

  // A cell of the same row as the last needs no division (an occupied row holds a dozen
  // occupied cells, and the three divisions weigh on the filter).
  void locate(std::int32_t cell) {
    if (row_first_ >= 0 && cell - row_first_ < dims_[0]) {
      cx_ = cell - row_first_;
      return;
    }
    const std::int32_t row = cell / dims_[0];
    cx_ = cell - row * dims_[0];
    cy_ = row % dims_[1];
    cz_ = row / dims_[1];
    row_first_ = cell - cx_;
  }
  std::int64_t cell_index(int x, int y, int z) const {
    return x + static_cast<std::int64_t>(dims_[0]) * (y + static_cast<std::int64_t>(dims_[1]) * z);
  }
  // cell (x, y, z), -1 on an axis for none
  void add_cell(int x, int y, int z) {
    if (x < 0 || y < 0 || z < 0) return;
    const std::int64_t c = cell_index(x, y, z);
    const std::int32_t b0 = cell_start_[c], b1 = cell_start_[c + 1];
    if (b0 == b1) return;
    if (n_ > 0 && hi_[n_ - 1] == b0) {
      hi_[n_ - 1] = b1;  // adjacent cells: one contiguous range
    } else {
      lo_[n_] = b0;
      hi_[n_++] = b1;
    }
  }
  // the cells [c0, c1) of one row, a contiguous run of slots
  void add_run(std::int64_t c0, std::int64_t c1) {
    const std::int32_t b0 = cell_start_[c0], b1 = cell_start_[c1];
    if (b0 == b1) return;
    lo_[n_] = b0;
    hi_[n_++] = b1;
  }
  // away from the grid's faces the half stencil is the next cell and four rows of three cells
  void add_half_interior(std::int32_t cell) {
    add_run(cell + 1, cell + 2);
    add_run(cell + row_stride_ - 1, cell + row_stride_ + 2);
    for (int oy = -1; oy <= 1; ++oy) {
      const std::int64_t c = cell + layer_stride_ + oy * row_stride_;
      add_run(c - 1, c + 2);
    }
  }
  // the same cells at a face: wrapped on a periodic axis, left out on a bounded one
  void add_half_at_faces() {
    add_cell(offset_cell(cx_, 1, dims_[0], periodic_[0]), cy_, cz_);
    for (int oz = 0; oz <= 1; ++oz)
      for (int oy = -1; oy <= 1; ++oy) {
        if (oz == 0 && oy <= 0) continue;
        const int y = offset_cell(cy_, oy, dims_[1], periodic_[1]);
        const int z = offset_cell(cz_, oz, dims_[2], periodic_[2]);
        for (int ox = -1; ox <= 1; ++ox) add_cell(offset_cell(cx_, ox, dims_[0], periodic_[0]), y, z);
      }
  }
  // every distinct neighbour cell, the own one included
  void add_full() {
    int xs[3], ys[3], zs[3], mx = 0, my = 0, mz = 0;
    for (int o = -1; o <= 1; ++o) {
      const int x = offset_cell(cx_, o, dims_[0], periodic_[0]);
      const int y = offset_cell(cy_, o, dims_[1], periodic_[1]);
      const int z = offset_cell(cz_, o, dims_[2], periodic_[2]);
      if (x >= 0 && std::find(xs, xs + mx, x) == xs + mx) xs[mx++] = x;
      if (y >= 0 && std::find(ys, ys + my, y) == ys + my) ys[my++] = y;
      if (z >= 0 && std::find(zs, zs + mz, z) == zs + mz) zs[mz++] = z;
    }
    for (int iz = 0; iz < mz; ++iz)
      for (int iy = 0; iy < my; ++iy)
        for (int ix = 0; ix < mx; ++ix) add_cell(xs[ix], ys[iy], zs[iz]);
  }
};

// The filter of one grain: its groups of candidates within reach, appended to the chunk's
// list; returns how many. The half stencil starts with the own cell's later grains,
// joined with the first neighbour range when that continues them (usually the next cell);
// the full stencil keeps only the partners of higher index.
std::int32_t filter_grain(ChunkFilter& filter, const NeighbourRanges& ranges, const std::int32_t* cell_start,
                          std::int64_t slot, std::int32_t cell) {
  filter.begin_grain(slot);
  const std::int32_t first = filter.groups();
  std::int32_t j0 = 0, j1 = 0;
  int k = 0;
  if (ranges.half()) {
    j0 = static_cast<std::int32_t>(slot + 1);
    j1 = cell_start[cell + 1];
    if (ranges.count() > 0 && ranges.lo(0) == j1) j1 = ranges.hi(k++);
  }
  for (;;) {
    filter.scan(j0, j1);
    if (k == ranges.count()) break;
    j0 = ranges.lo(k);
    j1 = ranges.hi(k++);
  }
  if (!ranges.half()) filter.keep_greater(slot, first);
  return filter.groups() - first;
}

// The first pass over the chunk of slots [lo, hi): each slot's partner groups into the
// chunk's list and their count into pair_first; returns the chunk's number of pairs.
std::int32_t filter_chunk(const Candidates& cand, const Scratch::Grid& grid, std::vector<PartnerGroup>& groups,
                          std::int32_t* pair_first, std::int64_t lo, std::int64_t hi) {
  NeighbourRanges ranges(grid);
  ChunkFilter filter(cand, groups);
  std::int32_t current = -1;
  for (std::int64_t slot = lo; slot < hi; ++slot) {
    const std::int32_t cell = grid.cell_of[grid.sorted[slot]];
    if (cell != current) {
      current = cell;
      ranges.move_to(cell);
    }
    pair_first[slot] = filter_grain(filter, ranges, grid.cell_start.data(), slot, cell);
  }
  return filter.contacts();
}

// The second pass over the chunk of slots [lo, hi), whose first pair is `at`: the chunk's
// masks expanded into contacts, each in its place, and each slot's count of groups in
// pair_first replaced by its first pair.
void write_chunk_contacts(const Candidates& cand, const Model& model, const PartnerGroup* group,
                          std::int32_t* pair_first, ContactPoint* out, std::int32_t at, std::int64_t lo,
                          std::int64_t hi) {
  for (std::int64_t i = lo; i < hi; ++i) {
    const std::int32_t n_groups = std::exchange(pair_first[i], at), a = cand.sorted[i];
    const Vec3 xa = cand.at(static_cast<std::int32_t>(i));
    const float ra = cand.radius[i];
    for (const PartnerGroup* end = group + n_groups; group != end; ++group)
      for (std::uint32_t m = group->mask; m != 0; m &= m - 1) {
        const std::int32_t j = group->first + lowest_set_bit(m);
        Vec3 d = xa - cand.at(j);
        if (cand.any_periodic) d = minimum_image(model, d);
        const float rb = cand.radius[j];
        const float dist = std::sqrt(dot(d, d));
        out[at++] = {a, cand.sorted[j], dist > 0.0f ? (1.0f / dist) * d : Vec3{0.0f, 1.0f, 0.0f}, dist - ra - rb,
                     ra, rb};
      }
  }
}

}  // namespace

void find_particle_contacts(Simulation& sim, const StepContext& ctx) {
  auto& grid = sim.scratch().grid;
  auto& contacts = sim.scratch().contacts;
  const std::int64_t n = sim.size();
  // A rank of a distributed simulation searches from its own grains only: the ghosts
  // above them, in its last slots (distributed/decompose.cpp), are partners, never a.
  const std::int64_t searched = owned_grains(sim);
  const std::int64_t n_chunks = (searched + kPairChunk - 1) / kPairChunk;
  if (contacts.pair_groups.size() < static_cast<size_t>(n_chunks))
    contacts.pair_groups.resize(static_cast<size_t>(n_chunks));
  // padding: a group read from a range's last slot stays in bounds
  for (auto* v : {&grid.sorted_x, &grid.sorted_y, &grid.sorted_z, &grid.sorted_radius, &grid.sorted_reach})
    v->resize(static_cast<size_t>(n) + kGroup - 1);
  const Candidates cand{sim.model,          grid.sorted.data(),        grid.sorted_x.data(),
                        grid.sorted_y.data(), grid.sorted_z.data(),    grid.sorted_radius.data(),
                        grid.sorted_reach.data(), any_periodic(sim.model)};
  contacts.pair_first.resize(static_cast<size_t>(n) + 1);
  std::int32_t* pair_first = contacts.pair_first.data();
  // the filter; chunk_start[c + 1] gets chunk c's number of pairs, and the prefix sum
  // below makes it each chunk's first pair
  std::vector<std::int32_t> chunk_start(static_cast<size_t>(n_chunks) + 1, 0);
  parallel_blocks(sim.threads, searched, kPairChunk, [&](std::int64_t chunk, std::int64_t lo, std::int64_t hi) {
    chunk_start[chunk + 1] =
        filter_chunk(cand, grid, contacts.pair_groups[static_cast<size_t>(chunk)], pair_first, lo, hi);
  });
  (void)ctx;
  for (std::int64_t c = 0; c < n_chunks; ++c) chunk_start[c + 1] += chunk_start[c];
  contacts.n_pairs = chunk_start[n_chunks];
  contacts.list.resize(static_cast<size_t>(contacts.n_pairs));
  // the arithmetic: every contact in its place
  parallel_blocks(sim.threads, searched, kPairChunk, [&](std::int64_t chunk, std::int64_t lo, std::int64_t hi) {
    write_chunk_contacts(cand, sim.model, contacts.pair_groups[static_cast<size_t>(chunk)].data(), pair_first,
                         contacts.list.data(), chunk_start[chunk], lo, hi);
  });
  std::fill(pair_first + searched, pair_first + n + 1, static_cast<std::int32_t>(contacts.n_pairs));
  sim.stats.particle_contacts = contacts.n_pairs;
}

}  // namespace peclet::dem
