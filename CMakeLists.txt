cmake_minimum_required(VERSION 3.21)
project(${SKBUILD_PROJECT_NAME} VERSION ${SKBUILD_PROJECT_VERSION} LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

set(PECLET_OPENMP "AUTO" CACHE STRING "Use OpenMP: AUTO (if found), ON (required) or OFF")
set_property(CACHE PECLET_OPENMP PROPERTY STRINGS AUTO ON OFF)
set(PECLET_SIMD "AUTO" CACHE STRING "Solver lanes: AUTO (AVX2 if this machine runs it), AVX2 or SSE2")
set_property(CACHE PECLET_SIMD PROPERTY STRINGS AUTO AVX2 SSE2)
option(PECLET_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)

find_package(Python REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cpp/cmake")
include(PecletOpenMP)
include(PecletSimd)
include(PecletMPI)

add_subdirectory(cpp)

pybind11_add_module(_peclet MODULE
  cpp/bindings/module.cpp
  cpp/bindings/bind_geom.cpp
  cpp/bindings/bind_dem.cpp
  cpp/bindings/bind_materials.cpp
  cpp/bindings/bind_checkpoint.cpp
  cpp/bindings/bind_distributed.cpp)
target_link_libraries(_peclet PRIVATE peclet_core)
target_compile_definitions(_peclet PRIVATE PECLET_VERSION="${SKBUILD_PROJECT_VERSION}")
install(TARGETS _peclet LIBRARY DESTINATION peclet)

# The MPI transport of a distributed simulation (cpp/mpi/module.cpp): a module of its own,
# so that _peclet never links MPI. It needs only the Transport interface's header.
if(PECLET_HAS_MPI)
  pybind11_add_module(_peclet_mpi MODULE cpp/mpi/module.cpp)
  target_include_directories(_peclet_mpi PRIVATE cpp/include "${PECLET_MPI4PY_INCLUDE}")
  target_link_libraries(_peclet_mpi PRIVATE MPI::MPI_CXX)
  # find the libmpi it was built with (an older system one may share its soname)
  set_target_properties(_peclet_mpi PROPERTIES INSTALL_RPATH_USE_LINK_PATH TRUE)
  install(TARGETS _peclet_mpi LIBRARY DESTINATION peclet)
endif()
