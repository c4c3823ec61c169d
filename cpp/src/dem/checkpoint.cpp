// SPDX-License-Identifier: MIT
// Checkpoints: a Simulation to bytes and back, so that a resumed run is bit-identical to
// one that was never interrupted.
//
// What "everything" means. A step reads the model (domain, periodicity, gravity, radii,
// material, iterations), the walls (their trees, pose and surface velocity), the grains
// (x, v, w, q, inverse mass, scale, inverse inertia), the time and the warm-start memory
// (last step's impulses per contact, and the dt they were accumulated over, which scales
// them). All of it is written. Derived data is not: compiled wall programs and
// wall parts are rebuilt by add_wall() from the stored trees and placed with the stored
// pose, which reproduces them exactly (compilation is deterministic and placement is
// absolute). Per-step scratch is rebuilt by the next step. The thread count is not state
// (results are bit-identical at every count), so a loaded simulation takes the loading
// process's default. The last step's wall loads, max_overlap and the step counter are
// diagnostics of the committed state and are restored too, so get_wall_force() and
// max_overlap() read the same before and after a save/load round trip. The solver's
// per-step statistics (contact counts, partition sizes) are not: they describe the next
// step once it has run, and leaving them out keeps this file independent of them.
//
// Format (version 3), little-endian, no padding:
//
//   header  magic "\x89PECLCK\n" (8 bytes; the high byte and newline catch text-mode
//           mangling), u32 version, u32 byte-order mark 0x0A0B0C0D, u64 payload size,
//           u64 checksum of the payload (FNV-1a, 64-bit)
//   payload sections in a fixed order, each: 4-byte tag, u64 byte length, bytes:
//           MODL model settings; WALL one per wall; GRNS grains, in storage order with
//           their user indices; WARM warm-start memory; DIAG diagnostics
//
// Version 1 files (before spatial storage, so without user indices) load with every grain
// stored at its user index. Version 2 files kept each pair's warm start under its smaller
// grain; version 3 keeps it under either grain, oriented for that one (commit.cpp), and
// the look-up searches both, so version 2 memory reads the same. A version 2 reader would
// miss the entries kept under the larger grain, hence the new number.
//
// Arrays are a u64 element count followed by the elements, written field by field (never
// a struct memcpy, so compiler padding never reaches the file). Loading checks the
// magic, version, byte order, size and checksum before reading a field, then that every
// section has its tag, is consumed exactly, and that every count and index is consistent
// (n <= capacity, per-grain arrays of n, warm-start rows monotone, keys in range and
// impulses finite, the normal one >= 0, as a step leaves them), and
// throws CheckpointError (ValueError) naming what is wrong: a corrupt, truncated or foreign
// file never becomes a half-built simulation.
//
// Adding state to Simulation that a step reads? Write it here, bump kCheckpointVersion,
// and tests/toolkit/test_checkpoint.py's resume test will say whether you caught it all.
#include "peclet/dem/checkpoint.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>
#include <type_traits>
#include <vector>

namespace peclet::dem {

namespace {

constexpr char kMagic[8] = {'\x89', 'P', 'E', 'C', 'L', 'C', 'K', '\n'};
constexpr std::uint32_t kByteOrder = 0x0A0B0C0Du;
constexpr std::size_t kHeaderSize = 8 + 4 + 4 + 8 + 8;

std::uint64_t fnv1a64(const char* p, std::size_t n) {
  std::uint64_t h = 0xcbf29ce484222325ull;
  for (std::size_t i = 0; i < n; ++i) {
    h ^= static_cast<unsigned char>(p[i]);
    h *= 0x100000001b3ull;
  }
  return h;
}

class Writer {
 public:
  template <class T>
  void put(T value) {
    static_assert(std::is_arithmetic_v<T>, "scalars only");
    char b[sizeof(T)];
    std::memcpy(b, &value, sizeof(T));
    out_.append(b, sizeof(T));
  }
  void put(Vec3 a) { put(a.x), put(a.y), put(a.z); }
  void put(Quat a) { put(a.x), put(a.y), put(a.z), put(a.w); }
  template <class T>
  void put_array(const std::vector<T>& a) {
    put(static_cast<std::uint64_t>(a.size()));
    for (const T& e : a) put(e);
  }
  void begin(const char tag[4]) {
    out_.append(tag, 4);
    length_at_ = out_.size();
    put(std::uint64_t{0});
  }
  void end() {
    const std::uint64_t len = out_.size() - length_at_ - 8;
    std::memcpy(&out_[length_at_], &len, 8);
  }
  std::string& bytes() { return out_; }

