// SPDX-License-Identifier: MIT
// Exact distance to a CSG solid's boundary: faces, their curves and corners (see
// closest_point.h for the argument). Double precision throughout.
#include "peclet/geom/closest_point.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace peclet::geom {

namespace {

struct D3 {
  double x = 0.0, y = 0.0, z = 0.0;
};
D3 operator+(D3 a, D3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
D3 operator-(D3 a, D3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
D3 operator*(double s, D3 a) { return {s * a.x, s * a.y, s * a.z}; }
double dot(D3 a, D3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
D3 cross(D3 a, D3 b) { return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x}; }
double norm(D3 a) { return std::sqrt(dot(a, a)); }
double clamp(double v, double lo, double hi) { return std::min(std::max(v, lo), hi); }
D3 widen(Vec3 v) { return {v.x, v.y, v.z}; }
Vec3 narrow(D3 v) { return {static_cast<float>(v.x), static_cast<float>(v.y), static_cast<float>(v.z)}; }
double component(D3 v, int k) { return k == 0 ? v.x : (k == 1 ? v.y : v.z); }
D3 unit_axis(int k) { return {k == 0 ? 1.0 : 0.0, k == 1 ? 1.0 : 0.0, k == 2 ? 1.0 : 0.0}; }

// A unit vector perpendicular to the unit vector a, chosen the same way every time: the
// direction of an azimuth that a point on an axis of revolution does not define.
D3 perpendicular(D3 a) {
  const D3 b = std::fabs(a.x) < 0.9 ? cross(a, D3{1.0, 0.0, 0.0}) : cross(a, D3{0.0, 1.0, 0.0});
  return (1.0 / norm(b)) * b;
}

struct M3 {
  double m[3][3] = {};
};
// s (u v^T + v u^T) / 2 added to h
void add_sym(M3& h, double s, D3 u, D3 v) {
  const double a[3] = {u.x, u.y, u.z}, b[3] = {v.x, v.y, v.z};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) h.m[i][j] += 0.5 * s * (a[i] * b[j] + b[i] * a[j]);
}

// A leaf's frame in double: x_world = R (s x_local) + t.
struct Frame {
  double r[3][3];
  D3 t;
  double s;
  explicit Frame(const Transform& tf) : t(widen(tf.t)), s(tf.scale) {
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) r[i][j] = tf.rot.m[i][j];
  }
  D3 rotate(D3 v) const {
    return {r[0][0] * v.x + r[0][1] * v.y + r[0][2] * v.z, r[1][0] * v.x + r[1][1] * v.y + r[1][2] * v.z,
            r[2][0] * v.x + r[2][1] * v.y + r[2][2] * v.z};
  }
  D3 point(D3 l) const { return rotate(s * l) + t; }
  D3 to_local(D3 w) const {
    const D3 v = w - t;
    return (1.0 / s) * D3{r[0][0] * v.x + r[1][0] * v.y + r[2][0] * v.z, r[0][1] * v.x + r[1][1] * v.y + r[2][1] * v.z,
                          r[0][2] * v.x + r[1][2] * v.y + r[2][2] * v.z};
  }
};

// The smooth surface a face lies on, as the zero set of e(x):
//   plane:    e = a . (x - c)                                      (a unit normal)
//   sphere:   e = |x - c| - k0
//   revolved about the axis through c along a, with y = a . (x - c) and rho the distance
//   from the axis, its meridian a line or a circle in the (rho, y) half plane:
//     line:   e = k0 rho + k1 y - k2                               (k0^2 + k1^2 = 1)
//     circle: e = |(rho - k0, y - k1)| - k2
enum SurfaceType : std::uint8_t { kPlaneSurface, kSphereSurface, kLineMeridian, kCircleMeridian };

struct Surface {
  SurfaceType type = kPlaneSurface;
  D3 c, a;
  double k0 = 0.0, k1 = 0.0, k2 = 0.0;
};

// e, its gradient and Hessian at x; false where they are not defined (on an axis).
bool surface_eval(const Surface& f, D3 x, double* e, D3* g, M3* h) {
  *h = M3{};
  const D3 v = x - f.c;
  switch (f.type) {
    case kPlaneSurface:
      *e = dot(f.a, v);
      *g = f.a;
      return true;
    case kSphereSurface: {
      const double l = norm(v);
      if (!(l > 0.0)) return false;
      *e = l - f.k0;
      *g = (1.0 / l) * v;
      const double inv = 1.0 / l;
      for (int i = 0; i < 3; ++i) h->m[i][i] = inv;
      add_sym(*h, -2.0 * inv, *g, *g);
      return true;
    }
    case kLineMeridian:
    case kCircleMeridian: {
      const double y = dot(f.a, v);
      const D3 w = v - y * f.a;
      const double rho = norm(w);
      if (!(rho > 0.0)) return false;
      const D3 u = (1.0 / rho) * w;
      double e_rho, e_y;
      if (f.type == kLineMeridian) {
        *e = f.k0 * rho + f.k1 * y - f.k2;
        e_rho = f.k0;
        e_y = f.k1;
      } else {
        const double dr = rho - f.k0, dy = y - f.k1;
        const double l = std::sqrt(dr * dr + dy * dy);
        if (!(l > 0.0)) return false;
        *e = l - f.k2;
        e_rho = dr / l;
        e_y = dy / l;
        const double l3 = l * l * l;
        add_sym(*h, 2.0 * dy * dy / l3, u, u);
        add_sym(*h, -2.0 * dr * dy / l3, u, f.a);
        add_sym(*h, 2.0 * dr * dr / l3, f.a, f.a);
      }
      *g = e_rho * u + e_y * f.a;
      // e_rho times the Hessian of rho: (I - a a^T - u u^T) / rho
      const double s = e_rho / rho;
      for (int i = 0; i < 3; ++i) h->m[i][i] += s;
      add_sym(*h, -2.0 * s, f.a, f.a);
      add_sym(*h, -2.0 * s, u, u);
      return true;
    }
  }
  return false;
}

// A face of a leaf, in the leaf's frame while it is listed: its surface and the nearest
// point of the face (the bounded piece of the surface) to the query point.
struct LocalFace {
  Surface surface;
  D3 nearest;
};

// A face in the world, within reach of the query point.
struct Face {
  Surface surface;
  D3 nearest;
  double distance;
  std::int32_t leaf;
};

struct Candidate {
  double distance;
  D3 point;
};

}  // namespace

