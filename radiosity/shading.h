// Smooth shading by vertex averaging (Buss ch. XI): each vertex takes the
// area-weighted mean radiosity of the patches around it. Vertices are not
// shared across surfaces, so a floor vertex never blends with a wall.
#pragma once

#include "mesh/patch_mesh.h"

namespace rad {

void average_vertex_radiosity(mesh::PatchMesh& mesh);

// Exposure that maps the 99th percentile (by area) of the luminance of the
// non-emitting patches to display white; 1 when nothing is lit.
double auto_exposure(const mesh::PatchMesh& mesh);

}  // namespace rad
