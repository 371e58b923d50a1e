#pragma once

#include <string>

#include "mesh/scene.h"

namespace rad::mesh {

// Reads an MGF 2.0 scene (Materials and Geometry Format, as used by Radiance
// and RenderPark): vertices and faces, objects, transforms (xf, including
// arrays), includes with transforms, materials (rd diffuse reflectance, ed
// emission, sides), colours (cxy, cct, cmix; cspec approximated by three
// band averages, with a warning), and the curved primitives tessellated
// (sph, cyl, cone, ring, torus, prism). Specular and transmission parts are
// ignored with one warning. Two-sided materials (the default) get a
// reversed copy of each polygon, so that both sides are lit. Throws
// InputError with file and line.
Scene load_mgf(const std::string& path);

}  // namespace rad::mesh