struct ExactWork {
  std::vector<LocalFace> local;
  std::vector<Face> faces;
  std::vector<Candidate> candidates;
  std::vector<D3> pair_points;          // up to two per pair of faces, for seeding corners
  std::vector<std::int32_t> pair_count;  // per pair (i, j), i < j: row i * faces + j
};

ExactScratch::ExactScratch() = default;
ExactScratch::~ExactScratch() = default;
ExactScratch::ExactScratch(ExactScratch&&) noexcept = default;
ExactScratch& ExactScratch::operator=(ExactScratch&&) noexcept = default;

namespace {

// -- faces of the primitives, in their canonical frames ---------------------------------------

// (rho, y) of q about the axis through c along a, and the azimuth's unit vector.
struct Meridian {
  double rho, y;
  D3 dir;
};
Meridian meridian(D3 q, D3 c, D3 a) {
  const D3 v = q - c;
  const double y = dot(v, a);
  const D3 w = v - y * a;
  const double rho = norm(w);
  return {rho, y, rho > 0.0 ? (1.0 / rho) * w : perpendicular(a)};
}

void plane_face(std::vector<LocalFace>& out, D3 q, D3 c, D3 n) {
  out.push_back({{kPlaneSurface, c, n}, q - dot(q - c, n) * n});
}

// The rectangle c + s u + t v, |s| <= hu, |t| <= hv, normal n.
void rect_face(std::vector<LocalFace>& out, D3 q, D3 c, D3 n, D3 u, double hu, D3 v, double hv) {
  const D3 d = q - c;
  out.push_back({{kPlaneSurface, c, n}, c + clamp(dot(d, u), -hu, hu) * u + clamp(dot(d, v), -hv, hv) * v});
}

// The disc or annulus ri <= rho <= ro in the plane through c normal to a.
void disc_face(std::vector<LocalFace>& out, D3 q, D3 c, D3 a, double ri, double ro) {
  const Meridian m = meridian(q, c, a);
  out.push_back({{kPlaneSurface, c, a}, c + clamp(m.rho, ri, ro) * m.dir});
}

// The band swept about the axis (c, a) by the meridian segment (r0, y0)-(r1, y1).
void band_face(std::vector<LocalFace>& out, D3 q, D3 c, D3 a, double r0, double y0, double r1, double y1) {
  const Meridian m = meridian(q, c, a);
  const double ex = r1 - r0, ey = y1 - y0;
  const double ee = ex * ex + ey * ey;
  const double t = clamp(((m.rho - r0) * ex + (m.y - y0) * ey) / ee, 0.0, 1.0);
  const double l = std::sqrt(ee);
  Surface s{kLineMeridian, c, a, ey / l, -ex / l, 0.0};
  s.k2 = s.k0 * r0 + s.k1 * y0;
  out.push_back({s, c + (y0 + t * ey) * a + (r0 + t * ex) * m.dir});
}

// The part of the sphere (c, r) whose outward directions d have sign[k] * d_k >= 0 for
// every k with sign[k] != 0 (all zero: the whole sphere).
void sphere_face(std::vector<LocalFace>& out, D3 q, D3 c, double r, const int sign[3]) {
  const D3 v = q - c;
  double d[3] = {v.x, v.y, v.z};
  int best = -1;
  for (int k = 0; k < 3; ++k) {
    if (sign[k] == 0) continue;
    if (best < 0 || sign[k] * d[k] > sign[best] * d[best]) best = k;
    d[k] = sign[k] * std::max(sign[k] * d[k], 0.0);
  }
  D3 dir{d[0], d[1], d[2]};
  double l = norm(dir);
  if (!(l > 0.0)) {  // pointing away from the whole piece: its nearest point is a corner of it
    dir = best >= 0 ? static_cast<double>(sign[best]) * unit_axis(best) : D3{0.0, 1.0, 0.0};
    l = 1.0;
  }
  out.push_back({{kSphereSurface, c, {}, r}, c + (r / l) * dir});
}

// The quarter cylinder of radius r about the segment along axis k through c, |y| <= h,
// on the side where sign_i * (x_i - c_i) >= 0 and sign_j * (x_j - c_j) >= 0.
void quarter_face(std::vector<LocalFace>& out, D3 q, D3 c, int k, double h, double r, int i, int si, int j,
                  int sj) {
  const D3 a = unit_axis(k);
  const D3 v = q - c;
  const double wi = si * std::max(si * component(v, i), 0.0), wj = sj * std::max(sj * component(v, j), 0.0);
  D3 dir = wi * unit_axis(i) + wj * unit_axis(j);
  double l = norm(dir);
  if (!(l > 0.0)) {
    dir = si * component(v, i) >= sj * component(v, j) ? static_cast<double>(si) * unit_axis(i)
                                                        : static_cast<double>(sj) * unit_axis(j);
    l = 1.0;
  }
  out.push_back({{kLineMeridian, c, a, 1.0, 0.0, r}, c + clamp(component(v, k), -h, h) * a + (r / l) * dir});
}

void box_faces(std::vector<LocalFace>& out, D3 q, D3 h) {
  const double e[3] = {h.x, h.y, h.z};
  for (int k = 0; k < 3; ++k) {
    const int i = (k + 1) % 3, j = (k + 2) % 3;
    for (int s = -1; s <= 1; s += 2) {
      const D3 n = static_cast<double>(s) * unit_axis(k);
      rect_face(out, q, e[k] * n, n, unit_axis(i), e[i], unit_axis(j), e[j]);
    }
  }
}

void rounded_box_faces(std::vector<LocalFace>& out, D3 q, D3 h, double rr) {
  const D3 inner{h.x - rr, h.y - rr, h.z - rr};
  const double e[3] = {inner.x, inner.y, inner.z}, full[3] = {h.x, h.y, h.z};
  for (int k = 0; k < 3; ++k) {
    const int i = (k + 1) % 3, j = (k + 2) % 3;
    for (int s = -1; s <= 1; s += 2) {
      const D3 n = static_cast<double>(s) * unit_axis(k);
      rect_face(out, q, full[k] * n, n, unit_axis(i), e[i], unit_axis(j), e[j]);
    }
  }
  if (!(rr > 0.0)) return;  // a box: its edges and corners are where its rectangles meet
  for (int k = 0; k < 3; ++k) {
    const int i = (k + 1) % 3, j = (k + 2) % 3;
    for (int si = -1; si <= 1; si += 2)
      for (int sj = -1; sj <= 1; sj += 2)
        quarter_face(out, q, si * e[i] * unit_axis(i) + sj * e[j] * unit_axis(j), k, e[k], rr, i, si, j, sj);
  }
  for (int c = 0; c < 8; ++c) {
    const int sign[3] = {(c & 1) ? 1 : -1, (c & 2) ? 1 : -1, (c & 4) ? 1 : -1};
    sphere_face(out, q, {sign[0] * e[0], sign[1] * e[1], sign[2] * e[2]}, rr, sign);
  }
}

// The annulus ri <= rho <= ro, |axial| <= hh about axis k (ri = 0: a solid cylinder).
void annulus_faces(std::vector<LocalFace>& out, D3 q, int k, double ri, double ro, double hh) {
  const D3 a = unit_axis(k);
  band_face(out, q, {}, a, ro, -hh, ro, hh);
  if (ri > 0.0) band_face(out, q, {}, a, ri, -hh, ri, hh);
  disc_face(out, q, hh * a, a, ri, ro);
  disc_face(out, q, -hh * a, a, ri, ro);
}

void torus_faces(std::vector<LocalFace>& out, D3 q, double R, double r) {
  const D3 a{0.0, 1.0, 0.0};
  const Meridian m = meridian(q, {}, a);
  const double dr = m.rho - R, dy = m.y;
  const double l = std::sqrt(dr * dr + dy * dy);
  const Surface s{kCircleMeridian, {}, a, R, 0.0, r};
  const double rho = l > 0.0 ? R + r * dr / l : R + r, y = l > 0.0 ? r * dy / l : 0.0;
  if (rho >= 0.0) out.push_back({s, y * a + rho * m.dir});
  if (r > R) {  // a spindle: the arc ends in a cusp on the axis at each end
    const double cusp = std::sqrt(r * r - R * R);
    out.push_back({s, cusp * a});
    out.push_back({s, -cusp * a});
  }
}

// The faces of leaf `kind` with parameters k, and each face's nearest point to q (local).
void leaf_faces(std::vector<LocalFace>& out, std::int32_t kind, const float* k, D3 q) {
  static const int kWhole[3] = {0, 0, 0};
  switch (kind) {
    case kSphere: sphere_face(out, q, {}, k[0], kWhole); return;
    case kBox: box_faces(out, q, {k[0], k[1], k[2]}); return;
    case kRoundedBox: rounded_box_faces(out, q, {k[0], k[1], k[2]}, k[3]); return;
    case kCapsule: {
      const double r = k[0], hl = k[1];
      const int up[3] = {0, 1, 0}, down[3] = {0, -1, 0};
      if (hl > 0.0) band_face(out, q, {}, {0.0, 1.0, 0.0}, r, -hl, r, hl);
      sphere_face(out, q, {0.0, hl, 0.0}, r, hl > 0.0 ? up : kWhole);
      if (hl > 0.0) sphere_face(out, q, {0.0, -hl, 0.0}, r, down);
      return;
    }
    case kTorus: torus_faces(out, q, k[0], k[1]); return;
    case kCone: {
      const double rb = k[0], rt = k[1], hh = k[2];
      const D3 a{0.0, 1.0, 0.0};
      band_face(out, q, {}, a, rb, -hh, rt, hh);
      if (rb > 0.0) disc_face(out, q, -hh * a, a, 0.0, rb);
      if (rt > 0.0) disc_face(out, q, hh * a, a, 0.0, rt);
      return;
    }
    case kCylinder: annulus_faces(out, q, 1, 0.0, k[0], k[1]); return;
    case kHollowCylinder: annulus_faces(out, q, 1, k[0] - k[2], k[0], 0.5 * k[1]); return;
    case kHollowCylinderShell: annulus_faces(out, q, 2, k[1], k[0], 0.5 * k[2]); return;
    case kHalfSpace: {
      const D3 n{k[0], k[1], k[2]};
      const D3 u = (1.0 / norm(n)) * n;
      plane_face(out, q, static_cast<double>(k[3]) * u, u);
      return;
    }
    default: return;  // refines() keeps programs with other leaves away
  }
}

Surface to_world(const Surface& s, const Frame& f) {
  Surface w = s;
  w.c = f.point(s.c);
  w.a = f.rotate(s.a);
  switch (s.type) {
    case kPlaneSurface: break;
    case kSphereSurface: w.k0 = f.s * s.k0; break;
    case kLineMeridian: w.k2 = f.s * s.k2; break;
    case kCircleMeridian:
      w.k0 = f.s * s.k0;
      w.k1 = f.s * s.k1;
      w.k2 = f.s * s.k2;
      break;
  }
  return w;
}

// -- Newton's method on curves and corners ----------------------------------------------------

// Solves a x = b for n <= 5 by Gaussian elimination with partial pivoting; false if a
// pivot vanishes against the matrix's scale.
bool solve(double a[5][5], double b[5], int n) {
  double scale = 0.0;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) scale = std::max(scale, std::fabs(a[i][j]));
  if (!(scale > 0.0)) return false;
  for (int c = 0; c < n; ++c) {
    int p = c;
    for (int r = c + 1; r < n; ++r)
      if (std::fabs(a[r][c]) > std::fabs(a[p][c])) p = r;
    if (!(std::fabs(a[p][c]) > 1e-12 * scale)) return false;
    if (p != c) {
      for (int j = 0; j < n; ++j) std::swap(a[p][j], a[c][j]);
      std::swap(b[p], b[c]);
    }
    for (int r = c + 1; r < n; ++r) {
      const double m = a[r][c] / a[c][c];
      for (int j = c; j < n; ++j) a[r][j] -= m * a[c][j];
      b[r] -= m * b[c];
    }
  }
  for (int c = n - 1; c >= 0; --c) {
    double v = b[c];
    for (int j = c + 1; j < n; ++j) v -= a[c][j] * b[j];
    b[c] = v / a[c][c];
  }
  return true;
}

