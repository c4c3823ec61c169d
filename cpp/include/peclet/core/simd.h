// SPDX-License-Identifier: MIT
// Float lanes, for kernels that solve independent rows at once.
//
// F4 (four lanes) and F8 (eight, a whole row block) are the smallest SIMD vocabulary the
// solver needs: lane-wise + - * /, sqrt, max, comparisons into masks, and a select. On
// x86-64, F4 is SSE2, which every x86-64 CPU has; F8 is one AVX register when the library
// is compiled for AVX2 (PECLET_SIMD, cpp/cmake/PecletSimd.cmake), else two SSE2 halves.
// Elsewhere F4 is a plain array of four floats that the compiler may vectorise. Every
// operation is a correctly rounded IEEE single-precision operation on each lane (no fused
// multiply-add, no approximate reciprocal), so a lane computes bit for bit what the same
// expression computes on scalars, and results do not depend on which backend was compiled.
// max follows SSE: max(a, b) = a > b ? a : b.
#pragma once

#include <cstdint>
#include <cstring>

#if defined(__SSE2__) || defined(_M_X64)
#include <emmintrin.h>
#define PECLET_SIMD_SSE2 1
#endif
#if defined(__AVX2__)
#include <immintrin.h>
#endif

// For a kernel's helpers that take lanes by value: a call passes them through memory.
#if defined(__GNUC__)
#define PECLET_FORCE_INLINE inline __attribute__((always_inline))
#else
#define PECLET_FORCE_INLINE inline
#endif