 private:
  std::string out_;
  std::size_t length_at_ = 0;
};

class Reader {
 public:
  Reader(const char* p, std::size_t n) : p_(p), end_(p + n) {}

  template <class T>
  T get() {
    static_assert(std::is_arithmetic_v<T>, "scalars only");
    need(sizeof(T));
    T v;
    std::memcpy(&v, p_, sizeof(T));
    p_ += sizeof(T);
    return v;
  }
  Vec3 vec() {
    const float x = get<float>(), y = get<float>(), z = get<float>();
    return {x, y, z};
  }
  Quat quat() {
    Quat q;
    q.x = get<float>(), q.y = get<float>(), q.z = get<float>(), q.w = get<float>();
    return q;
  }
  // element count of an array whose elements are at least `min_bytes` each
  std::uint64_t count(std::size_t min_bytes, const char* what) {
    const auto n = get<std::uint64_t>();
    if (min_bytes > 0 && n > static_cast<std::uint64_t>(end_ - p_) / min_bytes)
      fail(std::string(what) + " claims " + std::to_string(n) + " entries, more than the section holds");
    return n;
  }
  template <class T>
  std::vector<T> array(const char* what) {
    const auto n = count(sizeof(T), what);
    std::vector<T> a(static_cast<std::size_t>(n));
    for (auto& e : a) e = get<T>();
    return a;
  }
  std::vector<Vec3> vec_array(const char* what) {
    const auto n = count(12, what);
    std::vector<Vec3> a(static_cast<std::size_t>(n));
    for (auto& e : a) e = vec();
    return a;
  }
  std::vector<Quat> quat_array(const char* what) {
    const auto n = count(16, what);
    std::vector<Quat> a(static_cast<std::size_t>(n));
    for (auto& e : a) e = quat();
    return a;
  }
  // opens a section: checks its tag and narrows the reader to its bytes
  Reader section(const char tag[4]) {
    need(4);
    if (std::memcmp(p_, tag, 4) != 0)
      fail("expected section '" + std::string(tag, 4) + "', found '" + printable(p_, 4) + "'");
    p_ += 4;
    const auto len = get<std::uint64_t>();
    if (len > static_cast<std::uint64_t>(end_ - p_))
      fail("section '" + std::string(tag, 4) + "' runs past the end of the data");
    Reader sub(p_, static_cast<std::size_t>(len));
    sub.tag_ = std::string(tag, 4);
    p_ += len;
    return sub;
  }
  void finish() const {
    if (p_ != end_)
      fail(std::to_string(end_ - p_) + " unexpected trailing bytes" + (tag_.empty() ? "" : " in section '" + tag_ + "'"));
  }
  [[noreturn]] void fail(const std::string& why) const {
    throw CheckpointError("not a valid peclet checkpoint: " + (tag_.empty() ? "" : "section '" + tag_ + "': ") + why);
  }

