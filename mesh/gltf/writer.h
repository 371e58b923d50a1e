#pragma once

#include <string>

#include "mesh/patch_mesh.h"
#include "mesh/ply_io.h"

namespace rad::mesh {

// glTF 2.0 export of a solved patch mesh with tinygltf: binary (.glb) or
// text with the buffer embedded as a data: URI (.gltf), chosen by the
// extension. One node and mesh per surface, named after it; per vertex
// POSITION (with its min and max), NORMAL, COLOR_0 (the display colour
// clamp(exposure * radiosity), linear as glTF requires: a viewer's sRGB
// output then shows what the PNG shows) and _RADIOSITY (the linear smooth
// radiosity), all float; vertices split per side as in the PLY. The
// material is unlit (KHR_materials_unlit, white), so viewers show the baked
// light as it is; its extras keep the surface's reflectance and emission,
// so that load_gltf can solve the file again. The exposure goes in the
// asset's extras. Written atomically; throws InputError.
void write_gltf(const PatchMesh& mesh, const std::string& path, const ExportOptions& options);

}  // namespace rad::mesh
