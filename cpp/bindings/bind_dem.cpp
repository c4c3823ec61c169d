// SPDX-License-Identifier: MIT
// Bindings for the solver. Thin on purpose: shape checks, copies in and out, the GIL
// released while stepping. Argument meaning and validation live in peclet/dem/_simulation.py.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <array>
#include <cmath>
#include <cstring>
#include <string>
#include <type_traits>
#include <vector>

#include "arrays.h"
#include "peclet/dem/distributed.h"
#include "peclet/dem/simulation.h"
#include "peclet/geom/closest_point.h"

namespace py = pybind11;
using peclet::Quat;
using peclet::Vec3;
using peclet::dem::ContactReport;
using peclet::dem::Simulation;

namespace {

using V3 = std::array<float, 3>;
inline Vec3 vec(const V3& a) { return {a[0], a[1], a[2]}; }

// Per-grain arrays are stored in spatial order (simulation.h); users see their own order:
// stored grain i is user grain ids[i]. A rank of a distributed simulation holds some of
// the grains: its getters gather every rank's rows (a collective call), and its setters
// take the user's whole array and keep their own grains' rows.
template <class T>
CArray<float> to_user(const Simulation& sim, const std::vector<T>& v, py::ssize_t cols) {
  constexpr size_t width = sizeof(T) / sizeof(float);
  std::vector<py::ssize_t> shape{static_cast<py::ssize_t>(peclet::dem::global_grains(sim))};
  if (cols > 0) shape.push_back(cols);
  CArray<float> out(shape);
  float* o = out.mutable_data();
  if (sim.dist) {
    const std::vector<char> all = peclet::dem::gather_by_user(sim, v.data(), sizeof(T));
    if (!all.empty()) std::memcpy(o, all.data(), all.size());
    return out;
  }
  const auto& ids = sim.state.ids;
  for (size_t i = 0; i < v.size(); ++i) std::memcpy(o + width * static_cast<size_t>(ids[i]), &v[i], sizeof(T));
  return out;
}

std::int64_t grains_of(const Simulation& sim) { return peclet::dem::global_grains(sim); }


template <class T>
void from_user(const Simulation& sim, std::vector<T>& dst, const float* a) {
  constexpr size_t width = sizeof(T) / sizeof(float);
  const auto& ids = sim.state.ids;
  for (size_t i = 0; i < dst.size(); ++i) std::memcpy(&dst[i], a + width * static_cast<size_t>(ids[i]), sizeof(T));
}

CArray<float> rows3(const Simulation& sim, const std::vector<Vec3>& v) { return to_user(sim, v, 3); }

void set_rows3(Simulation& sim, std::vector<Vec3>& dst, const CArray<float>& a, const char* name) {
  require_shape(a, name, grains_of(sim), 3);
  from_user(sim, dst, a.data());
}

CArray<float> column(const Simulation& sim, const std::vector<float>& v) { return to_user(sim, v, 0); }

// A vector as a new numpy array: (N,) of T, or (N, 3) of float for Vec3.
static_assert(sizeof(Vec3) == 3 * sizeof(float), "a Vec3 is three packed floats");
template <class T>
py::array as_array(const std::vector<T>& v) {
  if constexpr (std::is_same_v<T, Vec3>) {
    CArray<float> out({static_cast<py::ssize_t>(v.size()), py::ssize_t{3}});
    if (!v.empty()) std::memcpy(out.mutable_data(), v.data(), v.size() * sizeof(Vec3));
    return std::move(out);
  } else {
    CArray<T> out(static_cast<py::ssize_t>(v.size()));
    if (!v.empty()) std::memcpy(out.mutable_data(), v.data(), v.size() * sizeof(T));
    return std::move(out);
  }
}

// step() is transactional for the state and the results (simulation.h), but the stats'
// per-step counts are written as the stages run; a refused step puts them back, so
// everything a user can read after a StepError is what it was before the step.
void step_or_restore(Simulation& sim, float dt) {
  const peclet::dem::StepStats stats = sim.stats;
  try {
    sim.step(dt);
  } catch (...) {
    double seconds[peclet::dem::kStageCount];
    std::memcpy(seconds, sim.stats.seconds, sizeof(seconds));  // the time was really spent
    sim.stats = stats;
    std::memcpy(sim.stats.seconds, seconds, sizeof(seconds));
    throw;
  }
}

// A field of the model or the state (`part` of the simulation) as a read-write property.
template <class Part, class T>
void def_field(py::class_<Simulation>& cls, const char* name, Part Simulation::*part, T Part::*field) {
  cls.def_property(
      name, [part, field](const Simulation& sim) { return sim.*part.*field; },
      [part, field](Simulation& sim, T value) { sim.*part.*field = value; });
}

void check_shape(const Simulation& sim, std::int64_t id) {
  if (id < 1 || id > static_cast<std::int64_t>(sim.model.shapes.size()))
    throw py::index_error("grain shape " + std::to_string(id) + " does not exist (shapes 1.." +
                          std::to_string(sim.model.shapes.size()) + " are registered; 0 is the sphere)");
}

// The orientations of the grains' own frames (as drawn), in storage order: a shape's
// stored orientation is its principal frame's (shape.h).
std::vector<Quat> drawn_orientations(const Simulation& sim) {
  std::vector<Quat> q = sim.state.q;
  if (sim.state.shape.empty()) return q;
  for (size_t i = 0; i < q.size(); ++i) {
    const std::int32_t id = sim.state.shape[i];
    if (id == 0) continue;
    const Quat p = sim.model.shape(id).principal;
    q[i] = peclet::qmul(q[i], Quat{-p.x, -p.y, -p.z, p.w});
  }
  return q;
}

py::dict shape_properties(const Simulation& sim, std::int64_t id) {
  check_shape(sim, id);
  const peclet::dem::GrainShape& s = sim.model.shape(static_cast<std::int32_t>(id));
  py::dict d;
  d["volume"] = s.mass.volume;
  d["centre_of_mass"] = py::make_tuple(s.centre.x, s.centre.y, s.centre.z);
  CArray<double> inertia({py::ssize_t{3}, py::ssize_t{3}});
  std::copy(s.mass.inertia.begin(), s.mass.inertia.end(), inertia.mutable_data());
  d["inertia"] = inertia;
  d["principal_moments"] = py::make_tuple(s.unit_moments.x, s.unit_moments.y, s.unit_moments.z);
  d["principal_axes"] = py::make_tuple(s.principal.x, s.principal.y, s.principal.z, s.principal.w);
  d["bounding_radius"] = s.bounding_radius;
  d["sample_spacing"] = s.spacing;
  d["samples"] = s.samples.size();
  d["quadrature_cell"] = s.mass.cell;
  return d;
}

// A shape's samples and normals in its tree frame (as drawn), at unit scale.
py::tuple shape_samples(const Simulation& sim, std::int64_t id) {
  check_shape(sim, id);
  const peclet::dem::GrainShape& s = sim.model.shape(static_cast<std::int32_t>(id));
  const peclet::Mat3 r = peclet::to_matrix(s.principal);
  const auto n = static_cast<py::ssize_t>(s.samples.size());
  CArray<float> p({n, py::ssize_t{3}}), nr({n, py::ssize_t{3}});
  for (py::ssize_t k = 0; k < n; ++k) {
    const Vec3 a = peclet::mul(r, s.samples[static_cast<size_t>(k)]) + s.centre;
    const Vec3 b = peclet::mul(r, s.normals[static_cast<size_t>(k)]);
    std::memcpy(p.mutable_data() + 3 * k, &a, sizeof(Vec3));
    std::memcpy(nr.mutable_data() + 3 * k, &b, sizeof(Vec3));
  }
  return py::make_tuple(p, nr);
}

// A wall id that names a wall; one that names a removed wall only where `removed_too`.
void check_wall(const Simulation& sim, int wall, bool removed_too = false) {
  if (wall < 0 || wall >= static_cast<int>(sim.model.walls.size()))
    throw py::index_error("wall " + std::to_string(wall) + " does not exist (" + std::to_string(sim.model.walls.size()) +
                          " walls)");
  if (!removed_too && sim.model.walls[static_cast<size_t>(wall)].removed)
    throw py::index_error("wall " + std::to_string(wall) +
                          " was removed (remove_wall): it has no geometry, loads or settings any more");
}

void check_outlet(const Simulation& sim, int outlet) {
  if (outlet < 0 || outlet >= static_cast<int>(sim.model.outlets.size()))
    throw py::index_error("outlet " + std::to_string(outlet) + " does not exist (" +
                          std::to_string(sim.model.outlets.size()) + " outlets)");
}

py::tuple counts_tuple(const peclet::dem::RemovalCounts& c) {
  return py::make_tuple(c.number, c.mass, c.total_number, c.total_mass);
}

py::object xyz(Vec3 v) { return py::make_tuple(v.x, v.y, v.z); }

// peclet.dem.StepError, and the translation of a StepError into one with its fields as
// attributes (None where the error has none); the class carries the same names as None,
// so an error raised from Python has them too.
PYBIND11_CONSTINIT py::gil_safe_call_once_and_store<py::object> step_error_type;

void register_step_error(py::module_& m) {
  step_error_type.call_once_and_store_result([&]() -> py::object {
    py::object type = py::register_exception<peclet::dem::StepError>(m, "StepError", PyExc_RuntimeError);
    for (const char* name : {"reason", "grain", "count", "wall", "position_before", "position_after"})
      type.attr(name) = py::none();
    return type;
  });
  py::register_exception_translator([](std::exception_ptr p) {
    if (!p) return;
    try {
      std::rethrow_exception(p);
    } catch (const peclet::dem::StepError& e) {
      const py::object& type = step_error_type.get_stored();
      py::object err = type(py::str(e.what()));
      err.attr("reason") = py::str(e.reason);
      err.attr("grain") = e.grain >= 0 ? py::object(py::int_(e.grain)) : py::none();
      err.attr("count") = py::int_(e.count);
      err.attr("wall") = e.wall >= 0 ? py::object(py::int_(e.wall)) : py::none();
      err.attr("position_before") = e.has_positions ? xyz(e.position_before) : py::none();
      err.attr("position_after") = e.has_positions ? xyz(e.position_after) : py::none();
      PyErr_SetObject(type.ptr(), err.ptr());
    }
  });
}

// The loads of the last committed step on `wall`: all grains' (material < 0) or those of
// one material's grains.
const peclet::dem::WallLoad& wall_load(const Simulation& sim, int wall, int material) {
  static const peclet::dem::WallLoad none;
  const auto& r = sim.results;
  if (material < 0) return r.wall_loads[wall];
  if (r.load_materials == 0) return material == 0 ? r.wall_loads[wall] : none;  // every grain is material 0
  if (material >= r.load_materials) return none;
  return r.wall_material_loads[static_cast<size_t>(wall) * r.load_materials + material];
}

}  // namespace

