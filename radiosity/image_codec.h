// The C interface of the OpenImageIO codec module (radiosity_oiio, built
// from image_codec_oiio.cpp). OpenImageIO pulls in some 250 shared
// libraries (OpenCV, FFmpeg, DCMTK, ...) that cost every process 0.4 s to
// load and initialise, with or without an image to write; image_io.cpp
// loads the module with dlopen only when an EXR is written or an image
// read (PNG is written with libpng: the module left 120 MB resident).
#pragma once

#include <cstddef>

extern "C" {

// Writes width x height RGB pixels: 8-bit (`bytes`) or float (`floats`),
// whichever is given, to `path` (its format from `format_path`'s
// extension). Returns 0, or nonzero with a message in error[0, error_size).
typedef int (*RadImageWriteFn)(const char* path, const char* format_path, int width, int height,
                               const unsigned char* bytes, const float* floats, char* error,
                               std::size_t error_size);
// Reads an image as float RGB: first with pixels == nullptr for the size,
// then into pixels[3 * width * height]. Returns 0, or nonzero with a message.
typedef int (*RadImageReadFn)(const char* path, int* width, int* height, float* pixels, char* error,
                              std::size_t error_size);
}
