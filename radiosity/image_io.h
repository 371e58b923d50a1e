// Image files: PNG (8-bit sRGB after exposure) written with libpng; EXR
// (linear float radiosity, no exposure) and reading through OpenImageIO,
// in a module loaded on first use (image_codec.h). Kept apart from
// rendering so that tools that only solve need not link either.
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