void bind_materials(py::class_<Simulation>& cls);  // bind_materials.cpp
void bind_distributed(py::class_<Simulation>& cls);  // bind_distributed.cpp

void bind_dem(py::module_& m) {
  register_step_error(m);

  using peclet::dem::Model;
  using peclet::dem::State;
  py::class_<Simulation> cls(m, "Simulation");
  def_field(cls, "base_radius", &Simulation::model, &Model::base_radius);
  def_field(cls, "global_scale", &Simulation::model, &Model::global_scale);
  def_field(cls, "position_iterations", &Simulation::model, &Model::position_iterations);
  def_field(cls, "velocity_iterations", &Simulation::model, &Model::velocity_iterations);
  def_field(cls, "dt", &Simulation::model, &Model::dt);
  def_field(cls, "time", &Simulation::state, &State::time);
  cls.def(py::init<std::int64_t>(), py::arg("capacity"))
      .def_property_readonly("capacity", [](const Simulation& sim) { return sim.model.capacity; })
      .def("set_domain",
           [](Simulation& sim, V3 lo, V3 hi) {
             sim.model.domain_lo = vec(lo);
             sim.model.domain_hi = vec(hi);
           })
      .def("set_escape_removes",
           [](Simulation& sim, bool remove) {
             sim.model.on_escape = remove ? peclet::dem::EscapePolicy::kRemove : peclet::dem::EscapePolicy::kRefuse;
           })
      .def("get_escape_removes",
           [](const Simulation& sim) { return sim.model.on_escape == peclet::dem::EscapePolicy::kRemove; })
      .def("get_escape_counts", [](const Simulation& sim) { return counts_tuple(sim.results.escape_counts); })
      .def("add_outlet",
           [](Simulation& sim, const CArray<std::int32_t>& ints, const CArray<float>& reals, std::int64_t root) {
             using peclet::geom::kNodeInts, peclet::geom::kNodeReals;
             if (ints.ndim() != 1 || reals.ndim() != 1 || ints.size() % kNodeInts != 0 ||
                 reals.size() != kNodeReals * (ints.size() / kNodeInts))
               throw std::invalid_argument("node arrays must hold " + std::to_string(kNodeInts) + " ints and " +
                                           std::to_string(kNodeReals) + " reals per node");
             return sim.add_outlet(ints.data(), reals.data(), ints.size() / kNodeInts, root);
           })
      .def("remove_outlet",
           [](Simulation& sim, int outlet) {
             check_outlet(sim, outlet);
             sim.remove_outlet(outlet);
           })
      .def_property_readonly("num_outlets", [](const Simulation& sim) { return sim.model.outlets.size(); })
      .def("outlet_removed",
           [](const Simulation& sim, int outlet) {
             check_outlet(sim, outlet);
             return sim.model.outlets[static_cast<size_t>(outlet)].removed;
           })
      .def("get_outlet_counts",
           [](const Simulation& sim, int outlet) {
             check_outlet(sim, outlet);
             return counts_tuple(sim.results.outlet_counts[static_cast<size_t>(outlet)]);
           })
      .def("outlet_sdf_at",
           [](const Simulation& sim, int outlet, const CArray<float>& pts) {
             check_outlet(sim, outlet);
             require_shape(pts, "points", -1, 3);
             const std::int64_t n = pts.shape(0);
             CArray<float> out(n);
             const float* in = pts.data();
             float* o = out.mutable_data();
             const auto& program = sim.model.outlets[static_cast<size_t>(outlet)].program;
             peclet::geom::EvalScratch es;
             program.make_scratch(es);
             for (std::int64_t i = 0; i < n; ++i) {
               Vec3 g;
               o[i] = program.evaluate({in[3 * i], in[3 * i + 1], in[3 * i + 2]}, &g, INFINITY, es);
             }
             return out;
           })
      .def("last_removed",
           [](const Simulation& sim) {
             const peclet::dem::RemovedGrains& r = sim.results.removed;
             py::dict d;
             d["index"] = as_array(r.ids), d["outlet"] = as_array(r.outlet);
             d["position"] = as_array(r.x), d["velocity"] = as_array(r.v);
             d["inv_mass"] = as_array(r.inv_mass);
             return d;
           })
      .def("get_domain", [](const Simulation& sim) {
        return py::make_tuple(py::make_tuple(sim.model.domain_lo.x, sim.model.domain_lo.y, sim.model.domain_lo.z),
                              py::make_tuple(sim.model.domain_hi.x, sim.model.domain_hi.y, sim.model.domain_hi.z));
      })
      .def("set_periodic",
           [](Simulation& sim, bool px, bool py_, bool pz) {
             sim.model.periodic[0] = px;
             sim.model.periodic[1] = py_;
             sim.model.periodic[2] = pz;
           })
      .def("get_periodic",
           [](const Simulation& sim) {
             const bool* p = sim.model.periodic;
             return py::make_tuple(p[0], p[1], p[2]);
           })
      .def("set_gravity", [](Simulation& sim, V3 g) { sim.model.gravity = vec(g); })
      .def("get_gravity",
           [](const Simulation& sim) {
             const Vec3 g = sim.model.gravity;
             return py::make_tuple(g.x, g.y, g.z);
           })
      .def("set_material",
           [](Simulation& sim, float e, float beta, float mu, float mu_r) {
             sim.model.material = {e, beta, mu, mu_r};
           })
      .def("get_material",
           [](const Simulation& sim) {
             const peclet::dem::Material& mat = sim.model.material;
             return py::make_tuple(mat.restitution, mat.tangential_restitution, mat.friction, mat.rolling_friction);
           })
      .def_property(
          "num_threads", [](const Simulation& sim) { return sim.threads.num_threads; },
          [](Simulation& sim, int n) { sim.threads.num_threads = n; })
      .def_property_readonly("num_particles", &grains_of)
      .def("set_positions",
           [](Simulation& sim, const CArray<float>& a) {
             require_shape(a, "positions", -1, 3);
             const std::int64_t n = a.shape(0);
             if (n != grains_of(sim)) {  // which forgets the warm starts too
               if (sim.dist) peclet::dem::resize_across_ranks(sim, n);
               else sim.resize(n);
             } else {
               sim.forget_warm_starts();
             }
             from_user(sim, sim.state.x, a.data());
           })
      .def("add_grains",
           [](Simulation& sim, const CArray<float>& x, const CArray<float>& v, const CArray<float>& w,
              const CArray<float>& scales, const CArray<float>& inv_mass, const CArray<std::uint8_t>& materials,
              const CArray<std::int32_t>& shapes) {
             require_shape(x, "positions", -1, 3);
             const std::int64_t k = x.shape(0);
             require_shape(v, "velocities", k, 3);
             require_shape(w, "angular velocities", k, 3);
             require_shape(scales, "scales", k, -1);
             require_shape(inv_mass, "inv_mass", k, -1);
             require_shape(materials, "material ids", k, -1);
             for (std::int64_t i = 0; i < k; ++i)
               if (!sim.model.materials.defined(materials.data()[i]))
                 throw peclet::dem::InputError("material " + std::to_string(materials.data()[i]) + " is not defined");
             require_shape(shapes, "shapes", k, -1);
             for (std::int64_t a = 0; a < k; ++a)
               if (shapes.data()[a] != 0) check_shape(sim, shapes.data()[a]);
             // (a distributed simulation's grains are all material 0 and spheres: peclet.dem._distributed
             // refuses others)
             if (sim.dist) peclet::dem::append_across_ranks(sim, k, x.data(), v.data(), w.data(), scales.data(), inv_mass.data());
             else sim.append_grains(k, x.data(), v.data(), w.data(), scales.data(), inv_mass.data(), materials.data(),
                                    shapes.data());
           })
      .def("remove_grains",
           [](Simulation& sim, const CArray<std::uint8_t>& gone) {
             require_shape(gone, "removed", grains_of(sim), -1);
             if (sim.dist) peclet::dem::remove_across_ranks(sim, gone.data());
             else sim.remove_grains(gone.data());
           })
      .def("get_positions", [](const Simulation& sim) { return rows3(sim, sim.state.x); })
      .def("get_velocities", [](const Simulation& sim) { return rows3(sim, sim.state.v); })
      .def("get_angular_velocities", [](const Simulation& sim) { return rows3(sim, sim.state.w); })
      .def("set_velocities",
           [](Simulation& sim, const CArray<float>& a) { set_rows3(sim, sim.state.v, a, "velocities"); })
      .def("set_angular_velocities",
           [](Simulation& sim, const CArray<float>& a) { set_rows3(sim, sim.state.w, a, "angular velocities"); })
      .def("get_orientations",
           [](const Simulation& sim) { return to_user(sim, drawn_orientations(sim), 4); })
      .def("set_orientations",
           [](Simulation& sim, const CArray<float>& a) {
             require_shape(a, "orientations", grains_of(sim), 4);
             from_user(sim, sim.state.q, a.data());
             for (size_t i = 0; i < sim.state.shape.size(); ++i) {  // to the principal frames
               const std::int32_t id = sim.state.shape[i];
               if (id != 0) sim.state.q[i] = peclet::qmul(sim.state.q[i], sim.model.shape(id).principal);
             }
           })
      .def("add_grain_shape",
           [](Simulation& sim, const CArray<std::int32_t>& ints, const CArray<float>& reals, std::int64_t root,
              float spacing, const CArray<float>& shell, std::array<float, 3> unit_inv_inertia) {
             using peclet::geom::kNodeInts, peclet::geom::kNodeReals;
             if (ints.ndim() != 1 || reals.ndim() != 1 || ints.size() % kNodeInts != 0 ||
                 reals.size() != kNodeReals * (ints.size() / kNodeInts))
               throw std::invalid_argument("node arrays must hold " + std::to_string(kNodeInts) + " ints and " +
                                           std::to_string(kNodeReals) + " reals per node");
             require_shape(shell, "shell", -1, 3);
             peclet::dem::ShapeSpec spec;
             spec.node_ints.assign(ints.data(), ints.data() + ints.size());
             spec.node_reals.assign(reals.data(), reals.data() + reals.size());
             spec.root = root;
             spec.sample_spacing = spacing;
             spec.shell.resize(static_cast<size_t>(shell.shape(0)));
             if (shell.shape(0) > 0) std::memcpy(spec.shell.data(), shell.data(), spec.shell.size() * sizeof(Vec3));
             spec.unit_inv_inertia = unit_inv_inertia;
             py::gil_scoped_release release;
             return sim.add_shape(std::move(spec));
           })
      .def_property_readonly("num_shapes", [](const Simulation& sim) { return sim.model.shapes.size(); })
      .def("shape_properties", &shape_properties)
      .def("shape_samples", &shape_samples)
      .def("set_grain_shapes",
           [](Simulation& sim, const CArray<std::int32_t>& ids) {
             require_shape(ids, "shape ids", sim.size(), -1);
             for (std::int64_t u = 0; u < sim.size(); ++u)
               if (ids.data()[u] != 0) check_shape(sim, ids.data()[u]);
             for (std::int64_t i = 0; i < sim.size(); ++i) sim.set_shape(i, ids.data()[sim.state.ids[i]]);
           })
      .def("get_grain_shapes",
           [](const Simulation& sim) {
             CArray<std::int32_t> out(sim.size());
             for (std::int64_t i = 0; i < sim.size(); ++i) out.mutable_data()[sim.state.ids[i]] = sim.shape_of(i);
             return out;
           })
      .def("set_inv_mass",
           [](Simulation& sim, const CArray<float>& a) {
             require_shape(a, "inv_mass", grains_of(sim), -1);
             from_user(sim, sim.state.inv_mass, a.data());
           })
      .def("get_inv_mass", [](const Simulation& sim) { return column(sim, sim.state.inv_mass); })
      .def("set_scales",
           [](Simulation& sim, const CArray<float>& a) {
             require_shape(a, "scales", grains_of(sim), -1);
             from_user(sim, sim.state.scale, a.data());
           })
      .def("get_scales", [](const Simulation& sim) { return column(sim, sim.state.scale); })
      .def("get_radii",
           [](const Simulation& sim) {
             std::vector<float> r(sim.state.scale.size());
             for (size_t i = 0; i < r.size(); ++i) r[i] = sim.radius_of(static_cast<std::int64_t>(i));
             return column(sim, r);
           })
      .def("set_inv_inertia",
           [](Simulation& sim, py::object a) {
             if (a.is_none()) {
               sim.state.inv_inertia.clear();
               peclet::dem::set_user_inertia(sim, false);
               return;
             }
             auto arr = a.cast<CArray<float>>();
             require_shape(arr, "inv_inertia", grains_of(sim), -1);
             sim.state.inv_inertia.resize(static_cast<size_t>(sim.size()));
             from_user(sim, sim.state.inv_inertia, arr.data());
             peclet::dem::set_user_inertia(sim, true);
           })
      .def("get_inv_inertia",
           [](const Simulation& sim) {
             const peclet::dem::State& state = sim.state;
             std::vector<float> ii(state.inv_mass.size());
             for (size_t i = 0; i < ii.size(); ++i) {
               const std::int32_t id = sim.shape_of(static_cast<std::int64_t>(i));
               if (id != 0) {  // a shape: the mean of its principal values
                 const Vec3 p = peclet::dem::principal_inv_inertia(sim.model.shape(id), state.inv_mass[i],
                                                                   sim.model.global_scale * state.scale[i]);
                 ii[i] = (p.x + p.y + p.z) / 3.0f;
                 continue;
               }
               const float r = sim.radius_of(static_cast<std::int64_t>(i));
               ii[i] = state.inv_inertia.empty() ? 2.5f * state.inv_mass[i] / (r * r) : state.inv_inertia[i];
             }
             return column(sim, ii);
           })
      .def("get_principal_inv_inertia",
           [](const Simulation& sim) {
             std::vector<Vec3> ii(sim.state.inv_mass.size());
             for (size_t i = 0; i < ii.size(); ++i) {
               const std::int32_t id = sim.shape_of(static_cast<std::int64_t>(i));
               const float im = sim.state.inv_mass[i];
               if (id != 0) {
                 ii[i] = peclet::dem::principal_inv_inertia(sim.model.shape(id), im, sim.model.global_scale * sim.state.scale[i]);
               } else {
                 const float r = sim.radius_of(static_cast<std::int64_t>(i));
                 const float v = sim.state.inv_inertia.empty() ? 2.5f * im / (r * r) : sim.state.inv_inertia[i];
                 ii[i] = {v, v, v};
               }
             }
             return rows3(sim, ii);
           })
      .def("step", [](Simulation& sim, float dt) {
        py::gil_scoped_release release;
        step_or_restore(sim, dt);
      })
      .def("run",
           [](Simulation& sim, std::int64_t n, float dt) {  // a refused step leaves the ones before it committed
             py::gil_scoped_release release;
             for (std::int64_t i = 0; i < n; ++i) step_or_restore(sim, dt);
           })
      .def("add_analytic_wall",
           [](Simulation& sim, const CArray<std::int32_t>& ints, const CArray<float>& reals, std::int64_t root,
              bool invert, float e, float mu) {
             using peclet::geom::kNodeInts, peclet::geom::kNodeReals;
             if (ints.ndim() != 1 || reals.ndim() != 1 || ints.size() % kNodeInts != 0 ||
                 reals.size() != kNodeReals * (ints.size() / kNodeInts))
               throw std::invalid_argument("node arrays must hold " + std::to_string(kNodeInts) + " ints and " +
                                           std::to_string(kNodeReals) + " reals per node");
             return sim.add_wall(ints.data(), reals.data(), ints.size() / kNodeInts, root, invert, e, mu);
           })
      .def_property_readonly("num_walls", [](const Simulation& sim) { return sim.model.walls.size(); })
      .def("remove_wall",
           [](Simulation& sim, int wall) {
             check_wall(sim, wall);
             sim.remove_wall(wall);
           })
      .def("wall_removed",
           [](const Simulation& sim, int wall) {
             check_wall(sim, wall, true);
             return sim.model.walls[static_cast<size_t>(wall)].removed;
           })
      .def("set_wall_enabled",
           [](Simulation& sim, int wall, bool enabled) {
             check_wall(sim, wall);
             sim.model.walls[static_cast<size_t>(wall)].enabled = enabled;
           })
      .def("get_wall_enabled",
           [](const Simulation& sim, int wall) {
             check_wall(sim, wall, true);
             return sim.model.walls[static_cast<size_t>(wall)].enabled;
           })
      .def("set_wall_transform",
           [](Simulation& sim, int wall, V3 t, std::array<float, 4> q) {
             check_wall(sim, wall);
             sim.model.set_wall_transform(wall, vec(t), Quat{q[0], q[1], q[2], q[3]});
           })
      .def("get_wall_transform",
           [](const Simulation& sim, int wall) {
             check_wall(sim, wall);
             const auto& w = sim.model.walls[wall];
             return py::make_tuple(py::make_tuple(w.translation.x, w.translation.y, w.translation.z),
                                   py::make_tuple(w.rotation.x, w.rotation.y, w.rotation.z, w.rotation.w));
           })
      .def("set_wall_velocity",
           [](Simulation& sim, int wall, V3 lin, V3 ang, V3 c) {
             check_wall(sim, wall);
             auto& w = sim.model.walls[wall];
             w.lin_vel = vec(lin);
             w.ang_vel = vec(ang);
             w.center = vec(c);
           })
      .def("get_wall_velocity",
           [](const Simulation& sim, int wall) {
             check_wall(sim, wall);
             const auto& w = sim.model.walls[wall];
             auto t = [](Vec3 v) { return py::make_tuple(v.x, v.y, v.z); };
             return py::make_tuple(t(w.lin_vel), t(w.ang_vel), t(w.center));
           })
      .def("set_wall_material",
           [](Simulation& sim, int wall, float e, float mu) {
             check_wall(sim, wall);
             sim.model.walls[wall].restitution = e;
             sim.model.walls[wall].friction = mu;
           })
      .def("get_wall_material",
           [](const Simulation& sim, int wall) {
             check_wall(sim, wall);
             return py::make_tuple(sim.model.walls[wall].restitution, sim.model.walls[wall].friction);
           })
      .def("wall_sdf_at",
           [](const Simulation& sim, int wall, const CArray<float>& pts) {
             check_wall(sim, wall);
             require_shape(pts, "points", -1, 3);
             const std::int64_t n = pts.shape(0);
             CArray<float> out(n);
             const float* in = pts.data();
             float* o = out.mutable_data();
             {
               py::gil_scoped_release release;
               peclet::parallel_blocks(sim.threads, n, 1024, [&](std::int64_t, std::int64_t lo, std::int64_t hi) {
                 peclet::geom::EvalScratch es;
                 sim.model.walls[wall].full.make_scratch(es);
                 for (std::int64_t i = lo; i < hi; ++i)
                   o[i] = sim.model.wall_sdf(wall, {in[3 * i], in[3 * i + 1], in[3 * i + 2]}, es);
               });
             }
             return out;
           })
      .def("wall_distance_at",
           [](const Simulation& s, int wall, const CArray<float>& pts, float reach) {
             check_wall(s, wall);
             require_shape(pts, "points", -1, 3);
             if (!(reach > 0.0f)) throw std::invalid_argument("reach must be > 0");
             const std::int64_t n = pts.shape(0);
             CArray<float> out(n);
             CArray<float> normal({n, static_cast<std::int64_t>(3)});
             const float* in = pts.data();
             float* o = out.mutable_data();
             float* g = normal.mutable_data();
             const auto& w = s.model.walls[wall];
             {
               py::gil_scoped_release release;
               peclet::parallel_blocks(s.threads, n, 256, [&](std::int64_t, std::int64_t lo, std::int64_t hi) {
                 peclet::geom::ExactScratch xs;
                 for (std::int64_t i = lo; i < hi; ++i) {
                   peclet::Vec3 gi;
                   const float d =
                       peclet::geom::distance_at(w.full, {in[3 * i], in[3 * i + 1], in[3 * i + 2]}, reach, &gi, xs);
                   const float sign = w.invert ? -1.0f : 1.0f;
                   o[i] = sign * d;
                   g[3 * i] = sign * gi.x;
                   g[3 * i + 1] = sign * gi.y;
                   g[3 * i + 2] = sign * gi.z;
                 }
               });
             }
             return py::make_tuple(out, normal);
           },
           py::arg("wall"), py::arg("points"), py::arg("reach") = INFINITY)
      .def("wall_leaves_exact",
           [](const Simulation& s, int wall) {
             check_wall(s, wall);
             return s.model.walls[wall].full.all_leaves_exact();
           })
      .def("get_contacts",
           [](const Simulation& sim) {
             if (!sim.contacts_committed)
               throw std::runtime_error(
                   sim.stats.steps == 0 ? "no contacts yet: take a step of dt > 0 first"
                                      : "no contacts of the last step: it was refused or of dt = 0, or grains were "
                                        "replaced or removed or a wall added since, or the state was loaded from "
                                        "a checkpoint; take a step of dt > 0");
             const ContactReport r = sim.dist ? peclet::dem::gather_contacts(sim) : sim.last_contacts();
             py::dict d;
             d["i"] = as_array(r.i), d["j"] = as_array(r.j), d["wall"] = as_array(r.wall);
             d["wall_node"] = as_array(r.node);
             d["normal"] = as_array(r.normal), d["point"] = as_array(r.point);
             d["force_normal"] = as_array(r.force_n), d["force_tangential"] = as_array(r.force_t);
             d["torque_rolling"] = as_array(r.torque_r);
             py::array_t<bool> bonded(static_cast<py::ssize_t>(r.bonded.size()));
             for (size_t k = 0; k < r.bonded.size(); ++k) bonded.mutable_data()[k] = r.bonded[k] != 0;
             d["bonded"] = bonded;
             return d;
           })
      .def(
          "get_wall_force",
          [](const Simulation& sim, int wall, int material) {
            check_wall(sim, wall);
            const auto& f = wall_load(sim, wall, material).force;
            return py::make_tuple(f[0], f[1], f[2]);
          },
          py::arg("wall"), py::arg("material") = -1)
      .def(
          "get_wall_torque",
          [](const Simulation& sim, int wall, V3 c, int material) {
             check_wall(sim, wall);
             const auto& f = wall_load(sim, wall, material).force;
             const auto& mo = wall_load(sim, wall, material).moment;
             // moment about c: M_origin - c x F
             const double cx = c[0], cy = c[1], cz = c[2];
             return py::make_tuple(mo[0] - (cy * f[2] - cz * f[1]), mo[1] - (cz * f[0] - cx * f[2]),
                                   mo[2] - (cx * f[1] - cy * f[0]));
          },
          py::arg("wall"), py::arg("center"), py::arg("material") = -1)
      .def_property_readonly("max_overlap", [](const Simulation& sim) { return sim.results.max_overlap; })
      .def("stage_times",
           [](const Simulation& sim) {
             py::dict d;
             for (int k = 0; k < peclet::dem::kStageCount; ++k) d[peclet::dem::stage_name(k)] = sim.stats.seconds[k];
             return d;
           })
      .def("reset_stage_times",
           [](Simulation& sim) {
             for (double& t : sim.stats.seconds) t = 0.0;
           })
      .def("stats", [](const Simulation& sim) {
        py::dict d;
        d["steps"] = sim.stats.steps;
        d["particle_contacts"] = sim.stats.particle_contacts;
        d["wall_contacts"] = sim.stats.wall_contacts;
        d["slabs"] = sim.stats.slabs;
        d["rows"] = sim.stats.rows;
        d["relax_sweeps"] = sim.stats.relax_sweeps;
        d["restitution_sweeps"] = sim.stats.restitution_sweeps;
        d["warm_starts"] = sim.warm_started_contacts();
        d["margin"] = sim.contact_margin();
        d["cell_size"] = sim.cell_size();
        if (sim.dist) {  // the counts above are every rank's (agreed at the step's end)
          const peclet::dem::DistributedStats ds = peclet::dem::distributed_stats(sim);
          d["warm_starts"] = ds.warm_starts;
          d["halo_bytes"] = ds.halo_bytes;
          d["halo_messages"] = ds.halo_messages;
          d["migrated"] = ds.migrated;
          d["ghosts"] = ds.ghosts;
          d["talk_seconds"] = ds.talk_seconds;
          d["rank_grains"] = ds.own_grains;
          d["rank_slabs"] = py::make_tuple(ds.first_slab, ds.end_slab);
        }
        return d;
      });
  bind_materials(cls);
  bind_distributed(cls);
}
