# peclet_core: the geometry and solver library the Python module links.
add_library(peclet_core STATIC
  src/geom/csg_compile.cpp
  src/geom/csg_eval.cpp
  src/geom/mesh_sdf.cpp
  src/geom/grid_sdf.cpp
  src/geom/closest_point.cpp
  src/dem/simulation.cpp
  src/dem/model.cpp
  src/dem/materials.cpp
  src/dem/thermostat.cpp
  src/dem/step.cpp
  src/dem/commit.cpp
  src/dem/integrate.cpp
  src/dem/broad_phase.cpp
  src/dem/contacts.cpp
  src/dem/warm_starts.cpp
  src/dem/partition.cpp
  src/dem/velocity_solver.cpp
  src/dem/position_solver.cpp
  src/dem/walls.cpp
  src/dem/checks.cpp
  src/dem/outlets.cpp
  src/dem/checkpoint.cpp
  src/dem/shapes/grain_shape.cpp
  src/dem/shapes/mass_properties.cpp
  src/dem/shapes/rotation.cpp
  src/dem/shapes/shape_contacts.cpp
  src/dem/shapes/surface_samples.cpp
  src/dem/distributed/decompose.cpp
  src/dem/distributed/halo.cpp
  src/dem/distributed/agreement.cpp
  src/dem/distributed/grains.cpp)
target_include_directories(peclet_core PUBLIC include PRIVATE src)

# Determinism: no fast-math, no FMA contraction (it differs between compilers and flags).
# -fno-math-errno only drops errno, which nothing reads: a square root stays the
# correctly rounded instruction, without the check and library call around it. It must
# come after -fno-fast-math, which turns errno back on.
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(peclet_core PUBLIC -ffp-contract=off -fno-fast-math -fno-math-errno)
  target_compile_options(peclet_core PRIVATE -Wall -Wextra -Wno-unused-parameter)
elseif(MSVC)
  target_compile_options(peclet_core PUBLIC /fp:precise)
endif()

# Every translation unit sees the same lanes (simd.h's F8 differs between the two).
target_compile_options(peclet_core PUBLIC ${PECLET_SIMD_FLAGS})

if(PECLET_HAS_OPENMP)
  target_link_libraries(peclet_core PUBLIC OpenMP::OpenMP_CXX)
  target_compile_definitions(peclet_core PUBLIC PECLET_HAS_OPENMP=1)
endif()

if(PECLET_SANITIZE)
  target_compile_options(peclet_core PUBLIC -fsanitize=address,undefined -fno-omit-frame-pointer)
  target_link_options(peclet_core PUBLIC -fsanitize=address,undefined)
endif()