constexpr int kNewtonIterations = 40;

// Scales a step to at most `cap` long.
D3 capped(D3 step, double cap) {
  const double l = norm(step);
  return l > cap ? (cap / l) * step : step;
}

// t^T h t
double quadratic(const M3& h, D3 t) {
  const double v[3] = {t.x, t.y, t.z};
  double q = 0.0;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) q += v[i] * h.m[i][j] * v[j];
  return q;
}


// Moves x onto the curve where surfaces A and B meet by minimum-norm Gauss-Newton steps
// (each solves the two linearised equations with the shortest step); false if the
// surfaces are tangent on the way or it does not converge.
bool onto_curve(const Surface& A, const Surface& B, D3& x, double tol) {
  for (int it = 0; it < kNewtonIterations; ++it) {
    double ea, eb;
    D3 ga, gb;
    M3 h;
    if (!surface_eval(A, x, &ea, &ga, &h) || !surface_eval(B, x, &eb, &gb, &h)) return false;
    if (std::fabs(ea) <= tol && std::fabs(eb) <= tol) return true;
    const double aa = dot(ga, ga), ab = dot(ga, gb), bb = dot(gb, gb);
    const double det = aa * bb - ab * ab;
    if (!(det > 1e-12 * aa * bb)) return false;  // the surfaces are tangent here
    // no step longer than both residuals together: the equations are distances (or
    // nearly), so a longer one means the linearisation is far off
    const D3 step = (-(bb * ea - ab * eb) / det) * ga + (-(aa * eb - ab * ea) / det) * gb;
    x = x + capped(step, 4.0 * (std::fabs(ea) + std::fabs(eb)) + tol);
  }
  return false;
}

