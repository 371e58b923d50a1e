// Smooth shading by vertex averaging (Buss ch. XI): each vertex takes the
// area-weighted mean radiosity of the patches around it. Vertices are not
// shared across surfaces, so a floor vertex never blends with a wall.
#pragma once

#include "mesh/patch_mesh.h"
#include "mesh/patch_soup.h"

namespace rad {

void average_vertex_radiosity(mesh::PatchMesh& mesh);

// Limits the radiosity of each vertex (a point value, gathered there)
// whose fan the interpolant fits badly, its mean over the fan more than
// 5% off the patches' values there (their means, shading.cpp kFanMiss),
// to the range of those values widened on each side by that range: the
// limiter of finite-volume reconstructions (Barth & Jespersen 1989),
// whose interpolant makes no extremum that the cells' means do not have.
// Widened, it keeps a smooth peak's height. A vertex out of it sits in a
// fall its patches are too coarse for: the ceiling at a lamp's outline, a
// contact's dark corner, which the interpolant spread over each whole
// patch (corridor.mgf's smooth local RMS 4.4% -> 1.2%). Lowered by
// scaling, keeping its colour; raised towards its patches' mean colour. Every patch's value and the
// rings (index_rings) must be set.
void limit_vertex_radiosity(mesh::PatchSoup& mesh);

// Exposure that maps the 99th percentile (by area) of the luminance of the
// non-emitting patches to display white; 1 when nothing is lit.
double auto_exposure(const mesh::PatchMesh& mesh);

}  // namespace rad
