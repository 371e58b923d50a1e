// Small double-precision vector and colour types shared by every library.
// Double precision throughout: scenes may sit 10^6 units from the origin.
#pragma once

#include <array>
#include <cmath>

namespace rad {

struct Vec3 {
  double x = 0, y = 0, z = 0;
  constexpr double operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
  constexpr double& operator[](int i) { return i == 0 ? x : (i == 1 ? y : z); }
};

constexpr Vec3 operator+(Vec3 a, Vec3 b) {
  return {a.x + b.x, a.y + b.y, a.z + b.z};
}
constexpr Vec3 operator-(Vec3 a, Vec3 b) {
  return {a.x - b.x, a.y - b.y, a.z - b.z};
}
constexpr Vec3 operator-(Vec3 a) {
  return {-a.x, -a.y, -a.z};
}
constexpr Vec3 operator*(Vec3 a, double s) {
  return {a.x * s, a.y * s, a.z * s};
}
constexpr Vec3 operator*(double s, Vec3 a) {
  return a * s;
}
constexpr Vec3 operator/(Vec3 a, double s) {
  return {a.x / s, a.y / s, a.z / s};
}
constexpr Vec3& operator+=(Vec3& a, Vec3 b) {
  return a = a + b;
}
constexpr Vec3& operator-=(Vec3& a, Vec3 b) {
  return a = a - b;
}
constexpr double dot(Vec3 a, Vec3 b) {
  return a.x * b.x + a.y * b.y + a.z * b.z;
}
constexpr Vec3 cross(Vec3 a, Vec3 b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline double length(Vec3 a) {
  return std::sqrt(dot(a, a));
}
inline Vec3 normalize(Vec3 a) {
  const double l = length(a);
  return l > 0 ? a / l : Vec3{};
}
inline double triangle_area(const std::array<Vec3, 3>& t) {
  return 0.5 * length(cross(t[1] - t[0], t[2] - t[0]));
}
inline bool is_finite(Vec3 a) {
  return std::isfinite(a.x) && std::isfinite(a.y) && std::isfinite(a.z);
}

// Linear RGB triple: reflectance, emitted radiosity (exitance) or radiosity.
struct Rgb {
  std::array<double, 3> c{0, 0, 0};
  constexpr double& operator[](int i) { return c[i]; }
  constexpr double operator[](int i) const { return c[i]; }
  constexpr double sum() const { return c[0] + c[1] + c[2]; }
  constexpr double max() const {
    return c[0] > c[1] ? (c[0] > c[2] ? c[0] : c[2]) : (c[1] > c[2] ? c[1] : c[2]);
  }
  // Rec. 709 luminance weights.
  constexpr double luminance() const { return 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]; }
};
constexpr Rgb operator+(Rgb a, Rgb b) {
  return {{a[0] + b[0], a[1] + b[1], a[2] + b[2]}};
}
constexpr Rgb operator*(Rgb a, double s) {
  return {{a[0] * s, a[1] * s, a[2] * s}};
}

// Unit tangents u, v with (u, v, n) right-handed (u x v = n), for a unit n.
inline void tangent_frame(Vec3 n, Vec3& u, Vec3& v) {
  const Vec3 helper = std::fabs(n.x) < 0.6 ? Vec3{1, 0, 0} : Vec3{0, 1, 0};
  u = normalize(cross(helper, n));
  v = cross(n, u);
}

// Coordinates beyond this make squared distances lose float precision in
// Embree and overflow double precision in form factors of distant patches.
constexpr double kMaxCoordinate = 1e12;
inline bool representable_coordinate(double x) {
  return std::isfinite(x) && std::fabs(x) <= kMaxCoordinate;
}

struct Box3 {
  Vec3 lo{INFINITY, INFINITY, INFINITY};
  Vec3 hi{-INFINITY, -INFINITY, -INFINITY};
  void extend(Vec3 p) {
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::fmin(lo[k], p[k]);
      hi[k] = std::fmax(hi[k], p[k]);
    }
  }
  Vec3 center() const { return (lo + hi) * 0.5; }
  double diagonal() const { return length(hi - lo); }
};

}  // namespace rad
