// Embree (v3) ray queries over the patches, in the PatchSet's local frame.
// One device and scene, shared read-only by all threads.
#pragma once

#include <cstdint>
#include <memory>

#include "radiosity/patch_set.h"

namespace rad {

struct RayHit {
  bool hit = false;
  std::uint32_t patch = 0;
  double distance = 0;
  double u = 0, v = 0;  // barycentrics of corners 1 and 2
};

class RayCaster {
 public:
  explicit RayCaster(const PatchSet& patches);
  ~RayCaster();
  RayCaster(const RayCaster&) = delete;
  RayCaster& operator=(const RayCaster&) = delete;

  // Is the open segment from `from` to `to` (local coordinates) blocked?
  // Endpoints must already be lifted off their surfaces (see offset()).
  bool occluded(Vec3 from, Vec3 to) const;
  // The same for n segments at once, in packets of eight (coherent rays,
  // such as a link's between two elements, share the traversal): the
  // number of them that nothing blocks, and each one's in `open` (if given).
  int open_segments(const Vec3* from, const Vec3* to, int n, std::uint8_t* open = nullptr) const;
  RayHit intersect(Vec3 origin, Vec3 direction, double max_distance = INFINITY) const;
  // The same for n rays at once, in packets of eight, into hits[0, n).
  void intersect_many(const Vec3* origins, const Vec3* directions, int n, RayHit* hits) const;

  // Distance to lift a ray endpoint off its surface along the normal: well
  // above Embree's float error at the scene's scale, well below any
  // geometric feature the engine resolves (1e-5 of the scene diagonal).
  double offset() const { return offset_; }
  // What Embree holds for the scene now (BVH and buffers), in bytes.
  std::size_t memory_bytes() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  double offset_;
  double to_embree_ = 1;  // a power of two: local coordinates times this go to Embree
};

}  // namespace rad