// A local minimum of |x - p| on the curve where surfaces A and B meet, from `seed`: onto
// the curve, then along it by Newton's step on phi(s) = |x(s) - p|^2 / 2, with phi' =
// (x - p) . t (t the tangent) and phi'' = 1 + la t^T H_A t + lb t^T H_B t (la, lb the
// Lagrange multipliers of x - p + la grad e_A + lb grad e_B = 0 fitted by least squares),
// or a gradient step where phi'' is not positive; each step is projected back onto the
// curve and halved until the distance decreases, so the search cannot climb to a maximum
// or cycle. Where the distance is constant along the curve (p on the axis of a circle)
// phi' = 0 at once. The result is a point of the curve in any case (its membership in the
// solid is tested by the caller); `tol` is the length below which a residual is rounding.
bool curve_point(const Surface& A, const Surface& B, D3 p, D3 seed, double tol, D3* out) {
  D3 x = seed;
  if (!onto_curve(A, B, x, tol)) return false;
  double dist = norm(x - p);
  for (int it = 0; it < kNewtonIterations; ++it) {
    double ea, eb;
    D3 ga, gb;
    M3 ha, hb;
    if (!surface_eval(A, x, &ea, &ga, &ha) || !surface_eval(B, x, &eb, &gb, &hb)) break;
    const D3 n = cross(ga, gb);
    const double aa = dot(ga, ga), ab = dot(ga, gb), bb = dot(gb, gb);
    const double det = dot(n, n);  // aa bb - ab^2
    if (!(det > 1e-12 * aa * bb)) break;
    const D3 t = (1.0 / std::sqrt(det)) * n;
    const D3 v = x - p;
    const double slope = dot(v, t);
    if (std::fabs(slope) <= tol) break;
    const double va = dot(v, ga), vb = dot(v, gb);
    const double la = -(bb * va - ab * vb) / det, lb = -(aa * vb - ab * va) / det;
    const double curvature = 1.0 + la * quadratic(ha, t) + lb * quadratic(hb, t);
    double s = curvature > 0.0 ? -slope / curvature : -slope;
    s = std::max(-dist, std::min(dist, s));
    bool moved = false;
    for (int halving = 0; halving < 40 && std::fabs(s) > tol; ++halving, s *= 0.5) {
      D3 y = x + s * t;
      if (onto_curve(A, B, y, tol) && norm(y - p) < dist) {
        x = y;
        dist = norm(y - p);
        moved = true;
        break;
      }
    }
    if (!moved) break;  // no shorter point nearby: a local minimum, to rounding
  }
  *out = x;
  return true;
}

