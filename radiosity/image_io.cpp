#include "radiosity/image_io.h"

#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "mesh/atomic_file.h"
#include "mesh/display.h"
#include "mesh/input_error.h"

namespace rad {

void write_image(const Image& image, const std::string& path, double exposure) {
  std::string ext = std::filesystem::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext != ".png" && ext != ".exr")
    throw InputError(path, "unknown image format '" + ext + "' (expected .png or .exr)");
  mesh::AtomicFile file(path);
  auto out = OIIO::ImageOutput::create(path);
  if (!out) throw InputError(path, "OpenImageIO cannot write this format: " + OIIO::geterror());
  if (ext == ".png") {
    OIIO::ImageSpec spec(image.width, image.height, 3, OIIO::TypeDesc::UINT8);
    std::vector<unsigned char> bytes(image.pixels.size());
    for (std::size_t i = 0; i < bytes.size(); ++i)
      bytes[i] = static_cast<unsigned char>(
          std::lround(255.0 * mesh::srgb_encode(image.pixels[i] * exposure)));
    if (!out->open(file.temp_path(), spec) ||
        !out->write_image(OIIO::TypeDesc::UINT8, bytes.data()) || !out->close())
      throw InputError(path, "cannot write image: " + out->geterror());
  } else {
    OIIO::ImageSpec spec(image.width, image.height, 3, OIIO::TypeDesc::FLOAT);
    spec.attribute("compression", "zip");
    if (!out->open(file.temp_path(), spec) ||
        !out->write_image(OIIO::TypeDesc::FLOAT, image.pixels.data()) || !out->close())
      throw InputError(path, "cannot write image: " + out->geterror());
  }
  file.commit();
}

Image read_image(const std::string& path) {
  auto in = OIIO::ImageInput::open(path);
  if (!in) throw InputError(path, "cannot read image: " + OIIO::geterror());
  const OIIO::ImageSpec& spec = in->spec();
  Image image;
  image.width = spec.width;
  image.height = spec.height;
  std::vector<float> all(static_cast<std::size_t>(spec.width) * spec.height * spec.nchannels);
  in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, all.data());
  in->close();
  image.pixels.resize(3 * static_cast<std::size_t>(spec.width) * spec.height);
  for (std::size_t i = 0; i < static_cast<std::size_t>(spec.width) * spec.height; ++i)
    for (int k = 0; k < 3; ++k)
      image.pixels[3 * i + k] = all[i * spec.nchannels + std::min(k, spec.nchannels - 1)];
  return image;
}

}  // namespace rad
