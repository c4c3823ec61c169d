// SPDX-License-Identifier: MIT
// Grains as bytes, for the messages of a distributed simulation: a grain's state and its
// warm-start memory entries (decompose.cpp sends grains that change rank and ghosts,
// grains.cpp gathers the state for getters and checkpoints). Every rank runs the same
// build, so the fields are copied as they are held, one after another.
#pragma once

#include <cstdint>
#include <cstring>
#include <vector>

#include "peclet/dem/state.h"

namespace peclet::dem {

class ByteWriter {
 public:
  explicit ByteWriter(std::vector<char>& out) : out_(out) {}
  template <class T>
  void put(const T& value) {
    const size_t at = out_.size();
    out_.resize(at + sizeof(T));
    std::memcpy(out_.data() + at, &value, sizeof(T));
  }

 private:
  std::vector<char>& out_;
};

class ByteReader {
 public:
  ByteReader(const char* p, const char* end) : p_(p), end_(end) {}
  template <class T>
  T get() {
    T value;
    std::memcpy(&value, p_, sizeof(T));
    p_ += sizeof(T);
    return value;
  }
  void skip(size_t bytes) { p_ += bytes; }
  const char* at() const { return p_; }
  bool done() const { return p_ >= end_; }

 private:
  const char* p_;
  const char* end_;
};

// One grain of a state and its memory entries. `user_inertia`: whether the states hold
// explicit inverse inertias (a rank without grains cannot tell from its empty array).
inline void write_grain(ByteWriter& w, const State& s, std::int64_t i, std::int32_t key, std::int32_t cell,
                        bool user_inertia) {
  w.put(s.x[i]), w.put(s.v[i]), w.put(s.w[i]), w.put(s.q[i]);
  w.put(s.inv_mass[i]), w.put(s.scale[i]), w.put(user_inertia ? s.inv_inertia[i] : 0.0f);
  w.put(s.ids[i]), w.put(key), w.put(cell);
  const WarmStartMemory& m = s.warm;
  const bool kept = m.start.size() > static_cast<size_t>(i) + 1;
  const std::int32_t first = kept ? m.start[i] : 0, end = kept ? m.start[i + 1] : 0;
  w.put(end - first);
  for (std::int32_t e = first; e < end; ++e) w.put(m.partner[e]), w.put(m.impulse[e]), w.put(m.rolling_of(e));
}

// Steps over a grain written by write_grain; returns its key.
inline std::int32_t skip_grain(ByteReader& r) {
  constexpr size_t kBeforeKey = 3 * sizeof(Vec3) + sizeof(Quat) + 3 * sizeof(float) + sizeof(std::int32_t);
  constexpr size_t kEntry = sizeof(std::int32_t) + sizeof(WarmStart) + sizeof(Vec3);
  r.skip(kBeforeKey);
  const auto key = r.get<std::int32_t>();
  r.get<std::int32_t>();  // the cell
  r.skip(kEntry * static_cast<size_t>(r.get<std::int32_t>()));
  return key;
}

// Appends a grain written by write_grain to `s` (its entries to the memory, whose start
// gets the grain's end); returns its key, and its cell in `cell`.
inline std::int32_t read_grain(ByteReader& r, State& s, bool user_inertia, bool rolling, std::int32_t& cell) {
  s.x.push_back(r.get<Vec3>()), s.v.push_back(r.get<Vec3>()), s.w.push_back(r.get<Vec3>());
  s.q.push_back(r.get<Quat>());
  s.inv_mass.push_back(r.get<float>()), s.scale.push_back(r.get<float>());
  const float inv_inertia = r.get<float>();
  if (user_inertia) s.inv_inertia.push_back(inv_inertia);
  s.ids.push_back(r.get<std::int32_t>());
  const auto key = r.get<std::int32_t>();
  cell = r.get<std::int32_t>();
  const auto entries = r.get<std::int32_t>();
  WarmStartMemory& m = s.warm;
  for (std::int32_t e = 0; e < entries; ++e) {
    m.partner.push_back(r.get<std::int32_t>());
    m.impulse.push_back(r.get<WarmStart>());
    const Vec3 roll = r.get<Vec3>();
    if (rolling) m.rolling.push_back(roll);
  }
  m.start.push_back(static_cast<std::int32_t>(m.impulse.size()));
  return key;
}

}  // namespace peclet::dem
