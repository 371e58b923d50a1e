// The OpenImageIO codec module (image_codec.h): compiled into its own
// shared object, loaded on demand by image_io.cpp.
#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cstring>
#include <string>
#include <vector>

#include "radiosity/image_codec.h"

namespace {
int fail(char* error, std::size_t size, const std::string& message) {
  if (size > 0) {
    std::strncpy(error, message.c_str(), size - 1);
    error[size - 1] = '\0';
  }
  return 1;
}
}  // namespace

extern "C" __attribute__((visibility("default"))) int rad_image_write(
    const char* path, const char* format_path, int width, int height, const unsigned char* bytes,
    const float* floats, char* error, std::size_t error_size) {
  auto out = OIIO::ImageOutput::create(format_path);
  if (!out)
    return fail(error, error_size, "OpenImageIO cannot write this format: " + OIIO::geterror());
  const OIIO::TypeDesc type = bytes ? OIIO::TypeDesc::UINT8 : OIIO::TypeDesc::FLOAT;
  OIIO::ImageSpec spec(width, height, 3, type);
  if (!bytes) spec.attribute("compression", "zip");
  const void* data = bytes ? static_cast<const void*>(bytes) : static_cast<const void*>(floats);
  if (!out->open(path, spec) || !out->write_image(type, data) || !out->close())
    return fail(error, error_size, "cannot write image: " + out->geterror());
  return 0;
}

extern "C" __attribute__((visibility("default"))) int rad_image_read(const char* path, int* width,
                                                                     int* height, float* pixels,
                                                                     char* error,
                                                                     std::size_t error_size) {
  auto in = OIIO::ImageInput::open(path);
  if (!in) return fail(error, error_size, "cannot read image: " + OIIO::geterror());
  const OIIO::ImageSpec& spec = in->spec();
  *width = spec.width;
  *height = spec.height;
  if (!pixels) return 0;
  const std::size_t count = static_cast<std::size_t>(spec.width) * spec.height;
  std::vector<float> all(count * spec.nchannels);
  if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, all.data()))
    return fail(error, error_size, "cannot read image: " + in->geterror());
  in->close();
  for (std::size_t i = 0; i < count; ++i)
    for (int k = 0; k < 3; ++k)
      pixels[3 * i + k] = all[i * spec.nchannels + std::min(k, spec.nchannels - 1)];
  return 0;
}
