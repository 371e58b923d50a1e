#include "radiosity/render.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <optional>
#include <vector>

#include "mesh/input_error.h"
#include "parallel/threading.h"
#include "radiosity/patch_set.h"
#include "radiosity/ray_caster.h"

namespace rad {

Shading parse_shading(const std::string& name) {
  if (name == "smooth") return Shading::Smooth;
  if (name == "flat") return Shading::Flat;
  throw InputError("--shading", "unknown shading '" + name + "' (smooth, flat)");
}

namespace {
// The share of rays from the scene's centre, spread over the bounding box's
// side in direction `axis` (sign `sign`), that leave the scene without a
// hit: an open side (the Cornell box's front) lets nearly all of them out.
double open_share(const PatchSet& patches, const RayCaster& rays, const Box3& box, int axis,
                  double sign) {
  constexpr int kSide = 5;
  const Vec3 size = box.hi - box.lo;
  const int a = (axis + 1) % 3, b = (axis + 2) % 3;
  int open = 0;
  for (int i = 0; i < kSide; ++i)
    for (int j = 0; j < kSide; ++j) {
      Vec3 target = box.center() - patches.origin;
      target[axis] += sign * 0.5 * size[axis];
      target[a] += 0.8 * size[a] * ((i + 0.5) / kSide - 0.5);
      target[b] += 0.8 * size[b] * ((j + 0.5) / kSide - 0.5);
      const Vec3 from = box.center() - patches.origin;
      if (!rays.intersect(from, target - from).hit) ++open;
    }
  return static_cast<double>(open) / (kSide * kSide);
}

// What a view from `eye` along `forward` (a 60 degree square view) sees:
// its rays' mean free length, each up to `reach` and counted only where
// the ray meets a surface's front; and how many of its rays meet a back
// face or nothing, as from inside a cabinet or a wall, or from outside.
struct ViewScore {
  double depth = 0;
  int blind = 0;
};

constexpr int kViewSide = 6;  // a view's rays: kViewSide x kViewSide

ViewScore score_view(const PatchSet& patches, const RayCaster& rays, Vec3 eye, Vec3 forward,
                     Vec3 up, double reach) {
  constexpr int kSide = kViewSide;
  const double spread = std::tan(30.0 * std::numbers::pi / 180.0);
  const Vec3 right = normalize(cross(forward, up)), above = cross(right, forward);
  ViewScore score;
  for (int i = 0; i < kSide; ++i)
    for (int j = 0; j < kSide; ++j) {
      const double x = 2 * (i + 0.5) / kSide - 1, y = 2 * (j + 0.5) / kSide - 1;
      const Vec3 d = normalize(forward + right * (x * spread) + above * (y * spread));
      const RayHit hit = rays.intersect(eye, d);
      if (!hit.hit || dot(patches.normals[hit.patch], d) >= 0) {
        ++score.blind;
        continue;
      }
      score.depth += std::min(hit.distance, reach) / (reach * kSide * kSide);
    }
  return score;
}

// A view of an interior as a photographer takes one: from a grid of eyes
// over the box's plan, at two heights, looking each of eight ways a little
// down, the view whose rays go furthest before they meet a surface. An eye
// from which any of its views' rays (1 in 12 of them) meet a back face or
// nothing is inside something or outside, and is passed over. The box's
// fixed point near one end had stood in office3's furniture, faced a wall a
// metre away in corridor.mgf and looked into an empty corner of the
// hospital.
std::optional<mesh::CameraSpec> interior_view(const PatchSet& patches, const RayCaster& rays,
                                              const Box3& box, int up_axis) {
  constexpr int kGrid = 7, kHeadings = 8, kRays = kViewSide * kViewSide;
  constexpr std::array<double, 2> kHeights{0.45, 0.6};
  const int a = (up_axis + 1) % 3, b = (up_axis + 2) % 3;
  const Vec3 size = box.hi - box.lo;
  const double reach = std::hypot(size[a], size[b]);
  if (!(reach > 0) || !(size[up_axis] > 0)) return std::nullopt;  // no room to stand in
  Vec3 up{};
  up[up_axis] = 1;
  auto eye_at = [&](std::size_t e) {
    Vec3 eye = box.lo - patches.origin;
    eye[a] += size[a] * (e % kGrid + 0.5) / kGrid;
    eye[b] += size[b] * (e / kGrid % kGrid + 0.5) / kGrid;
    eye[up_axis] += size[up_axis] * kHeights[e / (kGrid * kGrid)];
    return eye;
  };
  auto heading = [&](int k) {
    const double angle = 2 * std::numbers::pi * k / kHeadings;
    Vec3 forward = up * -0.15;
    forward[a] += std::cos(angle);
    forward[b] += std::sin(angle);
    return normalize(forward);
  };
  // Each eye's views in parallel; the best chosen in eye order after.
  constexpr std::size_t kEyes = kGrid * kGrid * kHeights.size();
  std::vector<std::array<ViewScore, kHeadings>> views(kEyes);
  parallel::for_each_index(kEyes, 1, [&](std::size_t e) {
    for (int k = 0; k < kHeadings; ++k)
      views[e][k] = score_view(patches, rays, eye_at(e), heading(k), up, reach);
  });
  std::optional<mesh::CameraSpec> best;
  double best_depth = 0;
  for (std::size_t e = 0; e < kEyes; ++e) {
    int blind = 0;
    for (const ViewScore& v : views[e]) blind += v.blind;
    if (blind * 12 > kHeadings * kRays) continue;
    for (int k = 0; k < kHeadings; ++k) {
      if (views[e][k].depth <= best_depth) continue;
      best_depth = views[e][k].depth;
      const Vec3 at = eye_at(e) + patches.origin;
      best = mesh::CameraSpec{at, at + heading(k), up, 60.0};
    }
  }
  return best;
}

// frame_camera's view, with the mesh's rays made by the caller.
mesh::CameraSpec frame_with(const mesh::PatchMesh& mesh, const PatchSet& patches,
                            const RayCaster& rays) {
  const Box3 box = mesh.bounds();
  const Vec3 size = box.hi - box.lo, center = box.center();
  // Up: y unless the scene is flatter along z (the MGF rooms are z-up).
  const int up_axis = size.z < size.y ? 2 : 1;
  const int long_axis = up_axis == 2 ? (size.x >= size.y ? 0 : 1) : (size.x >= size.z ? 0 : 2);
  const int short_axis = 3 - up_axis - long_axis;
  Vec3 up{};
  up[up_axis] = 1;
  if (mesh.patch_count() > 0) {
    // A side of the box the scene is open on (a Cornell box's front, or
    // any side of an object standing free): from outside it, far enough
    // back for the box to fill a 40 degree view. A close-up from inside
    // had shown the Cornell OBJ as its tall block's face.
    constexpr double kFov = 40.0;
    const double fit = 0.5 * std::max(size[short_axis], size[up_axis]) /
                       std::tan(0.5 * kFov * std::numbers::pi / 180.0);
    for (int axis : {long_axis, short_axis})
      for (double sign : {-1.0, 1.0}) {
        if (open_share(patches, rays, box, axis, sign) < 0.5) continue;
        const int across = axis == long_axis ? short_axis : long_axis;
        Vec3 eye = center;
        eye[axis] += sign * (0.5 * size[axis] + std::max(fit, 0.5 * size[across]));
        return {eye, center, up, kFov};
      }
    // Closed all round: an interior, seen from inside.
    if (const auto view = interior_view(patches, rays, box, up_axis)) return *view;
  }
  // No eye inside sees only surfaces' fronts: 5% from the box's wall along
  // its longest horizontal axis, looking at the centre.
  Vec3 back{};
  back[long_axis] = -0.45 * size[long_axis];
  return {center + back + up * (0.1 * size[up_axis]), center, up, 60.0};
}

Image render_with(const mesh::PatchMesh& mesh, const PatchSet& patches, const RayCaster& caster,
                  const mesh::CameraSpec& camera, const RenderOptions& options, std::uint64_t* rays,
                  const ProgressFn& progress) {
  // Each patch's values are assigned in the loop below, which first
  // touches their pages in parallel.
  OverwrittenVector<std::array<Rgb, 3>> corner_radiosity(mesh.patch_count());
  OverwrittenVector<Rgb> flat(mesh.patch_count());
  parallel::for_chunks(mesh.patch_count(), 1024, [&](std::size_t begin, std::size_t end) {
    for (auto p = static_cast<std::uint32_t>(begin); p < end; ++p) {
      const auto c = mesh.corners({p});
      for (int k = 0; k < 3; ++k) corner_radiosity[p][k] = mesh.vertex_radiosity(c[k]);
      flat[p] = mesh.radiosity({p});
    }
  });
  Image image;
  image.width = options.width;
  image.height = options.height;
  image.pixels.resize(3 * static_cast<std::size_t>(options.width) * options.height);
  const Vec3 eye = camera.eye - patches.origin;
  const Vec3 forward = normalize(camera.target - camera.eye);
  const Vec3 right = normalize(cross(forward, camera.up));
  const Vec3 up = cross(right, forward);
  const double tan_half = std::tan(0.5 * camera.vertical_fov_degrees * std::numbers::pi / 180.0);
  const double aspect = static_cast<double>(options.width) / options.height;
  int side = 1;
  while (side * side < options.samples_per_pixel) ++side;
  const int spp = side * side;
  ProgressCounter counter(progress, "render", static_cast<std::size_t>(options.height));
  parallel::for_each_index(static_cast<std::size_t>(options.height), 4, [&](std::size_t row) {
    const int y = static_cast<int>(row);
    for (int x = 0; x < options.width; ++x) {
      Rgb sum;
      for (int s = 0; s < spp; ++s) {
        const double px = (x + (s % side + 0.5) / side) / options.width;
        const double py = (y + (s / side + 0.5) / side) / options.height;
        const Vec3 d =
            forward + right * ((2 * px - 1) * tan_half * aspect) + up * ((1 - 2 * py) * tan_half);
        const RayHit hit = caster.intersect(eye, d);
        if (!hit.hit) continue;
        if (dot(patches.normals[hit.patch], d) >= 0) continue;  // back face: unlit side
        if (options.shading == Shading::Flat) {
          sum = sum + flat[hit.patch];
        } else {
          const auto& c = corner_radiosity[hit.patch];
          sum = sum + c[0] * (1 - hit.u - hit.v) + c[1] * hit.u + c[2] * hit.v;
        }
      }
      const std::size_t o = 3 * (row * options.width + x);
      for (int k = 0; k < 3; ++k) image.pixels[o + k] = static_cast<float>(sum[k] / spp);
    }
    counter.add(1);
  });
  counter.finish();
  if (rays) *rays = static_cast<std::uint64_t>(spp) * options.width * options.height;
  return image;
}
}  // namespace

mesh::CameraSpec frame_camera(const mesh::PatchMesh& mesh) {
  const PatchSet patches = PatchSet::from_mesh(mesh);
  const RayCaster rays(patches);
  return frame_with(mesh, patches, rays);
}

Image render_image(const mesh::PatchMesh& mesh, const mesh::CameraSpec& camera,
                   const RenderOptions& options, std::uint64_t* rays, const ProgressFn& progress) {
  const PatchSet patches = PatchSet::from_mesh(mesh);
  const RayCaster caster(patches);
  return render_with(mesh, patches, caster, camera, options, rays, progress);
}

Image render_framed(const mesh::PatchMesh& mesh, const std::optional<mesh::CameraSpec>& camera,
                    const RenderOptions& options, std::uint64_t* rays, const ProgressFn& progress) {
  const PatchSet patches = PatchSet::from_mesh(mesh);
  const RayCaster caster(patches);
  const mesh::CameraSpec view = camera ? *camera : frame_with(mesh, patches, caster);
  return render_with(mesh, patches, caster, view, options, rays, progress);
}

}  // namespace rad
