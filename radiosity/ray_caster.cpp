#include "radiosity/ray_caster.h"

#include <embree3/rtcore.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>

#include "parallel/threading.h"

namespace rad {

namespace {
// Embree reports errors through this callback; it must not throw across
// Embree's C frames, so it records the first message for the caller.
void embree_error(void* user, RTCError code, const char* message) {
  auto* first = static_cast<std::string*>(user);
  if (first->empty())
    *first =
        "Embree error " + std::to_string(static_cast<int>(code)) + ": " + (message ? message : "");
}
}  // namespace

// Embree's allocations as they happen (its memory monitor): what the BVH
// and the scene's buffers hold. Must not throw (Embree's C frames).
bool embree_memory(void* user, ssize_t bytes, bool /*post*/) {
  static_cast<std::atomic<long long>*>(user)->fetch_add(bytes, std::memory_order_relaxed);
  return true;
}
struct RayCaster::Impl {
  std::atomic<long long> embree_bytes{0};
  std::string error;
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  ~Impl() {
    if (scene) rtcReleaseScene(scene);
    if (device) rtcReleaseDevice(device);
  }
  void check(const char* what) const {
    if (!error.empty()) throw std::runtime_error(std::string(what) + ": " + error);
  }
};

RayCaster::RayCaster(const PatchSet& patches) : impl_(std::make_unique<Impl>()) {
  offset_ = 1e-5 * patches.scale;
  // Embree works in float: a scene of size 1e-20 would underflow in its
  // edge tests ((1e-20)^3 < 1e-45) and one of 1e12 lose its products to
  // overflow. Scaled by the power of two nearest 1 / size, every scene meets
  // Embree at size ~1; the scaling is exact, so hits (and the outputs) of
  // scenes of ordinary size are bitwise what they were without it.
  to_embree_ = std::ldexp(1.0, -std::ilogb(patches.scale));
#ifdef RADIOSITY_EMBREE_DEVICE_CONFIG
  impl_->device = rtcNewDevice(RADIOSITY_EMBREE_DEVICE_CONFIG);
#else
  impl_->device = rtcNewDevice(nullptr);
#endif
  if (!impl_->device) throw std::runtime_error("cannot create the Embree device");
  rtcSetDeviceErrorFunction(impl_->device, embree_error, &impl_->error);
  rtcSetDeviceMemoryMonitorFunction(impl_->device, embree_memory, &impl_->embree_bytes);
  impl_->scene = rtcNewScene(impl_->device);
  rtcSetSceneBuildQuality(impl_->scene, RTC_BUILD_QUALITY_HIGH);
  rtcSetSceneFlags(impl_->scene, RTC_SCENE_FLAG_ROBUST);
  RTCGeometry geometry = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_TRIANGLE);
  const std::size_t n = patches.size();
  auto* vertices = static_cast<float*>(rtcSetNewGeometryBuffer(
      geometry, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), 3 * n));
  auto* indices = static_cast<unsigned*>(rtcSetNewGeometryBuffer(
      geometry, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), n));
  impl_->check("allocating Embree buffers");
  // In parallel: the buffers are fresh, and their pages are first touched
  // here (a render's 40 k output triangles).
  parallel::for_chunks(n, 4096, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i) {
      for (int k = 0; k < 3; ++k) {
        const Vec3 p = patches.triangles[i][k] * to_embree_;
        vertices[9 * i + 3 * k + 0] = static_cast<float>(p.x);
        vertices[9 * i + 3 * k + 1] = static_cast<float>(p.y);
        vertices[9 * i + 3 * k + 2] = static_cast<float>(p.z);
        indices[3 * i + k] = static_cast<unsigned>(3 * i + k);
      }
    }
  });
  rtcCommitGeometry(geometry);
  rtcAttachGeometry(impl_->scene, geometry);
  rtcReleaseGeometry(geometry);
  rtcCommitScene(impl_->scene);
  impl_->check("building the Embree scene");
}

RayCaster::~RayCaster() = default;

std::size_t RayCaster::memory_bytes() const {
  return static_cast<std::size_t>(std::max(0LL, impl_->embree_bytes.load()));
}

bool RayCaster::occluded(Vec3 from, Vec3 to) const {
  from = from * to_embree_;
  const Vec3 d = to * to_embree_ - from;
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRay ray{};
  ray.org_x = static_cast<float>(from.x);
  ray.org_y = static_cast<float>(from.y);
  ray.org_z = static_cast<float>(from.z);
  ray.dir_x = static_cast<float>(d.x);
  ray.dir_y = static_cast<float>(d.y);
  ray.dir_z = static_cast<float>(d.z);
  ray.tnear = 0.0f;
  // Parametric: the segment ends at t = 1; stop just short of the target.
  ray.tfar = 1.0f - 1e-5f;
  ray.mask = 0xffffffffu;
  ray.flags = 0;
  rtcOccluded1(impl_->scene, &context, &ray);
  return ray.tfar < 0.0f;  // Embree sets tfar = -inf on a hit
}

