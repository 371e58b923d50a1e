#pragma once

#include <string>

#include "mesh/scene.h"

namespace rad::mesh {

// Reads an OBJ file and its MTL library with tinyobjloader: Kd is the
// reflectance, Ke the emitted radiosity. Polygons keep their vertex count
// (they are triangulated later, in their plane, by the mesher). A missing
// MTL file is a warning naming it; faces then get a default grey.
// Throws InputError (file and line) on unreadable, empty or malformed files.
Scene load_obj(const std::string& path);

}  // namespace rad::mesh