namespace peclet {

#ifdef PECLET_SIMD_SSE2

struct F4 {
  __m128 v;
};
struct M4 {  // a lane mask: all bits set where true
  __m128 m;
};

inline F4 load4(const float* p) { return {_mm_load_ps(p)}; }  // 16-byte aligned
inline void store4(float* p, F4 a) { _mm_store_ps(p, a.v); }
inline F4 splat4(float x) { return {_mm_set1_ps(x)}; }
inline F4 operator+(F4 a, F4 b) { return {_mm_add_ps(a.v, b.v)}; }
inline F4 operator-(F4 a, F4 b) { return {_mm_sub_ps(a.v, b.v)}; }
inline F4 operator*(F4 a, F4 b) { return {_mm_mul_ps(a.v, b.v)}; }
inline F4 operator/(F4 a, F4 b) { return {_mm_div_ps(a.v, b.v)}; }
inline F4 sqrt4(F4 a) { return {_mm_sqrt_ps(a.v)}; }
inline F4 max4(F4 a, F4 b) { return {_mm_max_ps(a.v, b.v)}; }
inline F4 abs4(F4 a) { return {_mm_andnot_ps(_mm_set1_ps(-0.0f), a.v)}; }
inline M4 operator>(F4 a, F4 b) { return {_mm_cmpgt_ps(a.v, b.v)}; }
inline M4 operator<(F4 a, F4 b) { return {_mm_cmplt_ps(a.v, b.v)}; }
inline M4 operator>=(F4 a, F4 b) { return {_mm_cmpge_ps(a.v, b.v)}; }
inline M4 operator<=(F4 a, F4 b) { return {_mm_cmple_ps(a.v, b.v)}; }
inline F4 operator-(F4 a) { return {_mm_xor_ps(a.v, _mm_set1_ps(-0.0f))}; }  // exact, as -x
inline M4 operator&(M4 a, M4 b) { return {_mm_and_ps(a.m, b.m)}; }
inline M4 operator|(M4 a, M4 b) { return {_mm_or_ps(a.m, b.m)}; }
inline M4 andnot4(M4 a, M4 b) { return {_mm_andnot_ps(a.m, b.m)}; }  // b and not a
inline F4 select4(M4 m, F4 a, F4 b) { return {_mm_or_ps(_mm_and_ps(m.m, a.v), _mm_andnot_ps(m.m, b.v))}; }
inline bool any4(M4 m) { return _mm_movemask_ps(m.m) != 0; }
inline bool all4(M4 m) { return _mm_movemask_ps(m.m) == 15; }
inline unsigned bits4(M4 m) { return static_cast<unsigned>(_mm_movemask_ps(m.m)); }  // bit i: lane i
// Rows p[0..3] of four floats each become columns: out[j] holds p[0][j], ..., p[3][j].
inline void transpose4(const float* const p[4], F4 out[4]) {
  __m128 r0 = _mm_load_ps(p[0]), r1 = _mm_load_ps(p[1]), r2 = _mm_load_ps(p[2]), r3 = _mm_load_ps(p[3]);
  _MM_TRANSPOSE4_PS(r0, r1, r2, r3);
  out[0].v = r0, out[1].v = r1, out[2].v = r2, out[3].v = r3;
}
// The inverse: column j of `in` is written to p[0][j], ..., p[3][j].
inline void untranspose4(const F4 in[4], float* const p[4]) {
  __m128 r0 = in[0].v, r1 = in[1].v, r2 = in[2].v, r3 = in[3].v;
  _MM_TRANSPOSE4_PS(r0, r1, r2, r3);
  _mm_store_ps(p[0], r0), _mm_store_ps(p[1], r1), _mm_store_ps(p[2], r2), _mm_store_ps(p[3], r3);
}

#else

struct F4 {
  float v[4];
};
struct M4 {
  bool m[4];
};

#define PECLET_F4_MAP(expr) \
  F4 r;                     \
  for (int i = 0; i < 4; ++i) r.v[i] = (expr); \
  return r
#define PECLET_M4_MAP(expr) \
  M4 r;                     \
  for (int i = 0; i < 4; ++i) r.m[i] = (expr); \
  return r

inline F4 load4(const float* p) { PECLET_F4_MAP(p[i]); }
inline void store4(float* p, F4 a) { std::memcpy(p, a.v, sizeof a.v); }
inline F4 splat4(float x) { PECLET_F4_MAP(x); }
inline F4 operator+(F4 a, F4 b) { PECLET_F4_MAP(a.v[i] + b.v[i]); }
inline F4 operator-(F4 a, F4 b) { PECLET_F4_MAP(a.v[i] - b.v[i]); }
inline F4 operator*(F4 a, F4 b) { PECLET_F4_MAP(a.v[i] * b.v[i]); }
inline F4 operator/(F4 a, F4 b) { PECLET_F4_MAP(a.v[i] / b.v[i]); }
inline F4 sqrt4(F4 a) { PECLET_F4_MAP(__builtin_sqrtf(a.v[i])); }
inline F4 max4(F4 a, F4 b) { PECLET_F4_MAP(a.v[i] > b.v[i] ? a.v[i] : b.v[i]); }
inline F4 abs4(F4 a) { PECLET_F4_MAP(__builtin_fabsf(a.v[i])); }
inline M4 operator>(F4 a, F4 b) { PECLET_M4_MAP(a.v[i] > b.v[i]); }
inline M4 operator<(F4 a, F4 b) { PECLET_M4_MAP(a.v[i] < b.v[i]); }
inline M4 operator>=(F4 a, F4 b) { PECLET_M4_MAP(a.v[i] >= b.v[i]); }
inline M4 operator<=(F4 a, F4 b) { PECLET_M4_MAP(a.v[i] <= b.v[i]); }
inline F4 operator-(F4 a) { PECLET_F4_MAP(-a.v[i]); }
inline M4 operator&(M4 a, M4 b) { PECLET_M4_MAP(a.m[i] && b.m[i]); }
inline M4 operator|(M4 a, M4 b) { PECLET_M4_MAP(a.m[i] || b.m[i]); }
inline M4 andnot4(M4 a, M4 b) { PECLET_M4_MAP(!a.m[i] && b.m[i]); }
inline F4 select4(M4 m, F4 a, F4 b) { PECLET_F4_MAP(m.m[i] ? a.v[i] : b.v[i]); }
inline bool any4(M4 m) { return m.m[0] || m.m[1] || m.m[2] || m.m[3]; }
inline bool all4(M4 m) { return m.m[0] && m.m[1] && m.m[2] && m.m[3]; }
inline unsigned bits4(M4 m) { return unsigned{m.m[0]} | unsigned{m.m[1]} << 1 | unsigned{m.m[2]} << 2 | unsigned{m.m[3]} << 3; }
inline void transpose4(const float* const p[4], F4 out[4]) {
  for (int j = 0; j < 4; ++j)
    for (int i = 0; i < 4; ++i) out[j].v[i] = p[i][j];
}
inline void untranspose4(const F4 in[4], float* const p[4]) {
  for (int j = 0; j < 4; ++j)
    for (int i = 0; i < 4; ++i) p[i][j] = in[j].v[i];
}

#undef PECLET_F4_MAP
#undef PECLET_M4_MAP

#endif

inline F4& operator+=(F4& a, F4 b) { return a = a + b; }
inline F4& operator-=(F4& a, F4 b) { return a = a - b; }

// Three lane values: the x, y and z components of four (V4) or eight (V8) vectors.
template <class F>
struct Lanes3 {
  F x, y, z;
};
template <class F>
inline Lanes3<F> operator+(Lanes3<F> a, Lanes3<F> b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
template <class F>
inline Lanes3<F> operator-(Lanes3<F> a, Lanes3<F> b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
template <class F>
inline Lanes3<F> operator*(F s, Lanes3<F> a) { return {s * a.x, s * a.y, s * a.z}; }
template <class F>
inline Lanes3<F>& operator+=(Lanes3<F>& a, Lanes3<F> b) { return a = a + b; }
template <class F>
inline Lanes3<F>& operator-=(Lanes3<F>& a, Lanes3<F> b) { return a = a - b; }
template <class F>
inline F dot(Lanes3<F> a, Lanes3<F> b) { return (a.x * b.x + a.y * b.y) + a.z * b.z; }
template <class F>
inline Lanes3<F> cross(Lanes3<F> a, Lanes3<F> b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
using V4 = Lanes3<F4>;
inline V4 select4(M4 m, V4 a, V4 b) { return {select4(m, a.x, b.x), select4(m, a.y, b.y), select4(m, a.z, b.z)}; }

// Eight float lanes: a whole row block (dem/simulation.h, kLanes = 8) in one value, so a
// kernel solves a block in one pass instead of two four-lane calls (the velocity sweeps
// got 7-9 % faster). With AVX it is one 256-bit register; with SSE2, two F4 halves (the
// low one lanes 0-3), which need twice the registers: a block's gathered grains alone are
// 32 of SSE2's 16, and the spills are most of what AVX saves (velocity pass -13 %).
//
// Both forms: load8/store8 take 16-byte aligned pointers; andnot8(a, b) is b and not a;
// comparisons are false on NaN; transpose8 makes rows p[0..7] of eight floats (16-byte
// aligned) into columns, out[j] holding p[0][j], ..., p[7][j], and untranspose8 writes
// column j of `in` back to p[0][j], ..., p[7][j]; transpose8x4 and untranspose8x4 do the
// same for rows of four floats. kLaneInstructions names the form built.
#if defined(__AVX2__)
inline constexpr const char* kLaneInstructions = "avx2";
struct F8 {
  __m256 v;
};
struct M8 {
  __m256 m;
};
inline F8 load8(const float* p) { return {_mm256_loadu_ps(p)}; }
inline void store8(float* p, F8 a) { _mm256_storeu_ps(p, a.v); }
inline F8 splat8(float x) { return {_mm256_set1_ps(x)}; }
inline F8 operator+(F8 a, F8 b) { return {_mm256_add_ps(a.v, b.v)}; }
inline F8 operator-(F8 a, F8 b) { return {_mm256_sub_ps(a.v, b.v)}; }
inline F8 operator*(F8 a, F8 b) { return {_mm256_mul_ps(a.v, b.v)}; }
inline F8 operator/(F8 a, F8 b) { return {_mm256_div_ps(a.v, b.v)}; }
inline F8 sqrt8(F8 a) { return {_mm256_sqrt_ps(a.v)}; }
inline F8 max8(F8 a, F8 b) { return {_mm256_max_ps(a.v, b.v)}; }
inline F8 abs8(F8 a) { return {_mm256_andnot_ps(_mm256_set1_ps(-0.0f), a.v)}; }
inline M8 operator>(F8 a, F8 b) { return {_mm256_cmp_ps(a.v, b.v, _CMP_GT_OS)}; }
inline M8 operator<(F8 a, F8 b) { return {_mm256_cmp_ps(a.v, b.v, _CMP_LT_OS)}; }
inline M8 operator>=(F8 a, F8 b) { return {_mm256_cmp_ps(a.v, b.v, _CMP_GE_OS)}; }
inline M8 operator<=(F8 a, F8 b) { return {_mm256_cmp_ps(a.v, b.v, _CMP_LE_OS)}; }
inline F8 operator-(F8 a) { return {_mm256_xor_ps(a.v, _mm256_set1_ps(-0.0f))}; }
inline M8 andnot8(M8 a, M8 b) { return {_mm256_andnot_ps(a.m, b.m)}; }
inline M8 operator&(M8 a, M8 b) { return {_mm256_and_ps(a.m, b.m)}; }
inline M8 operator|(M8 a, M8 b) { return {_mm256_or_ps(a.m, b.m)}; }
inline F8 select8(M8 m, F8 a, F8 b) { return {_mm256_blendv_ps(b.v, a.v, m.m)}; }
inline bool any8(M8 m) { return _mm256_movemask_ps(m.m) != 0; }
inline bool all8(M8 m) { return _mm256_movemask_ps(m.m) == 255; }
inline unsigned bits8(M8 m) { return static_cast<unsigned>(_mm256_movemask_ps(m.m)); }  // bit i: lane i
// Within each 128-bit half, a 4x4 transpose.
inline void transpose_halves(__m256& r0, __m256& r1, __m256& r2, __m256& r3) {
  const __m256 t0 = _mm256_unpacklo_ps(r0, r1), t1 = _mm256_unpackhi_ps(r0, r1);
  const __m256 t2 = _mm256_unpacklo_ps(r2, r3), t3 = _mm256_unpackhi_ps(r2, r3);
  r0 = _mm256_shuffle_ps(t0, t2, 0x44), r1 = _mm256_shuffle_ps(t0, t2, 0xEE);
  r2 = _mm256_shuffle_ps(t1, t3, 0x44), r3 = _mm256_shuffle_ps(t1, t3, 0xEE);
}
PECLET_FORCE_INLINE void transpose8(const float* const p[8], F8 out[8]) {
  for (int c = 0; c < 8; c += 4) {
    __m256 r[4];
    for (int k = 0; k < 4; ++k) r[k] = _mm256_insertf128_ps(_mm256_castps128_ps256(_mm_load_ps(p[k] + c)), _mm_load_ps(p[k + 4] + c), 1);
    transpose_halves(r[0], r[1], r[2], r[3]);
    for (int k = 0; k < 4; ++k) out[c + k].v = r[k];
  }
}
PECLET_FORCE_INLINE void untranspose8(const F8 in[8], float* const p[8]) {
  for (int c = 0; c < 8; c += 4) {
    __m256 r[4] = {in[c].v, in[c + 1].v, in[c + 2].v, in[c + 3].v};
    transpose_halves(r[0], r[1], r[2], r[3]);
    for (int k = 0; k < 4; ++k) {
      _mm_store_ps(p[k] + c, _mm256_castps256_ps128(r[k]));
      _mm_store_ps(p[k + 4] + c, _mm256_extractf128_ps(r[k], 1));
    }
  }
}
PECLET_FORCE_INLINE void transpose8x4(const float* const p[8], F8 out[4]) {
  __m256 r[4];
  for (int k = 0; k < 4; ++k) r[k] = _mm256_insertf128_ps(_mm256_castps128_ps256(_mm_load_ps(p[k])), _mm_load_ps(p[k + 4]), 1);
  transpose_halves(r[0], r[1], r[2], r[3]);
  for (int k = 0; k < 4; ++k) out[k].v = r[k];
}
PECLET_FORCE_INLINE void untranspose8x4(const F8 in[4], float* const p[8]) {
  __m256 r[4] = {in[0].v, in[1].v, in[2].v, in[3].v};
  transpose_halves(r[0], r[1], r[2], r[3]);
  for (int k = 0; k < 4; ++k) {
    _mm_store_ps(p[k], _mm256_castps256_ps128(r[k]));
    _mm_store_ps(p[k + 4], _mm256_extractf128_ps(r[k], 1));
  }
}

#else
#ifdef PECLET_SIMD_SSE2
inline constexpr const char* kLaneInstructions = "sse2";
#else
inline constexpr const char* kLaneInstructions = "portable";
#endif
struct F8 {
  F4 lo, hi;
};
struct M8 {
  M4 lo, hi;
};

inline F8 load8(const float* p) { return {load4(p), load4(p + 4)}; }
inline void store8(float* p, F8 a) { store4(p, a.lo), store4(p + 4, a.hi); }
inline F8 splat8(float x) { return {splat4(x), splat4(x)}; }
inline F8 operator+(F8 a, F8 b) { return {a.lo + b.lo, a.hi + b.hi}; }
inline F8 operator-(F8 a, F8 b) { return {a.lo - b.lo, a.hi - b.hi}; }
inline F8 operator*(F8 a, F8 b) { return {a.lo * b.lo, a.hi * b.hi}; }
inline F8 operator/(F8 a, F8 b) { return {a.lo / b.lo, a.hi / b.hi}; }
inline F8 sqrt8(F8 a) { return {sqrt4(a.lo), sqrt4(a.hi)}; }
inline F8 max8(F8 a, F8 b) { return {max4(a.lo, b.lo), max4(a.hi, b.hi)}; }
inline F8 abs8(F8 a) { return {abs4(a.lo), abs4(a.hi)}; }
inline M8 operator>(F8 a, F8 b) { return {a.lo > b.lo, a.hi > b.hi}; }
inline M8 operator<(F8 a, F8 b) { return {a.lo < b.lo, a.hi < b.hi}; }
inline M8 operator>=(F8 a, F8 b) { return {a.lo >= b.lo, a.hi >= b.hi}; }
inline M8 operator<=(F8 a, F8 b) { return {a.lo <= b.lo, a.hi <= b.hi}; }
inline F8 operator-(F8 a) { return {-a.lo, -a.hi}; }
inline M8 andnot8(M8 a, M8 b) { return {andnot4(a.lo, b.lo), andnot4(a.hi, b.hi)}; }
inline M8 operator&(M8 a, M8 b) { return {a.lo & b.lo, a.hi & b.hi}; }
inline M8 operator|(M8 a, M8 b) { return {a.lo | b.lo, a.hi | b.hi}; }
inline F8 select8(M8 m, F8 a, F8 b) { return {select4(m.lo, a.lo, b.lo), select4(m.hi, a.hi, b.hi)}; }
inline bool any8(M8 m) { return any4(m.lo) || any4(m.hi); }
inline bool all8(M8 m) { return all4(m.lo) && all4(m.hi); }
inline unsigned bits8(M8 m) { return bits4(m.lo) | bits4(m.hi) << 4; }
PECLET_FORCE_INLINE void transpose8(const float* const p[8], F8 out[8]) {
  F4 t[4];
  for (int half = 0; half < 2; ++half)
    for (int c = 0; c < 8; c += 4) {
      const float* const q[4] = {p[4 * half] + c, p[4 * half + 1] + c, p[4 * half + 2] + c, p[4 * half + 3] + c};
      transpose4(q, t);
      for (int j = 0; j < 4; ++j) (half == 0 ? out[c + j].lo : out[c + j].hi) = t[j];
    }
}
PECLET_FORCE_INLINE void untranspose8(const F8 in[8], float* const p[8]) {
  F4 t[4];
  for (int half = 0; half < 2; ++half)
    for (int c = 0; c < 8; c += 4) {
      float* const q[4] = {p[4 * half] + c, p[4 * half + 1] + c, p[4 * half + 2] + c, p[4 * half + 3] + c};
      for (int j = 0; j < 4; ++j) t[j] = half == 0 ? in[c + j].lo : in[c + j].hi;
      untranspose4(t, q);
    }
}
PECLET_FORCE_INLINE void transpose8x4(const float* const p[8], F8 out[4]) {
  F4 lo[4], hi[4];
  transpose4(p, lo), transpose4(p + 4, hi);
  for (int k = 0; k < 4; ++k) out[k] = {lo[k], hi[k]};
}
PECLET_FORCE_INLINE void untranspose8x4(const F8 in[4], float* const p[8]) {
  const F4 lo[4] = {in[0].lo, in[1].lo, in[2].lo, in[3].lo}, hi[4] = {in[0].hi, in[1].hi, in[2].hi, in[3].hi};
  untranspose4(lo, p), untranspose4(hi, p + 4);
}

#endif

inline F8& operator+=(F8& a, F8 b) { return a = a + b; }
inline F8& operator-=(F8& a, F8 b) { return a = a - b; }

using V8 = Lanes3<F8>;
inline V8 select8(M8 m, V8 a, V8 b) { return {select8(m, a.x, b.x), select8(m, a.y, b.y), select8(m, a.z, b.z)}; }

// The vocabulary by lane type, for kernels written once for four lanes and eight:
// Lanes<F4> and Lanes<F8> name the same operations (gather/scatter: rows of four floats).
template <class F>
struct Lanes;
template <>
struct Lanes<F4> {
  using M = M4;
  static constexpr int kWidth = 4;
  static F4 load(const float* p) { return load4(p); }
  static void store(float* p, F4 a) { store4(p, a); }
  static F4 splat(float x) { return splat4(x); }
  static F4 abs(F4 a) { return abs4(a); }
  static F4 root(F4 a) { return sqrt4(a); }
  static F4 max(F4 a, F4 b) { return max4(a, b); }
  static F4 select(M m, F4 a, F4 b) { return select4(m, a, b); }
  static V4 select(M m, V4 a, V4 b) { return select4(m, a, b); }
  static M andnot(M a, M b) { return andnot4(a, b); }
  static bool any(M m) { return any4(m); }
  static bool all(M m) { return all4(m); }
  static void gather(const float* const p[4], F4 out[4]) { transpose4(p, out); }
  static void scatter(const F4 in[4], float* const p[4]) { untranspose4(in, p); }
};
template <>
struct Lanes<F8> {
  using M = M8;
  static constexpr int kWidth = 8;
  static F8 load(const float* p) { return load8(p); }
  static void store(float* p, F8 a) { store8(p, a); }
  static F8 splat(float x) { return splat8(x); }
  static F8 abs(F8 a) { return abs8(a); }
  static F8 root(F8 a) { return sqrt8(a); }
  static F8 max(F8 a, F8 b) { return max8(a, b); }
  static F8 select(M m, F8 a, F8 b) { return select8(m, a, b); }
  static V8 select(M m, V8 a, V8 b) { return select8(m, a, b); }
  static M andnot(M a, M b) { return andnot8(a, b); }
  static bool any(M m) { return any8(m); }
  static bool all(M m) { return all8(m); }
  static void gather(const float* const p[8], F8 out[4]) { transpose8x4(p, out); }
  static void scatter(const F8 in[4], float* const p[8]) { untranspose8x4(in, p); }
};

}  // namespace peclet
