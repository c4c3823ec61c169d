// SPDX-License-Identifier: MIT
// Checkpoints: a Simulation to bytes and back, so that a resumed run is bit-identical to
// one that was never interrupted.
//
// A checkpoint is the model and the state (simulation.h), and the results of the last
// step. The model (model.h) is what a step reads: domain, periodicity, gravity, radii,
// material, the material table and the thermostat, iterations, the walls (their trees,
// pose, surface velocity, material id, and whether they are enabled or removed), the
// escape policy and the outlets (their trees). The state (state.h) is what a step
// evolves: the grains (x, v, w, q, inverse mass, scale, inverse inertia, user indices,
// material ids), the time and the warm-start memory (last step's impulses per contact
// and its bond, and the dt they were accumulated over, which scales them). All of it is
// written. Derived data is not: compiled wall programs and wall parts are rebuilt by
// add_wall() from the stored trees and placed with the stored pose, which reproduces
// them exactly (compilation is deterministic and placement is absolute). The scratch is
// rebuilt by the next step. The thread count is not state (results are bit-identical at
// every count), so a loaded simulation takes the loading process's default. The last
// step's results (wall loads, per material too, max_overlap, the outlets' and the
// escapes' counts, the grains the last step removed) and the step counter are restored too, so
// get_wall_force(), max_overlap() and the counts read the same before and after a
// save/load round trip. The solver's per-step statistics (contact counts, partition sizes) are not: they
// describe the next step once it has run, and leaving them out keeps this file
// independent of them.
//
// Format (version 6), little-endian, no padding:
//
//   header  magic "\x89PECLCK\n" (8 bytes; the high byte and newline catch text-mode
//           mangling), u32 version, u32 byte-order mark 0x0A0B0C0D, u64 payload size,
//           u64 checksum of the payload (FNV-1a, 64-bit)
//   payload sections in a fixed order, each: 4-byte tag, u64 byte length, bytes:
//           MODL model settings, the material table and the thermostat, the escape
//           policy, the number of outlets and of grain shapes; WALL one per wall, with
//           its material id, ending with its last loads and whether it is enabled and
//           removed; OUTL one per outlet: its tree, whether it is removed, its counts;
//           SHAP one per grain shape, its spec (shape.h); GRNS grains, in storage order
//           with their user indices, material ids and shape ids; WARM warm-start memory,
//           each entry with its bond; DIAG the last step's largest overlap, the step
//           counter, the escapes' counts, the grains the last step removed and the last
//           loads per wall and material
//
// Version 1 files (before spatial storage, so without user indices) load with every grain
// stored at its user index. Version 2 files kept each pair's warm start under its smaller
// grain; version 3 keeps it under either grain, oriented for that one (commit.cpp), and
// the look-up searches both, so version 2 memory reads the same. A version 2 reader would
// miss the entries kept under the larger grain, hence the new number. Version 4 added
// outlets, the escape policy and wall switching: a version 3 file loads with no outlets,
// the refusing policy and every wall enabled. Version 5 added the materials (table, ids,
// wall ids, bonds, per-material loads) and the thermostat: a version 3 or 4 file loads
// as a simulation of material 0 without cohesion or thermostat.
// Version 6 added the grain shapes: their count at the end of MODL, a SHAP section each
// after the outlets' (its spec only: the shape is rebuilt from it by make_grain_shape,
// which is deterministic), and each grain's shape id at the end of GRNS; older files have
// no shapes, every grain a sphere.
//
// Arrays are a u64 element count followed by the elements, written field by field (never
// a struct memcpy, so compiler padding never reaches the file). Loading checks the
// magic, version, byte order, size and checksum before reading a field, then that every
// section has its tag, is consumed exactly, and that every count and index is consistent
// (n <= capacity, per-grain arrays of n, warm-start rows monotone, keys in range and
// impulses finite, the normal one >= 0 unless a bond holds the entry, as a step leaves
// them; material ids defined), and
// throws CheckpointError (ValueError) naming what is wrong: a corrupt, truncated or foreign
// file never becomes a half-built simulation.
//
// A new field of the Model or the State? Write it in write_model or write_state and read
// it back in read_model or read_state, bump kCheckpointVersion (keeping the older versions
// readable), and tests/toolkit/test_checkpoint.py's resume test will say whether you
// caught it all.
#include "peclet/dem/checkpoint.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <string>
#include <type_traits>
#include <utility>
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