int RayCaster::open_segments(const Vec3* from, const Vec3* to, int n, std::uint8_t* each) const {
  int open = 0;
  for (int base = 0; base < n; base += 8) {
    alignas(32) int valid[8];
    alignas(32) RTCRay8 ray{};
    const int count = std::min(8, n - base);
    for (int k = 0; k < 8; ++k) {
      valid[k] = k < count ? -1 : 0;
      if (k >= count) continue;
      const Vec3 a = from[base + k] * to_embree_, d = to[base + k] * to_embree_ - a;
      ray.org_x[k] = static_cast<float>(a.x);
      ray.org_y[k] = static_cast<float>(a.y);
      ray.org_z[k] = static_cast<float>(a.z);
      ray.dir_x[k] = static_cast<float>(d.x);
      ray.dir_y[k] = static_cast<float>(d.y);
      ray.dir_z[k] = static_cast<float>(d.z);
      ray.tnear[k] = 0.0f;
      ray.tfar[k] = 1.0f - 1e-5f;  // as occluded(): short of the target
      ray.mask[k] = 0xffffffffu;
    }
    RTCIntersectContext context;
    rtcInitIntersectContext(&context);
    context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
    rtcOccluded8(valid, impl_->scene, &context, &ray);
    for (int k = 0; k < count; ++k) {
      const bool clear = !(ray.tfar[k] < 0.0f);
      open += clear ? 1 : 0;
      if (each) each[base + k] = clear ? 1 : 0;
    }
  }
  return open;
}

void RayCaster::intersect_many(const Vec3* origins, const Vec3* directions, int n,
                               RayHit* hits) const {
  for (int base = 0; base < n; base += 8) {
    alignas(32) int valid[8];
    alignas(32) RTCRayHit8 rh{};
    const int count = std::min(8, n - base);
    for (int k = 0; k < 8; ++k) {
      valid[k] = k < count ? -1 : 0;
      rh.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID;
      if (k >= count) continue;
      const Vec3 o = origins[base + k] * to_embree_, d = normalize(directions[base + k]);
      rh.ray.org_x[k] = static_cast<float>(o.x);
      rh.ray.org_y[k] = static_cast<float>(o.y);
      rh.ray.org_z[k] = static_cast<float>(o.z);
      rh.ray.dir_x[k] = static_cast<float>(d.x);
      rh.ray.dir_y[k] = static_cast<float>(d.y);
      rh.ray.dir_z[k] = static_cast<float>(d.z);
      rh.ray.tnear[k] = 0.0f;
      rh.ray.tfar[k] = INFINITY;
      rh.ray.mask[k] = 0xffffffffu;
    }
    RTCIntersectContext context;
    rtcInitIntersectContext(&context);
    rtcIntersect8(valid, impl_->scene, &context, &rh);
    for (int k = 0; k < count; ++k) {
      RayHit& hit = hits[base + k];
      hit = {};
      if (rh.hit.geomID[k] == RTC_INVALID_GEOMETRY_ID) continue;
      hit.hit = true;
      hit.patch = rh.hit.primID[k];
      hit.distance = rh.ray.tfar[k] / to_embree_;
      hit.u = rh.hit.u[k];
      hit.v = rh.hit.v[k];
    }
  }
}

RayHit RayCaster::intersect(Vec3 origin, Vec3 direction, double max_distance) const {
  origin = origin * to_embree_;
  max_distance *= to_embree_;
  const Vec3 d = normalize(direction);
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRayHit rh{};
  rh.ray.org_x = static_cast<float>(origin.x);
  rh.ray.org_y = static_cast<float>(origin.y);
  rh.ray.org_z = static_cast<float>(origin.z);
  rh.ray.dir_x = static_cast<float>(d.x);
  rh.ray.dir_y = static_cast<float>(d.y);
  rh.ray.dir_z = static_cast<float>(d.z);
  rh.ray.tnear = 0.0f;
  rh.ray.tfar = std::isfinite(max_distance) ? static_cast<float>(max_distance) : INFINITY;
  rh.ray.mask = 0xffffffffu;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(impl_->scene, &context, &rh);
  RayHit hit;
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return hit;
  hit.hit = true;
  hit.patch = rh.hit.primID;
  hit.distance = rh.ray.tfar / to_embree_;
  hit.u = rh.hit.u;
  hit.v = rh.hit.v;
  return hit;
}

}  // namespace rad