// A point where surfaces A, B and C meet, by Newton's method from `seed`.
bool corner_point(const Surface& A, const Surface& B, const Surface& C, D3 p, D3 seed, double tol, D3* out) {
  D3 x = seed;
  for (int it = 0; it < kNewtonIterations; ++it) {
    double e[3];
    D3 g[3];
    M3 h;
    if (!surface_eval(A, x, &e[0], &g[0], &h) || !surface_eval(B, x, &e[1], &g[1], &h) ||
        !surface_eval(C, x, &e[2], &g[2], &h))
      return false;
    double k[5][5] = {}, rhs[5] = {-e[0], -e[1], -e[2]};
    for (int i = 0; i < 3; ++i) {
      k[i][0] = g[i].x;
      k[i][1] = g[i].y;
      k[i][2] = g[i].z;
    }
    if (!solve(k, rhs, 3)) return false;
    const D3 s = capped({rhs[0], rhs[1], rhs[2]}, norm(x - p) + tol);
    x = x + s;
    if (norm(s) <= tol && std::fabs(e[0]) <= tol && std::fabs(e[1]) <= tol && std::fabs(e[2]) <= tol) {
      *out = x;
      return true;
    }
  }
  return false;
}

}  // namespace

bool leaf_has_faces(std::int32_t kind) {
  switch (kind) {
    case kSphere:
    case kBox:
    case kRoundedBox:
    case kCapsule:
    case kTorus:
    case kCone:
    case kCylinder:
    case kHollowCylinder:
    case kHollowCylinderShell:
    case kHalfSpace:
      return true;
    default:
      return false;
  }
}

