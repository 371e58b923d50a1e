#pragma once

#include "mesh/scene.h"

namespace rad::mesh {

// The Cornell box from Cornell's published measurement data (mm, +y up, open
// front at z = 0), one polygon per published quad, the red left wall
// non-planar as published, the light 0.1 mm below the ceiling facing down.
Scene cornell_box();

struct CameraSpec {
  Vec3 eye, target, up;
  double vertical_fov_degrees = 0;
};
// The published camera: eye (278, 273, -800) looking along +z, 35 mm lens on
// a 25 mm film, a vertical field of view of 2 atan(12.5 / 35) = 39.3 degrees.
CameraSpec cornell_camera();

}  // namespace rad::mesh