 private:
  void need(std::size_t n) const {
    if (n > static_cast<std::size_t>(end_ - p_)) fail("data ends early");
  }
  static std::string printable(const char* p, std::size_t n) {
    std::string s;
    for (std::size_t i = 0; i < n; ++i) s += (p[i] >= 32 && p[i] < 127) ? p[i] : '?';
    return s;
  }
  const char* p_;
  const char* end_;
  std::string tag_;
};

}  // namespace

std::string save_checkpoint(const Simulation& sim) {
  Writer w;

  w.begin("MODL");
  w.put(sim.model.capacity);
  w.put(sim.model.domain_lo), w.put(sim.model.domain_hi);
  for (bool p : sim.model.periodic) w.put(static_cast<std::uint8_t>(p));
  w.put(sim.model.gravity);
  w.put(sim.model.base_radius), w.put(sim.model.global_scale);
  w.put(sim.model.material.restitution), w.put(sim.model.material.tangential_restitution);
  w.put(sim.model.material.friction), w.put(sim.model.material.rolling_friction);
  w.put(static_cast<std::int32_t>(sim.model.position_iterations));
  w.put(static_cast<std::int32_t>(sim.model.velocity_iterations));
  w.put(sim.model.dt);
  w.put(static_cast<std::uint64_t>(sim.model.walls.size()));
  w.end();

  for (const Wall& wall : sim.model.walls) {
    w.begin("WALL");
    w.put_array(wall.node_ints);
    w.put_array(wall.node_reals);
    w.put(wall.root);
    w.put(static_cast<std::uint8_t>(wall.invert));
    w.put(wall.restitution), w.put(wall.friction);
    w.put(wall.translation), w.put(wall.rotation);
    w.put(wall.lin_vel), w.put(wall.ang_vel), w.put(wall.center);
    const WallLoad& load = sim.results.wall_loads[static_cast<size_t>(&wall - sim.model.walls.data())];
    for (double f : load.force) w.put(f);
    for (double m : load.moment) w.put(m);
    w.end();
  }

  w.begin("GRNS");
  w.put(sim.state.time);
  w.put_array(sim.state.x), w.put_array(sim.state.v), w.put_array(sim.state.w), w.put_array(sim.state.q);
  w.put_array(sim.state.inv_mass), w.put_array(sim.state.scale), w.put_array(sim.state.inv_inertia);
  w.put_array(sim.state.ids);
  w.end();

  w.begin("WARM");
  w.put(sim.state.warm.dt);
  w.put_array(sim.state.warm.start);
  w.put(static_cast<std::uint64_t>(sim.state.warm.impulse.size()));
  // each entry as its key (the partner), its normal and tangential impulses and its
  // rolling impulse, zero when the memory keeps none
  for (size_t i = 0; i < sim.state.warm.impulse.size(); ++i) {
    const WarmStart& f = sim.state.warm.impulse[i];
    w.put(sim.state.warm.partner[i]), w.put(f.lambda_n), w.put(f.lambda_t);
    w.put(sim.state.warm.rolling_of(static_cast<std::int32_t>(i)));
  }
  w.end();

  w.begin("DIAG");
  w.put(sim.results.max_overlap);
  w.put(sim.stats.steps);
  w.end();

  const std::string& payload = w.bytes();
  std::string out;
  out.reserve(kHeaderSize + payload.size());
  out.append(kMagic, 8);
  auto put = [&out](auto v) {
    char b[sizeof(v)];
    std::memcpy(b, &v, sizeof(v));
    out.append(b, sizeof(v));
  };
  put(kCheckpointVersion);
  put(kByteOrder);
  put(static_cast<std::uint64_t>(payload.size()));
  put(fnv1a64(payload.data(), payload.size()));
  out += payload;
  return out;
}

std::unique_ptr<Simulation> load_checkpoint(const char* data, std::size_t size) {
  Reader head(data, size);
  if (size < 8 || std::memcmp(data, kMagic, 8) != 0)
    head.fail("it does not start with the peclet checkpoint signature (a foreign file?)");
  if (size < kHeaderSize) head.fail("the header is truncated");
  std::uint32_t version, order;
  std::uint64_t payload_size, checksum;
  std::memcpy(&version, data + 8, 4);
  std::memcpy(&order, data + 12, 4);
  std::memcpy(&payload_size, data + 16, 8);
  std::memcpy(&checksum, data + 24, 8);
  if (order != kByteOrder) head.fail("it was written on a machine of the other byte order");
  if (version == 0 || version > kCheckpointVersion)
    head.fail("format version " + std::to_string(version) + "; this peclet reads versions 1 to " +
              std::to_string(kCheckpointVersion));
  const std::size_t have = size - kHeaderSize;
  if (payload_size > have)
    head.fail("truncated: the header promises " + std::to_string(payload_size) + " bytes of data, the file has " +
              std::to_string(have));
  if (payload_size < have)
    head.fail(std::to_string(have - payload_size) + " bytes follow the end of the checkpoint");
  const char* payload = data + kHeaderSize;
  if (fnv1a64(payload, payload_size) != checksum) head.fail("checksum mismatch: the file is corrupt");

  Reader r(payload, static_cast<std::size_t>(payload_size));

  Reader m = r.section("MODL");
  const auto capacity = m.get<std::int64_t>();
  if (capacity <= 0) m.fail("capacity " + std::to_string(capacity));
  auto sim = std::make_unique<Simulation>(capacity);
  sim->model.domain_lo = m.vec();
  sim->model.domain_hi = m.vec();
  for (bool& p : sim->model.periodic) p = m.get<std::uint8_t>() != 0;
  sim->model.gravity = m.vec();
  sim->model.base_radius = m.get<float>();
  sim->model.global_scale = m.get<float>();
  sim->model.material.restitution = m.get<float>();
  sim->model.material.tangential_restitution = m.get<float>();
  sim->model.material.friction = m.get<float>();
  sim->model.material.rolling_friction = m.get<float>();
  sim->model.position_iterations = m.get<std::int32_t>();
  sim->model.velocity_iterations = m.get<std::int32_t>();
  sim->model.dt = m.get<float>();
  const auto n_walls = m.get<std::uint64_t>();
  m.finish();

  for (std::uint64_t k = 0; k < n_walls; ++k) {
    Reader s = r.section("WALL");
    const auto ints = s.array<std::int32_t>("node_ints");
    const auto reals = s.array<float>("node_reals");
    if (ints.size() % geom::kNodeInts != 0 || reals.size() != geom::kNodeReals * (ints.size() / geom::kNodeInts))
      s.fail("node arrays of inconsistent lengths");
    const auto root = s.get<std::int64_t>();
    const bool invert = s.get<std::uint8_t>() != 0;
    const float e = s.get<float>(), mu = s.get<float>();
    const auto n_nodes = static_cast<std::int64_t>(ints.size() / geom::kNodeInts);
    std::int32_t id;
    try {
      id = sim->add_wall(ints.data(), reals.data(), n_nodes, root, invert, e, mu);
    } catch (const std::invalid_argument& err) {
      s.fail(std::string("wall tree does not compile: ") + err.what());
    }
    const Vec3 t = s.vec();
    const Quat q = s.quat();
    sim->model.set_wall_transform(id, t, q);
    Wall& wall = sim->model.walls[static_cast<std::size_t>(id)];
    wall.lin_vel = s.vec();
    wall.ang_vel = s.vec();
    wall.center = s.vec();
    WallLoad& load = sim->results.wall_loads[static_cast<std::size_t>(id)];
    for (double& f : load.force) f = s.get<double>();
    for (double& mo : load.moment) mo = s.get<double>();
    s.finish();
  }

  Reader g = r.section("GRNS");
  const double time = g.get<double>();
  auto x = g.vec_array("positions");
  const auto n = static_cast<std::int64_t>(x.size());
  if (n > capacity) g.fail(std::to_string(n) + " grains exceed the stored capacity " + std::to_string(capacity));
  sim->resize(n);
  sim->state.x = std::move(x);
  sim->state.v = g.vec_array("velocities");
  sim->state.w = g.vec_array("angular velocities");
  sim->state.q = g.quat_array("orientations");
  sim->state.inv_mass = g.array<float>("inv_mass");
  sim->state.scale = g.array<float>("scale");
  sim->state.inv_inertia = g.array<float>("inv_inertia");
  if (version >= 2) {
    sim->state.ids = g.array<std::int32_t>("user indices");
    if (sim->state.ids.size() != static_cast<std::size_t>(n)) g.fail("per-grain arrays of different lengths");
    std::vector<char> seen(static_cast<std::size_t>(n), 0);
    for (const std::int32_t id : sim->state.ids) {
      if (id < 0 || id >= n || seen[static_cast<std::size_t>(id)]) g.fail("the user indices are not a permutation");
      seen[static_cast<std::size_t>(id)] = 1;
    }
  }
  g.finish();
  const auto un = static_cast<std::size_t>(n);
  if (sim->state.v.size() != un || sim->state.w.size() != un || sim->state.q.size() != un || sim->state.inv_mass.size() != un ||
      sim->state.scale.size() != un || (!sim->state.inv_inertia.empty() && sim->state.inv_inertia.size() != un))
    g.fail("per-grain arrays of different lengths");
  sim->state.time = time;

  Reader c = r.section("WARM");
  sim->state.warm.dt = c.get<float>();
  if (!(std::isfinite(sim->state.warm.dt) && sim->state.warm.dt >= 0.0f))
    c.fail("warm-start time step " + std::to_string(sim->state.warm.dt) + " is not a finite number >= 0");
  sim->state.warm.start = c.array<std::int32_t>("warm-start rows");
  const auto n_cache = c.count(32, "warm-start entries");
  sim->state.warm.size_entries(static_cast<std::size_t>(n_cache));
  sim->state.warm.rolling.resize(static_cast<std::size_t>(n_cache));
  const auto n_parts = static_cast<std::int64_t>(sim->model.parts.size());
  for (size_t i = 0; i < sim->state.warm.impulse.size(); ++i) {
    std::int32_t& key = sim->state.warm.partner[i];
    float& lambda_n = sim->state.warm.impulse[i].lambda_n;
    Vec3& lambda_t = sim->state.warm.impulse[i].lambda_t;
    key = c.get<std::int32_t>();
    lambda_n = c.get<float>();
    lambda_t = c.vec();
    sim->state.warm.rolling[i] = c.vec();
    const bool ok = key >= 0 ? key < n : -static_cast<std::int64_t>(key) - 1 < n_parts;
    if (!ok) c.fail("warm-start key " + std::to_string(key) + " names no grain or wall part");
    const Vec3 lambda_r = sim->state.warm.rolling[i];
    const bool finite = std::isfinite(lambda_n) && std::isfinite(lambda_t.x) && std::isfinite(lambda_t.y) &&
                        std::isfinite(lambda_t.z) && std::isfinite(lambda_r.x) && std::isfinite(lambda_r.y) &&
                        std::isfinite(lambda_r.z);
    if (!finite) c.fail("warm-start entry " + std::to_string(i) + " holds a non-finite impulse");
    if (lambda_n < 0.0f)
      c.fail("warm-start entry " + std::to_string(i) + " holds a negative normal impulse " + std::to_string(lambda_n));
  }
  // only +0 (what a memory without rolling impulses writes): kept as the empty array,
  // which writes back the same bytes
  const auto plus_zero = [](float v) { return v == 0.0f && !std::signbit(v); };
  if (std::all_of(sim->state.warm.rolling.begin(), sim->state.warm.rolling.end(),
                  [&](Vec3 r) { return plus_zero(r.x) && plus_zero(r.y) && plus_zero(r.z); }))
    sim->state.warm.rolling.clear();
  c.finish();
  const auto& cs = sim->state.warm.start;
  if (!cs.empty()) {
    if (cs.size() != un + 1 || cs.front() != 0 || static_cast<std::uint64_t>(cs.back()) != n_cache)
      c.fail("warm-start rows do not match the grains and entries");
    for (std::size_t i = 0; i < un; ++i)
      if (cs[i] > cs[i + 1]) c.fail("warm-start rows are not monotone");
  } else if (n_cache != 0) {
    c.fail("warm-start entries without rows");
  }

  Reader d = r.section("DIAG");
  sim->results.max_overlap = d.get<float>();
  sim->stats.steps = d.get<std::int64_t>();
  d.finish();
  r.finish();
  return sim;
}

}  // namespace peclet::dem
