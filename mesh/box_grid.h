// A uniform 2D grid of axis-aligned boxes: each item is listed in every cell
// its box overlaps, so a query visits only the items near it. The mesher
// uses it per surface, where testing every point against every polygon of
// the surface (and every contact against every outline edge) made meshing
// quadratic: 14,400 coplanar quads took 2.1 s, a million duplicates hung.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

namespace rad::mesh {

struct Box2 {
  double x0 = INFINITY, y0 = INFINITY, x1 = -INFINITY, y1 = -INFINITY;

  void extend(double x, double y) {
    x0 = std::min(x0, x), y0 = std::min(y0, y), x1 = std::max(x1, x), y1 = std::max(y1, y);
  }
  Box2 grown(double margin) const { return {x0 - margin, y0 - margin, x1 + margin, y1 + margin}; }
};

class BoxGrid2 {
 public:
  // A grid over `bounds` sized for about `expected` items (one per cell);
  // items and queries outside the bounds fall into the border cells.
  BoxGrid2(const Box2& bounds, std::size_t expected) : bounds_(bounds) {
    const int side =
        std::clamp(static_cast<int>(std::ceil(std::sqrt(static_cast<double>(expected)))), 1, 512);
    side_ = side;
    cell_x_ = std::max((bounds.x1 - bounds.x0) / side, 1e-300);
    cell_y_ = std::max((bounds.y1 - bounds.y0) / side, 1e-300);
    cells_.resize(static_cast<std::size_t>(side) * side);
  }

  void insert(const Box2& box, std::uint32_t item) {
    const auto [i0, j0] = cell(box.x0, box.y0);
    const auto [i1, j1] = cell(box.x1, box.y1);
    for (int j = j0; j <= j1; ++j)
      for (int i = i0; i <= i1; ++i) cells_[index(i, j)].push_back(item);
  }

  // Items of the cell holding (x, y), in the order they were inserted.
  const std::vector<std::uint32_t>& at(double x, double y) const {
    const auto [i, j] = cell(x, y);
    return cells_[index(i, j)];
  }

  // Whether `test` holds for an item whose box may overlap `box` (an item
  // spanning several cells may be tested more than once).
  template <class Test>
  bool any(const Box2& box, Test&& test) const {
    const auto [i0, j0] = cell(box.x0, box.y0);
    const auto [i1, j1] = cell(box.x1, box.y1);
    for (int j = j0; j <= j1; ++j)
      for (int i = i0; i <= i1; ++i)
        for (const std::uint32_t item : cells_[index(i, j)])
          if (test(item)) return true;
    return false;
  }

 private:
  std::pair<int, int> cell(double x, double y) const {
    auto clamp = [&](double v) {
      return std::isnan(v) ? 0 : static_cast<int>(std::clamp(v, 0.0, side_ - 1.0));
    };
    return {clamp((x - bounds_.x0) / cell_x_), clamp((y - bounds_.y0) / cell_y_)};
  }
  std::size_t index(int i, int j) const { return static_cast<std::size_t>(j) * side_ + i; }

  Box2 bounds_;
  int side_ = 1;
  double cell_x_ = 1, cell_y_ = 1;
  std::vector<std::vector<std::uint32_t>> cells_;
};

}  // namespace rad::mesh
