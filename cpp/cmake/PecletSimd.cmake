# The instruction set of the solver's lanes (cpp/include/peclet/core/simd.h), chosen when
# the library is configured, as GROMACS and LAMMPS choose theirs:
#   AUTO  AVX2 if the compiler takes -mavx2 and the machine building the library runs
#         it, else SSE2 (the x86-64 baseline)
#   AVX2  always -mavx2; the library then refuses to import on a CPU without AVX2
#   SSE2  the baseline: for wheels that must run on any x86-64 CPU
# Every lane operation is a correctly rounded IEEE operation and -mavx2 brings no FMA, so
# both builds compute the same bits; AVX2 holds a row block's eight lanes in one register
# (the velocity pass about 13 % faster on the stirred column). Other CPUs build the
# portable lanes whatever is asked.
set(PECLET_SIMD_FLAGS "")
set(PECLET_SIMD_USED "SSE2")
if(NOT CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64|amd64")
  set(PECLET_SIMD_USED "portable")
elseif(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang" AND NOT PECLET_SIMD STREQUAL "SSE2")
  if(PECLET_SIMD STREQUAL "AVX2")
    set(PECLET_SIMD_FLAGS -mavx2)
  elseif(NOT CMAKE_CROSSCOMPILING)
    set(probe "${CMAKE_CURRENT_BINARY_DIR}/peclet_avx2_probe.cpp")
    file(WRITE "${probe}" "#include <immintrin.h>\nint main() {\n  if (!__builtin_cpu_supports(\"avx2\")) return 1;\n  volatile float x = 2.0f;\n  const __m256 v = _mm256_sqrt_ps(_mm256_set1_ps(x));\n  return _mm256_cvtss_f32(v) > 1.0f ? 0 : 1;\n}\n")
    try_run(avx2_runs avx2_compiles "${CMAKE_CURRENT_BINARY_DIR}/peclet_avx2_probe" "${probe}"
            COMPILE_DEFINITIONS -mavx2)
    if(avx2_compiles AND avx2_runs EQUAL 0)
      set(PECLET_SIMD_FLAGS -mavx2)
    endif()
  endif()
  if(PECLET_SIMD_FLAGS)
    set(PECLET_SIMD_USED "AVX2")
  endif()
elseif(PECLET_SIMD STREQUAL "AVX2")
  message(FATAL_ERROR "PECLET_SIMD=AVX2 needs GCC or Clang (got ${CMAKE_CXX_COMPILER_ID})")
endif()
message(STATUS "peclet: SIMD lanes ${PECLET_SIMD_USED}")
