// Rendering a solved patch mesh with Embree primary rays (image files:
// image_io.h).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "mesh/cornell.h"
#include "mesh/patch_mesh.h"
#include "parallel/huge_pages.h"
#include "radiosity/progress.h"

namespace rad {

enum class Shading { Smooth, Flat };
Shading parse_shading(const std::string& name);

struct RenderOptions {
  int width = 512;
  int height = 512;
  int samples_per_pixel = 4;  // stratified, fixed offsets: deterministic
  Shading shading = Shading::Smooth;
  double exposure = 1;
};

struct Image {
  int width = 0, height = 0;
  // Linear RGB, row-major from the top; every pixel is written by whoever
  // sizes it (the renderer's rows, the codec), so sizing writes nothing.
  OverwrittenVector<float> pixels;
  Rgb at(int x, int y) const {
    const std::size_t o = 3 * (static_cast<std::size_t>(y) * width + x);
    return {{pixels[o], pixels[o + 1], pixels[o + 2]}};
  }
};

// A camera for scenes without one (y up, or z up for scenes flatter along
// z): where the scene is open on a side of its box (rays from the centre
// leave through it), from outside that side, looking at the box's centre
// with a 40 degree field of view; where it is closed all round, from the
// inside eye and heading whose view reaches furthest, among eyes that see
// no surface's back (60 degrees).
mesh::CameraSpec frame_camera(const mesh::PatchMesh& mesh);

// Primary rays through pixel strata; the hit patch's flat radiosity or the
// barycentric interpolation of its vertex radiosities. Back faces and misses
// are black. Rows in parallel.
Image render_image(const mesh::PatchMesh& mesh, const mesh::CameraSpec& camera,
                   const RenderOptions& options, std::uint64_t* rays = nullptr,
                   const ProgressFn& progress = {});
// The same from `camera`, else from frame_camera's, with the mesh's patch
// set and BVH made once for both (the classroom's 300 k output triangles:
// 0.3 s each time).
Image render_framed(const mesh::PatchMesh& mesh, const std::optional<mesh::CameraSpec>& camera,
                    const RenderOptions& options, std::uint64_t* rays = nullptr,
                    const ProgressFn& progress = {});

}  // namespace rad
