// Affine transforms of 3-space as 3x4 matrices (the bottom row of a
// homogeneous 4x4 is 0 0 0 1): composition, points, the sign of the
// linear part's determinant (negative: the transform mirrors).
#pragma once

#include <array>
#include <cmath>
#include <vector>

#include "mesh/geometry.h"

namespace rad::mesh {

struct Affine {
  std::array<std::array<double, 4>, 3> m{{{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}}};

  Vec3 apply(Vec3 p) const {
    Vec3 out;
    for (int r = 0; r < 3; ++r) out[r] = m[r][0] * p.x + m[r][1] * p.y + m[r][2] * p.z + m[r][3];
    return out;
  }
  double determinant() const {
    return m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
           m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
           m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
  }
  bool finite() const {
    for (const auto& row : m)
      for (double v : row)
        if (!std::isfinite(v)) return false;
    return true;
  }
  friend Affine operator*(const Affine& a, const Affine& b) {
    Affine out;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c)
        out.m[r][c] = a.m[r][0] * b.m[0][c] + a.m[r][1] * b.m[1][c] + a.m[r][2] * b.m[2][c] +
                      (c == 3 ? a.m[r][3] : 0.0);
    return out;
  }

  // From a column-major 4x4 (glTF's and OpenGL's order); its bottom row is
  // taken to be 0 0 0 1.
  static Affine column_major(const std::vector<double>& v) {
    Affine out;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) out.m[r][c] = v[static_cast<std::size_t>(c * 4 + r)];
    return out;
  }
  // T * R * S: translation, unit quaternion (x, y, z, w; normalised here),
  // scale per axis.
  static Affine trs(Vec3 t, std::array<double, 4> q, Vec3 s) {
    const double n = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    const double x = q[0] / n, y = q[1] / n, z = q[2] / n, w = q[3] / n;
    const double r[3][3] = {{1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)},
                            {2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)},
                            {2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)}};
    Affine out;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) out.m[i][j] = r[i][j] * s[j];
      out.m[i][3] = t[i];
    }
    return out;
  }
};

}  // namespace rad::mesh
