// Small explicit geometry of the reactive controllers: the C++ twin of gambol/reactive/geometry.py.
//
// Same conventions: quaternions (w, x, y, z), rotation matrices act on column vectors (world = R * local),
// radians, ground plane z = 0, "heading frame" = the world turned by the character's yaw. Every function
// does the same arithmetic in the same order as the Python one, so both controllers agree to rounding.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <utility>
#include <vector>

namespace gambol {

constexpr double kGravity = 9.81;
constexpr double kPi = 3.14159265358979323846;

using Vec2 = std::array<double, 2>;
using Vec3 = std::array<double, 3>;

struct Mat3 {
  double m[3][3];
  double operator()(int i, int j) const { return m[i][j]; }
};

struct Mat2 {
  double m[2][2];
};

inline Vec3 operator+(const Vec3& a, const Vec3& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
inline Vec3 operator-(const Vec3& a, const Vec3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
inline Vec3 operator*(const Vec3& a, double s) { return {a[0] * s, a[1] * s, a[2] * s}; }
inline Vec2 operator+(const Vec2& a, const Vec2& b) { return {a[0] + b[0], a[1] + b[1]}; }
inline Vec2 operator-(const Vec2& a, const Vec2& b) { return {a[0] - b[0], a[1] - b[1]}; }
inline Vec2 operator*(const Vec2& a, double s) { return {a[0] * s, a[1] * s}; }
inline Vec2 operator/(const Vec2& a, double s) { return {a[0] / s, a[1] / s}; }

inline double dot(const Vec3& a, const Vec3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
inline double dot(const Vec2& a, const Vec2& b) { return a[0] * b[0] + a[1] * b[1]; }
inline double norm(const Vec3& a) { return std::sqrt(dot(a, a)); }
inline double norm(const Vec2& a) { return std::sqrt(dot(a, a)); }
inline Vec2 xy(const Vec3& a) { return {a[0], a[1]}; }

/// R @ v
inline Vec3 mul(const Mat3& R, const Vec3& v) {
  Vec3 out{};
  for (int i = 0; i < 3; ++i) out[i] = R.m[i][0] * v[0] + R.m[i][1] * v[1] + R.m[i][2] * v[2];
  return out;
}
/// R.T @ v
inline Vec3 mul_t(const Mat3& R, const Vec3& v) {
  Vec3 out{};
  for (int i = 0; i < 3; ++i) out[i] = R.m[0][i] * v[0] + R.m[1][i] * v[1] + R.m[2][i] * v[2];
  return out;
}
/// A @ B
inline Mat3 mul(const Mat3& A, const Mat3& B) {
  Mat3 C{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) C.m[i][j] = A.m[i][0] * B.m[0][j] + A.m[i][1] * B.m[1][j] + A.m[i][2] * B.m[2][j];
  return C;
}
inline Vec2 mul(const Mat2& R, const Vec2& v) {
  return {R.m[0][0] * v[0] + R.m[0][1] * v[1], R.m[1][0] * v[0] + R.m[1][1] * v[1]};
}
inline Vec2 mul_t(const Mat2& R, const Vec2& v) {
  return {R.m[0][0] * v[0] + R.m[1][0] * v[1], R.m[0][1] * v[0] + R.m[1][1] * v[1]};
}

/// Rotation matrix of a unit quaternion (w, x, y, z).
inline Mat3 quat_to_mat(double w, double x, double y, double z) {
  const double n = w * w + x * x + y * y + z * z;
  const double s = n > 0 ? 2.0 / n : 0.0;
  return Mat3{{{1 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y)},
               {s * (x * y + w * z), 1 - s * (x * x + z * z), s * (y * z - w * x)},
               {s * (x * z - w * y), s * (y * z + w * x), 1 - s * (x * x + y * y)}}};
}

inline Mat3 rot_x(double a) {
  const double c = std::cos(a), s = std::sin(a);
  return Mat3{{{1.0, 0.0, 0.0}, {0.0, c, -s}, {0.0, s, c}}};
}
inline Mat3 rot_y(double a) {
  const double c = std::cos(a), s = std::sin(a);
  return Mat3{{{c, 0.0, s}, {0.0, 1.0, 0.0}, {-s, 0.0, c}}};
}
inline Mat3 rot_z(double a) {
  const double c = std::cos(a), s = std::sin(a);
  return Mat3{{{c, -s, 0.0}, {s, c, 0.0}, {0.0, 0.0, 1.0}}};
}
inline Mat2 rot2(double yaw) {
  const double c = std::cos(yaw), s = std::sin(yaw);
  return Mat2{{{c, -s}, {s, c}}};
}

/// Python's min/max/clamp semantics (the first argument wins ties and NaN comparisons).
inline double clamp(double x, double lo, double hi) { return x < lo ? lo : x > hi ? hi : x; }
inline double pymax(double a, double b) { return b > a ? b : a; }
inline double pymin(double a, double b) { return b < a ? b : a; }

/// Python's float `%` (the result has the sign of the divisor).
inline double pymod(double x, double m) {
  double r = std::fmod(x, m);
  if (r != 0.0) {
    if ((m < 0) != (r < 0)) r += m;
  } else {
    r = std::copysign(0.0, m);
  }
  return r;
}

/// Heading of a body: the angle of its x axis projected on the ground (0 = facing +x).
inline double yaw_of(const Mat3& R) { return std::atan2(R.m[1][0], R.m[0][0]); }
/// Angle between a body's z axis and the world vertical (0 = upright).
inline double tilt_of(const Mat3& R) { return std::acos(pymax(-1.0, pymin(1.0, R.m[2][2]))); }

inline double smoothstep(double s) {
  s = pymax(0.0, pymin(1.0, s));
  return s * s * (3.0 - 2.0 * s);
}

inline double radians(double deg) { return deg * (kPi / 180.0); }   // math.radians: deg * (pi / 180)
inline double degrees(double rad) { return rad * (180.0 / kPi); }   // math.degrees: rad * (180 / pi)

inline double segment_distance(const Vec2& a, const Vec2& b, const Vec2& p) {
  const Vec2 ab = b - a;
  const double denom = dot(ab, ab);
  const double t = denom < 1e-18 ? 0.0 : pymax(0.0, pymin(1.0, dot(p - a, ab) / denom));
  return norm(a + ab * t - p);
}

using Polygon = std::vector<Vec2>;

/// Signed distance from p to a convex CCW polygon: < 0 inside, > 0 outside (1 vertex: a point, 2: a segment).
inline double polygon_signed_distance(const Polygon& poly, const Vec2& p) {
  const std::size_t n = poly.size();
  if (n == 0) return std::numeric_limits<double>::infinity();
  if (n == 1) return norm(p - poly[0]);
  if (n == 2) return segment_distance(poly[0], poly[1], p);
  bool inside = true;
  double worst = -std::numeric_limits<double>::infinity();
  double best_out = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < n; ++i) {
    const Vec2& a = poly[i];
    const Vec2& b = poly[(i + 1) % n];
    const Vec2 edge = b - a;
    const double length = std::hypot(edge[0], edge[1]);
    if (length < 1e-12) continue;
    const double side = ((p[0] - a[0]) * edge[1] - (p[1] - a[1]) * edge[0]) / length;
    worst = pymax(worst, side);
    if (side > 0) {
      inside = false;
      best_out = pymin(best_out, segment_distance(a, b, p));
    }
  }
  return inside ? worst : best_out;
}

/// Python's round(x, 9): the correctly rounded decimal, read back (printf rounds exactly, like CPython).
inline double round9(double x) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.9f", x);
  double r = std::strtod(buf, nullptr);
  return r == 0.0 ? std::copysign(0.0, x) : r;
}

/// Convex hull (CCW, no repeated vertex) by the monotone chain, of points rounded to 1e-9 m.
inline Polygon convex_hull(const std::vector<Vec2>& points) {
  std::vector<std::pair<double, double>> pts;
  pts.reserve(points.size());
  for (const auto& p : points) pts.emplace_back(round9(p[0]), round9(p[1]));
  std::sort(pts.begin(), pts.end());
  pts.erase(std::unique(pts.begin(), pts.end()), pts.end());
  auto as_poly = [](const std::vector<std::pair<double, double>>& v) {
    Polygon out;
    for (const auto& [x, y] : v) out.push_back({x, y});
    return out;
  };
  if (pts.size() <= 2) return as_poly(pts);
  auto cross = [](const std::pair<double, double>& o, const std::pair<double, double>& a,
                  const std::pair<double, double>& b) {
    return (a.first - o.first) * (b.second - o.second) - (a.second - o.second) * (b.first - o.first);
  };
  std::vector<std::pair<double, double>> lower, upper;
  for (const auto& p : pts) {
    while (lower.size() >= 2 && cross(lower[lower.size() - 2], lower.back(), p) <= 0) lower.pop_back();
    lower.push_back(p);
  }
  for (auto it = pts.rbegin(); it != pts.rend(); ++it) {
    while (upper.size() >= 2 && cross(upper[upper.size() - 2], upper.back(), *it) <= 0) upper.pop_back();
    upper.push_back(*it);
  }
  lower.pop_back();
  upper.pop_back();
  lower.insert(lower.end(), upper.begin(), upper.end());
  return as_poly(lower);
}

}  // namespace gambol
