// A shaft between two boxes (Haines & Wallace 1994, "Shaft culling for
// efficient ray-cast radiosity"): a convex region holding every segment
// from one box to the other, so that what lies wholly outside it blocks
// none of them. Cluster receivers keep a link only where nothing is in
// its shaft (Hierarchy::shaft_is_clear): then every member sees the source
// unoccluded and no shadow on part of the cluster is lost.
#pragma once

#include <array>

#include "mesh/geometry.h"

namespace rad::hierarchy_detail {

class Shaft {
 public:
  // The union of the two boxes cut by the planes through their edges
  // where one box's face bounds the union beside the other's.
  Shaft(const Box3& a, const Box3& b, double tolerance);
  // Only what lies in front of the plane dot(normal, x) = offset (further
  // than the tolerance) can block: the shaft's segments end on a planar
  // receiver or source and leave from its front.
  void keep_front_of(Vec3 normal, double offset);

  // Wholly outside the shaft (conservative: false may still miss it).
  bool excludes(const Box3& box) const;
  bool excludes(const std::array<Vec3, 3>& triangle) const;

  // The half-spaces dot(normal, x) <= bound whose intersection it is, the
  // union's six faces included.
  struct Plane {
    Vec3 normal;
    double bound;
  };
  int plane_count() const { return count_; }
  const Plane& plane(int k) const { return planes_[static_cast<std::size_t>(k)]; }

 private:
  void add(Vec3 normal, double bound);

  // 6 faces, at most 12 edge planes (two per pair of adjacent faces at
  // most one of which is ever taken), and the front cuts of both ends.
  std::array<Plane, 6 + 12 + 2> planes_{};
  int count_ = 0;
  double tolerance_;
};

}  // namespace rad::hierarchy_detail
