// Nearest-triangle queries over a fixed set of triangles: a uniform grid of
// the triangles' bounding boxes searched in growing shells around the query.
// Serves the reference's point snapping, the bench's point matching and the
// carrying over of a solution from one adaptive mesh to the next.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <vector>

#include "mesh/geometry.h"

namespace rad::mesh {

// Closest point on a triangle (Ericson, Real-Time Collision Detection, 5.1.5).
Vec3 closest_on_triangle(Vec3 p, const std::array<Vec3, 3>& triangle);

// Whether a triangle with this normal is on the side a point's normal hint
// picks (where surfaces meet; a zero hint accepts every side). Shared by the
// reference's snapping and the bench's matching, which must agree.
inline bool on_hinted_side(Vec3 hint, Vec3 normal) {
  return length(hint) == 0 || dot(hint, normal) >= 0.5;
}

class TriangleLocator {
 public:
  explicit TriangleLocator(std::vector<std::array<Vec3, 3>> triangles);

  struct Hit {
    std::int64_t triangle = -1;  // -1: no triangle passed the filter
    double distance = INFINITY;
    Vec3 point;  // closest point on that triangle
  };
  // Nearest triangle among those the filter accepts (all without one). Ties
  // go to the lowest index, so the answer never depends on the grid.
  using Filter = std::function<bool(std::uint32_t triangle)>;
  Hit nearest(Vec3 point, const Filter& accept = {}) const;

  std::size_t size() const { return triangles_.size(); }

 private:
  std::array<int, 3> cell_of(Vec3 p) const;

  std::vector<std::array<Vec3, 3>> triangles_;
  Box3 box_;
  std::array<int, 3> dims_{1, 1, 1};
  Vec3 cell_size_;
  std::vector<std::uint32_t> cell_start_;  // CSR: cell -> items
  std::vector<std::uint32_t> items_;
};

}  // namespace rad::mesh
