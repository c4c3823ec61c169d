// SPDX-License-Identifier: MIT
// Bindings for materials (materials.h) and the thermostat. Thin like bind_dem.cpp: the
// checks and messages are in peclet/dem/_simulation.py and _materials.py; the core
// refuses what would corrupt it (an undefined id) with InputError all the same.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cstdint>
#include <string>
#include <vector>

#include "arrays.h"
#include "peclet/dem/simulation.h"

namespace py = pybind11;
using peclet::dem::Cohesion;
using peclet::dem::CohesionLaw;
using peclet::dem::InputError;
using peclet::dem::MaterialTable;
using peclet::dem::PairMaterial;
using peclet::dem::Simulation;

namespace {

void require_defined(const Simulation& sim, int id) {
  if (!sim.model.materials.defined(id))
    throw InputError("material " + std::to_string(id) + " is not defined: set_pair_material names a material");
}

void require_wall(const Simulation& sim, int wall) {
  if (wall < 0 || wall >= static_cast<int>(sim.model.walls.size()))
    throw py::index_error("wall " + std::to_string(wall) + " does not exist (" + std::to_string(sim.model.walls.size()) +
                          " walls)");
}

py::tuple pair_tuple(const PairMaterial& m) {
  const Cohesion& c = m.cohesion;
  return py::make_tuple(m.restitution, m.friction, m.rolling_friction, static_cast<int>(c.law), c.surface_tension,
                        c.contact_angle, c.volume, c.pull_off_force, c.pull_off_per_radius, c.rupture_distance);
}

}  // namespace

void bind_materials(py::class_<Simulation>& cls) {
  cls.def_property_readonly_static("max_materials", [](py::object) { return MaterialTable::kMaxMaterials; })
      .def("material_defined", [](const Simulation& sim, int id) { return sim.model.materials.defined(id); })
      .def_property_readonly("num_materials", [](const Simulation& sim) { return sim.model.materials.count(); })
      .def("set_pair_material",
           [](Simulation& sim, int a, int b, float e, float mu, float mu_r, int law, float gamma, float theta,
              float volume, float pull_off, float per_radius, float rupture) {
             if (a < 0 || b < 0 || a >= MaterialTable::kMaxMaterials || b >= MaterialTable::kMaxMaterials)
               throw InputError("material ids are 0 to " + std::to_string(MaterialTable::kMaxMaterials - 1));
             if (law < 0 || law > static_cast<int>(CohesionLaw::kAdhesion))
               throw InputError("unknown cohesion law " + std::to_string(law));
             PairMaterial m;
             m.restitution = e, m.friction = mu, m.rolling_friction = mu_r;
             m.cohesion = {static_cast<CohesionLaw>(law), gamma, theta, volume, pull_off, per_radius, rupture};
             sim.model.materials.set_pair(a, b, m);
           })
      .def("get_pair_material",
           [](const Simulation& sim, int a, int b) {
             require_defined(sim, a);
             require_defined(sim, b);
             const MaterialTable& t = sim.model.materials;
             if (t.given[t.pair_index(a, b)]) return py::make_tuple(true, pair_tuple(t.pairs[t.pair_index(a, b)]));
             PairMaterial m;  // following the global material
             m.restitution = sim.model.material.restitution;
             m.friction = sim.model.material.friction;
             m.rolling_friction = sim.model.material.rolling_friction;
             return py::make_tuple(false, pair_tuple(m));
           })
      .def("set_material_ids",
           [](Simulation& sim, const CArray<std::uint8_t>& ids) {
             require_shape(ids, "material ids", sim.size(), -1);
             const std::uint8_t* p = ids.data();
             for (py::ssize_t i = 0; i < ids.shape(0); ++i) require_defined(sim, p[i]);
             sim.set_materials(p);
           })
      .def("get_material_ids",
           [](const Simulation& sim) {
             CArray<std::uint8_t> out(sim.size());
             std::uint8_t* o = out.mutable_data();
             for (std::int64_t i = 0; i < sim.size(); ++i) o[sim.state.ids[i]] = static_cast<std::uint8_t>(sim.state.material_of(i));
             return out;
           })
      .def("set_wall_material_id",
           [](Simulation& sim, int wall, int id) {
             require_wall(sim, wall);
             if (id != -1) require_defined(sim, id);
             sim.model.walls[static_cast<size_t>(wall)].material = id;
           })
      .def("get_wall_material_id",
           [](const Simulation& sim, int wall) {
             require_wall(sim, wall);
             return sim.model.walls[static_cast<size_t>(wall)].material;
           })
      .def("set_thermostat",
           [](Simulation& sim, bool on, float temperature, float coupling_time) {
             sim.model.thermostat = {on, temperature, coupling_time};
           })
      .def("get_thermostat", [](const Simulation& sim) {
        const auto& t = sim.model.thermostat;
        return py::make_tuple(t.on, t.temperature, t.coupling_time);
      });
}
