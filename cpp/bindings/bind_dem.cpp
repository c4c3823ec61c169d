// SPDX-License-Identifier: MIT
// Bindings for the solver. Thin on purpose: shape checks, copies in and out, the GIL
// released while stepping. Argument meaning and validation live in peclet/dem/_simulation.py.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <array>
#include <cstring>
#include <string>
#include <type_traits>
#include <vector>

#include "arrays.h"
#include "peclet/dem/simulation.h"

namespace py = pybind11;
using peclet::Quat;
using peclet::Vec3;
using peclet::dem::ContactReport;
using peclet::dem::Simulation;

namespace {

using V3 = std::array<float, 3>;
inline Vec3 vec(const V3& a) { return {a[0], a[1], a[2]}; }

// Per-grain arrays are stored in spatial order (simulation.h); users see their own order:
// stored grain i is user grain ids[i].
template <class T>
CArray<float> to_user(const Simulation& sim, const std::vector<T>& v, py::ssize_t cols) {
  constexpr size_t width = sizeof(T) / sizeof(float);
  std::vector<py::ssize_t> shape{static_cast<py::ssize_t>(v.size())};
  if (cols > 0) shape.push_back(cols);
  CArray<float> out(shape);
  float* o = out.mutable_data();
  for (size_t i = 0; i < v.size(); ++i) std::memcpy(o + width * static_cast<size_t>(sim.ids[i]), &v[i], sizeof(T));
  return out;
}

template <class T>
void from_user(const Simulation& sim, std::vector<T>& dst, const float* a) {
  constexpr size_t width = sizeof(T) / sizeof(float);
  for (size_t i = 0; i < dst.size(); ++i) std::memcpy(&dst[i], a + width * static_cast<size_t>(sim.ids[i]), sizeof(T));
}

CArray<float> rows3(const Simulation& sim, const std::vector<Vec3>& v) { return to_user(sim, v, 3); }

void set_rows3(Simulation& sim, std::vector<Vec3>& dst, const CArray<float>& a, const char* name) {
  require_shape(a, name, sim.size(), 3);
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

// step() is transactional for the grain state, but the wall loads (and the per-step
// contact counts) are written before check_state() decides; a refused step puts them
// back, so everything a user can read after a StepError is what it was before the step.
void step_or_restore(Simulation& s, float dt) {
  std::vector<std::array<double, 6>> loads(s.walls.size());
  for (size_t k = 0; k < loads.size(); ++k)
    for (int d = 0; d < 3; ++d) {
      loads[k][d] = s.walls[k].force[d];
      loads[k][3 + d] = s.walls[k].moment[d];
    }
  const peclet::dem::StepStats stats = s.stats;
  try {
    s.step(dt);
  } catch (...) {
    for (size_t k = 0; k < loads.size(); ++k)
      for (int d = 0; d < 3; ++d) {
        s.walls[k].force[d] = loads[k][d];
        s.walls[k].moment[d] = loads[k][3 + d];
      }
    double seconds[peclet::dem::kStageCount];
    std::memcpy(seconds, s.stats.seconds, sizeof(seconds));  // the time was really spent
    s.stats = stats;
    std::memcpy(s.stats.seconds, seconds, sizeof(seconds));
    throw;
  }
}

void check_wall(const Simulation& sim, int wall) {
  if (wall < 0 || wall >= static_cast<int>(sim.walls.size()))
    throw py::index_error("wall " + std::to_string(wall) + " does not exist (" + std::to_string(sim.walls.size()) +
                          " walls)");
}

}  // namespace

void bind_dem(py::module_& m) {
  py::register_exception<peclet::dem::StepError>(m, "StepError", PyExc_RuntimeError);

  py::class_<Simulation>(m, "Simulation")
      .def(py::init<std::int64_t>(), py::arg("capacity"))
      .def_readonly("capacity", &Simulation::capacity)
      .def("set_domain",
           [](Simulation& s, V3 lo, V3 hi) {
             s.domain_lo = vec(lo);
             s.domain_hi = vec(hi);
           })
      .def("get_domain", [](const Simulation& s) {
        return py::make_tuple(py::make_tuple(s.domain_lo.x, s.domain_lo.y, s.domain_lo.z),
                              py::make_tuple(s.domain_hi.x, s.domain_hi.y, s.domain_hi.z));
      })
      .def("set_periodic",
           [](Simulation& s, bool px, bool py_, bool pz) {
             s.periodic[0] = px;
             s.periodic[1] = py_;
             s.periodic[2] = pz;
           })
      .def("get_periodic", [](const Simulation& s) { return py::make_tuple(s.periodic[0], s.periodic[1], s.periodic[2]); })
      .def("set_gravity", [](Simulation& s, V3 g) { s.gravity = vec(g); })
      .def("get_gravity", [](const Simulation& s) { return py::make_tuple(s.gravity.x, s.gravity.y, s.gravity.z); })
      .def_readwrite("base_radius", &Simulation::base_radius)
      .def_readwrite("global_scale", &Simulation::global_scale)
      .def("set_material",
           [](Simulation& s, float e, float beta, float mu, float mu_r) {
             s.material = {e, beta, mu, mu_r};
           })
      .def("get_material", [](const Simulation& s) {
        return py::make_tuple(s.material.restitution, s.material.tangential_restitution, s.material.friction,
                              s.material.rolling_friction);
      })
      .def_readwrite("position_iterations", &Simulation::position_iterations)
      .def_readwrite("velocity_iterations", &Simulation::velocity_iterations)
      .def_readwrite("dt", &Simulation::dt)
      .def_readwrite("time", &Simulation::time)
      .def_property(
          "num_threads", [](const Simulation& s) { return s.threads.num_threads; },
          [](Simulation& s, int n) { s.threads.num_threads = n; })
      .def_property_readonly("num_particles", &Simulation::size)
      .def("set_positions",
           [](Simulation& s, const CArray<float>& a) {
             require_shape(a, "positions", -1, 3);
             const std::int64_t n = a.shape(0);
             if (n != s.size()) s.resize(n);  // which forgets the warm starts too
             else s.forget_warm_starts();
             from_user(s, s.x, a.data());
           })
      .def("add_grains",
           [](Simulation& s, const CArray<float>& x, const CArray<float>& v, const CArray<float>& w,
              const CArray<float>& scales, const CArray<float>& inv_mass) {
             require_shape(x, "positions", -1, 3);
             const std::int64_t k = x.shape(0);
             require_shape(v, "velocities", k, 3);
             require_shape(w, "angular velocities", k, 3);
             require_shape(scales, "scales", k, -1);
             require_shape(inv_mass, "inv_mass", k, -1);
             s.append_grains(k, x.data(), v.data(), w.data(), scales.data(), inv_mass.data());
           })
      .def("remove_grains",
           [](Simulation& s, const CArray<std::uint8_t>& gone) {
             require_shape(gone, "removed", s.size(), -1);
             s.remove_grains(gone.data());
           })
      .def("get_positions", [](const Simulation& s) { return rows3(s, s.x); })
      .def("get_velocities", [](const Simulation& s) { return rows3(s, s.v); })
      .def("get_angular_velocities", [](const Simulation& s) { return rows3(s, s.w); })
      .def("set_velocities", [](Simulation& s, const CArray<float>& a) { set_rows3(s, s.v, a, "velocities"); })
      .def("set_angular_velocities",
           [](Simulation& s, const CArray<float>& a) { set_rows3(s, s.w, a, "angular velocities"); })
      .def("get_orientations",
           [](const Simulation& s) { return to_user(s, s.q, 4); })
      .def("set_inv_mass",
           [](Simulation& s, const CArray<float>& a) {
             require_shape(a, "inv_mass", s.size(), -1);
             from_user(s, s.inv_mass, a.data());
           })
      .def("get_inv_mass", [](const Simulation& s) { return column(s, s.inv_mass); })
      .def("set_scales",
           [](Simulation& s, const CArray<float>& a) {
             require_shape(a, "scales", s.size(), -1);
             from_user(s, s.scale, a.data());
           })
      .def("get_scales", [](const Simulation& s) { return column(s, s.scale); })
      .def("get_radii",
           [](const Simulation& s) {
             std::vector<float> r(s.scale.size());
             for (size_t i = 0; i < r.size(); ++i) r[i] = s.radius_of(static_cast<std::int64_t>(i));
             return column(s, r);
           })
      .def("set_inv_inertia",
           [](Simulation& s, py::object a) {
             if (a.is_none()) {
               s.inv_inertia.clear();
               return;
             }
             auto arr = a.cast<CArray<float>>();
             require_shape(arr, "inv_inertia", s.size(), -1);
             s.inv_inertia.resize(static_cast<size_t>(s.size()));
             from_user(s, s.inv_inertia, arr.data());
           })
      .def("get_inv_inertia",
           [](const Simulation& s) {
             std::vector<float> ii(s.inv_mass.size());
             for (size_t i = 0; i < ii.size(); ++i) {
               const float r = s.radius_of(static_cast<std::int64_t>(i));
               ii[i] = s.inv_inertia.empty() ? 2.5f * s.inv_mass[i] / (r * r) : s.inv_inertia[i];
             }
             return column(s, ii);
           })
      .def("step", [](Simulation& s, float dt) {
        py::gil_scoped_release release;
        step_or_restore(s, dt);
      })
      .def("run",
           [](Simulation& s, std::int64_t n, float dt) {  // a refused step leaves the ones before it committed
             py::gil_scoped_release release;
             for (std::int64_t i = 0; i < n; ++i) step_or_restore(s, dt);
           })
      .def("add_analytic_wall",
           [](Simulation& s, const CArray<std::int32_t>& ints, const CArray<float>& reals, std::int64_t root,
              bool invert, float e, float mu) {
             if (ints.ndim() != 1 || reals.ndim() != 1 || ints.size() % 3 != 0 ||
                 reals.size() != 16 * (ints.size() / 3))
               throw std::invalid_argument("node arrays must hold 3 ints and 16 reals per node");
             return s.add_wall(ints.data(), reals.data(), ints.size() / 3, root, invert, e, mu);
           })
      .def_property_readonly("num_walls", [](const Simulation& s) { return s.walls.size(); })
      .def("set_wall_transform",
           [](Simulation& s, int wall, V3 t, std::array<float, 4> q) {
             check_wall(s, wall);
             s.set_wall_transform(wall, vec(t), Quat{q[0], q[1], q[2], q[3]});
           })
      .def("get_wall_transform",
           [](const Simulation& s, int wall) {
             check_wall(s, wall);
             const auto& w = s.walls[wall];
             return py::make_tuple(py::make_tuple(w.translation.x, w.translation.y, w.translation.z),
                                   py::make_tuple(w.rotation.x, w.rotation.y, w.rotation.z, w.rotation.w));
           })
      .def("set_wall_velocity",
           [](Simulation& s, int wall, V3 lin, V3 ang, V3 c) {
             check_wall(s, wall);
             auto& w = s.walls[wall];
             w.lin_vel = vec(lin);
             w.ang_vel = vec(ang);
             w.center = vec(c);
           })
      .def("get_wall_velocity",
           [](const Simulation& s, int wall) {
             check_wall(s, wall);
             const auto& w = s.walls[wall];
             auto t = [](Vec3 v) { return py::make_tuple(v.x, v.y, v.z); };
             return py::make_tuple(t(w.lin_vel), t(w.ang_vel), t(w.center));
           })
      .def("set_wall_material",
           [](Simulation& s, int wall, float e, float mu) {
             check_wall(s, wall);
             s.walls[wall].restitution = e;
             s.walls[wall].friction = mu;
           })
      .def("get_wall_material",
           [](const Simulation& s, int wall) {
             check_wall(s, wall);
             return py::make_tuple(s.walls[wall].restitution, s.walls[wall].friction);
           })
      .def("wall_sdf_at",
           [](const Simulation& s, int wall, const CArray<float>& pts) {
             check_wall(s, wall);
             require_shape(pts, "points", -1, 3);
             const std::int64_t n = pts.shape(0);
             CArray<float> out(n);
             const float* in = pts.data();
             float* o = out.mutable_data();
             {
               py::gil_scoped_release release;
               peclet::parallel_blocks(s.threads, n, 1024, [&](std::int64_t, std::int64_t lo, std::int64_t hi) {
                 peclet::geom::EvalScratch es;
                 s.walls[wall].full.make_scratch(es);
                 for (std::int64_t i = lo; i < hi; ++i)
                   o[i] = s.wall_sdf(wall, {in[3 * i], in[3 * i + 1], in[3 * i + 2]}, es);
               });
             }
             return out;
           })
      .def("get_contacts",
           [](const Simulation& s) {
             if (!s.contacts_committed)
               throw std::runtime_error(
                   s.stats.steps == 0 ? "no contacts yet: take a step of dt > 0 first"
                                      : "no contacts of the last step: it was refused or of dt = 0, or grains were "
                                        "replaced or removed or a wall added since, or the state was loaded from "
                                        "a checkpoint; take a step of dt > 0");
             const ContactReport r = s.last_contacts();
             py::dict d;
             d["i"] = as_array(r.i), d["j"] = as_array(r.j), d["wall"] = as_array(r.wall);
             d["wall_node"] = as_array(r.node);
             d["normal"] = as_array(r.normal), d["point"] = as_array(r.point);
             d["force_normal"] = as_array(r.force_n), d["force_tangential"] = as_array(r.force_t);
             d["torque_rolling"] = as_array(r.torque_r);
             return d;
           })
      .def("get_wall_force",
           [](const Simulation& s, int wall) {
             check_wall(s, wall);
             const auto& f = s.walls[wall].force;
             return py::make_tuple(f[0], f[1], f[2]);
           })
      .def("get_wall_torque",
           [](const Simulation& s, int wall, V3 c) {
             check_wall(s, wall);
             const auto& f = s.walls[wall].force;
             const auto& mo = s.walls[wall].moment;
             // moment about c: M_origin - c x F
             const double cx = c[0], cy = c[1], cz = c[2];
             return py::make_tuple(mo[0] - (cy * f[2] - cz * f[1]), mo[1] - (cz * f[0] - cx * f[2]),
                                   mo[2] - (cx * f[1] - cy * f[0]));
           })
      .def_readonly("max_overlap", &Simulation::max_overlap)
      .def("stage_times",
           [](const Simulation& s) {
             py::dict d;
             for (int k = 0; k < peclet::dem::kStageCount; ++k) d[peclet::dem::stage_name(k)] = s.stats.seconds[k];
             return d;
           })
      .def("reset_stage_times",
           [](Simulation& s) {
             for (double& t : s.stats.seconds) t = 0.0;
           })
      .def("stats", [](const Simulation& s) {
        py::dict d;
        d["steps"] = s.stats.steps;
        d["particle_contacts"] = s.stats.particle_contacts;
        d["wall_contacts"] = s.stats.wall_contacts;
        d["slabs"] = s.stats.slabs;
        d["rows"] = s.stats.rows;
        d["relax_sweeps"] = s.stats.relax_sweeps;
        d["restitution_sweeps"] = s.stats.restitution_sweeps;
        d["warm_starts"] = s.warm_started_contacts();
        d["margin"] = s.s.margin;
        d["cell_size"] = s.s.cell;
        return d;
      });
}