bool refines(const CsgProgram& program, bool outside) {
  if (!program.has_max_node(outside) || !program.all_leaves_exact()) return false;
  for (const PlacedNode& n : program.nodes())
    if (n.left < 0 && !leaf_has_faces(n.kind)) return false;
  return true;
}

float exact_distance(const CsgProgram& program, Vec3 x, float value, float reach, Vec3* grad, ExactScratch& s) {
  if (!s.work) s.work = std::make_unique<ExactWork>();
  ExactWork& w = *s.work;
  program.make_scratch(s.eval);
  const double side = value >= 0.0f ? 1.0 : -1.0;  // S = {side * f <= 0}
  const D3 p = widen(x);
  const double lim = reach;
  const double scale = std::max({std::fabs(p.x), std::fabs(p.y), std::fabs(p.z)}) + program.magnitude();
  const double newton_tol = 1e-13 * scale;
  // membership: side * f(q) <= tol, f evaluated in float (a few ulps of the coordinates)
  const float member_tol = static_cast<float>(0x1p-19 * scale);
  if (std::isnan(value)) return value;
  const auto member = [&](D3 q) {
    Vec3 g;
    const float c = side > 0.0 ? 2.0f * member_tol : INFINITY;  // culling may prove f > tol
    const float f = program.evaluate(narrow(q), &g, c, s.eval);
    return static_cast<float>(side) * f <= member_tol;
  };

  // The bound's own nearest point: the winning leaf's, x - value grad (its gradient has unit
  // length). If the solid holds it, the distance is at most |value|, which bounds it from
  // below: the bound is exact here, and so is its gradient. That settles the contacts on a
  // face away from every edge with one evaluation.
  const Vec3 g0 = *grad;
  if (std::fabs(length(g0) - 1.0f) < 1e-3f && member(p - static_cast<double>(value) * widen(g0))) return value;

  // the faces within reach
  w.faces.clear();
  w.candidates.clear();
  const auto& nodes = program.nodes();
  for (std::int32_t k = 0; k < static_cast<std::int32_t>(nodes.size()); ++k) {
    const PlacedNode& n = nodes[k];
    if (n.left >= 0) continue;
    if (n.box.bounded && std::sqrt(box_distance2(n.box, x)) * (1.0f - kCullSlack) >= reach) continue;
    const Frame f(n.world);
    w.local.clear();
    leaf_faces(w.local, n.kind, n.params, f.to_local(p));
    for (const LocalFace& lf : w.local) {
      const D3 q = f.point(lf.nearest);
      const double d = norm(q - p);
      if (!(d < lim)) continue;
      w.faces.push_back({to_world(lf.surface, f), q, d, k});
      w.candidates.push_back({d, q});
    }
  }

  // nearest member first; `best` only ever decreases
  double best = lim;
  D3 best_point;
  bool found = false;
  const auto take_nearest_member = [&]() {
    std::sort(w.candidates.begin(), w.candidates.end(),
              [](const Candidate& a, const Candidate& b) { return a.distance < b.distance; });
    for (const Candidate& c : w.candidates) {
      if (!(c.distance < best)) break;
      if (member(c.point)) {
        best = c.distance;
        best_point = c.point;
        found = true;
        break;
      }
    }
    w.candidates.clear();
  };
  take_nearest_member();  // 1: nearest points of faces
  // a curve or corner lies on all its faces, so only faces nearer than the best member
  // can hold one that beats it
  w.faces.erase(std::remove_if(w.faces.begin(), w.faces.end(), [&](const Face& f) { return !(f.distance < best); }),
                w.faces.end());

  // 2: critical points on curves where faces of two leaves meet
  const auto n_faces = static_cast<std::int32_t>(w.faces.size());
  w.pair_count.assign(static_cast<size_t>(n_faces) * n_faces, 0);
  w.pair_points.resize(static_cast<size_t>(n_faces) * n_faces * 2);
  for (std::int32_t i = 0; i < n_faces; ++i)
    for (std::int32_t j = i + 1; j < n_faces; ++j) {
      const Face& a = w.faces[i];
      const Face& b = w.faces[j];
      if (a.leaf == b.leaf) continue;
      const size_t row = static_cast<size_t>(i) * n_faces + j;
      for (const D3 seed : {a.nearest, b.nearest}) {
        D3 q;
        if (!curve_point(a.surface, b.surface, p, seed, newton_tol, &q)) continue;
        w.pair_points[2 * row + w.pair_count[row]++] = q;
        w.candidates.push_back({norm(q - p), q});
      }
    }
  take_nearest_member();

  // 3: corners where three faces (not all of one leaf) meet, among the faces nearer than
  // the best member now (the pairs' points, kept per pair, seed them)
  for (std::int32_t i = 0; i < n_faces; ++i)
    for (std::int32_t j = i + 1; j < n_faces; ++j)
      for (std::int32_t k = j + 1; k < n_faces; ++k) {
        const Face& a = w.faces[i];
        const Face& b = w.faces[j];
        const Face& c = w.faces[k];
        if ((a.leaf == b.leaf && b.leaf == c.leaf) || !(std::max({a.distance, b.distance, c.distance}) < best))
          continue;
        D3 seeds[9] = {a.nearest, b.nearest, c.nearest};
        int n_seeds = 3;
        for (const auto& [u, v] : {std::pair{i, j}, std::pair{i, k}, std::pair{j, k}}) {
          const size_t row = static_cast<size_t>(u) * n_faces + v;
          for (int m = 0; m < w.pair_count[row]; ++m) seeds[n_seeds++] = w.pair_points[2 * row + m];
        }
        // three surfaces may meet at several points: each seed adds the one it reaches
        for (int m = 0; m < n_seeds; ++m) {
          D3 q;
          if (corner_point(a.surface, b.surface, c.surface, p, seeds[m], newton_tol, &q))
            w.candidates.push_back({norm(q - p), q});
        }
      }
  take_nearest_member();

  // nothing within reach: outside, no surface to touch; inside, deeper than reach
  if (!found) return side > 0.0 ? INFINITY : -std::max(reach, std::fabs(value));
  if (best > 0.0) *grad = narrow((side / best) * (p - best_point));
  return static_cast<float>(side * best);
}

float distance_at(const CsgProgram& program, Vec3 x, float reach, Vec3* grad, ExactScratch& s) {
  program.make_scratch(s.eval);
  const float value = program.evaluate(x, grad, INFINITY, s.eval);
  return refines(program, value >= 0.0f) ? exact_distance(program, x, value, reach, grad, s) : value;
}

}  // namespace peclet::geom
