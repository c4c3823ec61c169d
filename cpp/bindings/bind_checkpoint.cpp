// SPDX-License-Identifier: MIT
// Bindings for checkpoints: bytes in, bytes out. File handling (paths, atomic replace,
// OSError) lives in peclet/dem/_simulation.py; format errors become ValueError.
// wall_tree() hands back a wall's tree as given (the checkpoint's source for it), so
// peclet.io can bound and mesh walls without the user keeping the arrays.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <algorithm>
#include <string>

#include "peclet/dem/checkpoint.h"
#include "peclet/dem/distributed.h"

namespace py = pybind11;
using peclet::dem::Simulation;

void bind_checkpoint(py::module_& m) {
  m.attr("CHECKPOINT_VERSION") = peclet::dem::kCheckpointVersion;
  m.def(
      "checkpoint_dumps",
      [](const Simulation& sim) {
        std::string bytes;
        {
          py::gil_scoped_release release;
          // a distributed simulation's checkpoint is the one-process simulation it computes
          // (collective: every rank gathers it)
          bytes = sim.dist ? peclet::dem::save_checkpoint(*peclet::dem::gather_simulation(sim))
                           : peclet::dem::save_checkpoint(sim);
        }
        return py::bytes(bytes);
      },
      py::arg("sim"), "The whole state of a simulation as a versioned, checksummed byte string.");
  m.def(
      "checkpoint_loads",
      [](const py::bytes& data) {
        char* p = nullptr;
        Py_ssize_t n = 0;
        if (PyBytes_AsStringAndSize(data.ptr(), &p, &n) != 0) throw py::error_already_set();
        py::gil_scoped_release release;
        return peclet::dem::load_checkpoint(p, static_cast<std::size_t>(n));
      },
      py::arg("data"), "A new simulation from checkpoint_dumps() bytes; ValueError if they are not one.");
  m.def(
      "wall_tree",
      [](const Simulation& sim, int wall) {
        if (wall < 0 || wall >= static_cast<int>(sim.model.walls.size()))
          throw py::index_error("wall " + std::to_string(wall) + " does not exist");
        const auto& w = sim.model.walls[static_cast<std::size_t>(wall)];
        py::array_t<std::int32_t> ints(static_cast<py::ssize_t>(w.node_ints.size()));
        py::array_t<float> reals(static_cast<py::ssize_t>(w.node_reals.size()));
        std::copy(w.node_ints.begin(), w.node_ints.end(), ints.mutable_data());
        std::copy(w.node_reals.begin(), w.node_reals.end(), reals.mutable_data());
        return py::make_tuple(ints, reals, w.root, w.invert);
      },
      py::arg("sim"), py::arg("wall"), "(node_ints, node_reals, root, invert) of a wall, as added.");
}
