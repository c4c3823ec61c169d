// SPDX-License-Identifier: MIT
// peclet._peclet: one extension, two submodules (geom, dem). One module means one shared
// crew of threads (core/parallel.h) and one set of type registrations; the public names
// are re-exported by the pure-Python packages peclet.core.geom and peclet.dem.
#include <pybind11/pybind11.h>

#include "peclet/core/parallel.h"
#include "peclet/core/simd.h"

namespace py = pybind11;

void bind_geom(py::module_& m);
void bind_dem(py::module_& m);
void bind_checkpoint(py::module_& m);

PYBIND11_MODULE(_peclet, m) {
#if defined(__AVX2__) && defined(__GNUC__)
  // built for AVX2 (PECLET_SIMD): say so rather than die on the first AVX instruction
  if (!__builtin_cpu_supports("avx2"))
    throw py::import_error(
        "this peclet was built for AVX2 (PECLET_SIMD=AUTO on an AVX2 machine, or AVX2), and this CPU "
        "has no AVX2: rebuild with -Ccmake.define.PECLET_SIMD=SSE2");
#endif
  m.doc() = "peclet's compiled core (use peclet.core.geom and peclet.dem)";
  m.attr("__version__") = PECLET_VERSION;
  m.attr("has_openmp") = peclet::has_openmp();
  m.attr("simd") = peclet::kLaneInstructions;
  m.def("max_threads", &peclet::max_hardware_threads, "Cores available to OpenMP (1 without OpenMP).");
  auto geom = m.def_submodule("geom", "CSG programs");
  bind_geom(geom);
  auto dem = m.def_submodule("dem", "the solver");
  bind_dem(dem);
  bind_checkpoint(dem);
}
