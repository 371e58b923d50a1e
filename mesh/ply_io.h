// PLY and OFF export of a solved patch mesh, and PLY import of our own files
// (to render a solved mesh again without solving).
#pragma once

#include <string>

#include "mesh/patch_mesh.h"

namespace rad::mesh {

struct ExportOptions {
  bool ascii = false;   // PLY: ASCII instead of binary little-endian
  double exposure = 1;  // display colour = sRGB(clamp(exposure * radiosity))
};

// PLY: per vertex float x y z, uchar red green blue (display colour of the
// smooth radiosity), float radiosity_r/g/b (linear, smooth); per face the
// vertex list, float radiosity_r/g/b (the patch's own value), int surface,
// float area. The exposure is kept in a header comment.
void write_ply(const PatchMesh& mesh, const std::string& path, const ExportOptions& options);

// OFF with vertex colours (COFF), RGBA 0..255.
void write_off(const PatchMesh& mesh, const std::string& path, const ExportOptions& options);

struct PlyContents {
  PatchMesh mesh;
  double exposure = 0;  // 0 when the file names none
  bool has_radiosity = false;
};
// Reads PLY files (binary little-endian or ASCII) with at least vertex x y z
// and faces; radiosity properties where present. Throws InputError.
PlyContents read_ply(const std::string& path);

}  // namespace rad::mesh