// ---- writing: the model, then the state, then the last step's results ----

void write_counts(Writer& w, const RemovalCounts& c) {
  w.put(c.number), w.put(c.mass), w.put(c.total_number), w.put(c.total_mass);
}

// In MODL: the material table (its species, then the pairs set_pair_material gave, each
// once) and the thermostat.
void write_materials(Writer& w, const Model& model) {
  const MaterialTable& table = model.materials;
  w.put(static_cast<std::uint32_t>(table.count()));
  for (const Species& sp : table.species) w.put(static_cast<std::uint8_t>(sp.defined));
  std::uint32_t given = 0;
  for (int a = 0; a < table.count(); ++a)
    for (int b = a; b < table.count(); ++b) given += table.given[table.pair_index(a, b)];
  w.put(given);
  for (int a = 0; a < table.count(); ++a)
    for (int b = a; b < table.count(); ++b) {
      if (!table.given[table.pair_index(a, b)]) continue;
      const PairMaterial& m = table.pairs[table.pair_index(a, b)];
      const Cohesion& c = m.cohesion;
      w.put(static_cast<std::uint32_t>(a)), w.put(static_cast<std::uint32_t>(b));
      w.put(m.restitution), w.put(m.friction), w.put(m.rolling_friction);
      w.put(static_cast<std::int32_t>(c.law));
      w.put(c.surface_tension), w.put(c.contact_angle), w.put(c.volume);
      w.put(c.pull_off_force), w.put(c.pull_off_per_radius), w.put(c.rupture_distance);
    }
  w.put(static_cast<std::uint8_t>(model.thermostat.on));
  w.put(model.thermostat.temperature), w.put(model.thermostat.coupling_time);
}

// MODL: the settings; then a WALL section per wall: its tree as given, its material,
// pose and surface velocity, (format 3 keeps them there) its loads of the last step and
// its switches; then an OUTL section per outlet: its tree as given and its counts.
void write_model(Writer& w, const Model& model, const StepResults& results) {
  w.begin("MODL");
  w.put(model.capacity);
  w.put(model.domain_lo), w.put(model.domain_hi);
  for (bool p : model.periodic) w.put(static_cast<std::uint8_t>(p));
  w.put(model.gravity);
  w.put(model.base_radius), w.put(model.global_scale);
  w.put(model.material.restitution), w.put(model.material.tangential_restitution);
  w.put(model.material.friction), w.put(model.material.rolling_friction);
  w.put(static_cast<std::int32_t>(model.position_iterations));
  w.put(static_cast<std::int32_t>(model.velocity_iterations));
  w.put(model.dt);
  write_materials(w, model);
  w.put(static_cast<std::uint64_t>(model.walls.size()));
  w.put(static_cast<std::uint8_t>(model.on_escape));
  w.put(static_cast<std::uint64_t>(model.outlets.size()));
  w.put(static_cast<std::uint64_t>(model.shapes.size()));
  w.end();

  for (size_t k = 0; k < model.walls.size(); ++k) {
    const Wall& wall = model.walls[k];
    w.begin("WALL");
    w.put_array(wall.node_ints);
    w.put_array(wall.node_reals);
    w.put(wall.root);
    w.put(static_cast<std::uint8_t>(wall.invert));
    w.put(wall.restitution), w.put(wall.friction), w.put(wall.material);
    w.put(wall.translation), w.put(wall.rotation);
    w.put(wall.lin_vel), w.put(wall.ang_vel), w.put(wall.center);
    const WallLoad& load = results.wall_loads[k];
    for (double f : load.force) w.put(f);
    for (double m : load.moment) w.put(m);
    w.put(static_cast<std::uint8_t>(wall.enabled)), w.put(static_cast<std::uint8_t>(wall.removed));
    w.end();
  }

  for (size_t k = 0; k < model.outlets.size(); ++k) {
    const Outlet& outlet = model.outlets[k];
    w.begin("OUTL");
    w.put_array(outlet.node_ints);
    w.put_array(outlet.node_reals);
    w.put(outlet.root);
    w.put(static_cast<std::uint8_t>(outlet.removed));
    write_counts(w, results.outlet_counts[k]);
    w.end();
  }

  for (const GrainShape& shape : model.shapes) {
    const ShapeSpec& spec = shape.spec;
    w.begin("SHAP");
    w.put_array(spec.node_ints);
    w.put_array(spec.node_reals);
    w.put(spec.root);
    w.put(spec.sample_spacing);
    w.put_array(spec.shell);
    for (float v : spec.unit_inv_inertia) w.put(v);
    w.end();
  }
}

