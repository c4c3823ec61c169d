// SPDX-License-Identifier: MIT
// Bindings for compiled CSG programs (peclet.core.geom.Scene builds on these).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "arrays.h"
#include "peclet/core/parallel.h"
#include "peclet/geom/closest_point.h"
#include "peclet/geom/csg.h"
#include "peclet/geom/mesh_sdf.h"

namespace py = pybind11;
using peclet::Quat;
using peclet::Transform;
using peclet::Vec3;
using peclet::geom::CsgProgram;

namespace {

CsgProgram compile_arrays(const CArray<std::int32_t>& ints, const CArray<float>& reals, std::int64_t root) {
  if (ints.ndim() != 1 || reals.ndim() != 1)
    throw std::invalid_argument("node_ints and node_reals must be 1-D arrays");
  if (ints.size() % 3 != 0)
    throw std::invalid_argument("node_ints has " + std::to_string(ints.size()) + " values, not a multiple of 3");
  const std::int64_t n = ints.size() / 3;
  if (reals.size() != 16 * n)
    throw std::invalid_argument("node_reals has " + std::to_string(reals.size()) + " values; " + std::to_string(n) +
                                " nodes need " + std::to_string(16 * n));
  return CsgProgram::compile(ints.data(), reals.data(), n, root);
}

}  // namespace

