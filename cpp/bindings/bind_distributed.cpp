// SPDX-License-Identifier: MIT
// Bindings for a simulation spread over several processes: the transport it is given, the
// check that every rank calls with the same arguments, and each rank's view of its own
// grains. The collective getters and setters are the ordinary ones (bind_dem.cpp).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cstring>
#include <string>
#include <vector>

#include "arrays.h"
#include "peclet/dem/distributed.h"
#include "peclet/dem/simulation.h"

namespace py = pybind11;
using peclet::Vec3;
using peclet::dem::Simulation;

namespace {

// The capsule name of a Transport* (cpp/mpi/module.cpp makes them).
constexpr const char* kTransportCapsule = "peclet.dem.Transport";

// This rank's rows as it stores them (the order of local_ids): no communication.
template <class T>
CArray<float> stored_rows(const std::vector<T>& v, py::ssize_t cols) {
  std::vector<py::ssize_t> shape{static_cast<py::ssize_t>(v.size())};
  if (cols > 0) shape.push_back(cols);
  CArray<float> out(shape);
  if (!v.empty()) std::memcpy(out.mutable_data(), v.data(), v.size() * sizeof(T));
  return out;
}

}  // namespace

void bind_distributed(py::class_<Simulation>& cls) {
  cls.def(
         "attach_transport",
         [](Simulation& sim, py::object capsule) {
           if (!PyCapsule_IsValid(capsule.ptr(), kTransportCapsule))
             throw std::invalid_argument("attach_transport takes the capsule of peclet._peclet_mpi.transport(comm)");
           if (sim.dist) throw std::invalid_argument("this simulation is already distributed");
           auto* t = static_cast<peclet::dem::Transport*>(PyCapsule_GetPointer(capsule.ptr(), kTransportCapsule));
           peclet::dem::attach_transport(sim, t);
         },
         "Spread this simulation over the transport's ranks; each keeps a run of its grains. The capsule must "
         "outlive the simulation.")
      .def_property_readonly("rank",
                             [](const Simulation& sim) {
                               const auto* t = peclet::dem::transport_of(sim);
                               return t ? t->rank() : 0;
                             })
      .def_property_readonly("ranks",
                             [](const Simulation& sim) {
                               const auto* t = peclet::dem::transport_of(sim);
                               return t ? t->size() : 1;
                             })
      .def("allgather_bytes",
           [](const Simulation& sim, const py::bytes& mine) {
             const std::string m = mine;
             std::vector<char> all;
             {
               py::gil_scoped_release release;
               all = peclet::dem::allgather_bytes(sim, m.data(), m.size());
             }
             py::list out;
             for (size_t r = 0; r * m.size() < all.size(); ++r) out.append(py::bytes(all.data() + r * m.size(), m.size()));
             return out;
           })
      .def("local_ids", [](const Simulation& sim) {
        CArray<std::int32_t> out(static_cast<py::ssize_t>(sim.state.ids.size()));
        if (!sim.state.ids.empty()) std::memcpy(out.mutable_data(), sim.state.ids.data(), sim.state.ids.size() * 4);
        return out;
      })
      .def("local_positions", [](const Simulation& sim) { return stored_rows(sim.state.x, 3); })
      .def("local_velocities", [](const Simulation& sim) { return stored_rows(sim.state.v, 3); })
      .def("local_angular_velocities", [](const Simulation& sim) { return stored_rows(sim.state.w, 3); })
      .def("local_orientations", [](const Simulation& sim) { return stored_rows(sim.state.q, 4); })
      .def("local_inv_mass", [](const Simulation& sim) { return stored_rows(sim.state.inv_mass, 0); });
}