// GRNS: the time and the grains in storage order with their user indices; WARM: the
// warm-start memory.
void write_state(Writer& w, const State& state) {
  w.begin("GRNS");
  w.put(state.time);
  w.put_array(state.x), w.put_array(state.v), w.put_array(state.w), w.put_array(state.q);
  w.put_array(state.inv_mass), w.put_array(state.scale), w.put_array(state.inv_inertia);
  w.put_array(state.ids);
  w.put_array(state.material);
  w.put_array(state.shape);
  w.end();

  const WarmStartMemory& warm = state.warm;
  w.begin("WARM");
  w.put(warm.dt);
  w.put_array(warm.start);
  w.put(static_cast<std::uint64_t>(warm.entries()));
  // each entry as its key (the partner), its normal and tangential impulses, its rolling
  // impulse (zero when the memory keeps none) and its bond (0 when none)
  for (size_t i = 0; i < warm.entries(); ++i) {
    const WarmStart& f = warm.impulse[i];
    w.put(warm.partner[i]), w.put(f.lambda_n), w.put(f.lambda_t);
    w.put(warm.rolling_of(static_cast<std::int32_t>(i)));
    w.put(static_cast<std::uint8_t>(warm.bonded_at(static_cast<std::int32_t>(i))));
  }
  w.end();
}

// DIAG: the largest overlap of the last step, the step counter, the escapes' counts,
// the grains the last step removed, and the last loads per wall and material.
void write_diagnostics(Writer& w, const Simulation& sim) {
  w.begin("DIAG");
  w.put(sim.results.max_overlap);
  w.put(sim.stats.steps);
  write_counts(w, sim.results.escape_counts);
  const RemovedGrains& removed = sim.results.removed;
  w.put_array(removed.ids), w.put_array(removed.outlet), w.put_array(removed.x), w.put_array(removed.v);
  w.put_array(removed.inv_mass);
  w.put(sim.results.load_materials);
  w.put(static_cast<std::uint64_t>(sim.results.wall_material_loads.size()));
  for (const WallLoad& load : sim.results.wall_material_loads) {
    for (double f : load.force) w.put(f);
    for (double m : load.moment) w.put(m);
  }
  w.end();
}

