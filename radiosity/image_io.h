// Image files through OpenImageIO (PNG: 8-bit sRGB after exposure; EXR:
// linear float radiosity, no exposure). Kept apart from rendering so that
// tools that only solve need not link OpenImageIO.
#pragma once

#include <string>

#include "radiosity/render.h"

namespace rad {

// .png (exposure, sRGB, 8-bit) or .exr (linear half/float). Written to a
// temporary then renamed. Throws InputError on unknown extensions or failure.
void write_image(const Image& image, const std::string& path, double exposure);
// Reads an image back as linear float RGB (for tests and tools).
Image read_image(const std::string& path);

}  // namespace rad