void bind_geom(py::module_& m) {
  py::register_exception<peclet::geom::GeomError>(m, "GeomError", PyExc_ValueError);

  m.def("kind_name", &peclet::geom::kind_name);
  m.def("leaf_param_count", &peclet::geom::leaf_param_count);
  m.def("leaf_is_exact", &peclet::geom::leaf_is_exact);
  m.def("validate_leaf_params", [](std::int32_t kind, const std::vector<float>& p) {
    std::vector<float> padded(8, 0.0f);
    for (size_t i = 0; i < p.size() && i < 8; ++i) padded[i] = p[i];
    peclet::geom::validate_leaf_params(kind, padded.data());
  });

  // Checks a mesh as a mesh leaf would (every check except the outward winding, which is
  // reported as the volume instead), and with build=True builds its search structures too:
  // what SceneBuilder.add_mesh validates with, and what benchmarks/mesh_walls.py times.
  m.def(
      "mesh_info",
      [](const CArray<float>& vertices, const CArray<std::int32_t>& faces, bool open_surface, bool build) {
        require_shape(vertices, "vertices", -1, 3);
        require_shape(faces, "faces", -1, 3);
        std::shared_ptr<const peclet::geom::MeshSdf> mesh;
        {
          py::gil_scoped_release release;
          mesh = peclet::geom::MeshSdf::build(vertices.data(), vertices.shape(0), faces.data(), faces.shape(0),
                                              open_surface, false, !build);
        }
        const Vec3 h = mesh->half_extents();
        const double* t = mesh->build_seconds();
        py::dict d;
        d["volume"] = mesh->signed_volume();
        d["half_extents"] = py::make_tuple(h.x, h.y, h.z);
        d["build_cpu_seconds"] = py::make_tuple(t[0], t[1], t[2]);  // checks, hierarchy, bound grid (0 unless built)
        return d;
      },
      py::arg("vertices").noconvert(), py::arg("faces").noconvert(), py::arg("open_surface"),
      py::arg("build") = false);
  m.def(
      "tree_bounds",
      [](const CArray<std::int32_t>& ints, const CArray<float>& reals, std::int64_t root) -> py::object {
        if (ints.ndim() != 1 || reals.ndim() != 1 || ints.size() % 3 != 0 || reals.size() != 16 * (ints.size() / 3))
          throw std::invalid_argument("node arrays must hold 3 ints and 16 reals per node");
        const auto b = CsgProgram::tree_bounds(ints.data(), reals.data(), ints.size() / 3, root);
        if (!b.bounded) return py::none();
        return py::make_tuple(py::make_tuple(b.lo.x, b.lo.y, b.lo.z), py::make_tuple(b.hi.x, b.hi.y, b.hi.z));
      },
      py::arg("node_ints").noconvert(), py::arg("node_reals").noconvert(), py::arg("root"));

  py::class_<CsgProgram>(m, "Program", "A CSG tree compiled into a flat program.")
      // noconvert: peclet.core.geom.Scene converts (and refuses) dtypes; this layer never guesses
      .def(py::init(&compile_arrays), py::arg("node_ints").noconvert(), py::arg("node_reals").noconvert(),
           py::arg("root"))
      .def("place",
           [](CsgProgram& p, std::array<float, 3> t, std::array<float, 4> q) {
             for (float v : t)
               if (!std::isfinite(v)) throw std::invalid_argument("translation must be finite");
             const double n2 = double(q[0]) * q[0] + double(q[1]) * q[1] + double(q[2]) * q[2] + double(q[3]) * q[3];
             if (!std::isfinite(n2) || !(n2 > 1e-24))
               throw std::invalid_argument("rotation quaternion must be finite and non-zero");
             const float inv = static_cast<float>(1.0 / std::sqrt(n2));
             Transform tf;
             tf.rot = peclet::to_matrix(Quat{q[0] * inv, q[1] * inv, q[2] * inv, q[3] * inv});
             tf.t = {t[0], t[1], t[2]};
             p.place(tf);
           })
      .def(
          "evaluate",
          [](const CsgProgram& p, const CArray<float>& pts, int threads, float cutoff) {
            require_shape(pts, "points", -1, 3);
            if (threads < 1) throw std::invalid_argument("threads must be >= 1");
            if (std::isnan(cutoff)) throw std::invalid_argument("cutoff must not be NaN");
            const std::int64_t n = pts.shape(0);
            CArray<float> val(n);
            CArray<float> grad({n, static_cast<std::int64_t>(3)});
            const float* in = pts.data();
            float* v = val.mutable_data();
            float* g = grad.mutable_data();
            {
              py::gil_scoped_release release;
              peclet::ThreadPolicy pol{std::min(threads, peclet::max_hardware_threads())};
              peclet::parallel_blocks(pol, n, 1024, [&](std::int64_t, std::int64_t lo, std::int64_t hi) {
                peclet::geom::EvalScratch es;
                p.make_scratch(es);
                for (std::int64_t i = lo; i < hi; ++i) {
                  Vec3 gi;
                  v[i] = p.evaluate({in[3 * i], in[3 * i + 1], in[3 * i + 2]}, &gi, cutoff, es);
                  g[3 * i] = gi.x;
                  g[3 * i + 1] = gi.y;
                  g[3 * i + 2] = gi.z;
                }
              });
            }
            return py::make_tuple(val, grad);
          },
          py::arg("points").noconvert(), py::arg("threads") = 1, py::arg("cutoff") = INFINITY)
      .def(
          "evaluate_exact",
          [](const CsgProgram& p, const CArray<float>& pts, int threads, float reach) {
            require_shape(pts, "points", -1, 3);
            if (threads < 1) throw std::invalid_argument("threads must be >= 1");
            if (!(reach > 0.0f)) throw std::invalid_argument("reach must be > 0");
            const std::int64_t n = pts.shape(0);
            CArray<float> val(n);
            CArray<float> grad({n, static_cast<std::int64_t>(3)});
            const float* in = pts.data();
            float* v = val.mutable_data();
            float* g = grad.mutable_data();
            {
              py::gil_scoped_release release;
              peclet::ThreadPolicy pol{std::min(threads, peclet::max_hardware_threads())};
              peclet::parallel_blocks(pol, n, 256, [&](std::int64_t, std::int64_t lo, std::int64_t hi) {
                peclet::geom::ExactScratch xs;
                for (std::int64_t i = lo; i < hi; ++i) {
                  Vec3 gi;
                  v[i] = peclet::geom::distance_at(p, {in[3 * i], in[3 * i + 1], in[3 * i + 2]}, reach, &gi, xs);
                  g[3 * i] = gi.x;
                  g[3 * i + 1] = gi.y;
                  g[3 * i + 2] = gi.z;
                }
              });
            }
            return py::make_tuple(val, grad);
          },
          py::arg("points").noconvert(), py::arg("threads") = 1, py::arg("reach") = INFINITY)
      .def("has_max_node", &CsgProgram::has_max_node, py::arg("outside"))
      .def("refines", [](const CsgProgram& p, bool outside) { return peclet::geom::refines(p, outside); },
           py::arg("outside"))
      .def_property_readonly("num_nodes", &CsgProgram::num_nodes)
      .def_property_readonly("num_leaves", &CsgProgram::num_leaves)
      .def_property_readonly("stack_depth", &CsgProgram::value_depth)
      .def_property_readonly("all_leaves_exact", &CsgProgram::all_leaves_exact)
      .def_property_readonly("bounds", [](const CsgProgram& p) -> py::object {
        const auto& b = p.bounds();
        if (!b.bounded) return py::none();
        return py::make_tuple(py::make_tuple(b.lo.x, b.lo.y, b.lo.z), py::make_tuple(b.hi.x, b.hi.y, b.hi.z));
      });
}