// The header before the payload: magic, version, byte order, size, checksum.
std::string with_header(const std::string& payload) {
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

// ---- reading: each section checked as it is read ----

struct Payload {
  std::uint32_t version;
  const char* data;
  std::size_t size;
};

// The payload of a checkpoint whose header is sound: signature, byte order, a version
// this build reads, the promised size and the checksum.
Payload read_header(const char* data, std::size_t size) {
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
  return {version, payload, static_cast<std::size_t>(payload_size)};
}

RemovalCounts read_counts(Reader& r) {
  RemovalCounts c;
  c.number = r.get<std::int64_t>();
  c.mass = r.get<double>();
  c.total_number = r.get<std::int64_t>();
  c.total_mass = r.get<double>();
  if (c.number < 0 || c.total_number < c.number || !(c.mass >= 0.0) || !(c.total_mass >= c.mass) ||
      !std::isfinite(c.total_mass))
    r.fail("removal counts that no run leaves (negative, non-finite, or a total below the last step's)");
  return c;
}

// In MODL (version 5): the material table and the thermostat, each pair checked as
// set_pair_material checks it.
void read_materials(Reader& m, Model& model) {
  const auto n = m.get<std::uint32_t>();
  if (n < 1 || n > static_cast<std::uint32_t>(MaterialTable::kMaxMaterials))
    m.fail("a material table of " + std::to_string(n) + " materials");
  MaterialTable table;
  table.species.assign(n, Species{});
  table.pairs.assign(static_cast<size_t>(n) * n, PairMaterial{});
  table.given.assign(table.pairs.size(), 0);
  for (Species& sp : table.species) sp.defined = m.get<std::uint8_t>() != 0;
  if (!table.species[0].defined) m.fail("material 0 is not defined");
  const auto given = m.get<std::uint32_t>();
  for (std::uint32_t k = 0; k < given; ++k) {
    const auto a = m.get<std::uint32_t>(), b = m.get<std::uint32_t>();
    PairMaterial p;
    p.restitution = m.get<float>(), p.friction = m.get<float>(), p.rolling_friction = m.get<float>();
    Cohesion& c = p.cohesion;
    const auto law = m.get<std::int32_t>();
    c.surface_tension = m.get<float>(), c.contact_angle = m.get<float>(), c.volume = m.get<float>();
    c.pull_off_force = m.get<float>(), c.pull_off_per_radius = m.get<float>(), c.rupture_distance = m.get<float>();
    if (a >= n || b >= n || !table.species[a].defined || !table.species[b].defined)
      m.fail("pair material (" + std::to_string(a) + ", " + std::to_string(b) + ") of an undefined material");
    if (law < 0 || law > static_cast<std::int32_t>(CohesionLaw::kAdhesion))
      m.fail("pair material (" + std::to_string(a) + ", " + std::to_string(b) + ") has cohesion law " +
             std::to_string(law));
    c.law = static_cast<CohesionLaw>(law);
    const float values[] = {p.restitution, p.friction, p.rolling_friction, c.surface_tension, c.contact_angle,
                            c.volume, c.pull_off_force, c.pull_off_per_radius, c.rupture_distance};
    if (!std::all_of(std::begin(values), std::end(values), [](float v) { return std::isfinite(v) && v >= 0.0f; }) ||
        p.restitution > 1.0f)
      m.fail("pair material (" + std::to_string(a) + ", " + std::to_string(b) + ") holds a value out of range");
    table.pairs[table.pair_index(a, b)] = table.pairs[table.pair_index(b, a)] = p;
    table.given[table.pair_index(a, b)] = table.given[table.pair_index(b, a)] = 1;
  }
  model.materials = std::move(table);
  Thermostat& t = model.thermostat;
  t.on = m.get<std::uint8_t>() != 0;
  t.temperature = m.get<float>(), t.coupling_time = m.get<float>();
  if (t.on && !(std::isfinite(t.temperature) && t.temperature >= 0.0f && std::isfinite(t.coupling_time) &&
                t.coupling_time > 0.0f))
    m.fail("a thermostat with temperature " + std::to_string(t.temperature) + " and coupling time " +
           std::to_string(t.coupling_time));
}

// MODL after the capacity: the settings; returns the number of walls that follow.
std::uint64_t read_settings(Reader& m, std::uint32_t version, Model& model) {
  model.domain_lo = m.vec();
  model.domain_hi = m.vec();
  for (bool& p : model.periodic) p = m.get<std::uint8_t>() != 0;
  model.gravity = m.vec();
  model.base_radius = m.get<float>();
  model.global_scale = m.get<float>();
  model.material.restitution = m.get<float>();
  model.material.tangential_restitution = m.get<float>();
  model.material.friction = m.get<float>();
  model.material.rolling_friction = m.get<float>();
  model.position_iterations = m.get<std::int32_t>();
  model.velocity_iterations = m.get<std::int32_t>();
  model.dt = m.get<float>();
  if (version >= 5) read_materials(m, model);
  return m.get<std::uint64_t>();
}

// One SHAP section: the shape rebuilt from its spec.
void read_shape(Reader& s, Simulation& sim) {
  ShapeSpec spec;
  spec.node_ints = s.array<std::int32_t>("shape node_ints");
  spec.node_reals = s.array<float>("shape node_reals");
  if (spec.node_ints.size() % geom::kNodeInts != 0 ||
      spec.node_reals.size() != geom::kNodeReals * (spec.node_ints.size() / geom::kNodeInts))
    s.fail("shape node arrays of inconsistent lengths");
  spec.root = s.get<std::int64_t>();
  spec.sample_spacing = s.get<float>();
  spec.shell = s.vec_array("shape shell");
  for (float& v : spec.unit_inv_inertia) v = s.get<float>();
  try {
    sim.add_shape(std::move(spec));
  } catch (const std::invalid_argument& err) {
    s.fail(std::string("grain shape does not build: ") + err.what());
  }
}

// One WALL section: the wall added from its tree (which rebuilds its compiled programs
// and parts), placed at its pose, with its surface velocity, its last loads and (from
// version 4) its switches.
void read_wall(Reader& s, std::uint32_t version, Simulation& sim) {
  const auto ints = s.array<std::int32_t>("node_ints");
  const auto reals = s.array<float>("node_reals");
  if (ints.size() % geom::kNodeInts != 0 || reals.size() != geom::kNodeReals * (ints.size() / geom::kNodeInts))
    s.fail("node arrays of inconsistent lengths");
  const auto root = s.get<std::int64_t>();
  const bool invert = s.get<std::uint8_t>() != 0;
  const float e = s.get<float>(), mu = s.get<float>();
  const std::int32_t material = version >= 5 ? s.get<std::int32_t>() : -1;
  if (material != -1 && !sim.model.materials.defined(material))
    s.fail("wall of material " + std::to_string(material) + ", which is not defined");
  const auto n_nodes = static_cast<std::int64_t>(ints.size() / geom::kNodeInts);
  std::int32_t id;
  try {
    id = sim.add_wall(ints.data(), reals.data(), n_nodes, root, invert, e, mu);
  } catch (const std::invalid_argument& err) {
    s.fail(std::string("wall tree does not compile: ") + err.what());
  }
  const Vec3 t = s.vec();
  const Quat q = s.quat();
  sim.model.set_wall_transform(id, t, q);
  Wall& wall = sim.model.walls[static_cast<std::size_t>(id)];
  wall.material = material;
  wall.lin_vel = s.vec();
  wall.ang_vel = s.vec();
  wall.center = s.vec();
  WallLoad& load = sim.results.wall_loads[static_cast<std::size_t>(id)];
  for (double& f : load.force) f = s.get<double>();
  for (double& mo : load.moment) mo = s.get<double>();
  if (version >= 4) {
    wall.enabled = s.get<std::uint8_t>() != 0;
    wall.removed = s.get<std::uint8_t>() != 0;
    if (wall.removed && wall.enabled) s.fail("a removed wall that is enabled");
  }
}

// One OUTL section: the outlet added from its tree, whether it is removed, its counts.
void read_outlet(Reader& s, Simulation& sim) {
  const auto ints = s.array<std::int32_t>("node_ints");
  const auto reals = s.array<float>("node_reals");
  if (ints.size() % geom::kNodeInts != 0 || reals.size() != geom::kNodeReals * (ints.size() / geom::kNodeInts))
    s.fail("node arrays of inconsistent lengths");
  const auto root = s.get<std::int64_t>();
  std::int32_t id;
  try {
    id = sim.add_outlet(ints.data(), reals.data(), static_cast<std::int64_t>(ints.size() / geom::kNodeInts), root);
  } catch (const std::invalid_argument& err) {
    s.fail(std::string("outlet tree does not compile: ") + err.what());
  }
  sim.model.outlets[static_cast<std::size_t>(id)].removed = s.get<std::uint8_t>() != 0;
  sim.results.outlet_counts[static_cast<std::size_t>(id)] = read_counts(s);
}

// MODL, the WALL, OUTL and SHAP sections: a simulation of the stored capacity with the
// stored model.
std::unique_ptr<Simulation> read_model(Reader& r, std::uint32_t version) {
  Reader m = r.section("MODL");
  const auto capacity = m.get<std::int64_t>();
  if (capacity <= 0) m.fail("capacity " + std::to_string(capacity));
  auto sim = std::make_unique<Simulation>(capacity);
  const std::uint64_t n_walls = read_settings(m, version, sim->model);
  std::uint64_t n_outlets = 0;
  if (version >= 4) {
    const auto policy = m.get<std::uint8_t>();
    if (policy > static_cast<std::uint8_t>(EscapePolicy::kRemove)) m.fail("escape policy " + std::to_string(policy));
    sim->model.on_escape = static_cast<EscapePolicy>(policy);
    n_outlets = m.get<std::uint64_t>();
  }
  const std::uint64_t n_shapes = version >= 6 ? m.get<std::uint64_t>() : 0;
  m.finish();
  for (std::uint64_t k = 0; k < n_walls; ++k) {
    Reader s = r.section("WALL");
    read_wall(s, version, *sim);
    s.finish();
  }
  for (std::uint64_t k = 0; k < n_outlets; ++k) {
    Reader s = r.section("OUTL");
    read_outlet(s, *sim);
    s.finish();
  }
  for (std::uint64_t k = 0; k < n_shapes; ++k) {
    Reader s = r.section("SHAP");
    read_shape(s, *sim);
    s.finish();
  }
  return sim;
}

void check_user_indices(const Reader& g, const std::vector<std::int32_t>& ids, std::int64_t n) {
  if (ids.size() != static_cast<std::size_t>(n)) g.fail("per-grain arrays of different lengths");
  std::vector<char> seen(static_cast<std::size_t>(n), 0);
  for (const std::int32_t id : ids) {
    if (id < 0 || id >= n || seen[static_cast<std::size_t>(id)]) g.fail("the user indices are not a permutation");
    seen[static_cast<std::size_t>(id)] = 1;
  }
}

// GRNS: the time and the grains. Version 1 stored no user indices: every grain is stored
// at its user index.
void read_grains(Reader& g, std::uint32_t version, Simulation& sim) {
  const double time = g.get<double>();
  auto x = g.vec_array("positions");
  const auto n = static_cast<std::int64_t>(x.size());
  if (n > sim.model.capacity)
    g.fail(std::to_string(n) + " grains exceed the stored capacity " + std::to_string(sim.model.capacity));
  sim.resize(n);
  State& state = sim.state;
  state.x = std::move(x);
  state.v = g.vec_array("velocities");
  state.w = g.vec_array("angular velocities");
  state.q = g.quat_array("orientations");
  state.inv_mass = g.array<float>("inv_mass");
  state.scale = g.array<float>("scale");
  state.inv_inertia = g.array<float>("inv_inertia");
  if (version >= 2) {
    state.ids = g.array<std::int32_t>("user indices");
    check_user_indices(g, state.ids, n);
  }
  if (version >= 5) {
    state.material = g.array<std::uint8_t>("material ids");
    if (!state.material.empty() && state.material.size() != static_cast<std::size_t>(n))
      g.fail("per-grain arrays of different lengths");
    for (const std::uint8_t id : state.material)
      if (!sim.model.materials.defined(id)) g.fail("a grain of material " + std::to_string(id) + ", which is not defined");
  }
  if (version >= 6) {
    state.shape = g.array<std::int32_t>("shape ids");
    const auto n_shapes = static_cast<std::int32_t>(sim.model.shapes.size());
    if (!state.shape.empty() && state.shape.size() != static_cast<std::size_t>(n))
      g.fail("per-grain arrays of different lengths");
    for (const std::int32_t id : state.shape)
      if (id < 0 || id > n_shapes) g.fail("shape id " + std::to_string(id) + " names no grain shape");
  }
  g.finish();
  const auto un = static_cast<std::size_t>(n);
  if (state.v.size() != un || state.w.size() != un || state.q.size() != un || state.inv_mass.size() != un ||
      state.scale.size() != un || (!state.inv_inertia.empty() && state.inv_inertia.size() != un))
    g.fail("per-grain arrays of different lengths");
  state.time = time;
}

inline bool finite(Vec3 a) { return std::isfinite(a.x) && std::isfinite(a.y) && std::isfinite(a.z); }

// The entries of the WARM section, each checked as a step leaves it: a key that names a
// grain or a wall part, finite impulses, the normal one >= 0 unless a bond holds it
// (from version 5 with a byte of bond per entry).
void read_warm_entries(Reader& c, std::uint32_t version, WarmStartMemory& warm, std::uint64_t n_entries,
                       std::int64_t n_grains, std::int64_t n_parts) {
  warm.size_entries(static_cast<std::size_t>(n_entries));
  warm.rolling.resize(static_cast<std::size_t>(n_entries));
  warm.bonded.assign(static_cast<std::size_t>(n_entries), 0);
  for (size_t i = 0; i < warm.entries(); ++i) {
    std::int32_t& key = warm.partner[i];
    float& lambda_n = warm.impulse[i].lambda_n;
    Vec3& lambda_t = warm.impulse[i].lambda_t;
    key = c.get<std::int32_t>();
    lambda_n = c.get<float>();
    lambda_t = c.vec();
    warm.rolling[i] = c.vec();
    if (version >= 5) warm.bonded[i] = c.get<std::uint8_t>();
    if (warm.bonded[i] > 1) c.fail("warm-start entry " + std::to_string(i) + " holds a bond of " + std::to_string(warm.bonded[i]));
    const bool ok = key >= 0 ? key < n_grains : -static_cast<std::int64_t>(key) - 1 < n_parts;
    if (!ok) c.fail("warm-start key " + std::to_string(key) + " names no grain or wall part");
    if (!(std::isfinite(lambda_n) && finite(lambda_t) && finite(warm.rolling[i])))
      c.fail("warm-start entry " + std::to_string(i) + " holds a non-finite impulse");
    if (lambda_n < 0.0f && !warm.bonded[i])
      c.fail("warm-start entry " + std::to_string(i) + " holds a negative normal impulse " + std::to_string(lambda_n) +
             " without a bond");
  }
  if (std::all_of(warm.bonded.begin(), warm.bonded.end(), [](std::uint8_t b) { return b == 0; })) warm.bonded.clear();
  // only +0 (what a memory without rolling impulses writes): kept as the empty array,
  // which writes back the same bytes
  const auto plus_zero = [](float v) { return v == 0.0f && !std::signbit(v); };
  if (std::all_of(warm.rolling.begin(), warm.rolling.end(),
                  [&](Vec3 r) { return plus_zero(r.x) && plus_zero(r.y) && plus_zero(r.z); }))
    warm.rolling.clear();
}

// The memory's rows: none, or one per grain, monotone, from 0 to the number of entries.
void check_warm_rows(const Reader& c, const std::vector<std::int32_t>& start, std::size_t n_grains,
                     std::uint64_t n_entries) {
  if (start.empty()) {
    if (n_entries != 0) c.fail("warm-start entries without rows");
    return;
  }
  if (start.size() != n_grains + 1 || start.front() != 0 || static_cast<std::uint64_t>(start.back()) != n_entries)
    c.fail("warm-start rows do not match the grains and entries");
  for (std::size_t i = 0; i < n_grains; ++i)
    if (start[i] > start[i + 1]) c.fail("warm-start rows are not monotone");
}

// WARM: the warm-start memory of the grains just read.
void read_warm_memory(Reader& c, std::uint32_t version, Simulation& sim) {
  WarmStartMemory& warm = sim.state.warm;
  warm.dt = c.get<float>();
  if (!(std::isfinite(warm.dt) && warm.dt >= 0.0f))
    c.fail("warm-start time step " + std::to_string(warm.dt) + " is not a finite number >= 0");
  warm.start = c.array<std::int32_t>("warm-start rows");
  const auto n_entries = c.count(32, "warm-start entries");
  read_warm_entries(c, version, warm, n_entries, sim.size(), static_cast<std::int64_t>(sim.model.parts.size()));
  c.finish();
  check_warm_rows(c, warm.start, static_cast<std::size_t>(sim.size()), n_entries);
}

// GRNS and WARM.
void read_state(Reader& r, std::uint32_t version, Simulation& sim) {
  Reader g = r.section("GRNS");
  read_grains(g, version, sim);
  Reader c = r.section("WARM");
  read_warm_memory(c, version, sim);
}

// DIAG; from version 4 with the escapes' counts and the grains the last step removed,
// from version 5 with the last loads per wall and material.
void read_diagnostics(Reader& r, std::uint32_t version, Simulation& sim) {
  Reader d = r.section("DIAG");
  sim.results.max_overlap = d.get<float>();
  sim.stats.steps = d.get<std::int64_t>();
  if (version >= 4) {
    sim.results.escape_counts = read_counts(d);
    RemovedGrains& removed = sim.results.removed;
    removed.ids = d.array<std::int32_t>("removed grains");
    removed.outlet = d.array<std::int32_t>("their outlets");
    removed.x = d.vec_array("their positions");
    removed.v = d.vec_array("their velocities");
    removed.inv_mass = d.array<float>("their inverse masses");
    const size_t k = removed.ids.size();
    if (removed.outlet.size() != k || removed.x.size() != k || removed.v.size() != k || removed.inv_mass.size() != k)
      d.fail("the removed grains' arrays are of different lengths");
    const auto n_outlets = static_cast<std::int32_t>(sim.model.outlets.size());
    for (size_t i = 0; i < k; ++i)
      if (removed.ids[i] < 0 || removed.outlet[i] < -1 || removed.outlet[i] >= n_outlets)
        d.fail("a removed grain of a negative index or of an outlet that does not exist");
  }
  if (version >= 5) {
    const auto materials = d.get<std::int32_t>();
    const auto n_loads = d.count(48, "loads per wall and material");
    if (materials < 0 || materials > MaterialTable::kMaxMaterials ||
        n_loads != static_cast<std::uint64_t>(materials) * sim.model.walls.size())
      d.fail("loads per wall and material do not match the walls");
    sim.results.load_materials = materials;
    sim.results.wall_material_loads.resize(static_cast<std::size_t>(n_loads));
    for (WallLoad& load : sim.results.wall_material_loads) {
      for (double& f : load.force) f = d.get<double>();
      for (double& mo : load.moment) mo = d.get<double>();
    }
  }
  d.finish();
}

}  // namespace

std::string save_checkpoint(const Simulation& sim) {
  Writer w;
  write_model(w, sim.model, sim.results);
  write_state(w, sim.state);
  write_diagnostics(w, sim);
  return with_header(w.bytes());
}

std::unique_ptr<Simulation> load_checkpoint(const char* data, std::size_t size) {
  const Payload payload = read_header(data, size);
  Reader r(payload.data, payload.size);
  std::unique_ptr<Simulation> sim = read_model(r, payload.version);
  read_state(r, payload.version, *sim);
  read_diagnostics(r, payload.version, *sim);
  r.finish();
  return sim;
}

}  // namespace peclet::dem
